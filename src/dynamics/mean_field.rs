//! Mean-field dissipation (paper eq. 4, MODEL.md §4): drag against the affine flow.

use super::{integrate, Dissipation, DynamicsError, Evaluation, Law, Resistance, Shear};
use crate::model::contacts::NeighbourList;
use crate::model::forces::{drag_floor, Want};
use crate::model::geometry::SimBox;
use crate::model::{hessian, Kind};

/// Mean-field drag (paper eq. 4, MODEL.md §4, 10): `v_i = gamma_dot y_i x_hat + F_i / (b (N~_i +
/// eps))`, with `N_i` the weighted neighbour count including overlapped plates, `N~_i =
/// max(1, N_i)` with the drag floor (`N_i` without) and `eps` the background drag against the
/// affine flow; a bubble with no contact follows the affine flow.
///
/// Without the floor and with `eps = 0` the velocity of a bubble whose contacts are all
/// shallower than `delta_w` is `k delta_w` (times a unit vector) however shallow they are,
/// so it jumps by that at touching, whatever the ramp; with the floor it is `F_i / b -> 0`
/// there, and with `eps > 0` `(k delta) / (eps + delta / delta_w) -> 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct MeanField {
    /// `eps` (`dynamics.background_drag`), in units of the drag of one full contact.
    pub background_drag: f64,
    /// `dynamics.drag_floor`: `N_i -> max(1, N_i)` ([`drag_floor`]).
    pub floor: bool,
    /// Scratch of [`spectral_bound`].
    pub(crate) bound_scratch: BoundScratch,
}

/// Per bubble the diagonal block of the Jacobian, the off-diagonal absolute row sums and
/// the inverse drag ([`spectral_bound`]).
pub type BoundScratch = Vec<(Block, [f64; 2], f64)>;

impl Default for MeanField {
    /// The model's defaults: no background drag, the drag floor on.
    fn default() -> MeanField {
        MeanField::new(0.0, true)
    }
}

/// `dynamics.dissipation = "mean-field"`.
pub const LAW: Law = Law {
    name: "mean-field",
    bytes_per_bubble: 1024,
    seconds_per_bubble_strain: 0.01,
    // RKC's evaluations are cheap enough to win at 900 bubbles at every rate
    method_at_rate: integrate::Method::Rkc,
    build: |s| Box::new(MeanField::new(s.background_drag, s.floor)),
};

/// `N~_i + eps` for a bubble of weighted neighbour count `n` ([`MeanField`]).
#[inline(always)]
pub fn resistance(n: f64, floor: bool, background_drag: f64) -> f64 {
    let lift = if floor { drag_floor(n) } else { 0.0 };
    n + lift + background_drag
}

impl MeanField {
    /// The law with background drag `eps` and the floor on or off.
    pub fn new(background_drag: f64, floor: bool) -> MeanField {
        MeanField {
            background_drag,
            floor,
            bound_scratch: Vec::new(),
        }
    }

    /// The mean-field velocity of one bubble of kind `kind` at height `y` with total force
    /// `f` and weighted neighbour count `n`; boundary bubbles move with their plates.
    #[inline(always)]
    pub fn velocity(&self, kind: Kind, y: f64, f: [f64; 2], n: f64, shear: Shear) -> [f64; 2] {
        match kind {
            Kind::Bottom => [0.0, 0.0],
            Kind::Top => [shear.plate_velocity(true), 0.0],
            Kind::Interior => {
                let a = shear.affine(y);
                let n = resistance(n, self.floor, self.background_drag);
                if n > 0.0 {
                    let inv = 1.0 / n;
                    [a + f[0] * inv, f[1] * inv]
                } else {
                    [a, 0.0]
                }
            }
        }
    }
}

impl Dissipation for MeanField {
    fn resistance(&self) -> Resistance {
        Resistance {
            pairwise: false,
            contacts: true,
            background_drag: self.background_drag,
            floor: self.floor,
        }
    }

    /// Each velocity follows from that bubble's force and drag count alone, so it is made
    /// in the force pass ([`Evaluation::pointwise`]).
    fn evaluate(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        _observed: bool,
    ) -> Result<(), DynamicsError> {
        let (kinds, shear, law) = (ev.kinds, ev.shear, &*self);
        ev.pointwise(pos, want, vel, |i, f, n| {
            law.velocity(kinds[i], pos[i][1], f, n, shear)
        })
    }

