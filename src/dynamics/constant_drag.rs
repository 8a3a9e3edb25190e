//! Constant drag against the affine flow (`dynamics.dissipation = "constant-drag"`): the
//! RD0 model of Olsson & Teitel (PRL 99, 178001 (2007)), `b (v_i - gamma_dot y_i x_hat) =
//! F_i` with one drag coefficient `b` for every bubble, whatever its contacts (MODEL.md §4).
//!
//! Against the mean-field law (paper eq. 4) it drops the count of contacts from the drag:
//! a bubble's velocity relative to the flow is its force over `b`, not over `b N_i`. So a
//! bubble that loses its contacts keeps its drag (no floor is needed, and
//! `dynamics.drag_floor`, `background_drag` and the drag ramp's weights do not enter the
//! velocities), and the relaxation time of a contact is `b / k` everywhere. It is the
//! mean-field velocity with `N_i = 0` and the background drag one full contact, so it
//! reuses that law's kernels: the fused force pass, the Jacobian bound and the diagonal `W`.

use super::mean_field::{self, BoundScratch, MeanField};
use super::{integrate, Dissipation, DynamicsError, Evaluation, Law, Resistance};
use crate::model::forces::Want;

/// `b (v_i - v_affine) = F_i`, with `b = 1` (the drag of one full contact, the unit of
/// time tau_d = b / k).
#[derive(Debug, Clone, Default)]
pub struct ConstantDrag {
    /// `N_i = 0` for the Jacobian bound, sized on first use.
    zeros: Vec<f64>,
    scratch: BoundScratch,
}

/// The mean-field law that gives the same velocities when its contact counts are zero.
const AS_MEAN_FIELD: Resistance = Resistance {
    pairwise: false,
    contacts: false,
    background_drag: 1.0,
    floor: false,
};

/// `dynamics.dissipation = "constant-drag"`.
pub const LAW: Law = Law {
    name: "constant-drag",
    bytes_per_bubble: mean_field::LAW.bytes_per_bubble,
    seconds_per_bubble_strain: mean_field::LAW.seconds_per_bubble_strain,
    method_at_rate: integrate::Method::Rkc,
    build: |_| Box::new(ConstantDrag::default()),
};

impl ConstantDrag {
    fn pointwise() -> MeanField {
        MeanField::new(AS_MEAN_FIELD.background_drag, AS_MEAN_FIELD.floor)
    }
}

impl Dissipation for ConstantDrag {
    fn resistance(&self) -> Resistance {
        AS_MEAN_FIELD
    }

    fn evaluate(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        _observed: bool,
    ) -> Result<(), DynamicsError> {
        let (kinds, shear, law) = (ev.kinds, ev.shear, ConstantDrag::pointwise());
        ev.pointwise(pos, want, vel, |i, f, _| {
            law.velocity(kinds[i], pos[i][1], f, 0.0, shear)
        })
    }

    fn has_spectral_bound(&self) -> bool {
        true
    }

