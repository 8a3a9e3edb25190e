//! Candidate pairs: a Verlet list with skin, built with a cell list periodic in x (and
//! under Lees–Edwards in y, its rows of cells meeting across `y = L_y` with the images'
//! offset) in O(N), and the spatial order of bubbles that keeps neighbours close in memory.
//!
//! The list holds every pair with `d_ij < a (R_i + R_j) + skin` at build time (`a >= 1` the
//! reach), as rows: row `i` holds its partners `j > i` in increasing order, stored as
//! parallel arrays (structure of arrays) with the constants of each pair's interaction,
//! `R_i + R_j` and `k_ij = 1 / (R_i + R_j)`, so the force loop streams them and divides once.
//! It is rebuilt when some bubble has moved more than `skin / 2` since the last build, so no
//! pair closer than `a (R_i + R_j)` is ever missing. Because the order is canonical and
//! pairs not overlapping contribute exact zeros, every sum over the list is bit-identical
//! whenever the list happens to be rebuilt (runs are reproducible and resumable).

/// Bubbles per thread below which a pass (a list build, a force pass) runs on one thread
/// (the threads' start-up and synchronisation cost more than they save).
pub const PARALLEL_MIN: usize = 20_000;

/// The neighbour lists' skin by default (`integrator.skin`, units ⟨R⟩).
pub const DEFAULT_SKIN: f64 = 0.3;

use super::geometry::SimBox;
use super::Kind;
use std::ops::Range;

/// The Verlet list of candidate pairs (see the module documentation): every pair with
/// `d_ij < reach (R_i + R_j) + skin` at the last build, by rows, with each pair's `R_i + R_j`
/// and `k_ij`.
#[derive(Debug, Clone)]
pub struct NeighbourList {
    skin: f64,
    reach: f64,
    /// Row `i` is `row_start[i]..row_start[i + 1]`.
    row_start: Vec<u32>,
    /// First and second bubble of each pair, `i < j`.
    pi: Vec<u32>,
    pj: Vec<u32>,
    /// `R_i + R_j`.
    sum_r: Vec<f64>,
    /// `k_ij = F0 / (R_i + R_j)`.
    k: Vec<f64>,
    reference: Vec<[f64; 2]>,
    /// The box's Lees–Edwards offset at the last build (0 between plates): the strain since
    /// then is its change over `L_y`.
    reference_tilt: f64,
    /// Largest radius at the last build (bounds how far apart a listed pair can be).
    r_max: f64,
    builds: u64,
    /// Unique to each build of any list (caches of derived data key on it).
    build_id: u64,
    cells: CellGrid,
    scratch: Vec<u32>,
}

impl NeighbourList {
    /// A list complete for pairs closer than `reach (R_i + R_j)`, `reach >= 1`.
    pub fn new(skin: f64, reach: f64) -> Self {
        NeighbourList {
            skin,
            reach,
            row_start: Vec::new(),
            pi: Vec::new(),
            pj: Vec::new(),
            sum_r: Vec::new(),
            k: Vec::new(),
            reference: Vec::new(),
            reference_tilt: 0.0,
            r_max: 0.0,
            builds: 0,
            build_id: 0,
            cells: CellGrid::default(),
            scratch: Vec::new(),
        }
    }

    /// The skin beyond `reach (R_i + R_j)` that the list holds (units ⟨R⟩).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Number of candidate pairs.
    pub fn len(&self) -> usize {
        self.pi.len()
    }

    /// Whether the list holds no pair.
    pub fn is_empty(&self) -> bool {
        self.pi.is_empty()
    }

    /// The pairs of row `i` (all `j > i`), as indices into the pair arrays.
    #[inline(always)]
    pub fn row(&self, i: usize) -> Range<usize> {
        self.row_start[i] as usize..self.row_start[i + 1] as usize
    }

    /// Where each row starts in the pair arrays, and the end of the last (`rows() + 1`
    /// entries).
    pub fn row_starts(&self) -> &[u32] {
        &self.row_start
    }

    /// Number of rows (bubbles) of the last build.
    pub fn rows(&self) -> usize {
        self.row_start.len().saturating_sub(1)
    }

    /// Pair `p` as `(i, j)`, `i < j`.
    #[inline(always)]
    pub fn pair(&self, p: usize) -> (u32, u32) {
        (self.pi[p], self.pj[p])
    }

