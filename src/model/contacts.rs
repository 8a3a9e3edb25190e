//! Candidate pairs: a Verlet list with skin, built with a cell list periodic in x (O(N)).
//!
//! The list holds every pair with `d_ij < a (R_i + R_j) + skin` at build time (`a >= 1` the
//! reach, the T1 proximity coefficient of SPEC 7), as `(i, j)` with `i < j` in lexicographic
//! order. It is rebuilt when some bubble has moved more than `skin / 2` since the last
//! build, so no pair closer than `a (R_i + R_j)` is ever missing. Because the order
//! is canonical and non-overlapping pairs contribute exact zeros, every sum over the list is
//! bit-identical whenever the list happens to be rebuilt (runs are reproducible and resumable).

use super::geometry::SimBox;

/// A candidate pair with the constants of its interaction, so the force loop loads one
/// stream and divides once: `sum_r = R_i + R_j`, `k = F0 / (R_i + R_j)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub i: u32,
    pub j: u32,
    pub sum_r: f64,
    pub k: f64,
}

#[derive(Debug, Clone)]
pub struct NeighbourList {
    skin: f64,
    reach: f64,
    pairs: Vec<Candidate>,
    reference: Vec<[f64; 2]>,
    builds: u64,
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    cell_members: Vec<u32>,
    scratch: Vec<u32>,
}

impl NeighbourList {
    /// A list complete for pairs closer than `reach (R_i + R_j)`, `reach >= 1`.
    pub fn new(skin: f64, reach: f64) -> Self {
        NeighbourList {
            skin,
            reach,
            pairs: Vec::new(),
            reference: Vec::new(),
            builds: 0,
            cell_of: Vec::new(),
            cell_start: Vec::new(),
            cell_members: Vec::new(),
            scratch: Vec::new(),
        }
    }

    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// The candidate pairs of the last build.
    pub fn pairs(&self) -> &[Candidate] {
        &self.pairs
    }

    /// Number of builds so far.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// The positions of the last build (the list is a function of them).
    pub fn reference(&self) -> &[[f64; 2]] {
        &self.reference
    }

    /// Rebuilds the list a checkpoint saw: built from the same reference positions, with
    /// the build count carried over.
    pub fn restore(&mut self, reference: &[[f64; 2]], radii: &[f64], bx: &SimBox, builds: u64) {
        self.build(reference, radii, bx);
        self.builds = builds;
    }

    /// Rebuilds the list if a bubble moved more than `skin / 2` since the last build.
    /// Returns whether it rebuilt.
    pub fn update(&mut self, pos: &[[f64; 2]], radii: &[f64], bx: &SimBox) -> bool {
        let half = 0.5 * self.skin;
        let stale = self.reference.len() != pos.len()
            || pos.iter().zip(&self.reference).any(|(p, r)| {
                let dx = p[0] - r[0];
                let dy = p[1] - r[1];
                dx * dx + dy * dy > half * half
            });
        if stale {
            self.build(pos, radii, bx);
        }
        stale
    }

