//! Local dissipation (paper eqs. 3, 5; SPEC 4): for every interior bubble i,
//! `b sum_j w_ij (v_i - v_j) + b sum_plates w_p (v_i - V_p) = F_i`.
//!
//! With boundary velocities known this is `A v_I = F_I / b + L_IB v_B + W_p V_p`, `A` the
//! interior block of the weighted overlap-network Laplacian plus the plate weights on its
//! diagonal, solved for x and y at once by Jacobi-preconditioned conjugate gradients, warm
//! started from the previous solution. Components of interior bubbles with no path to a
//! boundary bubble or a plate ("floating", isolated bubbles included) make `A` singular;
//! their forces sum to zero, so the equations are consistent and we take the limit of a
//! vanishing background drag: the component's mean velocity is the mean affine velocity of
//! its members, the rest solved exactly.

use crate::dynamics::{Dissipation, DynamicsError, Shear};
use crate::forces::Interactions;
use crate::geometry::Kind;

/// The local drag with its scratch space (sized on first use, reused after).
#[derive(Debug, Clone, Default)]
pub struct LocalDrag {
    /// Relative residual `|b - A v| / |b|` at which the solve stops, per coordinate.
    pub tol: f64,
    /// Iterations of the last solve.
    pub last_iterations: usize,
    diag: Vec<f64>,
    rhs: Vec<[f64; 2]>,
    x: Vec<[f64; 2]>,
    r: Vec<[f64; 2]>,
    z: Vec<[f64; 2]>,
    p: Vec<[f64; 2]>,
    ap: Vec<[f64; 2]>,
    /// Interior-interior edges `(i, j, w)`.
    edges: Vec<(u32, u32, f64)>,
    parent: Vec<u32>,
    anchored: Vec<bool>,
    comp_sum: Vec<[f64; 3]>,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[parent[i as usize] as usize];
        parent[i as usize] = p;
        i = p;
    }
    i
}

impl LocalDrag {
    pub fn new(tol: f64) -> LocalDrag {
        LocalDrag {
            tol,
            ..LocalDrag::default()
        }
    }

    /// `out = A x` over interior bubbles (zero elsewhere).
    fn apply(&self, kinds: &[Kind], x: &[[f64; 2]], out: &mut [[f64; 2]]) {
        for i in 0..x.len() {
            out[i] = if kinds[i] == Kind::Interior {
                [self.diag[i] * x[i][0], self.diag[i] * x[i][1]]
            } else {
                [0.0; 2]
            };
        }
        for &(i, j, w) in &self.edges {
            let (i, j) = (i as usize, j as usize);
            out[i][0] -= w * x[j][0];
            out[i][1] -= w * x[j][1];
            out[j][0] -= w * x[i][0];
            out[j][1] -= w * x[i][1];
        }
    }
}

fn dot(a: &[[f64; 2]], b: &[[f64; 2]]) -> [f64; 2] {
    a.iter()
        .zip(b)
        .fold([0.0; 2], |s, (x, y)| [s[0] + x[0] * y[0], s[1] + x[1] * y[1]])
}