    /// The first bubble `i` of every pair, in list order.
    pub fn first(&self) -> &[u32] {
        &self.pi
    }

    /// The second bubble `j > i` of every pair, in list order.
    pub fn second(&self) -> &[u32] {
        &self.pj
    }

    /// `R_i + R_j` of every pair, in list order (units ⟨R⟩).
    pub fn sum_r(&self) -> &[f64] {
        &self.sum_r
    }

    /// The spring constant `k_ij = F0 / (R_i + R_j)` of every pair, in list order (units
    /// F0 / ⟨R⟩).
    pub fn stiffness(&self) -> &[f64] {
        &self.k
    }

    /// An identifier unique to the last build of this list among all builds of all lists
    /// in this process (0 before the first build).
    pub fn build_id(&self) -> u64 {
        self.build_id
    }

    /// Number of builds so far.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// The positions of the last build (the list is a function of them and of the box's
    /// offset then, [`NeighbourList::reference_tilt`]).
    pub fn reference(&self) -> &[[f64; 2]] {
        &self.reference
    }

    /// The box's Lees–Edwards offset at the last build.
    pub fn reference_tilt(&self) -> f64 {
        self.reference_tilt
    }

    /// Rebuilds the list a checkpoint saw: built from the same reference positions and
    /// images' offset (`bx` as it was then), with the build count carried over.
    pub fn restore(&mut self, reference: &[[f64; 2]], radii: &[f64], bx: &SimBox, builds: u64) {
        self.build(reference, radii, bx);
        self.builds = builds;
    }

    /// Rebuilds the list if a bubble moved more than `skin / 2` since the last build.
    /// Returns whether it rebuilt.
    pub fn update(&mut self, pos: &[[f64; 2]], radii: &[f64], bx: &SimBox) -> bool {
        self.update_sheared(pos, radii, bx, 0.0)
    }

    /// The square of the largest displacement `d_i` from the affinely sheared reference,
    /// `d_i = (x_i - x_i^ref - shift y_i^ref, y_i - y_i^ref)`, for which the list stays
    /// complete after a simple shear by `shift` since its build: a pair can then approach
    /// by at most `2 max|d_i| + |shift| (2 R_max reach + skin)` (its affine part is the shift
    /// times its height difference, below the candidate cutoff for a listed or a near pair),
    /// which must stay below the skin. Negative when no displacement is allowed.
    pub fn allowed_displacement2(&self, shift: f64) -> f64 {
        let slack = self.skin - shift.abs() * (2.0 * self.r_max * self.reach + self.skin);
        if slack > 0.0 {
            0.25 * slack * slack
        } else {
            -1.0
        }
    }

    /// [`NeighbourList::update`] in the frame that moves with a simple shear of strain
    /// `shift` (x += shift y) since the last build: a sheared foam whose bubbles follow
    /// the flow keeps its list until the shear itself uses up the skin.
    pub fn update_sheared(
        &mut self,
        pos: &[[f64; 2]],
        radii: &[f64],
        bx: &SimBox,
        shift: f64,
    ) -> bool {
        let half2 = self.allowed_displacement2(shift);
        // in runs of bubbles without an early exit, so that the test vectorises
        let stale = self.reference.len() != pos.len()
            || pos
                .chunks(256)
                .zip(self.reference.chunks(256))
                .any(|(ps, rs)| {
                    let mut far = false;
                    for (p, r) in ps.iter().zip(rs) {
                        let dx = p[0] - r[0] - shift * r[1];
                        let dy = p[1] - r[1];
                        far |= dx * dx + dy * dy > half2;
                    }
                    far
                });
        if stale {
            self.build(pos, radii, bx);
        }
        stale
    }

