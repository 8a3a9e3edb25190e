//! Bubble-bubble repulsion, wall repulsion, elastic energy, virial stress and drag weights
//! (SPEC 3, 4). One pass over the candidate pairs computes all of them.
//!
//! The pass is written for speed: the pair constants stream from the list's arrays, bubble
//! i's sums stay in registers through its row, the minimum image rounds without a library
//! call, and there is one square root and one division per contact. What an evaluation
//! must produce besides forces and drag counts is chosen by [`Want`]: the integrators'
//! intermediate stages need neither energies nor contact lists, only the states the run
//! observes do.
//!
//! Units: `<R> = F0 = b = 1`.

use super::contacts::NeighbourList;
use super::geometry::{round_fast, SimBox};
use super::Kind;
use std::ops::Range;

/// A plate that an interior bubble overlaps: enters the drag as one more neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    pub i: u32,
    pub top: bool,
    /// Drag weight `min(1, (R_i - h_i)/delta_w)`, `h_i` the distance to the plate.
    pub weight: f64,
}

/// What an evaluation computes besides forces, drag counts and wall contacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Want {
    /// The drag weight of every candidate pair (0 when not overlapping), for local drag.
    pub pair_weights: bool,
    /// Energies, virial and the diagnostics (largest overlap and interior force).
    pub energy: bool,
    /// The overlap list.
    pub overlaps: bool,
}

impl Want {
    /// Everything an observed state needs.
    pub const OBSERVED: Want = Want {
        pair_weights: false,
        energy: true,
        overlaps: true,
    };
}

/// Everything one evaluation of the interactions yields, in buffers sized once and reused.
#[derive(Debug, Clone, Default)]
pub struct Interactions {
    /// Total force on each bubble, pair plus wall (units F0).
    pub force: Vec<[f64; 2]>,
    /// Weighted neighbour count `N_i = sum_j w_ij + plate weight` (SPEC 4).
    pub drag: Vec<f64>,
    /// Plates overlapped by interior bubbles.
    pub walls: Vec<WallContact>,
    /// Drag weight `w_ij` of each candidate pair, 0 when not overlapping
    /// ([`Want::pair_weights`]).
    pub pair_weights: Vec<f64>,
    /// Overlapping pairs `d_ij < R_i + R_j`, `i < j`, sorted ([`Want::overlaps`]; the rest
    /// with [`Want::energy`]): of the last evaluation that computed them.
    pub overlaps: Vec<(u32, u32)>,
    /// Elastic energy `E = sum_pairs k_ij delta_ij^2 / 2` (units F0 <R>).
    pub energy: f64,
    /// Wall energy `sum (F0 / 2R_i) (R_i - h_i)^2`, kept apart from `E`.
    pub wall_energy: f64,
    /// `sum_pairs x_ij F_ij,y`; `sigma_xy = -virial_xy / A`.
    pub virial_xy: f64,
    /// Largest `delta_ij / (R_i + R_j)`: a runaway-overlap diagnostic.
    pub max_overlap_ratio: f64,
    /// Largest force magnitude on an interior bubble.
    pub max_interior_force: f64,
    /// Per-row energy and virial sums, added in row order so the totals do not depend on
    /// how rows are split between threads.
    row_sums: Vec<[f64; 2]>,
    block: PairBlock,
}

impl Interactions {
    /// Shear stress (virial, per unit area) `sigma_xy = -(1/A) sum_pairs x_ij F_ij,y`,
    /// positive when the foam resists a shear with the top plate moving in +x.
    pub fn stress_xy(&self, bx: &SimBox) -> f64 {
        -self.virial_xy / bx.area()
    }

    /// Number of overlapping bubble pairs.
    pub fn contacts(&self) -> usize {
        self.overlaps.len()
    }
}

/// Drag weight of SPEC 4: `w = min(1, overlap / delta_w)`, or 1 for `delta_w = 0`.
#[inline(always)]
pub fn drag_weight(overlap: f64, drag_ramp: f64) -> f64 {
    Ramp::new(drag_ramp).weight(overlap)
}

/// The drag ramp with its reciprocal precomputed (no division in the pair loop).
#[derive(Debug, Clone, Copy)]
struct Ramp {
    inv: f64,
}

