//! Bubble-bubble repulsion, wall repulsion, elastic energy, virial stress and drag weights
//! (MODEL.md §3, 4). One pass over the candidate pairs computes all of them.
//!
//! The pass is written for speed: the pair constants stream from the list's arrays, bubble
//! i's sums stay in registers through its row, the minimum image rounds without a library
//! call, and there is one square root and one division per contact. What an evaluation
//! must produce besides forces and drag counts is chosen by [`Want`]: the integrators'
//! intermediate stages need neither energies nor contact lists, only the states the run
//! observes do.
//!
//! Units: `<R> = F0 = b = 1`.

mod kernel;

use super::contacts::NeighbourList;
use super::geometry::SimBox;
use super::Kind;
pub use kernel::Isa;
use kernel::{Chunk, Ctx, FnSink, Outs, Sent, VelSink, Q};

/// A plate that an interior bubble overlaps: enters the drag as one more neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    /// The interior bubble.
    pub i: u32,
    /// The plate: the top one if true, else the bottom one.
    pub top: bool,
    /// Drag weight `min(1, (R_i - h_i)/delta_w)`, `h_i` the distance to the plate.
    pub weight: f64,
}

/// What an evaluation computes besides forces, drag counts and wall contacts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Want {
    /// The drag weight of every candidate pair (0 when not overlapping), for local drag.
    pub pair_weights: bool,
    /// Energies, virial and the largest overlap (the largest interior force comes with
    /// every pass).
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
    /// Weighted neighbour count `N_i = sum_j w_ij + plate weight` (MODEL.md §4).
    pub drag: Vec<f64>,
    /// Plates overlapped by interior bubbles.
    pub walls: Vec<WallContact>,
    /// Drag weight `w_ij` of each candidate pair, 0 when not overlapping
    /// ([`Want::pair_weights`]).
    pub pair_weights: Vec<f64>,
    /// Overlapping pairs `d_ij < R_i + R_j`, `i < j`, sorted ([`Want::overlaps`]; the rest
    /// with [`Want::energy`]): of the last evaluation that computed them.
    pub overlaps: Vec<(u32, u32)>,
    /// Elastic energy `E = sum_pairs k_ij delta_ij^2 / 2` (units F0 ⟨R⟩).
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
    /// Negated lower sums `-(F_x, F_y), N` of each bubble, a dummy slot per chunk after.
    nlow: Vec<Q>,
    /// Whether `nlow` is all zero (a pass leaves it so when it completes).
    nlow_clean: bool,
    chunks: Vec<Chunk>,
    sent: Vec<Sent>,
    /// The pairs of each chunk whose partner is in a later chunk, for the list build and
    /// split `outgoing_key` (build id, bubbles, chunks).
    outgoing: Vec<Vec<u32>>,
    outgoing_key: Option<(u64, usize, usize)>,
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

/// Each bubble's elastic energy: half of each of its pairs' `k delta^2 / 2`, over the
/// overlapping pairs `overlaps` (so the energies add up to `E`). Returns the pressure of
/// the bubble-bubble repulsion (virial, per unit area, units F0 / ⟨R⟩),
/// `p = (1/2A) sum_pairs d_ij |F_ij|`, `|F_ij| = k delta_ij`, `k = 1/(R_i + R_j)`; it is
/// `-dE/dA` under a uniform dilation. Same pass, since both need each pair's distance.
pub fn bubble_energies(
    pos: &[[f64; 2]],
    radii: &[f64],
    bx: &SimBox,
    overlaps: &[(u32, u32)],
    out: &mut Vec<f64>,
) -> f64 {
    out.clear();
    out.resize(pos.len(), 0.0);
    let mut virial = 0.0;
    for &(i, j) in overlaps {
        let (i, j) = (i as usize, j as usize);
        let d = bx.separation(pos[i], pos[j]);
        let sum = radii[i] + radii[j];
        let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let delta = (sum - dist).max(0.0);
        let half = 0.25 * delta * delta / sum;
        out[i] += half;
        out[j] += half;
        virial += dist * delta / sum;
    }
    0.5 * virial / bx.area()
}