    fn has_spectral_bound(&self) -> bool {
        true
    }

    fn spectral_bound(&mut self, ev: &Evaluation, pos: &[[f64; 2]]) -> Option<f64> {
        let jac = ev.jacobian_inputs(
            &ev.inter.drag,
            ev.drag_ramp,
            self.background_drag,
            self.floor,
        );
        Some(spectral_bound(pos, ev.nlist, &jac, &mut self.bound_scratch))
    }
}

/// What the mean-field Jacobian `J = dv/dr` (units 1/tau_d) depends on besides positions:
/// the interactions at the point (`F_i`, `N_i`) and the model's coefficients.
#[derive(Clone, Copy)]
pub struct JacobianInputs<'a> {
    /// The bubbles' radii (units ⟨R⟩).
    pub radii: &'a [f64],
    /// Interior, bottom or top, per bubble (plate bubbles' rows of `J` vanish).
    pub kinds: &'a [Kind],
    /// The box, for the minimum-image separations and the plates.
    pub bx: &'a SimBox,
    /// Total force `F_i` on each bubble, pairs plus walls (units F0).
    pub force: &'a [[f64; 2]],
    /// Weighted neighbour count `N_i = sum_j w_ij` plus plate weights, before the floor and
    /// `eps`.
    pub drag: &'a [f64],
    /// `delta_w` (`dynamics.drag_ramp`).
    pub drag_ramp: f64,
    /// `eps` (`dynamics.background_drag`).
    pub background_drag: f64,
    /// `dynamics.drag_floor`.
    pub floor: bool,
    /// `gamma_dot`.
    pub rate: f64,
}

/// A 2x2 block `[xx, xy, yx, yy]` of the Jacobian.
pub type Block = [f64; 4];

