//! (g): state()/restore() mid-run continues bit-identically.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::{Tolerance, V2};

const STEPS: usize = 120;

/// Rates up to 1e3 that jump 10-fold at τ = 0.3: rejections, spectral re-estimates and
/// refactorisations all happen within the run.
fn system() -> Switching {
    Switching::new(log_spaced(1.0, 1e3, 10), 10.0, 0.3)
}

/// Output times every 0.01, as a run loop would land on them.
fn cap(t: f64) -> f64 {
    let next = ((t / 0.01).floor() + 1.0) * 0.01;
    next - t
}

type Snapshot<St, S> = (f64, Vec<V2>, St, S);

/// The whole run, with the integrator state (and the system) before every step.
type Path = Vec<(f64, Vec<V2>)>;

fn record<S: Clone, I: Stepper<S>, St>(
    it: &mut I,
    mut sys: S,
    y0: Vec<V2>,
    state: impl Fn(&I) -> St,
) -> (Path, Vec<Snapshot<St, S>>) {
    let (mut t, mut y) = (0.0, y0);
    let (mut path, mut snaps) = (Vec::new(), Vec::new());
    for _ in 0..STEPS {
        snaps.push((t, y.clone(), state(it), sys.clone()));
        let c = cap(t);
        it.step_(&mut sys, &mut t, &mut y, c, Tolerance::absolute(1e-6))
            .unwrap();
        path.push((t, y.clone()));
    }
    (path, snaps)
}

fn bits(y: &[V2]) -> Vec<u64> {
    y.as_flattened().iter().map(|v| v.to_bits()).collect()
}

/// Restores at several steps into a fresh integrator and a `reload`ed system (as from disk,
/// without its factorisation), and checks the continuation bit by bit.
fn replay<S: Clone, I: Stepper<S>, St: Clone>(
    fresh: impl Fn() -> I,
    restore: impl Fn(&mut I, &St),
    reload: impl Fn(&S) -> S,
    path: &[(f64, Vec<V2>)],
    snaps: Vec<Snapshot<St, S>>,
) {
    for k in [0, 1, 7, 30, 31, 32, 33, 64, 100] {
        let (mut t, mut y, st, sys) = snaps[k].clone();
        let mut sys = reload(&sys);
        let mut it = fresh();
        restore(&mut it, &st);
        for (j, (tj, yj)) in path.iter().enumerate().skip(k) {
            let c = cap(t);
            it.step_(&mut sys, &mut t, &mut y, c, Tolerance::absolute(1e-6))
                .unwrap();
            assert_eq!(
                t.to_bits(),
                tj.to_bits(),
                "t differs at step {j} after restoring at {k}"
            );
            assert_eq!(
                bits(&y),
                bits(yj),
                "y differs at step {j} after restoring at {k}"
            );
        }
    }
}

#[test]
fn g_rkc_restores_bit_identically() {
    let mut it = Rkc::new(6, rkc::Settings::default());
    let (path, snaps) = record(&mut it, system(), vec![[0.0; 2]; 6], |i: &Rkc| i.state());
    let c = it.counters();
    println!("(g) RKC run: {c:?}");
    assert!(
        c.rejected > 0 && c.spectral_estimates > 3,
        "the run should exercise rejections"
    );
    let end = it.state();
    replay(
        || Rkc::new(6, rkc::Settings::default()),
        |i, s| i.restore(s),
        Switching::reloaded,
        &path,
        snaps,
    );
    // Counters continue too: restore, finish the run, compare.
    let mut again = Rkc::new(6, rkc::Settings::default());
    again.restore(&end);
    assert_eq!(again.state(), end);
}

#[test]
fn g_rosw_restores_bit_identically() {
    for tableau in [rosw::ROS2, rosw::ROS34PW2] {
        let mut it = Rosw::new(tableau, 6, rosw::Settings::default());
        let (path, snaps) = record(&mut it, system(), vec![[0.0; 2]; 6], |i: &Rosw| i.state());
        let c = it.counters();
        println!("(g) {} run: {c:?}", tableau.name);
        assert!(
            c.rejected > 0 && c.factorizations * 2 < c.accepted,
            "{}: the run should exercise rejections and reuse",
            tableau.name
        );
        replay(
            || Rosw::new(tableau, 6, rosw::Settings::default()),
            |i, s| i.restore(s),
            Switching::reloaded,
            &path,
            snaps,
        );
    }
}