    /// Builds the list from scratch.
    pub fn build(&mut self, pos: &[[f64; 2]], radii: &[f64], bx: &SimBox) {
        let n = pos.len();
        let r_max = radii.iter().cloned().fold(0.0, f64::max);
        let reach = 2.0 * r_max * self.reach + self.skin;
        let (ncx, ncy) = cell_grid(bx, reach, n);
        let cw = bx.lx / ncx as f64;
        let ch = bx.ly / ncy as f64;
        self.cell_of.clear();
        self.cell_of.extend(pos.iter().map(|p| {
            let cx = ((bx.wrap_x(p[0]) / cw) as usize).min(ncx - 1);
            let cy = ((p[1] / ch).max(0.0) as usize).min(ncy - 1);
            (cy * ncx + cx) as u32
        }));
        // counting sort of bubbles by cell
        let ncell = ncx * ncy;
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        for &c in &self.cell_of {
            self.cell_start[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.cell_members.clear();
        self.cell_members.resize(n, 0);
        let mut fill = self.cell_start.clone();
        for (i, &c) in self.cell_of.iter().enumerate() {
            self.cell_members[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        // distinct neighbouring columns (fewer than three when the box is narrow)
        let mut cols: Vec<isize> = vec![-1, 0, 1];
        if ncx < 3 {
            cols = (0..ncx as isize).collect();
        }
        self.pairs.clear();
        for i in 0..n {
            let ci = self.cell_of[i] as usize;
            let (cxi, cyi) = ((ci % ncx) as isize, (ci / ncx) as isize);
            self.scratch.clear();
            for dy in -1isize..=1 {
                let cy = cyi + dy;
                if cy < 0 || cy >= ncy as isize {
                    continue;
                }
                for &dc in &cols {
                    let cx = if ncx < 3 {
                        dc
                    } else {
                        (cxi + dc).rem_euclid(ncx as isize)
                    };
                    let c = cy as usize * ncx + cx as usize;
                    for &j in &self.cell_members
                        [self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
                    {
                        if (j as usize) <= i {
                            continue;
                        }
                        let d = bx.separation(pos[i], pos[j as usize]);
                        let cut = self.reach * (radii[i] + radii[j as usize]) + self.skin;
                        if d[0] * d[0] + d[1] * d[1] < cut * cut {
                            self.scratch.push(j);
                        }
                    }
                }
            }
            self.scratch.sort_unstable();
            self.pairs.extend(self.scratch.iter().map(|&j| {
                let sum_r = radii[i] + radii[j as usize];
                Candidate {
                    i: i as u32,
                    j,
                    sum_r,
                    k: 1.0 / sum_r,
                }
            }));
        }
        self.reference.clear();
        self.reference.extend_from_slice(pos);
        self.builds += 1;
    }
}

/// Cells per row and column: at least `reach` wide, and no more of them than a few per
/// bubble, so that a sparse foam in a huge box needs no memory for empty cells.
/// y may leave `[0, L_y]` slightly (wall overlap): the end rows absorb it.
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

/// Pairs `i < j` with `d_ij < a (R_i + R_j)` among `candidates`, sorted like them.
pub fn pairs_within(
    pos: &[[f64; 2]],
    bx: &SimBox,
    candidates: &[Candidate],
    a: f64,
    out: &mut Vec<(u32, u32)>,
) {
    out.clear();
    out.extend(candidates.iter().filter_map(|c| {
        let d = bx.separation(pos[c.i as usize], pos[c.j as usize]);
        let cut = a * c.sum_r;
        (d[0] * d[0] + d[1] * d[1] < cut * cut).then_some((c.i, c.j))
    }));
}

#[cfg(test)]
mod tests {
    use super::*;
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

    #[test]
    fn cell_list_matches_brute_force_including_narrow_boxes() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for &(n, lx, ly) in &[(300, 40.0, 30.0), (30, 8.0, 40.0), (50, 15.0, 15.0)] {
            let bx = SimBox { lx, ly };
            let radii: Vec<f64> = (0..n).map(|_| rng.gen_range(0.2..1.8)).collect();
            // unwrapped x far outside the box and y slightly outside the plates
            let pos: Vec<[f64; 2]> = (0..n)
                .map(|_| {
                    [
                        rng.gen_range(-3.0 * lx..3.0 * lx),
                        rng.gen_range(-0.5..ly + 0.5),
                    ]
                })
                .collect();
            let mut nl = NeighbourList::new(0.3, 1.0);
            nl.build(&pos, &radii, &bx);
            let ij: Vec<(u32, u32)> = nl.pairs().iter().map(|c| (c.i, c.j)).collect();
            assert_eq!(ij, brute_force(&pos, &radii, &bx, 0.3));
            let mut within = Vec::new();
            pairs_within(&pos, &bx, nl.pairs(), 1.0, &mut within);
            assert_eq!(within, brute_force(&pos, &radii, &bx, 0.0));
            let mut wide = NeighbourList::new(0.3, 1.2);
            wide.build(&pos, &radii, &bx);
            pairs_within(&pos, &bx, wide.pairs(), 1.2, &mut within);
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

    #[test]
    fn a_huge_sparse_box_needs_few_cells() {
        let bx = SimBox { lx: 1e9, ly: 1e9 };
        let (cx, cy) = cell_grid(&bx, 2.3, 2);
        assert!(cx * cy <= 72, "{cx} x {cy}");
        let pos = vec![[1.0, 1.0], [2.0, 1.0], [5e8, 5e8]];
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(&pos, &[1.0; 3], &bx);
        assert_eq!(nl.pairs().len(), 1);
        // an ordinary foam keeps cells of about the reach
        let bx = SimBox { lx: 40.0, ly: 40.0 };
        assert_eq!(cell_grid(&bx, 4.0, 144), (10, 10));
    }

    #[test]
    fn rebuilds_only_after_half_skin_displacement() {
        let bx = SimBox { lx: 20.0, ly: 20.0 };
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
}