impl Ramp {
    fn new(drag_ramp: f64) -> Ramp {
        Ramp {
            inv: if drag_ramp > 0.0 {
                1.0 / drag_ramp
            } else {
                0.0
            },
        }
    }

    #[inline(always)]
    fn weight(self, overlap: f64) -> f64 {
        if self.inv > 0.0 {
            (overlap * self.inv).min(1.0)
        } else {
            1.0
        }
    }
}

/// Evaluates all interactions at `pos` over the candidate pairs of `list` (SPEC 3):
/// `F_ij = k_ij [(R_i + R_j) - d_ij] r_hat_ij`, `k_ij = 1/(R_i + R_j)`, and on interior
/// bubbles the wall force `(1/R_i)(R_i - y_i) y_hat` (mirrored at the top).
///
/// # Panics
/// If `list` was not built for `pos.len()` bubbles.
#[allow(clippy::too_many_arguments)]
pub fn compute(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    drag_ramp: f64,
    want: Want,
    out: &mut Interactions,
) {
    compute_with(
        pos,
        radii,
        kinds,
        bx,
        list,
        drag_ramp,
        want,
        out,
        |_, _, _| {},
    )
}

/// [`compute`], calling `finish(i, F_i, N_i)` as soon as bubble i's force and drag count
/// are final, in index order, so that a drag law local to each bubble (mean-field) runs in
/// the same pass over memory. On x86-64 with AVX2 the whole pass is compiled a second time
/// for those instructions and chosen at run time; the results are the same to the bit (the
/// same IEEE operations in the same order, no fused multiply-add).
#[allow(clippy::too_many_arguments)]
pub fn compute_with<F: FnMut(usize, [f64; 2], f64)>(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    drag_ramp: f64,
    want: Want,
    out: &mut Interactions,
    finish: F,
) {
    let n = pos.len();
    assert!(
        list.rows() == n && radii.len() == n && kinds.len() == n,
        "neighbour list of {} rows for {n} bubbles",
        list.rows()
    );
    let ramp = Ramp::new(drag_ramp);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { pass_avx2(pos, radii, kinds, bx, list, ramp, want, out, finish) };
        }
    }
    pass(pos, radii, kinds, bx, list, ramp, want, out, finish)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn pass_avx2<F: FnMut(usize, [f64; 2], f64)>(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    ramp: Ramp,
    want: Want,
    out: &mut Interactions,
    finish: F,
) {
    pass(pos, radii, kinds, bx, list, ramp, want, out, finish)
}

/// The pass over all bubbles, in blocks of rows: the pair pass of a block, then each row's
/// sums, its wall, and `finish`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pass<F: FnMut(usize, [f64; 2], f64)>(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    ramp: Ramp,
    want: Want,
    out: &mut Interactions,
    mut finish: F,
) {
    let n = pos.len();
    out.force.clear();
    out.force.resize(n, [0.0; 2]);
    out.drag.clear();
    out.drag.resize(n, 0.0);
    out.walls.clear();
    if want.pair_weights {
        out.pair_weights.clear();
        out.pair_weights.resize(list.len(), 0.0);
    }
    if want.overlaps {
        out.overlaps.clear();
    }
    if want.energy {
        out.row_sums.clear();
        out.row_sums.resize(n, [0.0; 2]);
    }
    let (mut max_ratio, mut max_f2, mut wall_energy) = (0.0f64, 0.0f64, 0.0);
    let mut block = std::mem::take(&mut out.block);
    let mut rows = 0..0;
    while rows.end < n {
        // rows whose pairs fill at most one block (a row longer than a block alone)
        rows = rows.end..rows.end + 1;
        while rows.end < n && list.row(rows.end).end - list.row(rows.start).start <= BLOCK {
            rows.end += 1;
        }
        let pairs = list.row(rows.start).start..list.row(rows.end - 1).end;
        block.resize(pairs.len());
        pair_pass(pos, bx, list, ramp, pairs.clone(), &mut block);
        for i in rows.clone() {
            max_ratio = max_ratio.max(accumulate_row(list, want, i, pairs.start, &block, out));
        }
        // every row up to this block's last has its pair sums now (later rows only add to
        // partners after them): walls and `finish` while the block is in cache
        for i in rows.clone() {
            if kinds[i] == Kind::Interior {
                wall_energy += wall(pos[i][1], radii[i], bx.ly, ramp, i, out);
                if want.energy {
                    let f = out.force[i];
                    max_f2 = max_f2.max(f[0] * f[0] + f[1] * f[1]);
                }
            }
            finish(i, out.force[i], out.drag[i]);
        }
    }
    out.block = block;
    if want.energy {
        let (mut energy, mut virial) = (0.0, 0.0);
        for r in &out.row_sums {
            energy += r[0];
            virial += r[1];
        }
        out.energy = energy;
        out.virial_xy = virial;
        out.wall_energy = wall_energy;
        out.max_overlap_ratio = max_ratio;
        out.max_interior_force = max_f2.sqrt();
    }
}