    /// The mean-field bound with `N_i = 0` and no ramp terms (the drag does not move with
    /// the weights): the Gershgorin radius of `H / b`.
    fn spectral_bound(&mut self, ev: &Evaluation, pos: &[[f64; 2]]) -> Option<f64> {
        self.zeros.resize(pos.len(), 0.0);
        let law = AS_MEAN_FIELD;
        let jac = ev.jacobian_inputs(&self.zeros, 0.0, law.background_drag, law.floor);
        Some(mean_field::spectral_bound(
            pos,
            ev.nlist,
            &jac,
            &mut self.scratch,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{DissipationForm, Drive, Model, PlateDrive};
    use crate::model::forces::tests::random_foam;
    use crate::model::geometry::SimBox;
    use crate::model::{Foam, Kind};

    fn model(foam: &Foam, rate: f64, ramp: f64) -> Model {
        Model::new(
            foam,
            rate,
            ramp,
            0.3,
            1.0,
            Box::new(ConstantDrag::default()),
        )
    }

    /// Two bubbles pressed together: each moves at its force over `b = 1`, whatever the
    /// drag ramp (the weights do not enter), where mean-field divides by the weight too.
    #[test]
    fn a_pressed_pair_moves_at_its_force() {
        let foam = Foam {
            bx: SimBox::new(40.0, 40.0),
            pos: vec![[19.5, 20.0], [20.9, 20.0]],
            radii: vec![1.0, 0.5],
            kinds: vec![Kind::Interior; 2],
        };
        for ramp in [0.0, 0.3] {
            let mut m = model(&foam, 0.0, ramp);
            let mut v = vec![[0.0; 2]; 2];
            m.eval_observed(&foam.pos, &mut v).unwrap();
            // an overlap of 0.1 pushes them apart along x
            let (f0, f1) = (m.inter.force[0], m.inter.force[1]);
            assert!(f0[0] < 0.0, "pushed apart: {f0:?}");
            for (u, f) in v.iter().zip([f0, f1]) {
                assert_eq!(*u, f, "ramp {ramp}");
            }
        }
    }

    /// An isolated bubble follows the flow, plate bubbles their plates, and a bubble in
    /// contact moves relative to the flow by its force.
    #[test]
    fn the_velocity_is_the_flow_plus_the_force() {
        let (pos, radii, bx) = random_foam(30, 4);
        let kinds: Vec<Kind> = (0..pos.len())
            .map(|i| match i % 7 {
                0 => Kind::Bottom,
                1 => Kind::Top,
                _ => Kind::Interior,
            })
            .collect();
        let foam = Foam {
            bx,
            pos,
            radii,
            kinds,
        };
        let rate = 0.02;
        let mut m = model(&foam, rate, 1e-3);
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval_observed(&foam.pos, &mut v).unwrap();
        for i in 0..foam.len() {
            let expect = match foam.kinds[i] {
                Kind::Bottom => [0.0, 0.0],
                Kind::Top => [rate * foam.bx.ly, 0.0],
                Kind::Interior => {
                    let f = m.inter.force[i];
                    [rate * foam.pos[i][1] + f[0], f[1]]
                }
            };
            assert!(
                (v[i][0] - expect[0]).abs() < 1e-13 && (v[i][1] - expect[1]).abs() < 1e-13,
                "bubble {i}: {:?} vs {expect:?}",
                v[i]
            );
        }
    }

    /// The bound is at least the spectral radius of the Jacobian, which for this law is
    /// `H / b`: checked against the power iteration's value on finite differences.
    #[test]
    fn the_spectral_bound_holds_the_finite_difference_jacobian() {
        let (pos, radii, bx) = random_foam(24, 9);
        let n = pos.len();
        let foam = Foam {
            bx,
            pos,
            radii,
            kinds: vec![Kind::Interior; n],
        };
        let mut m = model(&foam, 0.0, 1e-3);
        let bound = m.spectral_bound(&foam.pos, false).unwrap();
        // the largest |eigenvalue| of J by the power iteration on J v = (f(y + e v) - f(y)) / e
        let mut f0 = vec![[0.0; 2]; n];
        m.eval(&foam.pos, &mut f0).unwrap();
        let mut dir: Vec<[f64; 2]> = (0..n).map(|i| [(i % 3) as f64 - 1.0, 1.0]).collect();
        let mut sigma = 0.0;
        for _ in 0..200 {
            let norm = dir.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
            let e = 1e-7;
            let y: Vec<[f64; 2]> = foam
                .pos
                .iter()
                .zip(&dir)
                .map(|(p, d)| [p[0] + e * d[0] / norm, p[1] + e * d[1] / norm])
                .collect();
            let mut f1 = vec![[0.0; 2]; n];
            m.eval(&y, &mut f1).unwrap();
            dir = f1
                .iter()
                .zip(&f0)
                .map(|(a, b)| [(a[0] - b[0]) / e, (a[1] - b[1]) / e])
                .collect();
            sigma = dir.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
        }
        assert!(sigma > 0.1, "a compressed foam has stiff modes: {sigma}");
        assert!(
            bound >= sigma * (1.0 - 1e-6),
            "bound {bound} < radius {sigma}"
        );
        assert!(bound < 4.0 * sigma, "a useful bound: {bound} vs {sigma}");
    }

    /// The law's `W = M + c H` is the identity plus `c H`: a solve of the linearly
    /// implicit integrators matches the dense `(I + c H)^-1`.
    #[test]
    fn its_w_matrix_is_the_identity_plus_c_h() {
        use crate::dynamics::integrate::LinearlyImplicit;
        use crate::model::contacts::NeighbourList;
        use crate::model::hessian;
        let (pos, radii, bx) = random_foam(16, 2);
        let n = pos.len();
        let foam = Foam {
            bx,
            pos,
            radii,
            kinds: vec![Kind::Interior; n],
        };
        let c = 0.3;
        let mut m = model(&foam, 0.0, 1e-3);
        m.prepare(0.0, &foam.pos, &vec![[0.0; 2]; n], c).unwrap();
        let b: Vec<[f64; 2]> = (0..n).map(|i| [(i % 5) as f64 * 0.1, 1.0]).collect();
        let mut x = b.clone();
        m.solve(&mut x).unwrap();
        // (I + c H) x = b, checked by multiplying out
        let mut list = NeighbourList::new(0.3, 1.0);
        list.build(&foam.pos, &foam.radii, &foam.bx);
        let h = hessian::dense(&foam.pos, &foam.radii, &foam.kinds, &foam.bx, &list);
        let xf = x.as_flattened();
        for r in 0..2 * n {
            let ax = xf[r] + c * (0..2 * n).map(|q| h[r][q] * xf[q]).sum::<f64>();
            assert!(
                (ax - b.as_flattened()[r]).abs() < 1e-10,
                "row {r}: {ax} vs {}",
                b.as_flattened()[r]
            );
        }
    }

    /// Under a force-driven plate the default balance of a pointwise law holds: the
    /// plate's drag against the applied force and the foam's.
    #[test]
    fn a_driven_plate_balances_its_drag() {
        let (pos, radii, bx) = random_foam(30, 5);
        let kinds: Vec<Kind> = (0..pos.len())
            .map(|i| {
                if i % 6 == 1 {
                    Kind::Top
                } else {
                    Kind::Interior
                }
            })
            .collect();
        let foam = Foam {
            bx,
            pos,
            radii,
            kinds,
        };
        let drive = PlateDrive {
            force: 0.4,
            drag: 2.0,
        };
        let mut m = model(&foam, 0.0, 1e-3);
        m.set_drive(Drive::plate(drive));
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval_observed(&foam.pos, &mut v).unwrap();
        let plate = (drive.force + PlateDrive::foam_force(&foam.kinds, &m.inter.force)) / 2.0;
        let top = foam.kinds.iter().position(|&k| k == Kind::Top).unwrap();
        assert!((v[top][0] - plate).abs() < 1e-14);
        assert_eq!(DissipationForm::ConstantDrag.to_string(), "constant-drag");
    }
}