/// Elastic energy of the pairs whose two bubbles are glued to the same plate,
/// `sum k delta^2 / 2` over such overlapping pairs (units F0 ⟨R⟩). Those bubbles move
/// rigidly with their plate, so this part of `E` is a constant of the run: it sets a floor
/// under `E_b` that no rearrangement can release (issue 12 asks for `E_b` without it).
/// Plates hold about `sqrt(N)` bubbles each, so the all-pairs loop is cheap.
pub fn same_plate_energy(pos: &[[f64; 2]], radii: &[f64], kinds: &[Kind], bx: &SimBox) -> f64 {
    let mut e = 0.0;
    for plate in [Kind::Bottom, Kind::Top] {
        let on: Vec<usize> = (0..pos.len()).filter(|&i| kinds[i] == plate).collect();
        for (a, &i) in on.iter().enumerate() {
            for &j in &on[a + 1..] {
                let d = bx.separation(pos[i], pos[j]);
                let sum = radii[i] + radii[j];
                let delta = sum - (d[0] * d[0] + d[1] * d[1]).sqrt();
                if delta > 0.0 {
                    e += 0.5 * delta * delta / sum;
                }
            }
        }
    }
    e
}

/// Drag weight of MODEL.md §4: `w = min(1, overlap / delta_w)`, or 1 for `delta_w = 0`.
#[inline(always)]
pub fn drag_weight(overlap: f64, drag_ramp: f64) -> f64 {
    Ramp::new(drag_ramp).weight(overlap)
}

/// The drag floor of MODEL.md §4: the extra drag against the affine flow, `max(0, 1 - total)`,
/// that lifts the total drag weight `total` (contacts and plates) of an interior bubble
/// that touches something to that of one full contact. Without it a bubble whose every
/// contact is shallower than `delta_w` has `F_i / N_i = k delta_w` however shallow they are
/// (a relay: its velocity jumps by `k delta_w / b` at touching); with it the velocity is
/// continuous there. 0 for a bubble touching nothing (it moves with the flow anyway) and
/// for `total >= 1`, so at `delta_w = 0` (weights 0 or 1) it changes nothing.
#[inline(always)]
pub fn drag_floor(total: f64) -> f64 {
    if total > 0.0 && total < 1.0 {
        1.0 - total
    } else {
        0.0
    }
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

/// Evaluates all interactions at `pos` over the candidate pairs of `list` (MODEL.md §3):
/// `F_ij = k_ij [(R_i + R_j) - d_ij] r_hat_ij`, `k_ij = 1/(R_i + R_j)`, and between plates
/// on interior bubbles the wall force `(1/R_i)(R_i - y_i) y_hat` (mirrored at the top). Runs on the
/// threads of the current rayon pool when the foam is large enough to gain from them, with
/// the same results for any number of threads.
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
    compute_into(
        pos,
        radii,
        kinds,
        bx,
        list,
        drag_ramp,
        want,
        out,
        &mut [],
        None::<fn(usize, [f64; 2], f64) -> [f64; 2]>,
        None,
    );
}

/// [`compute`], calling `finish(i, F_i, N_i)` as soon as bubble i's force and drag count
/// are final, in index order, so that a drag law local to each bubble (mean-field) runs in
/// the same pass over memory. One thread.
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
    compute_with_isa(
        Isa::best(),
        pos,
        radii,
        kinds,
        bx,
        list,
        drag_ramp,
        want,
        out,
        finish,
    )
}

/// [`compute_with`] with the pair pass in instruction set `isa` (for tests: every one gives
/// the same bits).
///
/// # Panics
/// If the CPU lacks `isa`.
#[allow(clippy::too_many_arguments)]
pub fn compute_with_isa<F: FnMut(usize, [f64; 2], f64)>(
    isa: Isa,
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
    assert!(isa.available(), "this CPU cannot run {isa:?}");
    let cx = Ctx::new(pos, radii, kinds, bx, list, Ramp::new(drag_ramp), want);
    let n = pos.len();
    let outs = Outs::prepare(out, want, n, list.len(), 1);
    let mut ch = std::mem::take(&mut out.chunks[0]);
    kernel::reset(&mut ch);
    // SAFETY: `outs` was sized for this list, one chunk owns everything
    unsafe {
        kernel::run_chunk(isa, &cx, 0..n, n, n, outs, &mut ch, &mut FnSink(finish));
    }
    out.chunks[0] = ch;
    gather(out, want, 1);
}

