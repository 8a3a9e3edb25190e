//! StepError cases, failure handling, and the h_cap logic.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, Rkc};
use foam::dynamics::integrate::rosw::{self, Rosw};
use foam::dynamics::integrate::{LinearlyImplicit, StepError, System, Tolerance, V2};

/// `y' = 1` in every coordinate; evaluation fails beyond `limit` (an "unphysical" state),
/// and `prepare` fails for `c > c_max`.
#[derive(Clone, Debug)]
struct Wall {
    limit: f64,
    c_max: f64,
}

impl System for Wall {
    type Error = Fail;
    fn eval(&mut self, _t: f64, y: &[V2], dydt: &mut [V2]) -> Result<(), Fail> {
        if y.as_flattened().iter().any(|&v| v > self.limit) {
            return Err("beyond the wall");
        }
        dydt.fill([1.0, 1.0]);
        Ok(())
    }
}

impl LinearlyImplicit for Wall {
    fn prepare(&mut self, _t: f64, _y: &[V2], _ahead: &[V2], c: f64) -> Result<(), Fail> {
        if c > self.c_max {
            Err("cannot factorise")
        } else {
            Ok(())
        }
    }
    fn solve(&mut self, _b: &mut [V2]) -> Result<(), Fail> {
        Ok(())
    }
}

fn settings() -> (rkc::Settings, rosw::Settings) {
    let r = rkc::Settings {
        h_init: 1e-2,
        h_min: 1e-4,
        ..Default::default()
    };
    let w = rosw::Settings {
        h_init: 1e-2,
        h_min: 1e-4,
        ..Default::default()
    };
    (r, w)
}

#[test]
fn underflow_carries_the_last_system_error() {
    // 1e-5 from the wall: every step longer than that fails, and h_min is 1e-4.
    let y0 = vec![[1.0 - 1e-5, 0.0]; 3];
    let mut sys = Wall {
        limit: 1.0,
        c_max: f64::INFINITY,
    };
    let (rs, ws) = settings();
    let mut t = 0.0;
    let mut y = y0.clone();
    let e = Rkc::new(3, rs).step(&mut sys, &mut t, &mut y, 1.0, Tolerance::absolute(1e-3));
    assert!(
        matches!(e, Err(StepError::StepSizeUnderflow { h, last_error: Some("beyond the wall"), .. }) if h < 1e-4),
        "{e:?}"
    );
    assert_eq!((t, &y), (0.0, &y0), "a failed step must leave (t, y) alone");
    let e =
        Rosw::new(rosw::ROS2, 3, ws).step(&mut sys, &mut t, &mut y, 1.0, Tolerance::absolute(1e-3));
    assert!(
        matches!(
            e,
            Err(StepError::StepSizeUnderflow {
                last_error: Some("beyond the wall"),
                ..
            })
        ),
        "{e:?}"
    );
    assert_eq!((t, &y), (0.0, &y0));
}

#[test]
fn a_failing_stage_is_a_rejection_with_a_shorter_retry() {
    let mut sys = Wall {
        limit: 1.0,
        c_max: f64::INFINITY,
    };
    let (rs, ws) = settings();
    for which in 0..2 {
        let (mut t, mut y) = (0.0, vec![[1.0 - 3e-3, 0.0]; 3]);
        let (h, c) = if which == 0 {
            let mut it = Rkc::new(3, rs);
            let h = it
                .step(&mut sys, &mut t, &mut y, 1.0, Tolerance::absolute(1e-3))
                .unwrap();
            let c = it.counters();
            // The radius is estimated once at this point: the rejections there keep it.
            assert!(c.rejected > 0);
            assert_eq!(c.spectral_estimates, 1);
            (h, c)
        } else {
            let mut it = Rosw::new(rosw::ROS2, 3, ws);
            (
                it.step(&mut sys, &mut t, &mut y, 1.0, Tolerance::absolute(1e-3))
                    .unwrap(),
                it.counters(),
            )
        };
        assert!(h <= 3e-3 && c.rejected >= 1 && c.accepted == 1, "{h} {c:?}");
        assert_eq!(t, h);
    }
}