/// Pairs per block: the per-pair results of a block stay in the L1 cache between the two
/// passes.
const BLOCK: usize = 256;

/// Per-pair results of the pair pass for one block of rows (zero for pairs not
/// overlapping): force on the first bubble `(fx, fy)`, drag weight, and the energy terms.
#[derive(Debug, Clone, Default)]
struct PairBlock {
    fx: Vec<f64>,
    fy: Vec<f64>,
    w: Vec<f64>,
    /// `k_ij delta_ij^2 / 2`.
    e: Vec<f64>,
    /// `x_ij F_ij,y`.
    vir: Vec<f64>,
    /// `delta_ij / (R_i + R_j)`.
    ratio: Vec<f64>,
}

impl PairBlock {
    fn resize(&mut self, len: usize) {
        for v in [
            &mut self.fx,
            &mut self.fy,
            &mut self.w,
            &mut self.e,
            &mut self.vir,
            &mut self.ratio,
        ] {
            v.resize(len, 0.0);
        }
    }
}

/// The pair pass over `pairs`: every candidate pair's force, weight and energy terms,
/// without branches, so that the compiler vectorises it.
#[inline(always)]
fn pair_pass(
    pos: &[[f64; 2]],
    bx: &SimBox,
    list: &NeighbourList,
    ramp: Ramp,
    pairs: Range<usize>,
    out: &mut PairBlock,
) {
    let (lx, inv_lx) = (bx.lx, 1.0 / bx.lx);
    let (ramp_on, inv_ramp) = (ramp.inv > 0.0, ramp.inv);
    let len = pairs.len();
    let (pi, pj) = (&list.first()[pairs.clone()], &list.second()[pairs.clone()]);
    let (sums, ks) = (&list.sum_r()[pairs.clone()], &list.stiffness()[pairs]);
    let (fxs, fys, ws) = (&mut out.fx[..len], &mut out.fy[..len], &mut out.w[..len]);
    let (es, virs, ratios) = (
        &mut out.e[..len],
        &mut out.vir[..len],
        &mut out.ratio[..len],
    );
    for q in 0..len {
        // SAFETY: the list was built for `pos.len()` bubbles (asserted by `compute`), so
        // both indices are in range; no bounds checks in the loop.
        let (a, b) = unsafe {
            (
                *pos.get_unchecked(pi[q] as usize),
                *pos.get_unchecked(pj[q] as usize),
            )
        };
        let (sum_r, k) = (sums[q], ks[q]);
        let mut dx = a[0] - b[0];
        dx -= lx * round_fast(dx * inv_lx);
        let dy = a[1] - b[1];
        let d2 = dx * dx + dy * dy;
        let d = d2.sqrt();
        // k overlap / d = 1/d - k: one division per pair; coincident centres get no force
        let s = if d2 > 0.0 { 1.0 / d - k } else { 0.0 };
        let contact = d2 < sum_r * sum_r;
        let overlap = sum_r - d;
        let s = if contact { s } else { 0.0 };
        let w = if ramp_on {
            (overlap * inv_ramp).min(1.0)
        } else {
            1.0
        };
        let (fx, fy) = (s * dx, s * dy);
        fxs[q] = fx;
        fys[q] = fy;
        ws[q] = if contact { w } else { 0.0 };
        es[q] = if contact {
            0.5 * k * overlap * overlap
        } else {
            0.0
        };
        virs[q] = dx * fy;
        ratios[q] = if contact { overlap * k } else { 0.0 };
    }
}