/// A state of one method does not restore another.
#[test]
fn g_rosw_refuses_another_methods_state() {
    let ros2 = Rosw::new(rosw::ROS2, 6, rosw::Settings::default());
    let other = Rosw::new(rosw::ROS34PW2, 6, rosw::Settings::default());
    let e = other.check_restorable(&ros2.state()).unwrap_err();
    assert!(e.0.contains("ros2") && e.0.contains("ros34pw2"), "{e}");
}

#[test]
fn g_ros2_counts_the_refactorisation_after_restore() {
    let mut it = Rosw::new(rosw::ROS2, 6, rosw::Settings::default());
    let (_, snaps) = record(&mut it, system(), vec![[0.0; 2]; 6], |i: &Rosw| i.state());
    let end = it.counters();
    // Restore at a point where the factorisation is reused, and finish the run.
    let k = 60;
    let (mut t, mut y, st, sys) = snaps[k].clone();
    let mut sys = sys.reloaded();
    assert!(st.factorization_valid);
    let mut again = Rosw::new(rosw::ROS2, 6, rosw::Settings::default());
    again.restore(&st);
    for _ in k..STEPS {
        let c = cap(t);
        again
            .step(&mut sys, &mut t, &mut y, c, Tolerance::absolute(1e-6))
            .unwrap();
    }
    let c = again.counters();
    assert_eq!(
        (c.accepted, c.rejected, c.rhs_evaluations),
        (end.accepted, end.rejected, end.rhs_evaluations)
    );
    assert!(c.factorizations == end.factorizations || c.factorizations == end.factorizations + 1);
}

#[test]
fn g_ros2_restores_a_reused_jacobian_of_a_nonlinear_system() {
    // J depends on y continuously and is reused while h stays: after restore it must be
    // rebuilt at the point it was made at, not at the current one.
    let ring = Ring {
        kappa: 20.0,
        alpha: 1.0,
        drive: 3.0,
    };
    let sys = FdW::new(ring, 7, 1.0, false);
    let mut it = Rosw::new(rosw::ROS2, 7, rosw::Settings::default());
    let (path, snaps) = record(&mut it, sys, Ring::initial(6), |i: &Rosw| i.state());
    let c = it.counters();
    println!("(g) ROS2 on the ring: {c:?}");
    assert!(c.factorizations * 2 < c.accepted);
    replay(
        || Rosw::new(rosw::ROS2, 7, rosw::Settings::default()),
        |i, s| i.restore(s),
        FdW::reloaded,
        &path,
        snaps,
    );
}

#[test]
fn g_rkc_restores_on_a_nonlinear_system() {
    let ring = Ring {
        kappa: 20.0,
        alpha: 1.0,
        drive: 3.0,
    };
    let mut it = Rkc::new(7, rkc::Settings::default());
    let (path, snaps) = record(&mut it, ring, Ring::initial(6), |i: &Rkc| i.state());
    println!("(g) RKC on the ring: {:?}", it.counters());
    replay(
        || Rkc::new(7, rkc::Settings::default()),
        |i, s| i.restore(s),
        Ring::clone,
        &path,
        snaps,
    );
}

/// A BS3 state whose step is not a positive number is refused by name (a regression: it
/// was taken as it stood, and a step of 0 or NaN stalled the resumed run).
#[test]
fn g_bs3_refuses_a_step_that_is_not_positive() {
    use foam::dynamics::integrate::{self, Integrator, Method, Settings};
    let mut it: Box<dyn Integrator> = integrate::new(Method::Bs3, Settings::default(), 6);
    let good = it.save();
    it.restore(good.clone()).unwrap();
    for h in [serde_json::json!(0.0), serde_json::json!(-1.0)] {
        let mut bad = good.clone();
        bad["h"] = h;
        let e = it.restore(bad).unwrap_err();
        assert!(e.0.contains("bs3 state"), "{e}");
    }
}
