//! (h): cost on a stiff (ρ = 1e3), slowly forced linear problem, against an explicit
//! third-order method; and ROS2's factorisation reuse.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::{Tolerance, V2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const T: f64 = 30.0;
const TOL: f64 = 1e-4;
const OMEGA: f64 = 0.3;

fn forced() -> Linear {
    let modal = Modal::new(log_spaced(1.0, 1e3, 20), 11);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let amp = (0..10)
        .map(|_| [rng.gen_range(0.5..1.5), rng.gen_range(0.5..1.5)])
        .collect();
    let mut sys = Linear::new(modal.a(), 20).forced(amp);
    sys.omega = OMEGA;
    sys
}

fn start() -> Vec<V2> {
    vec![[0.0, 0.0]; 11]
}

fn run<I: Stepper<Linear>>(it: &mut I, sys: &mut Linear) -> Vec<V2> {
    let (mut t, mut y) = (0.0, start());
    integrate_to(it, sys, &mut t, &mut y, T, Tolerance::absolute(TOL));
    y
}

#[test]
fn h_rkc_is_far_cheaper_than_an_explicit_third_order_method() {
    // h λ_max = 0.1: RK4's own error is ~1e-12.
    let exact = rk4(&mut forced(), &start(), T, 300_000);
    let mut r = Rkc::new(11, rkc::Settings::default());
    let yr = run(&mut r, &mut forced());
    let bs = bs3(&mut forced(), &start(), T, TOL, 1e-4);
    let mut w = Rosw::new(rosw::ROS2, 11, rosw::Settings::default());
    let yw = run(&mut w, &mut forced());
    let mut sys = forced();
    sys.clock_column = true;
    let mut w2 = Rosw::new(rosw::ROS2, 11, rosw::Settings::default());
    let yw2 = run(&mut w2, &mut sys);
    let (er, eb, ew, ew2) = (
        max_diff(&yr, &exact),
        max_diff(&bs.y, &exact),
        max_diff(&yw, &exact),
        max_diff(&yw2, &exact),
    );
    let c = r.counters();
    println!(
        "(h) RKC: {} evaluations ({} for ρ), {} steps, {} rejected, error {er:.2e}",
        c.rhs_evaluations,
        r.rho_evaluations(),
        c.accepted,
        c.rejected
    );
    println!(
        "(h) BS3: {} evaluations, {} steps, {} rejected, error {eb:.2e}",
        bs.evaluations, bs.accepted, bs.rejected
    );
    println!(
        "(h) ROS2, W without ∂f/∂τ: {:?}, error {ew:.2e}",
        w.counters()
    );
    println!(
        "(h) ROS2, W with ∂f/∂τ: {:?}, error {ew2:.2e}",
        w2.counters()
    );
    assert!(er < 10.0 * TOL && eb < 10.0 * TOL, "errors {er:e}, {eb:e}");
    assert!(
        5 * c.rhs_evaluations < bs.evaluations,
        "RKC {} vs BS3 {} evaluations",
        c.rhs_evaluations,
        bs.evaluations
    );
}

#[test]
fn ros2_reuses_factorizations() {
    let mut sys = forced();
    sys.clock_column = true;
    // a narrow band: on this smooth problem the default [1, 2] (chosen on the foam, where a
    // factorisation costs ten steps' evaluations) trades more steps for fewer factorisations
    let mut with_band = Rosw::new(
        rosw::ROS2,
        11,
        rosw::Settings {
            reuse_band: (1.0, 1.2),
            ..Default::default()
        },
    );
    run(&mut with_band, &mut sys.clone());
    let mut without = Rosw::new(
        rosw::ROS2,
        11,
        rosw::Settings {
            reuse_band: (1.0, 1.0),
            ..Default::default()
        },
    );
    run(&mut without, &mut sys);
    let (a, b) = (with_band.counters(), without.counters());
    println!("(h) ROS2 band [1, 1.2]: {a:?}");
    println!("(h) ROS2 band [1, 1]:   {b:?}");
    assert!(a.factorizations * 2 < a.accepted, "little reuse: {a:?}");
    assert!(
        b.factorizations >= b.accepted,
        "without the band every step refactorises"
    );
    assert!(
        a.accepted < b.accepted + b.accepted / 4,
        "the band costs too many steps"
    );
}
