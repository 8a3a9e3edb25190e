//! (a), (b): linear problems with known solutions, adaptive steps.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::Tolerance;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Largest deviation from `exp(-λ t)` over the output times, for `y' = -λ_k y_k`.
fn diagonal_error<I: Stepper<Linear>>(it: &mut I, lambda: &[f64], tol: f64) -> (f64, f64) {
    let mut sys = Linear::diagonal(lambda);
    let mut y = vec![[1.0, -1.0]; lambda.len() / 2];
    let y0: Vec<f64> = y.as_flattened().to_vec();
    let mut t = 0.0;
    let mut worst = 0.0f64;
    for t_out in [1e-3, 1e-2, 0.1, 0.5, 1.0, 2.0] {
        integrate_to(
            it,
            &mut sys,
            &mut t,
            &mut y,
            t_out,
            Tolerance::absolute(tol),
        );
        for (k, (&yk, &l)) in y.as_flattened().iter().zip(lambda).enumerate() {
            worst = worst.max((yk - y0[k] * (-l * t_out).exp()).abs());
        }
    }
    // The stiffest modes must be gone, not merely bounded.
    let stiff = y.as_flattened()[lambda.len() - 1].abs();
    (worst, stiff)
}

#[test]
fn a_scalar_decays_with_rates_up_to_1e4() {
    let lambda = log_spaced(1.0, 1e4, 16);
    for tol in [1e-4, 1e-6] {
        let mut r = Rkc::new(8, rkc::Settings::default());
        let (er, sr) = diagonal_error(&mut r, &lambda, tol);
        let mut w = Rosw::new(rosw::ROS2, 8, rosw::Settings::default());
        let (ew, sw) = diagonal_error(&mut w, &lambda, tol);
        println!(
            "(a) tol {tol:e}: RKC max error {er:.2e} ({:?}, max stages {}), ROS2 max error {ew:.2e} ({:?})",
            r.counters(),
            r.last_stages(),
            w.counters()
        );
        assert!(er < 30.0 * tol, "RKC error {er:e} at tol {tol:e}");
        assert!(ew < 30.0 * tol, "ROS2 error {ew:e} at tol {tol:e}");
        assert!(
            sr < tol && sw < tol,
            "stiff mode not damped: {sr:e}, {sw:e}"
        );
        // Stiffness must not drive the step: an explicit method needs ~ rho T / 2 = 1e4.
        // (ROS2's first-order estimate makes h ~ tol^(1/2), so at 1e-6 accuracy does.)
        if tol == 1e-4 {
            assert!(r.counters().accepted < 300 && w.counters().accepted < 2000);
        }
    }
}

fn modal_errors<I: Stepper<Linear>>(it: &mut I, modal: &Modal, y0: &[f64], tol: f64) -> f64 {
    let mut sys = Linear::new(modal.a(), modal.dim);
    let mut y = to_v2(y0);
    let mut t = 0.0;
    let mut worst = 0.0f64;
    for k in 1..=30 {
        let t_out = 0.05 * k as f64;
        integrate_to(
            it,
            &mut sys,
            &mut t,
            &mut y,
            t_out,
            Tolerance::absolute(tol),
        );
        let exact = to_v2(&modal.exact(y0, t_out));
        worst = worst.max(max_diff(&y, &exact));
    }
    worst
}

#[test]
fn b_mass_weighted_linear_system_matches_its_eigendecomposition() {
    let modal = Modal::new(log_spaced(1.0, 1e3, 20), 7);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let y0: Vec<f64> = (0..20).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let tol = 1e-6;
    let mut r = Rkc::new(10, rkc::Settings::default());
    let er = modal_errors(&mut r, &modal, &y0, tol);
    let mut w = Rosw::new(rosw::ROS2, 10, rosw::Settings::default());
    let ew = modal_errors(&mut w, &modal, &y0, tol);
    println!(
        "(b) RKC max error {er:.2e} {:?}; ROS2 max error {ew:.2e} {:?}",
        r.counters(),
        w.counters()
    );
    // RKC: global error ~ tol^(2/3) under absolute control (h ~ tol^(1/3)), ~10 tol here.
    assert!(er < 30.0 * tol, "RKC error {er:e}");
    assert!(ew < 5.0 * tol, "ROS2 error {ew:e}");
}