impl JacobianInputs<'_> {
    /// `1 / (N~_i + eps)` ([`resistance`]); 0 for a plate bubble (its row of `J` is zero)
    /// and for a bubble without drag (it moves affinely, touching nothing).
    #[inline(always)]
    pub fn inv_drag(&self, i: usize) -> f64 {
        let m = resistance(self.drag[i], self.floor, self.background_drag);
        if m > 0.0 && self.kinds[i] == Kind::Interior {
            1.0 / m
        } else {
            0.0
        }
    }

    /// `1 / delta_w` for the ramp terms of row `r`, 0 where they vanish: without a ramp,
    /// and where the floor holds the drag at one contact (`N_r < 1`: `max(1, N_r)` does
    /// not move with the weights).
    #[inline(always)]
    fn ramp_of_row(&self, r: usize) -> f64 {
        if self.floor && drag_floor(self.drag[r]) > 0.0 {
            0.0
        } else {
            self.inv_ramp()
        }
    }

    /// The blocks `dv_i/dr_j` and `dv_j/dr_i` of the pair `(i, j)` at separation `d =
    /// r_i - r_j` with `sum_r = R_i + R_j` and stiffness `k`, or `None` if it does not
    /// overlap; `inv` is `(1/N~_i, 1/N~_j)` ([`JacobianInputs::inv_drag`], computed once per
    /// bubble by the caller). With `v_i = gamma_dot y_i x_hat + F_i / N~_i` (b = 1), `K_ij`
    /// the pair's Hessian block (`model::hessian::pair_block`), `n_ij = d / |d|` and
    /// `w_ij = min(1, delta_ij / delta_w)`:
    ///
    /// ```text
    /// dv_i/dr_j = K_ij / N~_i - F_i (x) (n_ij / delta_w) / N~_i^2
    /// ```
    ///
    /// the second term only inside the ramp (`0 < delta < delta_w`) and not where the floor
    /// holds `N~_i = 1` (`JacobianInputs::ramp_of_row`); a plate bubble's row
    /// is zero through its `inv` (a branch there costs a fifth of the pass). The pair adds
    /// minus each block to its row's diagonal block.
    #[inline(always)]
    pub fn pair(
        &self,
        (i, j): (usize, usize),
        inv: (f64, f64),
        d: [f64; 2],
        sum_r: f64,
        k: f64,
    ) -> Option<(Block, Block)> {
        let [kxx, kxy, kyy] = hessian::pair_block(d[0], d[1], sum_r, k)?;
        let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let (nx, ny, overlap) = (d[0] / dist, d[1] / dist, sum_r - dist);
        let in_ramp = overlap < self.drag_ramp;
        // the row of `r`, with n_rc = sign n_ij
        let row = |r: usize, a: f64, sign: f64| {
            let ramp = if in_ramp { self.ramp_of_row(r) } else { 0.0 };
            let w = sign * ramp * a * a;
            let (fx, fy) = (self.force[r][0] * w, self.force[r][1] * w);
            [
                a * kxx - fx * nx,
                a * kxy - fx * ny,
                a * kxy - fy * nx,
                a * kyy - fy * ny,
            ]
        };
        Some((row(i, inv.0, 1.0), row(j, inv.1, -1.0)))
    }

    /// `1 / delta_w` (0 without a ramp: then no pair is inside it).
    #[inline(always)]
    fn inv_ramp(&self) -> f64 {
        if self.drag_ramp > 0.0 {
            1.0 / self.drag_ramp
        } else {
            0.0
        }
    }

    /// What the diagonal block `dv_i/dr_i` has besides minus the pair blocks of its row:
    /// the affine flow's `gamma_dot x_hat y_hat^T`, and for a wall overlapped by `depth`
    /// (force `sign depth / R_i` in y, `d depth/dy = -sign`) `-1/(R_i N~_i)` in `yy` and,
    /// inside the ramp, `-F_i (x) (dw/dy) y_hat / N~_i^2`. Zero for plate bubbles.
    #[inline(always)]
    pub fn diagonal(&self, i: usize, y: f64) -> Block {
        if self.kinds[i] != Kind::Interior {
            return [0.0; 4];
        }
        let mut m = [0.0, self.rate, 0.0, 0.0];
        if !self.bx.has_plates() {
            return m;
        }
        let (r, a) = (self.radii[i], self.inv_drag(i));
        for (depth, sign) in [(r - y, 1.0), (y - (self.bx.ly - r), -1.0)] {
            if depth > 0.0 {
                m[3] -= a / r;
                if depth < self.drag_ramp {
                    let g = -sign * self.ramp_of_row(i) * a * a;
                    m[1] -= self.force[i][0] * g;
                    m[3] -= self.force[i][1] * g;
                }
            }
        }
        m
    }
}