use super::contacts::PARALLEL_MIN;

/// What [`compute_into`] found besides the interactions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pass {
    /// Every velocity is finite.
    pub finite: bool,
    /// Some bubble moved more than half the skin from the list's reference positions (the
    /// test of [`NeighbourList::update`]): the list may miss contacts, the results are
    /// void; rebuild the list and evaluate again.
    pub stale: bool,
}

/// [`compute`], setting `vel[i] = v(i, F_i, N_i)` for every bubble (a drag law local to
/// each bubble, in the same pass over memory), on the threads of the current rayon pool
/// when the foam is large enough; the same results for any number of threads. `v = None`
/// sets no velocities (`vel` may be empty). With `check_list = Some(shift)`, makes the
/// staleness test of [`NeighbourList::update_sheared`] in the same pass (the list must have
/// reference positions for every bubble).
#[allow(clippy::too_many_arguments)]
pub fn compute_into<V: Fn(usize, [f64; 2], f64) -> [f64; 2] + Sync>(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    drag_ramp: f64,
    want: Want,
    out: &mut Interactions,
    vel: &mut [[f64; 2]],
    v: Option<V>,
    check_list: Option<f64>,
) -> Pass {
    let n = pos.len();
    let threads = rayon::current_num_threads();
    let chunks = (n / PARALLEL_MIN).clamp(1, threads);
    let moved = check_list.map(|shift| {
        assert_eq!(list.reference().len(), n, "no reference positions to test");
        (list.reference(), list.allowed_displacement2(shift), shift)
    });
    compute_chunked(
        Isa::best(),
        chunks,
        pos,
        radii,
        kinds,
        bx,
        list,
        drag_ramp,
        want,
        out,
        vel,
        v,
        moved,
    )
}

/// [`compute_into`] in `chunks` chunks of rows with instruction set `isa` (for tests).
#[allow(clippy::too_many_arguments)]
pub fn compute_chunked<V: Fn(usize, [f64; 2], f64) -> [f64; 2] + Sync>(
    isa: Isa,
    chunks: usize,
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
    drag_ramp: f64,
    want: Want,
    out: &mut Interactions,
    vel: &mut [[f64; 2]],
    v: Option<V>,
    moved: Option<(&[[f64; 2]], f64, f64)>,
) -> Pass {
    use rayon::prelude::*;
    assert!(isa.available(), "this CPU cannot run {isa:?}");
    let n = pos.len();
    assert!(
        v.is_none() || vel.len() == n,
        "{} velocities for {n} bubbles",
        vel.len()
    );
    let mut cx = Ctx::new(pos, radii, kinds, bx, list, Ramp::new(drag_ramp), want);
    cx.moved = moved;
    let chunks = chunks.clamp(1, n.max(1));
    let outs = Outs::prepare(out, want, n, list.len(), chunks);
    let vel_ptr = SendPtr(vel.as_mut_ptr());
    let bounds = |c: usize| c * n / chunks..(c + 1) * n / chunks;
    let run = |c: usize, ch: &mut Chunk, sent: &[Sent]| {
        let rows = bounds(c);
        kernel::reset(ch);
        // SAFETY: chunk c alone writes the lower sums of its rows and its dummy (zero
        // before the pass: each pass leaves them so)
        unsafe {
            for s in &sent[..c] {
                for &(j, g) in s {
                    if rows.contains(&(j as usize)) {
                        let low = &mut (*outs.nlow.add(j as usize)).0;
                        for k in 0..4 {
                            low[k] += g.0[k];
                        }
                    }
                }
            }
        }
        let (owned, dummy) = (rows.end, n + c);
        // SAFETY: as above; `vel` has a slot for every bubble when `v` is given
        unsafe {
            match &v {
                Some(v) => {
                    let mut sink = VelSink {
                        v,
                        vel: { vel_ptr }.0,
                    };
                    kernel::run_chunk(isa, &cx, rows, owned, dummy, outs, ch, &mut sink);
                }
                None => {
                    let mut sink = FnSink(|_, _, _| {});
                    kernel::run_chunk(isa, &cx, rows, owned, dummy, outs, ch, &mut sink);
                }
            }
        }
    };
    let mut states = std::mem::take(&mut out.chunks);
    let mut sent = std::mem::take(&mut out.sent);
    if chunks == 1 {
        run(0, &mut states[0], &[]);
    } else {
        // which pairs cross into later chunks: once per list build and split
        let key = (list.build_id(), n, chunks);
        if out.outgoing_key != Some(key) {
            out.outgoing.resize(chunks, Vec::new());
            out.outgoing[..chunks]
                .par_iter_mut()
                .enumerate()
                .for_each(|(c, o)| kernel::outgoing(list, bounds(c), bounds(c).end, o));
            out.outgoing_key = Some(key);
        }
        let outgoing = &out.outgoing;
        sent[..chunks]
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, s)| kernel::run_sent(isa, &cx, &outgoing[c], s));
        let sent_ref = &sent[..chunks];
        states[..chunks]
            .par_iter_mut()
            .enumerate()
            .for_each(|(c, ch)| run(c, ch, sent_ref));
    }
    out.chunks = states;
    out.sent = sent;
    let finite = gather(out, want, chunks);
    Pass {
        finite,
        stale: out.chunks[..chunks].iter().any(|ch| ch.far),
    }
}