/// Row `i` of the accumulation: bubble i's sums over its row in order (in registers), the
/// partners' shares added to them; the row's energy terms. Returns the row's largest overlap
/// ratio. Pairs not overlapping add exact zeros, so the sums are those of the contacts alone.
#[inline(always)]
fn accumulate_row(
    list: &NeighbourList,
    want: Want,
    i: usize,
    block_start: usize,
    block: &PairBlock,
    out: &mut Interactions,
) -> f64 {
    let r = list.row(i);
    let (q0, q1) = (r.start - block_start, r.end - block_start);
    let js = &list.second()[r.clone()];
    let mut acc = [0.0f64; 3];
    for (q, &j) in (q0..q1).zip(js) {
        let (fx, fy, w) = (block.fx[q], block.fy[q], block.w[q]);
        acc[0] += fx;
        acc[1] += fy;
        acc[2] += w;
        let ju = j as usize;
        // SAFETY: `ju < pos.len() == force.len() == drag.len()` (list built for them).
        unsafe {
            let f = out.force.get_unchecked_mut(ju);
            f[0] -= fx;
            f[1] -= fy;
            *out.drag.get_unchecked_mut(ju) += w;
        }
    }
    let f = &mut out.force[i];
    f[0] += acc[0];
    f[1] += acc[1];
    out.drag[i] += acc[2];
    if want.pair_weights {
        out.pair_weights[r.clone()].copy_from_slice(&block.w[q0..q1]);
    }
    if want.overlaps {
        for (q, &j) in (q0..q1).zip(js) {
            if block.w[q] > 0.0 {
                out.overlaps.push((i as u32, j));
            }
        }
    }
    let mut max_ratio = 0.0f64;
    if want.energy {
        let (mut e_row, mut v_row) = (0.0, 0.0);
        for q in q0..q1 {
            e_row += block.e[q];
            v_row += block.vir[q];
            max_ratio = max_ratio.max(block.ratio[q]);
        }
        out.row_sums[i] = [e_row, v_row];
    }
    max_ratio
}