impl Dissipation for LocalDrag {
    fn velocities(
        &mut self,
        pos: &[[f64; 2]],
        kinds: &[Kind],
        inter: &Interactions,
        shear: Shear,
        vel: &mut [[f64; 2]],
    ) -> Result<(), DynamicsError> {
        let n = pos.len();
        self.diag.clear();
        self.diag.extend_from_slice(&inter.drag);
        self.rhs.clear();
        self.rhs.extend(
            inter
                .force
                .iter()
                .zip(kinds)
                .map(|(f, k)| if *k == Kind::Interior { *f } else { [0.0; 2] }),
        );
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.anchored.clear();
        self.anchored.resize(n, false);
        self.edges.clear();
        for (&(i, j), &w) in inter.overlaps.iter().zip(&inter.weights) {
            let (iu, ju) = (i as usize, j as usize);
            match (kinds[iu] == Kind::Interior, kinds[ju] == Kind::Interior) {
                (true, true) => {
                    self.edges.push((i, j, w));
                    let (a, b) = (find(&mut self.parent, i), find(&mut self.parent, j));
                    if a != b {
                        self.parent[a.max(b) as usize] = a.min(b);
                    }
                }
                (true, false) => {
                    self.rhs[iu][0] += w * vel[ju][0];
                    self.rhs[iu][1] += w * vel[ju][1];
                    self.anchored[iu] = true;
                }
                (false, true) => {
                    self.rhs[ju][0] += w * vel[iu][0];
                    self.rhs[ju][1] += w * vel[iu][1];
                    self.anchored[ju] = true;
                }
                (false, false) => {}
            }
        }
        for wc in &inter.walls {
            let i = wc.i as usize;
            self.rhs[i][0] += wc.weight * shear.plate_velocity(wc.top);
            self.anchored[i] = true;
        }
        // per component root: anchored?, and sums for the floating ones
        for i in 0..n {
            let root = find(&mut self.parent, i as u32) as usize;
            if self.anchored[i] {
                self.anchored[root] = true;
            }
        }
        self.comp_sum.clear();
        self.comp_sum.resize(n, [0.0; 3]);
        let floating = |s: &mut Self, i: usize| -> Option<usize> {
            if kinds[i] != Kind::Interior {
                return None;
            }
            let root = find(&mut s.parent, i as u32) as usize;
            (!s.anchored[root]).then_some(root)
        };
        for i in 0..n {
            if let Some(root) = floating(self, i) {
                let c = &mut self.comp_sum[root];
                c[0] += self.rhs[i][0];
                c[1] += self.rhs[i][1];
                c[2] += 1.0;
            }
        }
        // remove the round-off of sum F = 0 on floating components so the system is consistent
        for i in 0..n {
            if let Some(root) = floating(self, i) {
                let c = self.comp_sum[root];
                self.rhs[i][0] -= c[0] / c[2];
                self.rhs[i][1] -= c[1] / c[2];
            }
        }
        self.solve(kinds)?;
        // floating components: mean velocity = mean affine velocity of the members
        self.comp_sum.iter_mut().for_each(|c| *c = [0.0; 3]);
        for i in 0..n {
            if let Some(root) = floating(self, i) {
                let c = &mut self.comp_sum[root];
                c[0] += self.x[i][0] - shear.affine(pos[i][1]);
                c[1] += self.x[i][1];
                c[2] += 1.0;
            }
        }
        for i in 0..n {
            if kinds[i] != Kind::Interior {
                continue;
            }
            vel[i] = self.x[i];
            if let Some(root) = floating(self, i) {
                let c = self.comp_sum[root];
                vel[i][0] -= c[0] / c[2];
                vel[i][1] -= c[1] / c[2];
            }
        }
        Ok(())
    }
}

impl LocalDrag {
    /// Jacobi-preconditioned CG on `A x = rhs` for both coordinates, from the previous `x`.
    fn solve(&mut self, kinds: &[Kind]) -> Result<(), DynamicsError> {
        let n = kinds.len();
        if self.x.len() != n {
            self.x = vec![[0.0; 2]; n];
        }
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.ap] {
            v.resize(n, [0.0; 2]);
        }
        // bubbles without any drag (isolated): A's row is empty; their x is set by the shift
        let inv_diag = |d: f64| if d > 0.0 { 1.0 / d } else { 0.0 };
        for i in 0..n {
            if kinds[i] != Kind::Interior || self.diag[i] == 0.0 {
                self.x[i] = [0.0; 2];
            }
        }
        let mut ax = std::mem::take(&mut self.ap);
        self.apply(kinds, &self.x, &mut ax);
        self.ap = ax;
        for i in 0..n {
            for c in 0..2 {
                self.r[i][c] = self.rhs[i][c] - self.ap[i][c];
                self.z[i][c] = self.r[i][c] * inv_diag(self.diag[i]);
            }
        }
        self.p.copy_from_slice(&self.z);
        let bnorm = dot(&self.rhs, &self.rhs);
        let target = [
            self.tol * self.tol * bnorm[0],
            self.tol * self.tol * bnorm[1],
        ];
        let mut rz = dot(&self.r, &self.z);
        let max_iter = 10 * n + 100;
        for it in 0..=max_iter {
            let rr = dot(&self.r, &self.r);
            if rr[0] <= target[0] && rr[1] <= target[1] {
                self.last_iterations = it;
                return Ok(());
            }
            if it == max_iter {
                break;
            }
            let mut ap = std::mem::take(&mut self.ap);
            self.apply(kinds, &self.p, &mut ap);
            self.ap = ap;
            let pap = dot(&self.p, &self.ap);
            let alpha = [0, 1].map(|c| if pap[c] > 0.0 { rz[c] / pap[c] } else { 0.0 });
            for i in 0..n {
                for c in 0..2 {
                    self.x[i][c] += alpha[c] * self.p[i][c];
                    self.r[i][c] -= alpha[c] * self.ap[i][c];
                    self.z[i][c] = self.r[i][c] * inv_diag(self.diag[i]);
                }
            }
            let rz_new = dot(&self.r, &self.z);
            let beta = [0, 1].map(|c| if rz[c] > 0.0 { rz_new[c] / rz[c] } else { 0.0 });
            rz = rz_new;
            for i in 0..n {
                for c in 0..2 {
                    self.p[i][c] = self.z[i][c] + beta[c] * self.p[i][c];
                }
            }
        }
        Err(DynamicsError::Solver(format!(
            "conjugate gradients did not reach relative residual {} in {} iterations",
            self.tol, max_iter
        )))
    }
}
