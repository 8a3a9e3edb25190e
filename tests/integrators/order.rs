//! (c), (e): convergence order under fixed steps on a smooth nonlinear problem.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};

const N: usize = 6;
const T: f64 = 2.0;

/// Stiff (rho ~ 8000) so that RKC uses from 4 to 12 stages.
fn stiff_ring() -> Ring {
    Ring {
        kappa: 2000.0,
        alpha: 1.0,
        drive: 3.0,
    }
}

/// Mildly stiff (rho ~ 10), so that h rho < 1 over the whole range: the order of a W-method
/// with a wrong W is an asymptotic property, and h rho >> 1 hides it behind large terms in
/// (h J)^k.
fn ring() -> Ring {
    Ring {
        kappa: 1.0,
        alpha: 0.5,
        drive: 3.0,
    }
}

fn reference(
    mut sys: Ring,
    y0: &[foam::dynamics::integrate::V2],
) -> Vec<foam::dynamics::integrate::V2> {
    rk4(&mut sys, y0, T, 200_000)
}

/// A start on the slow manifold of the stiff ring: an unresolved O(1) stiff transient,
/// damped only by |R| <= 0.95 per RKC step, would leak into the smooth modes through the
/// nonlinearity and swamp the O(h²) error with an erratic, s-dependent one.
fn stiff_start() -> Vec<foam::dynamics::integrate::V2> {
    rk4(&mut stiff_ring(), &Ring::initial(N), 0.1, 20_000)
}

/// Global errors at `T` for `T/steps`, each run from scratch.
fn errors<I: Stepper<S>, S>(make: impl Fn() -> (I, S), steps: &[usize]) -> Vec<f64> {
    let exact = &reference(ring(), &Ring::initial(N));
    steps
        .iter()
        .map(|&m| {
            let (mut it, mut sys) = make();
            let mut y = Ring::initial(N);
            fixed_steps(&mut it, &mut sys, &mut y, T / m as f64, m);
            max_diff(&y, exact)
        })
        .collect()
}

fn check_order(label: &str, steps: &[usize], errs: &[f64]) {
    check_order_of(label, steps, errs, 2.0)
}

/// [`check_order`] for a method of order `order`.
fn check_order_of(label: &str, steps: &[usize], errs: &[f64], order: f64) {
    let hs: Vec<f64> = steps.iter().map(|&m| T / m as f64).collect();
    let local: Vec<f64> = errs.windows(2).map(|w| (w[0] / w[1]).log2()).collect();
    // The coarsest steps may be pre-asymptotic (ROS2's error has large (γ h J)^k terms):
    // fit the finest four, and require the order between the last halvings.
    let k = errs.len() - 4;
    let p = slope(&hs[k..], &errs[k..]);
    let e: Vec<String> = errs.iter().map(|e| format!("{e:.2e}")).collect();
    println!("{label}: errors {e:?}, successive orders {local:.2?}, fitted {p:.3}");
    let band = (order - 0.2)..=(order + 0.2);
    assert!(band.contains(&p), "{label}: fitted order {p}");
    for q in &local[local.len() - 2..] {
        assert!(
            band.contains(q),
            "{label}: order {q} between successive halvings"
        );
    }
}

#[test]
fn c_rkc_is_second_order_with_varying_stage_counts() {
    let steps = [100, 200, 400, 800, 1600];
    let y0 = stiff_start();
    let exact = reference(stiff_ring(), &y0);
    let mut stages = Vec::new();
    let errs: Vec<f64> = steps
        .iter()
        .map(|&m| {
            let mut it = Rkc::new(N + 1, rkc::Settings::default());
            let mut y = y0.clone();
            fixed_steps(&mut it, &mut stiff_ring(), &mut y, T / m as f64, m);
            stages.push(it.last_stages());
            max_diff(&y, &exact)
        })
        .collect();
    println!("(c) RKC stages per step size: {stages:?}");
    assert!(stages[0] >= 10, "the coarse steps should use many stages");
    check_order("(c) RKC", &steps, &errs);
}

#[test]
fn c_ros2_is_second_order() {
    let steps = [20, 40, 80, 160, 320, 640, 1280];
    let make = |fresh| {
        move || {
            (
                Rosw::new(rosw::ROS2, N + 1, rosw::Settings::default()),
                FdW::new(ring(), N + 1, 1.0, fresh),
            )
        }
    };
    check_order(
        "(c) ROS2, J frozen at y0",
        &steps,
        &errors(make(false), &steps),
    );
    check_order(
        "(c) ROS2, J every step",
        &steps,
        &errors(make(true), &steps),
    );
}

#[test]
fn e_ros2_stays_second_order_with_a_wrong_w() {
    let steps = [20, 40, 80, 160, 320, 640, 1280];
    for scale in [0.5, 2.0] {
        let make = move || {
            (
                Rosw::new(rosw::ROS2, N + 1, rosw::Settings::default()),
                FdW::new(ring(), N + 1, scale, true),
            )
        };
        check_order(
            &format!("(e) ROS2, J scaled by {scale}"),
            &steps,
            &errors(make, &steps),
        );
    }
    // W = I: explicit, so only steps inside the explicit stability limit (h rho < 2).
    let steps = [20, 40, 80, 160, 320];
    let make = || {
        (
            Rosw::new(rosw::ROS2, N + 1, rosw::Settings::default()),
            FdW::new(ring(), N + 1, 0.0, false),
        )
    };
    check_order("(e) ROS2, W = I", &steps, &errors(make, &steps));
}

#[test]
fn c_ros34pw2_is_third_order() {
    let steps = [20, 40, 80, 160, 320, 640];
    let make = |fresh| {
        move || {
            (
                Rosw::new(rosw::ROS34PW2, N + 1, rosw::Settings::default()),
                FdW::new(ring(), N + 1, 1.0, fresh),
            )
        }
    };
    for (fresh, label) in [(false, "J frozen at y0"), (true, "J every step")] {
        check_order_of(
            &format!("(c) ROS34PW2, {label}"),
            &steps,
            &errors(make(fresh), &steps),
            3.0,
        );
    }
}

/// The order of a W-method holds for any `W`: a Jacobian scaled by a half or two, and
/// none at all (explicit, inside its stability limit).
#[test]
fn e_ros34pw2_stays_third_order_with_a_wrong_w() {
    let steps = [20, 40, 80, 160, 320, 640];
    for scale in [0.5, 2.0] {
        let make = move || {
            (
                Rosw::new(rosw::ROS34PW2, N + 1, rosw::Settings::default()),
                FdW::new(ring(), N + 1, scale, true),
            )
        };
        check_order_of(
            &format!("(e) ROS34PW2, J scaled by {scale}"),
            &steps,
            &errors(make, &steps),
            3.0,
        );
    }
    let make = || {
        (
            Rosw::new(rosw::ROS34PW2, N + 1, rosw::Settings::default()),
            FdW::new(ring(), N + 1, 0.0, false),
        )
    };
    check_order_of("(e) ROS34PW2, W = I", &steps, &errors(make, &steps), 3.0);
}
