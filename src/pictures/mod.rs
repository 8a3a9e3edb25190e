//! Pictures: the paper's figures ([`plot`]), configurations drawn as disks ([`render`]) and
//! movies ([`movie`]), as PNG and SVG. Reads run folders through [`crate::io`] and re-runs
//! events through [`crate::simulation`].

pub mod movie;
pub mod plot;
pub mod render;