#[test]
fn ros2_retries_when_prepare_fails() {
    let mut sys = Wall {
        limit: f64::INFINITY,
        c_max: 1e-3,
    };
    let (_, ws) = settings();
    let mut it = Rosw::new(rosw::ROS2, 3, ws);
    let (mut t, mut y) = (0.0, vec![[0.0, 0.0]; 3]);
    let h = it
        .step(&mut sys, &mut t, &mut y, 1.0, Tolerance::absolute(1e-3))
        .unwrap();
    assert!(rosw::ROS2.gamma[0][0] * h <= 1e-3 && it.counters().rejected >= 1);
}

#[test]
fn too_many_steps_and_failure_at_the_accepted_point() {
    let mut sys = Wall {
        limit: 10.0,
        c_max: f64::INFINITY,
    };
    let (mut rs, mut ws) = settings();
    rs.max_steps = 3;
    ws.max_steps = 3;
    let mut r = Rkc::new(1, rs);
    let mut w = Rosw::new(rosw::ROS2, 1, ws);
    let (mut t1, mut y1, mut t2, mut y2) = (0.0, vec![[0.0; 2]], 0.0, vec![[0.0; 2]]);
    for _ in 0..3 {
        r.step(&mut sys, &mut t1, &mut y1, 1e-3, Tolerance::absolute(1e-3))
            .unwrap();
        w.step(&mut sys, &mut t2, &mut y2, 1e-3, Tolerance::absolute(1e-3))
            .unwrap();
    }
    let e = r.step(&mut sys, &mut t1, &mut y1, 1e-3, Tolerance::absolute(1e-3));
    assert!(
        matches!(e, Err(StepError::TooManySteps { steps: 3, .. })),
        "{e:?}"
    );
    let e = w.step(&mut sys, &mut t2, &mut y2, 1e-3, Tolerance::absolute(1e-3));
    assert!(
        matches!(e, Err(StepError::TooManySteps { steps: 3, .. })),
        "{e:?}"
    );
    // Starting beyond the wall: f fails at the point itself.
    let (rs, ws) = settings();
    let mut y = vec![[11.0, 0.0]];
    let e = Rkc::new(1, rs).step(&mut sys, &mut t1, &mut y, 1.0, Tolerance::absolute(1e-3));
    assert!(
        matches!(
            e,
            Err(StepError::System {
                error: "beyond the wall",
                ..
            })
        ),
        "{e:?}"
    );
    let e = Rosw::new(rosw::ROS2, 1, ws).step(
        &mut sys,
        &mut t1,
        &mut y,
        1.0,
        Tolerance::absolute(1e-3),
    );
    assert!(
        matches!(
            e,
            Err(StepError::System {
                error: "beyond the wall",
                ..
            })
        ),
        "{e:?}"
    );
}

/// A step clipped by h_cap (an output time) neither shrinks the next proposal nor enters the
/// controller's history.
fn clipping_keeps_the_proposal<I: Stepper<S>, S>(mut it: I, mut sys: S, mut y: Vec<V2>) {
    let tol = Tolerance::absolute(1e-5);
    let mut t = 0.0;
    for _ in 0..30 {
        it.step_(&mut sys, &mut t, &mut y, 1.0, tol).unwrap();
    }
    let p = it.proposal();
    let h = it.step_(&mut sys, &mut t, &mut y, 1e-3 * p, tol).unwrap();
    assert_eq!(h, 1e-3 * p);
    assert!(
        it.proposal() >= p,
        "proposal {p} -> {} after a clipped step",
        it.proposal()
    );
}

#[test]
fn clipped_steps_do_not_count_against_the_proposal() {
    let ring = || Ring {
        kappa: 20.0,
        alpha: 1.0,
        drive: 3.0,
    };
    clipping_keeps_the_proposal(
        Rkc::new(7, rkc::Settings::default()),
        ring(),
        Ring::initial(6),
    );
    clipping_keeps_the_proposal(
        Rosw::new(rosw::ROS2, 7, rosw::Settings::default()),
        FdW::new(ring(), 7, 1.0, false),
        Ring::initial(6),
    );
}
