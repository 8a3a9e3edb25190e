//! A request to stop, for the computations that run long inside one step of a run: the
//! packing and an AQS relaxation poll it, where the run loop sees it only between steps
//! (measured before: 42 s for a 40,000-bubble packing, and an AQS relaxation at force
//! tolerance 1e-12 without end). The CLI sets it from SIGTERM and SIGINT; a library user
//! may set it from anywhere.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// The flag itself (for a signal handler to set).
pub fn flag() -> &'static AtomicBool {
    &REQUESTED
}

/// Asks every computation that polls the flag to stop.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Withdraws a request (a library user starting a new run after an interrupted one).
pub fn clear() {
    REQUESTED.store(false, Ordering::SeqCst);
}

/// Whether a stop was asked for.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}
