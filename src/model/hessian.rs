//! The Hessian of the potential `E + E_wall` (MODEL.md §3) in 2x2 blocks, for linearly implicit
//! integrators and the static shear modulus.
//!
//! For a pair in contact (`d < sigma = R_i + R_j`, `delta = sigma - d`, `n = r_ij / d`):
//! `d^2 E / dr_i dr_i = k n n^T - (k delta / d)(I - n n^T)`, and the block between i and j
//! is its negative. A wall adds `1/R_i` to the `yy` entry of an interior bubble it overlaps.
//! `H = -dF/dr`.

use super::contacts::NeighbourList;
use super::geometry::SimBox;
use super::Kind;

/// A symmetric 2x2 block `[[xx, xy], [xy, yy]]`.
pub type Block = [f64; 3];

/// The block `d^2 E / dr_i dr_i` of one pair at separation `(dx, dy)`, or `None` if the pair
/// does not overlap (or its centres coincide, where the direction is undefined).
#[inline]
pub fn pair_block(dx: f64, dy: f64, sum_r: f64, k: f64) -> Option<Block> {
    let d2 = dx * dx + dy * dy;
    if d2 >= sum_r * sum_r || d2 == 0.0 {
        return None;
    }
    let d = d2.sqrt();
    let (nx, ny) = (dx / d, dy / d);
    let tension = k * (sum_r - d) / d;
    let radial = k + tension;
    Some([
        radial * nx * nx - tension,
        radial * nx * ny,
        radial * ny * ny - tension,
    ])
}

/// The normal part `k n n^T` of [`pair_block`] (the stiffness along the line of centres,
/// without the tangential `-(k delta / d)(I - n n^T)`), or `None` if the pair does not
/// overlap: positive semidefinite whatever the configuration.
#[inline]
pub fn normal_block(dx: f64, dy: f64, sum_r: f64, k: f64) -> Option<Block> {
    let d2 = dx * dx + dy * dy;
    if d2 >= sum_r * sum_r || d2 == 0.0 {
        return None;
    }
    let inv = k / d2;
    Some([inv * dx * dx, inv * dx * dy, inv * dy * dy])
}

/// The wall's `d^2 E_wall / dy^2` for an interior bubble at height `y` of radius `r`.
#[inline]
pub fn wall_stiffness(y: f64, r: f64, ly: f64) -> f64 {
    if y < r || y > ly - r {
        1.0 / r
    } else {
        0.0
    }
}

/// The pair blocks of every overlapping candidate pair, `(p, block)` with `p` the pair's
/// index in `list`.
pub fn pair_blocks(
    pos: &[[f64; 2]],
    bx: &SimBox,
    list: &NeighbourList,
    out: &mut Vec<(u32, Block)>,
) {
    out.clear();
    for p in 0..list.len() {
        let (i, j) = list.pair(p);
        let d = bx.separation(pos[i as usize], pos[j as usize]);
        if let Some(b) = pair_block(d[0], d[1], list.sum_r()[p], list.stiffness()[p]) {
            out.push((p as u32, b));
        }
    }
}

/// The whole Hessian as a dense `2n x 2n` matrix (rows `2i`, `2i + 1` are bubble i's x, y),
/// for tests and small systems.
pub fn dense(
    pos: &[[f64; 2]],
    radii: &[f64],
    kinds: &[Kind],
    bx: &SimBox,
    list: &NeighbourList,
) -> Vec<Vec<f64>> {
    let n = pos.len();
    let mut h = vec![vec![0.0; 2 * n]; 2 * n];
    let mut blocks = Vec::new();
    pair_blocks(pos, bx, list, &mut blocks);
    for (p, b) in blocks {
        let (i, j) = list.pair(p as usize);
        let (i, j) = (i as usize, j as usize);
        let m = [[b[0], b[1]], [b[1], b[2]]];
        for a in 0..2 {
            for c in 0..2 {
                h[2 * i + a][2 * i + c] += m[a][c];
                h[2 * j + a][2 * j + c] += m[a][c];
                h[2 * i + a][2 * j + c] -= m[a][c];
                h[2 * j + a][2 * i + c] -= m[a][c];
            }
        }
    }
    for i in 0..n {
        if kinds[i] == Kind::Interior {
            h[2 * i + 1][2 * i + 1] += wall_stiffness(pos[i][1], radii[i], bx.ly);
        }
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::forces::{compute, tests::random_foam, Interactions, Want};

    fn forces(pos: &[[f64; 2]], radii: &[f64], kinds: &[Kind], bx: &SimBox) -> Vec<[f64; 2]> {
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(pos, radii, bx);
        let mut out = Interactions::default();
        compute(pos, radii, kinds, bx, &nl, 0.0, Want::default(), &mut out);
        out.force
    }

    #[test]
    fn the_hessian_is_minus_the_derivative_of_the_forces() {
        for seed in 0..3 {
            let (pos, radii, bx) = random_foam(40, seed);
            let kinds: Vec<Kind> = (0..pos.len())
                .map(|i| {
                    if i % 5 == 0 {
                        Kind::Bottom
                    } else {
                        Kind::Interior
                    }
                })
                .collect();
            let mut nl = NeighbourList::new(0.3, 1.0);
            nl.build(&pos, &radii, &bx);
            let h = dense(&pos, &radii, &kinds, &bx, &nl);
            let eps = 1e-7;
            let mut worst: f64 = 0.0;
            for j in 0..pos.len() {
                for c in 0..2 {
                    let mut p = pos.clone();
                    p[j][c] += eps;
                    let up = forces(&p, &radii, &kinds, &bx);
                    p[j][c] -= 2.0 * eps;
                    let down = forces(&p, &radii, &kinds, &bx);
                    for i in 0..pos.len() {
                        for a in 0..2 {
                            let fd = -(up[i][a] - down[i][a]) / (2.0 * eps);
                            worst = worst.max((fd - h[2 * i + a][2 * j + c]).abs());
                        }
                    }
                }
            }
            assert!(worst < 1e-5, "seed {seed}: |H + dF/dr| = {worst}");
            for (a, row) in h.iter().enumerate() {
                for (b, v) in row.iter().enumerate() {
                    assert!((v - h[b][a]).abs() < 1e-12, "not symmetric");
                }
            }
        }
    }
}
