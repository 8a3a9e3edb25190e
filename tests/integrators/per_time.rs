//! (f): error-per-unit-step control makes the global error proportional to `per_time`.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::{Tolerance, V2};

const N: usize = 6;
const T: f64 = 5.0;

fn ring() -> Ring {
    Ring {
        kappa: 100.0,
        alpha: 1.0,
        drive: 3.0,
    }
}

/// On the slow manifold, so the error is the smooth solution's, not a transient's.
fn start() -> Vec<V2> {
    rk4(&mut ring(), &Ring::initial(N), 0.5, 20_000)
}

const OUTPUTS: usize = 50;

/// The reference at `T k / OUTPUTS`, `k = 0..=OUTPUTS`.
fn reference() -> Vec<Vec<V2>> {
    let mut r = vec![start()];
    for k in 0..OUTPUTS {
        let next = rk4(&mut ring(), &r[k], T / OUTPUTS as f64, 4000);
        r.push(next);
    }
    r
}

/// The largest error over the output times. (The error at one time is a poor measure: its
/// components change sign along the way, and a max over a grid of times is not.)
fn global_error<I: Stepper<S>, S>(
    mut it: I,
    mut sys: S,
    tol: Tolerance,
    exact: &[Vec<V2>],
) -> (f64, u64) {
    let (mut t, mut y) = (0.0, start());
    let mut worst = 0.0f64;
    for (k, yk) in exact.iter().enumerate().skip(1) {
        integrate_to(
            &mut it,
            &mut sys,
            &mut t,
            &mut y,
            T * k as f64 / OUTPUTS as f64,
            tol,
        );
        worst = worst.max(max_diff(&y, yk));
    }
    (worst, it.counters_().accepted)
}

fn geometric_mean(xs: &[f64]) -> f64 {
    (xs.iter().map(|x| x.ln()).sum::<f64>() / xs.len() as f64).exp()
}

fn ratios(errs: &[f64]) -> Vec<f64> {
    errs.windows(2).map(|w| w[0] / w[1]).collect()
}

#[test]
fn f_halving_per_time_halves_the_rkc_error() {
    let exact = reference();
    let rkc = || Rkc::new(N + 1, rkc::Settings::default());
    let ps = [4e-4, 2e-4, 1e-4, 5e-5, 2.5e-5];
    let runs: Vec<(f64, u64)> = ps
        .iter()
        .map(|&p| global_error(rkc(), ring(), Tolerance::per_unit_time(p), &exact))
        .collect();
    let errs: Vec<f64> = runs.iter().map(|r| r.0).collect();
    let r = ratios(&errs);
    let steps: Vec<u64> = runs.iter().map(|r| r.1).collect();
    println!(
        "(f) RKC per_time {ps:?}: errors {}, steps {steps:?}, ratios {r:.2?}",
        sci(&errs)
    );
    // For contrast: absolute control gives error ~ tol^(2/3), ratio 2^(2/3) = 1.59.
    let abs: Vec<f64> = ps
        .iter()
        .map(|&p| global_error(rkc(), ring(), Tolerance::absolute(p * 0.1), &exact).0)
        .collect();
    println!(
        "(f) RKC abs = per_time/10: errors {}, ratios {:.2?}",
        sci(&abs),
        ratios(&abs)
    );
    let g = geometric_mean(&r);
    println!(
        "(f) RKC: mean ratio per halving {g:.2} with per_time, {:.2} with abs",
        geometric_mean(&ratios(&abs))
    );
    assert!(
        (1.75..=2.3).contains(&g),
        "mean error ratio {g} for halved per_time"
    );
    for q in &r {
        assert!(
            (1.5..=2.6).contains(q),
            "error ratio {q} for halved per_time"
        );
    }
    // And the error per unit time is of the order of per_time.
    for (e, p) in errs.iter().zip(ps) {
        assert!(*e < p * T, "error {e} above per_time * T = {}", p * T);
    }
}

#[test]
fn f_per_time_bounds_the_ros2_error() {
    let exact = reference();
    let ros2 = || {
        (
            Rosw::new(rosw::ROS2, N + 1, rosw::Settings::default()),
            FdW::new(ring(), N + 1, 1.0, true),
        )
    };
    let ps = [1e-2, 5e-3, 2.5e-3, 1.25e-3, 6.25e-4];
    let runs: Vec<(f64, u64)> = ps
        .iter()
        .map(|&p| {
            let (it, sys) = ros2();
            global_error(it, sys, Tolerance::per_unit_time(p), &exact)
        })
        .collect();
    let errs: Vec<f64> = runs.iter().map(|r| r.0).collect();
    let r = ratios(&errs);
    let steps: Vec<u64> = runs.iter().map(|r| r.1).collect();
    println!(
        "(f) ROS2 per_time {ps:?}: errors {}, steps {steps:?}, ratios {r:.2?}",
        sci(&errs)
    );
    let abs: Vec<f64> = ps
        .iter()
        .map(|&p| {
            let (it, sys) = ros2();
            global_error(it, sys, Tolerance::absolute(p * 0.1), &exact).0
        })
        .collect();
    println!(
        "(f) ROS2 abs = per_time/10: errors {}, ratios {:.2?}",
        sci(&abs),
        ratios(&abs)
    );
    for (e, p) in errs.iter().zip(ps) {
        assert!(*e < p * T, "error {e} above per_time * T = {}", p * T);
    }
    let g = geometric_mean(&r);
    println!(
        "(f) ROS2: mean ratio per halving {g:.2} with per_time, {:.2} with abs",
        geometric_mean(&ratios(&abs))
    );
    // The estimate is first order (see ros2's doc): at least proportional, up to quadratic.
    assert!(
        (1.75..=4.5).contains(&g),
        "mean error ratio {g} for halved per_time"
    );
}