/// A bound on the spectral radius of the mean-field Jacobian ([`JacobianInputs`]) at `pos`:
/// its largest absolute row sum over the rows and columns of interior bubbles. Gershgorin:
/// every eigenvalue lies in a disc about a diagonal entry whose radius is the rest of its
/// row; the rows of plate bubbles are zero, so their eigenvalues are zero and their columns
/// do not enter. Units 1/tau_d. One pass over the rows of `list` (row `i` holds its
/// partners `j > i`), so a row is complete when its pass ends; `scratch` holds, per
/// bubble, what earlier rows gave to its diagonal block and its off-diagonal row sums.
pub fn spectral_bound(
    pos: &[[f64; 2]],
    list: &NeighbourList,
    jac: &JacobianInputs,
    scratch: &mut BoundScratch,
) -> f64 {
    let n = pos.len();
    scratch.clear();
    scratch.extend((0..n).map(|i| ([0.0; 4], [0.0; 2], jac.inv_drag(i))));
    let interior = |i: usize| jac.kinds[i] == Kind::Interior;
    let abs_rows = |m: &Block| [m[0].abs() + m[1].abs(), m[2].abs() + m[3].abs()];
    let (second, sum_r, stiffness) = (list.second(), list.sum_r(), list.stiffness());
    let mut bound = 0.0f64;
    for i in 0..n {
        // the row is kept in registers; partners j > i get theirs through `scratch`
        let (mut diag, mut off, inv_i) = scratch[i];
        for p in list.row(i) {
            let j = second[p] as usize;
            let d = jac.bx.separation(pos[i], pos[j]);
            let inv = (inv_i, scratch[j].2);
            let Some((mij, mji)) = jac.pair((i, j), inv, d, sum_r[p], stiffness[p]) else {
                continue;
            };
            for (e, x) in diag.iter_mut().zip(mij) {
                *e -= x;
            }
            let (dj, oj, _) = &mut scratch[j];
            for (e, x) in dj.iter_mut().zip(mji) {
                *e -= x;
            }
            if interior(i) && interior(j) {
                let (a, b) = (abs_rows(&mij), abs_rows(&mji));
                off = [off[0] + a[0], off[1] + a[1]];
                *oj = [oj[0] + b[0], oj[1] + b[1]];
            }
        }
        if interior(i) {
            let extra = jac.diagonal(i, pos[i][1]);
            for (e, x) in diag.iter_mut().zip(extra) {
                *e += x;
            }
            let rows = abs_rows(&diag);
            bound = bound.max(rows[0] + off[0]).max(rows[1] + off[1]);
        }
    }
    bound
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::forces::tests::{random_foam, sheared_foam};
    use crate::model::forces::{compute, Interactions};
    use crate::model::geometry::Boundary;

    struct Case {
        pos: Vec<[f64; 2]>,
        radii: Vec<f64>,
        kinds: Vec<Kind>,
        bx: SimBox,
        list: NeighbourList,
    }

    /// Random overlapping foams between plates (every fourth bubble a plate bubble) and in
    /// sheared Lees–Edwards boxes.
    fn cases() -> Vec<Case> {
        let plates = (0..3).map(|seed| random_foam(60, seed));
        let sheared = (0..2).map(|seed| sheared_foam(60, seed, [1.3, -7.9][seed as usize]));
        plates
            .chain(sheared)
            .map(|(pos, radii, bx)| {
                let kinds = (0..pos.len())
                    .map(|i| match bx.boundary {
                        Boundary::Plates => {
                            [Kind::Interior, Kind::Bottom, Kind::Interior, Kind::Top][i % 4]
                        }
                        Boundary::LeesEdwards => Kind::Interior,
                    })
                    .collect();
                let mut list = NeighbourList::new(0.3, 1.0);
                list.build(&pos, &radii, &bx);
                Case {
                    pos,
                    radii,
                    kinds,
                    bx,
                    list,
                }
            })
            .collect()
    }

    fn velocities(
        c: &Case,
        pos: &[[f64; 2]],
        law: &MeanField,
        ramp: f64,
        rate: f64,
    ) -> (Vec<[f64; 2]>, Interactions) {
        let mut inter = Interactions::default();
        compute(
            pos,
            &c.radii,
            &c.kinds,
            &c.bx,
            &c.list,
            ramp,
            Want::default(),
            &mut inter,
        );
        let shear = Shear {
            rate,
            ly: c.bx.ly,
            lees_edwards: c.bx.periodic_y(),
        };
        let v = (0..pos.len())
            .map(|i| law.velocity(c.kinds[i], pos[i][1], inter.force[i], inter.drag[i], shear))
            .collect();
        (v, inter)
    }

    fn inputs<'a>(
        c: &'a Case,
        inter: &'a Interactions,
        (drag_ramp, background_drag, floor, rate): (f64, f64, bool, f64),
    ) -> JacobianInputs<'a> {
        JacobianInputs {
            radii: &c.radii,
            kinds: &c.kinds,
            bx: &c.bx,
            force: &inter.force,
            drag: &inter.drag,
            drag_ramp,
            background_drag,
            floor,
            rate,
        }
    }

    /// `J` from [`JacobianInputs`] as a dense `2n x 2n` matrix (zero rows for plate bubbles).
    fn dense(c: &Case, jac: &JacobianInputs) -> Vec<Vec<f64>> {
        let n = c.pos.len();
        let mut j = vec![vec![0.0; 2 * n]; 2 * n];
        let mut add = |r: usize, col: usize, m: Block, sign: f64| {
            for (e, x) in m.iter().enumerate() {
                j[2 * r + e / 2][2 * col + e % 2] += sign * x;
            }
        };
        for p in 0..c.list.len() {
            let (a, b) = c.list.pair(p);
            let (a, b) = (a as usize, b as usize);
            let d = c.bx.separation(c.pos[a], c.pos[b]);
            let inv = (jac.inv_drag(a), jac.inv_drag(b));
            let (sum_r, k) = (c.list.sum_r()[p], c.list.stiffness()[p]);
            if let Some((mab, mba)) = jac.pair((a, b), inv, d, sum_r, k) {
                add(a, b, mab, 1.0);
                add(a, a, mab, -1.0);
                add(b, a, mba, 1.0);
                add(b, b, mba, -1.0);
            }
        }
        for i in 0..n {
            add(i, i, jac.diagonal(i, c.pos[i][1]), 1.0);
        }
        j
    }

    /// Central differences of the velocities; every interior row, every column.
    fn finite_differences(c: &Case, law: &MeanField, ramp: f64, rate: f64) -> Vec<Vec<f64>> {
        let n = c.pos.len();
        let h = 1e-7;
        let mut j = vec![vec![0.0; 2 * n]; 2 * n];
        for col in 0..2 * n {
            let mut p = c.pos.clone();
            p[col / 2][col % 2] += h;
            let (up, _) = velocities(c, &p, law, ramp, rate);
            p[col / 2][col % 2] -= 2.0 * h;
            let (down, _) = velocities(c, &p, law, ramp, rate);
            for row in 0..2 * n {
                if c.kinds[row / 2] == Kind::Interior {
                    j[row][col] = (up[row / 2][row % 2] - down[row / 2][row % 2]) / (2.0 * h);
                }
            }
        }
        j
    }

    /// The coefficients `(drag_ramp, eps, floor, rate)` of a case.
    type Coefficients = (f64, f64, bool, f64);

    /// Runs `check(label, case, coefficients, interactions, J_fd)` on every case and setting
    /// of the ramp, the background drag and the floor. A ramp of 0.3 puts most contacts
    /// inside it, and with the floor many bubbles below one full contact.
    fn each_case(mut check: impl FnMut(&str, &Case, Coefficients, &Interactions, &[Vec<f64>])) {
        const SETTINGS: [(f64, f64); 4] = [(0.3, 0.0), (0.3, 0.05), (0.0, 0.0), (1e-3, 1e-3)];
        for (k, c) in cases().iter().enumerate() {
            for (ramp, eps) in SETTINGS {
                for floor in [false, true] {
                    let rate = 0.1;
                    let law = &MeanField::new(eps, floor);
                    let (_, inter) = velocities(c, &c.pos, law, ramp, rate);
                    let fd = finite_differences(c, law, ramp, rate);
                    let label = format!("case {k}, ramp {ramp}, eps {eps}, floor {floor}");
                    check(&label, c, (ramp, eps, floor, rate), &inter, &fd);
                }
            }
        }
    }

    #[test]
    fn the_jacobian_is_the_derivative_of_the_velocities() {
        let mut floored_rows = 0;
        each_case(|label, c, coefficients, inter, fd| {
            if coefficients.2 {
                floored_rows += (0..c.pos.len())
                    .filter(|&i| c.kinds[i] == Kind::Interior && drag_floor(inter.drag[i]) > 0.0)
                    .count();
            }
            let exact = dense(c, &inputs(c, inter, coefficients));
            let scale = exact.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
            let worst = exact
                .iter()
                .flatten()
                .zip(fd.iter().flatten())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                worst <= 1e-6 * scale,
                "{label}: |J - J_fd| = {worst:e} (scale {scale:e})"
            );
        });
        // the floor's rows (no ramp terms) are among those checked
        assert!(floored_rows >= 10, "{floored_rows} rows held by the floor");
    }

    #[test]
    fn the_bound_is_the_largest_row_sum_of_the_interior_jacobian() {
        each_case(|label, c, coefficients, inter, fd| {
            let interior = |i: usize| c.kinds[i / 2] == Kind::Interior;
            let row_sums = (0..fd.len()).filter(|&r| interior(r)).map(|r| {
                (0..fd.len())
                    .filter(|&col| interior(col))
                    .map(|col| fd[r][col].abs())
                    .sum::<f64>()
            });
            let gershgorin = row_sums.fold(0.0f64, f64::max);
            let bound = spectral_bound(
                &c.pos,
                &c.list,
                &inputs(c, inter, coefficients),
                &mut Vec::new(),
            );
            assert!(
                (bound - gershgorin).abs() <= 1e-6 * gershgorin,
                "{label}: bound {bound} vs {gershgorin}"
            );
        });
    }
}