/// The plates' repulsion on interior bubble `i` at height `y`, radius `r`: adds the force
/// and drag weight, records the contact, returns the wall energy.
#[inline(always)]
fn wall(y: f64, r: f64, ly: f64, ramp: Ramp, i: usize, out: &mut Interactions) -> f64 {
    let (depth, top) = if y < r {
        (r - y, false)
    } else if y > ly - r {
        (y - (ly - r), true)
    } else {
        return 0.0;
    };
    let f = depth / r;
    out.force[i][1] += if top { -f } else { f };
    let w = ramp.weight(depth);
    out.drag[i] += w;
    out.walls.push(WallContact {
        i: i as u32,
        top,
        weight: w,
    });
    0.5 * depth * depth / r
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::contacts::NeighbourList;
    use rand::{Rng, SeedableRng};

    /// A random dense foam in a small box, some bubbles across the seam and the plates.
    pub(crate) fn random_foam(n: usize, seed: u64) -> (Vec<[f64; 2]>, Vec<f64>, SimBox) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2..1.8)).collect();
        let bx = SimBox::from_phi(&radii, 1.0, 1.0);
        let pos = (0..n)
            .map(|_| {
                [
                    rng.gen_range(-bx.lx..2.0 * bx.lx),
                    rng.gen_range(0.0..bx.ly),
                ]
            })
            .collect();
        (pos, radii, bx)
    }

    const ALL: Want = Want {
        pair_weights: true,
        energy: true,
        overlaps: true,
    };

    fn eval(pos: &[[f64; 2]], radii: &[f64], kinds: &[Kind], bx: &SimBox) -> Interactions {
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(pos, radii, bx);
        let mut out = Interactions::default();
        compute(pos, radii, kinds, bx, &nl, 1e-3, ALL, &mut out);
        out
    }

    /// SPEC 3 written out over all pairs, as plainly as possible.
    #[allow(clippy::type_complexity)]
    fn plain(
        pos: &[[f64; 2]],
        radii: &[f64],
        kinds: &[Kind],
        bx: &SimBox,
        ramp: f64,
    ) -> (Vec<[f64; 2]>, Vec<f64>, f64, f64, f64, Vec<(u32, u32)>) {
        let n = pos.len();
        let (mut f, mut drag) = (vec![[0.0; 2]; n], vec![0.0; n]);
        let (mut e, mut ew, mut vir, mut ov) = (0.0, 0.0, 0.0, Vec::new());
        for i in 0..n {
            for j in i + 1..n {
                let mut dx = pos[i][0] - pos[j][0];
                dx -= bx.lx * (dx / bx.lx).round();
                let dy = pos[i][1] - pos[j][1];
                let d = (dx * dx + dy * dy).sqrt();
                let sum = radii[i] + radii[j];
                if d < sum {
                    let k = 1.0 / sum;
                    let fm = k * (sum - d);
                    let (fx, fy) = (fm * dx / d, fm * dy / d);
                    f[i][0] += fx;
                    f[i][1] += fy;
                    f[j][0] -= fx;
                    f[j][1] -= fy;
                    let w = if ramp > 0.0 {
                        ((sum - d) / ramp).min(1.0)
                    } else {
                        1.0
                    };
                    drag[i] += w;
                    drag[j] += w;
                    e += 0.5 * k * (sum - d) * (sum - d);
                    vir += dx * fy;
                    ov.push((i as u32, j as u32));
                }
            }
            let (r, y) = (radii[i], pos[i][1]);
            if kinds[i] == Kind::Interior {
                for (depth, sign) in [(r - y, 1.0), (y - (bx.ly - r), -1.0)] {
                    if depth > 0.0 {
                        f[i][1] += sign * depth / r;
                        ew += 0.5 * depth * depth / r;
                        drag[i] += if ramp > 0.0 {
                            (depth / ramp).min(1.0)
                        } else {
                            1.0
                        };
                    }
                }
            }
        }
        (f, drag, e, ew, vir, ov)
    }

    #[test]
    fn the_kernel_agrees_with_a_plain_evaluation() {
        for seed in 0..6 {
            let (pos, radii, bx) = random_foam(150, seed);
            let kinds: Vec<Kind> = (0..pos.len())
                .map(|i| [Kind::Interior, Kind::Interior, Kind::Bottom, Kind::Top][i % 4])
                .collect();
            let got = eval(&pos, &radii, &kinds, &bx);
            let (f, drag, e, ew, vir, ov) = plain(&pos, &radii, &kinds, &bx, 1e-3);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
            for i in 0..pos.len() {
                assert!(close(got.force[i][0], f[i][0]) && close(got.force[i][1], f[i][1]));
                assert!(close(got.drag[i], drag[i]), "drag {i}");
            }
            assert!(
                close(got.energy, e) && close(got.wall_energy, ew) && close(got.virial_xy, vir)
            );
            assert_eq!(got.overlaps, ov);
            // a stage evaluation gives the same forces and drag, bit for bit
            let mut nl = NeighbourList::new(0.3, 1.0);
            nl.build(&pos, &radii, &bx);
            let mut stage = Interactions::default();
            compute(
                &pos,
                &radii,
                &kinds,
                &bx,
                &nl,
                1e-3,
                Want::default(),
                &mut stage,
            );
            assert_eq!(stage.force, got.force);
            assert_eq!(stage.drag, got.drag);
            // pair weights sit at their candidate's index
            let weighted: Vec<(u32, u32)> = (0..nl.len())
                .filter(|&p| got.pair_weights[p] > 0.0)
                .map(|p| nl.pair(p))
                .collect();
            assert_eq!(weighted, ov);
        }
    }

    #[test]
    fn forces_are_minus_the_gradient_of_the_energy() {
        for seed in 0..4 {
            let (pos, radii, bx) = random_foam(60, seed);
            let kinds = vec![Kind::Interior; pos.len()];
            let base = eval(&pos, &radii, &kinds, &bx);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for i in 0..pos.len() {
                for c in 0..2 {
                    let mut p = pos.clone();
                    p[i][c] += h;
                    let up = eval(&p, &radii, &kinds, &bx);
                    p[i][c] -= 2.0 * h;
                    let down = eval(&p, &radii, &kinds, &bx);
                    let de =
                        (up.energy + up.wall_energy - down.energy - down.wall_energy) / (2.0 * h);
                    worst = worst.max((base.force[i][c] + de).abs());
                }
            }
            assert!(worst < 1e-6, "seed {seed}: |F + dE/dr| = {worst}");
            assert!(!base.walls.is_empty() && base.overlaps.len() > pos.len());
        }
    }

    #[test]
    fn internal_forces_sum_to_zero_and_seam_pairs_act() {
        let (pos, radii, bx) = random_foam(80, 7);
        let kinds = vec![Kind::Bottom; pos.len()]; // no wall forces
        let out = eval(&pos, &radii, &kinds, &bx);
        let s = out
            .force
            .iter()
            .fold([0.0, 0.0], |a, f| [a[0] + f[0], a[1] + f[1]]);
        assert!(s[0].abs() < 1e-10 && s[1].abs() < 1e-10, "{s:?}");
        // a pair straddling the seam
        let bx = SimBox { lx: 10.0, ly: 10.0 };
        let pos = vec![[0.2, 5.0], [9.6, 5.0]];
        let radii = vec![0.5, 0.5];
        let out = eval(&pos, &radii, &[Kind::Interior; 2], &bx);
        // d = 0.6, overlap 0.4, k = 1: bubble 0 pushed in +x
        assert!((out.force[0][0] - 0.4).abs() < 1e-12);
        assert!((out.energy - 0.08).abs() < 1e-12);
    }

    #[test]
    fn energy_and_forces_are_translation_and_relabelling_invariant() {
        let (pos, radii, bx) = random_foam(50, 11);
        let kinds = vec![Kind::Top; pos.len()];
        let a = eval(&pos, &radii, &kinds, &bx);
        let shifted: Vec<[f64; 2]> = pos
            .iter()
            .map(|p| [p[0] + 3.7 * bx.lx + 0.3, p[1]])
            .collect();
        let b = eval(&shifted, &radii, &kinds, &bx);
        assert!((a.energy - b.energy).abs() < 1e-9 * a.energy);
        let perm: Vec<usize> = (0..pos.len()).rev().collect();
        let pp: Vec<[f64; 2]> = perm.iter().map(|&i| pos[i]).collect();
        let rr: Vec<f64> = perm.iter().map(|&i| radii[i]).collect();
        let c = eval(&pp, &rr, &kinds, &bx);
        assert!((a.energy - c.energy).abs() < 1e-9 * a.energy);
        assert!((a.virial_xy - c.virial_xy).abs() < 1e-9 * a.virial_xy.abs().max(1.0));
        for (k, &i) in perm.iter().enumerate() {
            assert!((c.force[k][0] - a.force[i][0]).abs() < 1e-9);
            assert!((c.force[k][1] - a.force[i][1]).abs() < 1e-9);
        }
        assert_eq!(a.contacts(), c.contacts());
    }

    #[test]
    fn stress_is_positive_for_a_pair_compressed_along_the_shear_compression_axis() {
        let bx = SimBox { lx: 10.0, ly: 10.0 };
        // simple shear with the top plate moving +x compresses pairs along (1, -1)
        let along_compression = vec![[5.0, 5.0], [5.6, 4.4]];
        let s1 = eval(&along_compression, &[1.0, 1.0], &[Kind::Interior; 2], &bx).stress_xy(&bx);
        let along_extension = vec![[5.0, 5.0], [5.6, 5.6]];
        let s2 = eval(&along_extension, &[1.0, 1.0], &[Kind::Interior; 2], &bx).stress_xy(&bx);
        assert!(s1 > 0.0 && s2 < 0.0, "{s1} {s2}");
    }

    #[test]
    fn drag_weights_ramp_linearly() {
        assert_eq!(drag_weight(0.5e-3, 1e-3), 0.5);
        assert_eq!(drag_weight(2e-3, 1e-3), 1.0);
        assert_eq!(drag_weight(1e-9, 0.0), 1.0);
    }
}
