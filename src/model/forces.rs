//! Bubble-bubble repulsion, wall repulsion, elastic energy, virial stress and drag weights
//! (SPEC 3, 4). One pass over the candidate pairs computes all of them.
//!
//! Units: `<R> = F0 = b = 1`.

use super::contacts::Candidate;
use super::geometry::{round_fast, SimBox};
use super::Kind;

/// A plate that an interior bubble overlaps: enters the drag as one more neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    pub i: u32,
    pub top: bool,
    /// Drag weight `min(1, (R_i - h_i)/delta_w)`, `h_i` the distance to the plate.
    pub weight: f64,
}

/// Everything one evaluation of the interactions yields, in buffers sized once and reused.
#[derive(Debug, Clone, Default)]
pub struct Interactions {
    /// Total force on each bubble, pair plus wall (units F0).
    pub force: Vec<[f64; 2]>,
    /// Weighted neighbour count `N_i = sum_j w_ij + plate weight` (SPEC 4).
    pub drag: Vec<f64>,
    /// Overlapping pairs `d_ij < R_i + R_j`, `i < j`, sorted.
    pub overlaps: Vec<(u32, u32)>,
    /// Drag weight `w_ij` of each entry of `overlaps`.
    pub weights: Vec<f64>,
    /// Position of each entry of `overlaps` in the candidate list it came from.
    pub candidate: Vec<u32>,
    /// Plates overlapped by interior bubbles.
    pub walls: Vec<WallContact>,
    /// Elastic energy `E = sum_pairs k_ij delta_ij^2 / 2` (units F0 <R>).
    pub energy: f64,
    /// Wall energy `sum (F0 / 2R_i) (R_i - h_i)^2`, kept apart from `E`.
    pub wall_energy: f64,
    /// `sum_pairs x_ij F_ij,y`; `sigma_xy = -virial_xy / A`.
    pub virial_xy: f64,
    /// Largest `delta_ij / (R_i + R_j)`: a runaway-overlap diagnostic.
    pub max_overlap_ratio: f64,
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

    /// Largest force magnitude on an interior bubble.
    pub fn max_interior_force(&self, kinds: &[Kind]) -> f64 {
        self.force
            .iter()
            .zip(kinds)
            .filter(|(_, k)| **k == Kind::Interior)
            .map(|(f, _)| (f[0] * f[0] + f[1] * f[1]).sqrt())
            .fold(0.0, f64::max)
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

/// Evaluates all interactions at `pos` over the candidate `pairs` (SPEC 3):
/// `F_ij = k_ij [(R_i + R_j) - d_ij] r_hat_ij`, `k_ij = 1/(R_i + R_j)`, and on interior
/// bubbles the wall force `(1/R_i)(R_i - y_i) y_hat` (mirrored at the top).
pub fn compute(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    pairs: &[Candidate],
    drag_ramp: f64,
    out: &mut Interactions,
) {
    let n = pos.len();
    out.force.clear();
    out.force.resize(n, [0.0; 2]);
    out.drag.clear();
    out.drag.resize(n, 0.0);
    out.overlaps.clear();
    out.weights.clear();
    out.candidate.clear();
    out.walls.clear();
    let mut energy = 0.0;
    let mut virial = 0.0;
    let mut max_ratio: f64 = 0.0;
    let (lx, inv_lx) = (bx.lx, 1.0 / bx.lx);
    let ramp = Ramp::new(drag_ramp);
    // Pairs come sorted by i: bubble i's sums stay in registers until i changes, which
    // keeps the loop free of store-to-load chains through out.force[i].
    let mut cur = u32::MAX;
    let mut acc = [0.0f64; 3];
    let flush = |cur: u32, acc: [f64; 3], out: &mut Interactions| {
        if cur != u32::MAX {
            let f = &mut out.force[cur as usize];
            f[0] += acc[0];
            f[1] += acc[1];
            out.drag[cur as usize] += acc[2];
        }
    };
    for (p, c) in pairs.iter().enumerate() {
        if c.i != cur {
            flush(cur, acc, out);
            cur = c.i;
            acc = [0.0; 3];
        }
        let (i, j) = (c.i, c.j);
        let ju = j as usize;
        let (pi, pj) = (pos[i as usize], pos[ju]);
        let mut dx = pi[0] - pj[0];
        dx -= lx * round_fast(dx * inv_lx);
        let dy = pi[1] - pj[1];
        let d2 = dx * dx + dy * dy;
        if d2 >= c.sum_r * c.sum_r {
            continue;
        }
        // k overlap / d = 1/d - k: one division per contact
        let (d, s) = if d2 > 0.0 {
            let inv_d = 1.0 / d2.sqrt();
            (d2 * inv_d, inv_d - c.k)
        } else {
            // coincident centres: no direction, no force (keeps E's gradient finite)
            (0.0, 0.0)
        };
        let overlap = c.sum_r - d;
        energy += 0.5 * c.k * overlap * overlap;
        let (fx, fy) = (s * dx, s * dy);
        virial += dx * fy;
        let w = ramp.weight(overlap);
        acc[0] += fx;
        acc[1] += fy;
        acc[2] += w;
        out.force[ju][0] -= fx;
        out.force[ju][1] -= fy;
        out.drag[ju] += w;
        out.overlaps.push((i, j));
        out.weights.push(w);
        out.candidate.push(p as u32);
        max_ratio = max_ratio.max(overlap * c.k);
    }
    flush(cur, acc, out);
    let mut wall_energy = 0.0;
    for i in 0..n {
        if kinds[i] != Kind::Interior {
            continue;
        }
        let r = radii[i];
        let y = pos[i][1];
        let (depth, top) = if y < r {
            (r - y, false)
        } else if y > bx.ly - r {
            (y - (bx.ly - r), true)
        } else {
            continue;
        };
        let f = depth / r;
        out.force[i][1] += if top { -f } else { f };
        wall_energy += 0.5 * depth * depth / r;
        let w = ramp.weight(depth);
        out.drag[i] += w;
        out.walls.push(WallContact {
            i: i as u32,
            top,
            weight: w,
        });
    }
    out.energy = energy;
    out.wall_energy = wall_energy;
    out.virial_xy = virial;
    out.max_overlap_ratio = max_ratio;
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

    fn eval(pos: &[[f64; 2]], radii: &[f64], kinds: &[Kind], bx: &SimBox) -> Interactions {
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(pos, radii, bx);
        let mut out = Interactions::default();
        compute(pos, radii, kinds, bx, nl.pairs(), 1e-3, &mut out);
        out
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