    /// Builds the list from scratch. Large foams are split into ranges of rows built on the
    /// threads of the current rayon pool; rows do not depend on each other, so the list is
    /// the same for any number of threads.
    pub fn build(&mut self, pos: &[[f64; 2]], radii: &[f64], bx: &SimBox) {
        use rayon::prelude::*;
        let n = pos.len();
        let r_max = radii.iter().cloned().fold(0.0, f64::max);
        self.r_max = r_max;
        let reach = 2.0 * r_max * self.reach + self.skin;
        self.cells.fill(pos, bx, reach);
        let rows = RowBuilder {
            g: &self.cells,
            pos,
            radii,
            bx,
            reach: self.reach,
            skin: self.skin,
        };
        let chunks = (n / PARALLEL_MIN).clamp(1, rayon::current_num_threads());
        if chunks == 1 {
            let mut all = Rows {
                pi: std::mem::take(&mut self.pi),
                pj: std::mem::take(&mut self.pj),
                sum_r: std::mem::take(&mut self.sum_r),
                k: std::mem::take(&mut self.k),
                ends: std::mem::take(&mut self.row_start),
                scratch: std::mem::take(&mut self.scratch),
            };
            all.clear();
            all.ends.push(0);
            rows.fill(0..n, &mut all);
            (self.pi, self.pj, self.sum_r, self.k) = (all.pi, all.pj, all.sum_r, all.k);
            (self.row_start, self.scratch) = (all.ends, all.scratch);
        } else {
            // allocated per build (builds are rare): a second copy of the list kept between
            // builds would double its memory
            let mut parts: Vec<Rows> = (0..chunks).map(|_| Rows::default()).collect();
            parts.par_iter_mut().enumerate().for_each(|(c, part)| {
                rows.fill(c * n / chunks..(c + 1) * n / chunks, part);
            });
            self.pi.clear();
            self.pj.clear();
            self.sum_r.clear();
            self.k.clear();
            self.row_start.clear();
            self.row_start.push(0);
            for part in &parts {
                let base = self.pi.len() as u32;
                self.row_start.extend(part.ends.iter().map(|e| base + e));
                self.pi.extend_from_slice(&part.pi);
                self.pj.extend_from_slice(&part.pj);
                self.sum_r.extend_from_slice(&part.sum_r);
                self.k.extend_from_slice(&part.k);
            }
        }
        self.reference.clear();
        self.reference.extend_from_slice(pos);
        self.reference_tilt = bx.tilt;
        self.builds += 1;
        static BUILDS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        self.build_id = BUILDS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Rows of a neighbour list under construction: the pairs of consecutive rows and where
/// each row ends (relative to the first pair of the range).
#[derive(Debug, Clone, Default)]
struct Rows {
    pi: Vec<u32>,
    pj: Vec<u32>,
    sum_r: Vec<f64>,
    k: Vec<f64>,
    ends: Vec<u32>,
    scratch: Vec<u32>,
}

impl Rows {
    fn clear(&mut self) {
        self.pi.clear();
        self.pj.clear();
        self.sum_r.clear();
        self.k.clear();
        self.ends.clear();
    }
}

/// What building a row needs: the cells and the cutoff `reach (R_i + R_j) + skin`.
struct RowBuilder<'a> {
    g: &'a CellGrid,
    pos: &'a [[f64; 2]],
    radii: &'a [f64],
    bx: &'a SimBox,
    reach: f64,
    skin: f64,
}

impl RowBuilder<'_> {
    /// Appends rows `range` to `out`: row `i` holds its partners `j > i` in increasing order.
    fn fill(&self, range: Range<usize>, out: &mut Rows) {
        let (g, pos, radii, bx) = (self.g, self.pos, self.radii, self.bx);
        let (ncx, ncy) = (g.ncx as isize, g.ncy as isize);
        let cw = bx.lx / g.ncx as f64;
        for i in range {
            let ci = g.cell_of[i] as usize;
            let (cxi, cyi) = ((ci % g.ncx) as isize, (ci / g.ncx) as isize);
            out.scratch.clear();
            for dy in -1isize..=1 {
                let mut cy = cyi + dy;
                // the column of i's neighbourhood in the row of cells: under Lees–Edwards a
                // row across y = L_y (or 0) holds images shifted by -tilt (or +tilt)
                let mut centre = cxi;
                if cy < 0 || cy >= ncy {
                    if !bx.periodic_y() {
                        continue;
                    }
                    let up = if cy >= ncy { 1.0 } else { -1.0 };
                    cy = cy.rem_euclid(ncy);
                    let x = bx.wrap(pos[i])[0] - up * bx.tilt;
                    centre = ((bx.wrap_x(x) / cw) as isize).min(ncx - 1);
                }
                // distinct neighbouring columns (fewer than three when the box is narrow)
                let cols: [isize; 3] = [-1, 0, 1].map(|d| (centre + d).rem_euclid(ncx));
                let cols = &cols[..g.ncx.min(3)];
                for &cx in cols {
                    for &j in g.members(cy as usize * g.ncx + cx as usize) {
                        if (j as usize) <= i {
                            continue;
                        }
                        let d = self.bx.separation(pos[i], pos[j as usize]);
                        let cut = self.reach * (radii[i] + radii[j as usize]) + self.skin;
                        if d[0] * d[0] + d[1] * d[1] < cut * cut {
                            out.scratch.push(j);
                        }
                    }
                }
            }
            out.scratch.sort_unstable();
            // a low Lees–Edwards box reaches a row of cells both ways round
            out.scratch.dedup();
            for &j in &out.scratch {
                let s = radii[i] + radii[j as usize];
                out.pi.push(i as u32);
                out.pj.push(j);
                out.sum_r.push(s);
                out.k.push(1.0 / s);
            }
            out.ends.push(out.pi.len() as u32);
        }
    }
}