/// A pointer the chunks share (each writes its own indices).
#[derive(Clone, Copy)]
struct SendPtr<T>(*mut T);
// SAFETY: chunks write disjoint indices.
unsafe impl<T> Send for SendPtr<T> {}
unsafe impl<T> Sync for SendPtr<T> {}

/// The totals of a pass from its chunks' results, in chunk order. Returns whether every
/// velocity was finite.
fn gather(out: &mut Interactions, want: Want, chunks: usize) -> bool {
    out.nlow_clean = true;
    let states = &mut out.chunks[..chunks];
    if chunks == 1 {
        std::mem::swap(&mut out.walls, &mut states[0].walls);
        if want.overlaps {
            std::mem::swap(&mut out.overlaps, &mut states[0].overlaps);
        }
    } else {
        out.walls.clear();
        out.overlaps.clear();
        for ch in states.iter() {
            out.walls.extend_from_slice(&ch.walls);
            if want.overlaps {
                out.overlaps.extend_from_slice(&ch.overlaps);
            }
        }
    }
    let states = &out.chunks[..chunks];
    if want.energy {
        let (mut energy, mut virial) = (0.0, 0.0);
        for r in &out.row_sums {
            energy += r[0];
            virial += r[1];
        }
        let mut wall_energy = 0.0;
        for ch in states {
            for &e in &ch.wall_e {
                wall_energy += e;
            }
        }
        out.energy = energy;
        out.virial_xy = virial;
        out.wall_energy = wall_energy;
        out.max_overlap_ratio = states.iter().fold(0.0, |m, ch| m.max(ch.max_ratio));
    }
    out.max_interior_force = states.iter().fold(0.0f64, |m, ch| m.max(ch.max_f2)).sqrt();
    states.iter().all(|ch| ch.finite)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::contacts::NeighbourList;
    use crate::model::geometry::Boundary;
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

    /// MODEL.md §3 written out over all pairs, as plainly as possible.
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
        // the nearest image by search: rows of images n = -3..3 under Lees–Edwards (each
        // shifted by n tilt), in each the nearest column
        let rows = if bx.periodic_y() { 3 } else { 0 };
        let nearest = |a: [f64; 2], b: [f64; 2]| {
            let mut best = [f64::INFINITY; 2];
            for n in -rows..=rows {
                let dy = a[1] - b[1] - n as f64 * bx.ly;
                let mut dx = (a[0] - b[0] - n as f64 * bx.tilt).rem_euclid(bx.lx);
                if dx >= 0.5 * bx.lx {
                    dx -= bx.lx;
                }
                if dx * dx + dy * dy < best[0] * best[0] + best[1] * best[1] {
                    best = [dx, dy];
                }
            }
            best
        };
        for i in 0..n {
            for j in i + 1..n {
                let [dx, dy] = nearest(pos[i], pos[j]);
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
            if kinds[i] == Kind::Interior && bx.has_plates() {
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

    /// A random dense foam in a Lees–Edwards box at an offset, y unwrapped over three
    /// periods.
    pub(crate) fn sheared_foam(
        n: usize,
        seed: u64,
        tilt: f64,
    ) -> (Vec<[f64; 2]>, Vec<f64>, SimBox) {
        let (mut pos, radii, bx) = random_foam(n, seed);
        let mut bx = bx.with_boundary(Boundary::LeesEdwards);
        bx.tilt = tilt;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed + 100);
        for p in &mut pos {
            p[1] = rng.gen_range(-bx.ly..2.0 * bx.ly);
        }
        (pos, radii, bx)
    }

    #[test]
    fn the_kernel_agrees_with_a_plain_evaluation() {
        let plates = (0..6).map(|seed| random_foam(150, seed));
        let sheared =
            (0..4).map(|seed| sheared_foam(150, seed, [0.0, 2.3, -7.9, 31.7][seed as usize]));
        for (seed, (pos, radii, bx)) in plates.chain(sheared).enumerate() {
            let kinds: Vec<Kind> = (0..pos.len())
                .map(|i| match bx.boundary {
                    Boundary::Plates => {
                        [Kind::Interior, Kind::Interior, Kind::Bottom, Kind::Top][i % 4]
                    }
                    Boundary::LeesEdwards => Kind::Interior,
                })
                .collect();
            let got = eval(&pos, &radii, &kinds, &bx);
            let (f, drag, e, ew, vir, ov) = plain(&pos, &radii, &kinds, &bx, 1e-3);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
            for i in 0..pos.len() {
                assert!(close(got.force[i][0], f[i][0]) && close(got.force[i][1], f[i][1]));
                assert!(
                    close(got.drag[i], drag[i]),
                    "case {seed} drag {i}: {} vs {}",
                    got.drag[i],
                    drag[i]
                );
            }
            assert!(
                close(got.energy, e) && close(got.wall_energy, ew) && close(got.virial_xy, vir),
                "case {seed}"
            );
            assert_eq!(got.overlaps, ov);
            if bx.periodic_y() {
                assert!(got.walls.is_empty() && ew == 0.0);
            }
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

    /// Every result of an evaluation, as bits.
    fn bits(out: &Interactions, vel: &[[f64; 2]]) -> Vec<u64> {
        let mut b: Vec<u64> = Vec::new();
        b.extend(out.force.iter().flatten().map(|x| x.to_bits()));
        b.extend(out.drag.iter().map(|x| x.to_bits()));
        b.extend(out.pair_weights.iter().map(|x| x.to_bits()));
        b.extend(vel.iter().flatten().map(|x| x.to_bits()));
        for x in [
            out.energy,
            out.wall_energy,
            out.virial_xy,
            out.max_overlap_ratio,
            out.max_interior_force,
        ] {
            b.push(x.to_bits());
        }
        b.extend(
            out.overlaps
                .iter()
                .map(|&(i, j)| ((i as u64) << 32) | j as u64),
        );
        for w in &out.walls {
            b.extend([w.i as u64, w.top as u64, w.weight.to_bits()]);
        }
        b
    }

    /// A foam of `n` random bubbles with every kind, its list, and a velocity law.
    fn case(n: usize, seed: u64) -> (Vec<[f64; 2]>, Vec<f64>, Vec<Kind>, SimBox, NeighbourList) {
        let (pos, radii, bx) = random_foam(n, seed);
        let kinds: Vec<Kind> = (0..n)
            .map(|i| {
                [
                    Kind::Interior,
                    Kind::Interior,
                    Kind::Interior,
                    Kind::Bottom,
                    Kind::Top,
                ][i % 5]
            })
            .collect();
        let mut nl = NeighbourList::new(0.3, 1.0 + 0.1 * (seed % 3) as f64);
        nl.build(&pos, &radii, &bx);
        (pos, radii, kinds, bx, nl)
    }

    fn law(i: usize, f: [f64; 2], n: f64) -> [f64; 2] {
        let inv = if n > 0.0 { 1.0 / n } else { 0.0 };
        [1e-3 * i as f64 + f[0] * inv, f[1] * inv]
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let isas: Vec<Isa> = [Isa::Plain, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| i.available())
            .collect();
        let sheared = |n: usize, seed: u64| {
            let (pos, radii, bx) = sheared_foam(n, seed, 5.1);
            let mut nl = NeighbourList::new(0.3, 1.0);
            nl.build(&pos, &radii, &bx);
            (pos, radii, vec![Kind::Interior; n], bx, nl)
        };
        let cases = [(1, 0), (7, 1), (150, 2), (1000, 3), (3000, 4)]
            .map(|(n, seed)| case(n, seed))
            .into_iter()
            .chain([(150, 5), (1000, 6)].map(|(n, seed)| sheared(n, seed)));
        for (pos, radii, kinds, bx, nl) in cases {
            let n = pos.len();
            for ramp in [1e-3, 0.0, 0.05] {
                for want in [ALL, Want::default(), Want::OBSERVED] {
                    let mut reference = None;
                    for &isa in &isas {
                        let mut out = Interactions::default();
                        let mut vel = vec![[0.0; 2]; n];
                        // twice: the second pass starts from the first's scratch space
                        for _ in 0..2 {
                            compute_with_isa(
                                isa,
                                &pos,
                                &radii,
                                &kinds,
                                &bx,
                                &nl,
                                ramp,
                                want,
                                &mut out,
                                |i, f, d| vel[i] = law(i, f, d),
                            );
                        }
                        let b = bits(&out, &vel);
                        match &reference {
                            None => reference = Some(b),
                            Some(r) => assert!(*r == b, "{isa:?} differs, n {n} ramp {ramp}"),
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn any_number_of_threads_gives_the_same_bits() {
        for (n, seed) in [(5, 0), (900, 1), (4000, 2), (2 * PARALLEL_MIN + 123, 3)] {
            let (pos, radii, kinds, bx, nl) = case(n, seed);
            for want in [ALL, Want::default()] {
                let run = |isa: Isa, chunks: usize| {
                    let mut out = Interactions::default();
                    let mut vel = vec![[0.0; 2]; n];
                    for _ in 0..2 {
                        let pass = compute_chunked(
                            isa,
                            chunks,
                            &pos,
                            &radii,
                            &kinds,
                            &bx,
                            &nl,
                            1e-3,
                            want,
                            &mut out,
                            &mut vel,
                            Some(law),
                            None,
                        );
                        assert!(pass.finite && !pass.stale);
                    }
                    bits(&out, &vel)
                };
                let reference = run(Isa::Plain, 1);
                for chunks in [2, 3, 4, 7] {
                    assert!(
                        run(Isa::Plain, chunks) == reference,
                        "{chunks} chunks, n {n}"
                    );
                    assert!(
                        run(Isa::best(), chunks) == reference,
                        "{chunks} chunks, n {n}"
                    );
                }
                // the pools' own choice, as Model::eval makes it
                for threads in [1, 2, 4] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let got = pool.install(|| {
                        let mut out = Interactions::default();
                        let mut vel = vec![[0.0; 2]; n];
                        compute_into(
                            &pos,
                            &radii,
                            &kinds,
                            &bx,
                            &nl,
                            1e-3,
                            want,
                            &mut out,
                            &mut vel,
                            Some(law),
                            Some(0.0),
                        );
                        let forced = run(Isa::best(), rayon::current_num_threads());
                        assert!(forced == reference, "{threads} threads, n {n}");
                        bits(&out, &vel)
                    });
                    assert!(got == reference, "{threads} threads, n {n}");
                }
            }
        }
    }

    #[test]
    fn a_non_finite_velocity_is_reported() {
        let (mut pos, radii, kinds, bx, nl) = case(200, 5);
        let i = (100..200).find(|&i| !nl.row(i).is_empty()).unwrap();
        pos[i][1] = f64::NAN;
        let mut out = Interactions::default();
        let mut vel = vec![[0.0; 2]; pos.len()];
        for chunks in [1, 3] {
            assert!(
                !compute_chunked(
                    Isa::best(),
                    chunks,
                    &pos,
                    &radii,
                    &kinds,
                    &bx,
                    &nl,
                    1e-3,
                    Want::default(),
                    &mut out,
                    &mut vel,
                    Some(law),
                    None,
                )
                .finite
            );
        }
    }

    #[test]
    fn the_pass_tests_the_list_as_update_does() {
        let (pos, radii, kinds, bx, nl) = case(3000, 6);
        let mut out = Interactions::default();
        let mut vel = vec![[0.0; 2]; pos.len()];
        for (shift, chunks) in [(0.149, 1), (0.151, 1), (0.149, 3), (0.151, 3), (0.0, 2)] {
            let mut moved = pos.clone();
            moved[2345][1] += shift;
            let half2 = nl.allowed_displacement2(0.0);
            let pass = compute_chunked(
                Isa::best(),
                chunks,
                &moved,
                &radii,
                &kinds,
                &bx,
                &nl,
                1e-3,
                Want::default(),
                &mut out,
                &mut vel,
                Some(law),
                Some((nl.reference(), half2, 0.0)),
            );
            let mut copy = nl.clone();
            assert_eq!(pass.stale, copy.update(&moved, &radii, &bx), "{shift}");
        }
    }

    #[test]
    fn forces_are_minus_the_gradient_of_the_energy() {
        let sheared = (4..6).map(|seed| sheared_foam(60, seed, 1.9));
        for (seed, (pos, radii, bx)) in (0..4)
            .map(|seed| random_foam(60, seed))
            .chain(sheared)
            .enumerate()
        {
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
            assert!(base.walls.is_empty() != bx.has_plates() && base.overlaps.len() > pos.len());
        }
    }

    #[test]
    fn pressure_is_minus_the_energy_derivative_under_dilation() {
        for seed in 0..3 {
            let (pos, radii, bx) = random_foam(60, seed);
            let kinds = vec![Kind::Interior; pos.len()];
            // E of bubble pairs only, with positions and box scaled by s
            let pair_energy = |s: f64| {
                let p: Vec<[f64; 2]> = pos.iter().map(|q| [s * q[0], s * q[1]]).collect();
                let b = SimBox::new(s * bx.lx, s * bx.ly);
                let inter = eval(&p, &radii, &kinds, &b);
                let mut e = Vec::new();
                bubble_energies(&p, &radii, &b, &inter.overlaps, &mut e);
                (e.iter().sum::<f64>(), inter.energy)
            };
            let inter = eval(&pos, &radii, &kinds, &bx);
            let mut e = Vec::new();
            let p = bubble_energies(&pos, &radii, &bx, &inter.overlaps, &mut e);
            let (sum, total) = pair_energy(1.0);
            assert!((sum - total).abs() < 1e-12 * total, "{sum} vs {total}");
            let h = 1e-6;
            // dA/ds = 2A at s = 1
            let de_ds = (pair_energy(1.0 + h).0 - pair_energy(1.0 - h).0) / (2.0 * h);
            let fd = -de_ds / (2.0 * bx.area());
            assert!(
                p > 0.0 && (p - fd).abs() < 1e-6 * p,
                "seed {seed}: {p} vs {fd}"
            );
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
        let bx = SimBox::new(10.0, 10.0);
        let pos = vec![[0.2, 5.0], [9.6, 5.0]];
        let radii = vec![0.5, 0.5];
        let out = eval(&pos, &radii, &[Kind::Interior; 2], &bx);
        // d = 0.6, overlap 0.4, k = 1: bubble 0 pushed in +x
        assert!((out.force[0][0] - 0.4).abs() < 1e-12);
        assert!((out.energy - 0.08).abs() < 1e-12);
    }

    /// Lees–Edwards: moving bubbles by lattice vectors of the images, `m (L_x, 0) +
    /// n (tilt, L_y)`, changes no force, energy or stress.
    #[test]
    fn lees_edwards_forces_are_invariant_under_a_shift_by_the_image_offset() {
        for (seed, tilt) in [(1, 0.0), (2, 3.3), (3, -40.1)] {
            let (pos, radii, bx) = sheared_foam(120, seed, tilt);
            let kinds = vec![Kind::Interior; pos.len()];
            let a = eval(&pos, &radii, &kinds, &bx);
            let moved: Vec<[f64; 2]> = pos
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let (m, n) = ((i % 5) as f64 - 2.0, (i % 3) as f64 - 1.0);
                    [p[0] + m * bx.lx + n * bx.tilt, p[1] + n * bx.ly]
                })
                .collect();
            let b = eval(&moved, &radii, &kinds, &bx);
            assert!(a.overlaps.len() > pos.len(), "a dense foam");
            assert_eq!(a.overlaps, b.overlaps);
            assert!((a.energy - b.energy).abs() < 1e-10 * a.energy);
            assert!((a.virial_xy - b.virial_xy).abs() < 1e-10 * a.virial_xy.abs().max(1.0));
            for (fa, fb) in a.force.iter().zip(&b.force) {
                assert!((fa[0] - fb[0]).abs() < 1e-9 && (fa[1] - fb[1]).abs() < 1e-9);
            }
        }
    }

    /// A pair touching across the sheared boundary (one bubble near the top, the other
    /// near the bottom, the images offset by the tilt) acts as the same pair placed inside
    /// an unsheared box.
    #[test]
    fn a_pair_across_the_sheared_boundary_matches_the_pair_in_an_unsheared_copy() {
        let radii = vec![1.0, 0.7];
        let (dx, dy) = (0.55, 1.2);
        let mut bx = SimBox::new(12.0, 10.0).with_boundary(Boundary::LeesEdwards);
        bx.set_strain(0.83);
        // b's image one row up sits at (x_b + tilt, y_b + L_y) = a + (dx, dy)
        let a = [4.0, 9.6];
        let b = [a[0] + dx - bx.tilt + 2.0 * bx.lx, a[1] + dy - bx.ly];
        let across = eval(&[a, b], &radii, &[Kind::Interior; 2], &bx);
        let inside = eval(
            &[[4.0, 4.0], [4.0 + dx, 4.0 + dy]],
            &radii,
            &[Kind::Interior; 2],
            &SimBox::new(12.0, 10.0),
        );
        assert_eq!(across.overlaps.len(), 1);
        assert!((across.energy - inside.energy).abs() < 1e-12);
        assert!((across.virial_xy - inside.virial_xy).abs() < 1e-12);
        assert!(inside.virial_xy.abs() > 1e-3 && inside.energy > 1e-3);
        for c in 0..2 {
            assert!((across.force[0][c] - inside.force[0][c]).abs() < 1e-12);
            assert!((across.force[1][c] - inside.force[1][c]).abs() < 1e-12);
        }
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
        let bx = SimBox::new(10.0, 10.0);
        // simple shear with the top plate moving +x compresses pairs along (1, -1)
        let along_compression = vec![[5.0, 5.0], [5.6, 4.4]];
        let s1 = eval(&along_compression, &[1.0, 1.0], &[Kind::Interior; 2], &bx).stress_xy(&bx);
        let along_extension = vec![[5.0, 5.0], [5.6, 5.6]];
        let s2 = eval(&along_extension, &[1.0, 1.0], &[Kind::Interior; 2], &bx).stress_xy(&bx);
        assert!(s1 > 0.0 && s2 < 0.0, "{s1} {s2}");
    }

    #[test]
    fn same_plate_energy_counts_only_pairs_on_one_plate() {
        let bx = SimBox::new(10.0, 10.0);
        // bottom pair across the x seam (distance 1.8: delta 0.2), a top bubble
        // overlapping the first of them, an interior bubble overlapping the second
        let pos = vec![[0.4, 1.0], [8.6, 1.0], [0.4, 2.5], [8.6, 2.0]];
        let radii = [1.0; 4];
        let kinds = [Kind::Bottom, Kind::Bottom, Kind::Top, Kind::Interior];
        let e = same_plate_energy(&pos, &radii, &kinds, &bx);
        assert!((e - 0.5 * 0.04 / 2.0).abs() < 1e-12, "{e}");
        // all on one plate: every pair counts, as in the full energy without walls
        let (pos, radii, bx) = random_foam(40, 3);
        let kinds = vec![Kind::Top; pos.len()];
        let all = eval(&pos, &radii, &kinds, &bx).energy;
        let e = same_plate_energy(&pos, &radii, &kinds, &bx);
        assert!(all > 0.0 && (e - all).abs() < 1e-9 * all, "{e} {all}");
    }

    #[test]
    fn drag_weights_ramp_linearly() {
        assert_eq!(drag_weight(0.5e-3, 1e-3), 0.5);
        assert_eq!(drag_weight(2e-3, 1e-3), 1.0);
        assert_eq!(drag_weight(1e-9, 0.0), 1.0);
    }

    #[test]
    fn the_drag_floor_lifts_shallow_contacts_to_one_full_contact() {
        assert_eq!(drag_floor(0.25), 0.75);
        assert_eq!(0.6 + drag_floor(0.6), 1.0);
        // nothing to lift: no contact, or one full contact or more
        for total in [0.0, 1.0, 2.5] {
            assert_eq!(drag_floor(total), 0.0);
        }
    }
}