/// Bubbles sorted into square-ish cells of at least `reach`, row-major.
#[derive(Debug, Clone, Default)]
struct CellGrid {
    ncx: usize,
    ncy: usize,
    cell_of: Vec<u32>,
    start: Vec<u32>,
    members: Vec<u32>,
}

impl CellGrid {
    fn fill(&mut self, pos: &[[f64; 2]], bx: &SimBox, reach: f64) {
        let n = pos.len();
        let (ncx, ncy) = cell_grid(bx, reach, n);
        let cw = bx.lx / ncx as f64;
        let ch = bx.ly / ncy as f64;
        self.ncx = ncx;
        self.ncy = ncy;
        self.cell_of.clear();
        self.cell_of.extend(pos.iter().map(|&p| {
            let p = bx.wrap(p);
            let cx = ((p[0] / cw) as usize).min(ncx - 1);
            // y may leave [0, L_y] slightly (wall overlap): the end rows absorb it
            let cy = ((p[1] / ch).max(0.0) as usize).min(ncy - 1);
            (cy * ncx + cx) as u32
        }));
        // counting sort of bubbles by cell
        let ncell = ncx * ncy;
        self.start.clear();
        self.start.resize(ncell + 1, 0);
        for &c in &self.cell_of {
            self.start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.start[c + 1] += self.start[c];
        }
        self.members.clear();
        self.members.resize(n, 0);
        let mut fill = self.start.clone();
        for (i, &c) in self.cell_of.iter().enumerate() {
            self.members[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
    }

    fn members(&self, c: usize) -> &[u32] {
        &self.members[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

/// Cells per row and column: at least `reach` wide, and no more of them than a few per
/// bubble, so that a sparse foam in a huge box needs no memory for empty cells.
fn cell_grid(bx: &SimBox, reach: f64, n: usize) -> (usize, usize) {
    let fit = |l: f64| (l / reach).floor().clamp(1.0, 1e9);
    let (mut cx, mut cy) = (fit(bx.lx), fit(bx.ly));
    let max_cells = (4 * n + 64) as f64;
    if cx * cy > max_cells {
        let f = (cx * cy / max_cells).sqrt();
        cx = (cx / f).floor().max(1.0);
        cy = (cy / f).floor().max(1.0);
    }
    (cx as usize, cy as usize)
}

/// A spatial order of the bubbles: sorted along a Morton (Z-order) curve through cells of
/// about `cell` (units `<R>`), so that bubbles near in space are near in memory, and a
/// contiguous range of indices is a compact patch (good for caches and for splitting work
/// between threads). Returns `order` with `order[new] = old`. Deterministic: ties keep the
/// old order.
pub fn spatial_order(pos: &[[f64; 2]], bx: &SimBox, cell: f64) -> Vec<u32> {
    let nx = ((bx.lx / cell).floor() as u64).clamp(1, 1 << 20);
    let ny = ((bx.ly / cell).floor() as u64).clamp(1, 1 << 20);
    let key = |&p: &[f64; 2]| {
        let p = bx.wrap(p);
        let cx = ((p[0] / bx.lx * nx as f64) as u64).min(nx - 1);
        let cy = ((p[1] / bx.ly * ny as f64).max(0.0) as u64).min(ny - 1);
        spread_bits(cx) | (spread_bits(cy) << 1)
    };
    let mut order: Vec<u32> = (0..pos.len() as u32).collect();
    order.sort_by_key(|&i| key(&pos[i as usize]));
    order
}

/// The bits of `v` (below 2^32) moved to the even positions of a u64.
fn spread_bits(v: u64) -> u64 {
    let mut x = v & 0xffff_ffff;
    x = (x | (x << 16)) & 0x0000_ffff_0000_ffff;
    x = (x | (x << 8)) & 0x00ff_00ff_00ff_00ff;
    x = (x | (x << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
    x = (x | (x << 2)) & 0x3333_3333_3333_3333;
    (x | (x << 1)) & 0x5555_5555_5555_5555
}

/// Pairs `i < j` with `d_ij < a (R_i + R_j)` among the candidates, sorted like them.
pub fn pairs_within(
    pos: &[[f64; 2]],
    bx: &SimBox,
    list: &NeighbourList,
    a: f64,
    out: &mut Vec<(u32, u32)>,
) {
    out.clear();
    for p in 0..list.len() {
        let (i, j) = list.pair(p);
        let d = bx.separation(pos[i as usize], pos[j as usize]);
        let cut = a * list.sum_r[p];
        if d[0] * d[0] + d[1] * d[1] < cut * cut {
            out.push((i, j));
        }
    }
}

/// The contact number of the rigid part of a packing: interior bubbles with fewer than
/// `d + 1 = 3` contacts are rattlers and removed, repeatedly (a removal can make others
/// rattlers); returns `(Z, rattlers)` with `Z` the mean number of contacts of the
/// remaining interior bubbles with the remaining bubbles (plate bubbles never rattle).
/// `Z -> 4 = 2d` at the jamming point of frictionless disks (isostaticity); `Z = 0` when
/// every interior bubble rattles.
pub fn rigid_coordination(kinds: &[Kind], overlaps: &[(u32, u32)]) -> (f64, usize) {
    let n = kinds.len();
    let mut count = vec![0u32; n];
    for &(i, j) in overlaps {
        count[i as usize] += 1;
        count[j as usize] += 1;
    }
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &(i, j) in overlaps {
        neighbours[i as usize].push(j);
        neighbours[j as usize].push(i);
    }
    let mut gone = vec![false; n];
    let mut queue: Vec<usize> = (0..n)
        .filter(|&i| kinds[i] == Kind::Interior && count[i] < 3)
        .collect();
    while let Some(i) = queue.pop() {
        if gone[i] {
            continue;
        }
        gone[i] = true;
        for &j in &neighbours[i] {
            let j = j as usize;
            count[j] -= 1;
            if !gone[j] && kinds[j] == Kind::Interior && count[j] < 3 {
                queue.push(j);
            }
        }
    }
    let rigid: Vec<usize> = (0..n)
        .filter(|&i| kinds[i] == Kind::Interior && !gone[i])
        .collect();
    let rattlers = (0..n).filter(|&i| gone[i]).count();
    if rigid.is_empty() {
        return (0.0, rattlers);
    }
    let z = rigid.iter().map(|&i| count[i] as f64).sum::<f64>() / rigid.len() as f64;
    (z, rattlers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rattlers_are_removed_until_none_is_left() {
        use Kind::{Bottom as B, Interior as I};
        // bubbles 0-3 each touch the other three (a rigid 4-clique, Z = 3); 4 touches 0
        // and 5; 5 touches 4 only: 5 rattles, then 4
        let kinds = [I, I, I, I, I, I];
        let mut pairs = vec![
            (0, 1),
            (0, 2),
            (0, 3),
            (1, 2),
            (1, 3),
            (2, 3),
            (0, 4),
            (4, 5),
        ];
        assert_eq!(rigid_coordination(&kinds, &pairs), (3.0, 2));
        // a plate bubble never rattles, but its contacts count for its neighbours
        let kinds = [I, I, I, I, B, I];
        pairs.push((4, 1));
        pairs.push((4, 2));
        let (z, rattlers) = rigid_coordination(&kinds, &pairs);
        assert_eq!(rattlers, 1);
        assert!((z - 15.0 / 4.0).abs() < 1e-12, "{z}");
        assert_eq!(rigid_coordination(&[I, I], &[(0, 1)]), (0.0, 2));
    }
    use crate::model::geometry::Boundary;
    use rand::{Rng, SeedableRng};

    fn brute_force(
        pos: &[[f64; 2]],
        radii: &[f64],
        bx: &SimBox,
        cut_extra: f64,
    ) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let d = bx.separation(pos[i], pos[j]);
                let c = radii[i] + radii[j] + cut_extra;
                if d[0] * d[0] + d[1] * d[1] < c * c {
                    v.push((i as u32, j as u32));
                }
            }
        }
        v
    }

    fn all_pairs(nl: &NeighbourList) -> Vec<(u32, u32)> {
        (0..nl.len()).map(|p| nl.pair(p)).collect()
    }

    #[test]
    fn a_list_built_on_threads_is_the_list_built_on_one() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let n = 2 * PARALLEL_MIN + 123;
        let bx = SimBox::from_phi(&vec![1.0; n], 0.9, 1.0);
        let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2..1.8)).collect();
        let pos: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.gen_range(0.0..bx.lx), rng.gen_range(0.0..bx.ly)])
            .collect();
        let build = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let mut nl = NeighbourList::new(0.3, 1.0);
            pool.install(|| nl.build(&pos, &radii, &bx));
            nl
        };
        let one = build(1);
        assert!(one.len() > n, "{} pairs", one.len());
        for threads in [2, 3, 4] {
            let many = build(threads);
            assert_eq!(many.row_starts(), one.row_starts(), "{threads} threads");
            assert_eq!(all_pairs(&many), all_pairs(&one), "{threads} threads");
            assert_eq!(many.sum_r(), one.sum_r());
            assert_eq!(many.stiffness(), one.stiffness());
        }
    }

    #[test]
    fn cell_list_matches_brute_force_including_narrow_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let plates = [(300, 40.0, 30.0), (30, 8.0, 40.0), (50, 15.0, 15.0)]
            .map(|(n, lx, ly)| (n, SimBox::new(lx, ly)));
        // Lees–Edwards at several offsets, low boxes (two or one rows of cells) included
        let sheared = [
            (300, 40.0, 30.0, 3.7),
            (60, 15.0, 8.0, -12.3),
            (80, 40.0, 8.0, 1e3 + 0.5),
        ]
        .map(|(n, lx, ly, tilt)| {
            let mut bx = SimBox::new(lx, ly).with_boundary(Boundary::LeesEdwards);
            bx.tilt = tilt;
            (n, bx)
        });
        for (n, bx) in plates.into_iter().chain(sheared) {
            let (lx, ly) = (bx.lx, bx.ly);
            let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2..1.8)).collect();
            // unwrapped x far outside the box; y slightly outside the plates, or under
            // Lees–Edwards several periods away
            let y_out = if bx.periodic_y() { 2.0 * ly } else { 0.5 };
            let pos: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    [
                        rng.gen_range(-3.0 * lx..3.0 * lx),
                        rng.gen_range(-y_out..ly + y_out),
                    ]
                })
                .collect();
            let mut nl = NeighbourList::new(0.3, 1.0);
            nl.build(&pos, &radii, &bx);
            assert_eq!(all_pairs(&nl), brute_force(&pos, &radii, &bx, 0.3));
            for i in 0..n {
                assert!(nl.row(i).all(|p| nl.pair(p).0 == i as u32));
            }
            let mut within = Vec::new();
            pairs_within(&pos, &bx, &nl, 1.0, &mut within);
            assert_eq!(within, brute_force(&pos, &radii, &bx, 0.0));
            let mut wide = NeighbourList::new(0.3, 1.2);
            wide.build(&pos, &radii, &bx);
            pairs_within(&pos, &bx, &wide, 1.2, &mut within);
            let expect: Vec<(u32, u32)> = brute_force(&pos, &radii, &bx, 2.0)
                .into_iter()
                .filter(|&(i, j)| {
                    let d = bx.separation(pos[i as usize], pos[j as usize]);
                    let c = 1.2 * (radii[i as usize] + radii[j as usize]);
                    d[0] * d[0] + d[1] * d[1] < c * c
                })
                .collect();
            assert_eq!(within, expect);
        }
    }

    /// The co-moving staleness test: a list stays complete while a foam is sheared
    /// affinely plus a small non-affine jiggle, until the shear uses up the skin; the
    /// lab-frame test rebuilds at once.
    #[test]
    fn a_sheared_list_stays_complete_in_the_co_moving_frame() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let bx = SimBox::new(30.0, 30.0);
        let n = 300;
        let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2..1.8)).collect();
        let pos: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.gen_range(0.0..30.0), rng.gen_range(0.0..30.0)])
            .collect();
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(&pos, &radii, &bx);
        let cut_max = 2.0 * 1.8 + 0.3;
        for &(gamma, jiggle) in &[
            (0.01, 0.05),
            (0.03, 0.05),
            (-0.02, 0.08),
            (0.05, 0.04),
            (0.08, 0.0),
        ] {
            let moved: Vec<[f64; 2]> = pos
                .iter()
                .map(|p| {
                    let (a, b): (f64, f64) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                    [
                        p[0] + gamma * p[1] + jiggle * a / 2f64.sqrt(),
                        p[1] + jiggle * b / 2f64.sqrt(),
                    ]
                })
                .collect();
            // 2 |d| + |gamma| cut_max < skin: still complete, no rebuild
            let valid = 2.0 * jiggle + gamma.abs() * cut_max < 0.3;
            let mut copy = nl.clone();
            assert_eq!(
                copy.update_sheared(&moved, &radii, &bx, gamma),
                !valid,
                "{gamma}"
            );
            if valid {
                let listed = all_pairs(&nl);
                for pair in brute_force(&moved, &radii, &bx, 0.0) {
                    assert!(
                        listed.binary_search(&pair).is_ok(),
                        "{pair:?} missing at {gamma}"
                    );
                }
            }
            // in the lab frame the affine motion (up to gamma L_y) makes it stale
            let mut lab = nl.clone();
            assert!(lab.update(&moved, &radii, &bx));
        }
    }

    #[test]
    fn a_huge_sparse_box_needs_few_cells() {
        let bx = SimBox::new(1e9, 1e9);
        let (cx, cy) = cell_grid(&bx, 2.3, 2);
        assert!(cx * cy <= 72, "{cx} x {cy}");
        let pos = vec![[1.0, 1.0], [2.0, 1.0], [5e8, 5e8]];
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(&pos, &[1.0; 3], &bx);
        assert_eq!(nl.len(), 1);
        // an ordinary foam keeps cells of about the reach
        let bx = SimBox::new(40.0, 40.0);
        assert_eq!(cell_grid(&bx, 4.0, 144), (10, 10));
    }

    #[test]
    fn rebuilds_only_after_half_skin_displacement() {
        let bx = SimBox::new(20.0, 20.0);
        let radii = vec![1.0; 2];
        let mut pos = vec![[5.0, 5.0], [8.0, 5.0]];
        let mut nl = NeighbourList::new(0.4, 1.0);
        assert!(nl.update(&pos, &radii, &bx));
        pos[0][0] += 0.19;
        assert!(!nl.update(&pos, &radii, &bx));
        pos[0][0] += 0.02;
        assert!(nl.update(&pos, &radii, &bx));
        assert_eq!(nl.builds(), 2);
    }

    #[test]
    fn spatial_order_is_a_permutation_that_keeps_neighbours_close() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let bx = SimBox::new(100.0, 100.0);
        let pos: Vec<[f64; 2]> = (0..5000)
            .map(|_| [rng.gen_range(0.0..100.0), rng.gen_range(0.0..100.0)])
            .collect();
        let order = spatial_order(&pos, &bx, 2.0);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..5000).collect::<Vec<u32>>());
        // consecutive bubbles of the new order are close in space, unlike the old order
        let mean_gap = |ix: &[u32]| {
            ix.windows(2)
                .map(|w| {
                    let d = bx.separation(pos[w[0] as usize], pos[w[1] as usize]);
                    (d[0] * d[0] + d[1] * d[1]).sqrt()
                })
                .sum::<f64>()
                / (ix.len() - 1) as f64
        };
        let old: Vec<u32> = (0..5000).collect();
        assert!(
            mean_gap(&order) < 0.1 * mean_gap(&old),
            "{} vs {}",
            mean_gap(&order),
            mean_gap(&old)
        );
        assert_eq!(spread_bits(0b1011), 0b1000101);
    }
}
