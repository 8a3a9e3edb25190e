//! Local dissipation (paper eqs. 3, 5; MODEL.md §4): for every interior bubble i,
//! `b sum_j w_ij (v_i - v_j) + b sum_plates w_p (v_i - V_p) = F_i`.
//! Under Lees–Edwards (MODEL.md §10) `v_j` is the velocity of the image of j that i touches,
//! `v_j + n_ij gamma_dot L_y x_hat` for the image `n_ij` rows up; there are no plates, so
//! the whole network floats and its mean velocity is the mean affine velocity.
//!
//! With boundary velocities known this is `A v_I = F_I / b + L_IB v_B + W_p V_p`, `A` the
//! interior block of the weighted overlap-network Laplacian plus the plate weights on its
//! diagonal (with the drag floor `max(0, 1 - sum_j w_ij)` of a shallowly held bubble,
//! MODEL.md §4, and `eps` from `dynamics.background_drag`, MODEL.md §10, each against the affine
//! flow), solved for x and y at
//! once, either by a sparse Cholesky factorisation (faer) whose symbolic part is computed
//! once per neighbour list (its pattern holds every interior candidate pair, explicit zeros
//! for those not overlapping) and whose numeric factor is reused between observed
//! evaluations through a low-rank update (see `Direct`), or by
//! Jacobi-preconditioned conjugate gradients warm-started from the previous solution
//! (`dynamics.local_solver`; BENCHMARKS.md compares them). Components of interior bubbles with no path to a
//! boundary bubble or a plate ("floating", isolated bubbles included) make `A` singular;
//! their forces sum to zero, so the equations are consistent and we take the limit of a
//! vanishing background drag: the component's mean velocity is the mean affine velocity of
//! its members, the rest solved exactly.

use super::{
    integrate, Dissipation, DynamicsError, Evaluation, Law, PlateDrive, Resistance, Shear,
};
use crate::model::contacts::NeighbourList;
use crate::model::forces::{drag_floor, Interactions, Want};
use crate::model::Kind;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, LltRef, SymbolicCholesky, SymbolicCholeskyRaw,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};
use serde::{Deserialize, Serialize};

/// Linear solver of the local-dissipation equations (`dynamics.local_solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LocalSolver {
    /// Sparse Cholesky (faer), symbolic factorisation reused while the neighbour list stands.
    Cholesky,
    /// Jacobi-preconditioned conjugate gradients, warm-started.
    Cg,
}

/// The local drag with its scratch space (sized on first use, reused after).
pub struct LocalDrag {
    /// `dynamics.local_solver`: sparse Cholesky or conjugate gradients.
    pub method: LocalSolver,
    /// Velocities with a driven plate at rest (scratch of `evaluate_driven`).
    at_rest: Vec<[f64; 2]>,
    /// `eps` (`dynamics.background_drag`): a drag `eps b (v_i - v_affine)` on every interior
    /// bubble; with `eps > 0` no component floats.
    pub background_drag: f64,
    /// `dynamics.drag_floor`: a drag `max(0, 1 - sum_j w_ij) b (v_i - v_affine)` on every
    /// interior bubble that touches something ([`drag_floor`]; plates count in the sum).
    pub floor: bool,
    /// Conjugate gradients: relative residual `|b - A v| / |b|` at which the solve stops.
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
    /// Interior-interior edges `(i, j, w, candidate index)`.
    edges: Vec<(u32, u32, f64, u32)>,
    parent: Vec<u32>,
    anchored: Vec<bool>,
    /// Roots of floating components: pinned to zero in the direct solve.
    pinned: Vec<bool>,
    comp_sum: Vec<[f64; 3]>,
    direct: Option<Direct>,
}

/// Numeric factorisations and solves of the Cholesky path, by kind (`foam bench` reports
/// them per right-hand side).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FactorCounts {
    /// Fresh numeric factorisations (`A0 := A`).
    pub factorisations: u64,
    /// Solves with the reference factor alone (`A = A0`).
    pub reuses: u64,
    /// Low-rank (Woodbury) solves against the reference factor.
    pub updates: u64,
    /// Low-rank solves refused by their residual check (a factorisation followed).
    pub fallbacks: u64,
    /// Sum of the ranks `k` of the low-rank solves.
    pub rank_sum: u64,
    /// Columns of `Z` solved for (the rest came from the cache).
    pub columns: u64,
}

/// Relative residual `|b - A x| / |b|` (2-norm over both coordinates) a low-rank solve must
/// reach, else the system is factorised afresh.
const UPDATE_TOL: f64 = 1e-12;

/// A diagonal change left over after the edge terms, of at most this many ulps of the
/// diagonal entry, is the round-off of the weight sums (`drag` sums the same weights in
/// another order) and is left out of the update.
const DIAG_ULPS: f64 = 8.0;

/// One rank-1 term `gamma u u^T` of `A - A0`: `u = e_r - e_c` for an off-diagonal value
/// slot at `(r, c)`, `u = e_c` for the diagonal slot of column `c`.
#[derive(Debug, Clone, Copy)]
struct Term {
    slot: u32,
    gamma: f64,
}

/// The sparse Cholesky path: pattern and symbolic factorisation of one neighbour list,
/// with the numeric factor and the workspaces sized once (the low-rank caches grow to their
/// largest size and stay: no allocation per solve after the first few).
///
/// The factor is kept between solves as a reference: `A0 = L L^T` (permuted), `A0` the
/// values it was computed from. Between neighbour-list builds `A` differs from `A0` only
/// where a pair weight moved inside the drag ramp, a contact appeared or vanished, a plate
/// weight changed or a bubble's pinning changed, so `A - A0` is sparse. Written entry-wise
/// as rank-1 terms, an off-diagonal change `d` at `(r, c)` is
/// `gamma (e_r - e_c)(e_r - e_c)^T` with `gamma = -d` (a pair weight `w` moving by `gamma`),
/// and what is left on the diagonal after these terms is `gamma e_c e_c^T`:
/// `A = A0 + U G U^T`, `G = diag(gamma)`, `U` of rank `k`. Woodbury then solves `A x = b`
/// with the reference factor:
///
/// `y = A0^-1 b`, `Z = A0^-1 U`, `(I + G U^T Z) s = G U^T y`, `x = y - Z s`,
///
/// the columns of `Z` cached per term until the next factorisation. A solve whose residual
/// `|b - A x| / |b|` exceeds [`UPDATE_TOL`], or whose small system is singular, is redone
/// with a fresh factorisation. Refactorising (`A0 := A`) is ski rental: the estimated
/// extra work of the low-rank solves since the last factorisation may not exceed that of
/// one factorisation ([`Direct::factor_cost`], in flops). An observed evaluation (a point
/// that may become an accepted state, a checkpoint's) always factorises afresh (unless
/// `A = A0` exactly: the factor is then the fresh one), so that its velocities, and the
/// solver state after it, are functions of that point alone: a resumed run repeats them bit
/// for bit without the factor in the checkpoint.
struct Direct {
    /// `NeighbourList::builds()` of the list the pattern was made from.
    list_build: u64,
    /// Bubble of each column.
    bubble: Vec<u32>,
    pattern: SymbolicSparseColMat<usize>,
    /// Column of each value slot (its row is in `pattern`).
    slot_col: Vec<u32>,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
    /// `A0`, the values `factor` holds (empty until the first factorisation).
    reference: Vec<f64>,
    factor: Vec<f64>,
    factor_scratch: MemBuffer,
    solve_scratch: MemBuffer,
    diag_pos: Vec<usize>,
    /// Value slot of each candidate pair (`usize::MAX` unless both bubbles are interior).
    candidate_pos: Vec<usize>,
    rhs: Mat<f64>,
    /// The right-hand side in column order, kept for the residual check.
    b: Vec<[f64; 2]>,
    /// One column of `Z` being solved for.
    column: Mat<f64>,
    /// The cached columns of `Z = A0^-1 U`, `m` values each.
    z: Vec<f64>,
    /// Column of `z` of each slot's term (`u32::MAX`: not solved since the factorisation).
    z_of_slot: Vec<u32>,
    terms: Vec<Term>,
    /// The terms whose column of `Z` is not cached.
    missing: Vec<Term>,
    diag_left: Vec<f64>,
    /// `I + G U^T Z`, row-major, and the right-hand sides `G U^T y`, then `s`, then the
    /// residual `b - A x`.
    cap: Vec<f64>,
    cap_rhs: Vec<[f64; 2]>,
    /// Estimated flops of the low-rank solves since the last factorisation.
    spent: f64,
    /// Estimated flops of a factorisation and of one column's triangular solves.
    factor_cost: f64,
    solve_cost: f64,
    counts: FactorCounts,
}

/// Why the direct solve failed: the pivot of a column that was not positive.
struct NotPositive {
    column: usize,
}

impl Direct {
    /// The lower triangle of `A`'s pattern over all interior candidate pairs, and its
    /// symbolic Cholesky factorisation (fill-reducing ordering chosen by faer).
    fn new(
        kinds: &[Kind],
        nlist: &NeighbourList,
        counts: FactorCounts,
    ) -> Result<Direct, DynamicsError> {
        let mut column = vec![u32::MAX; kinds.len()];
        let mut bubble = Vec::new();
        for (i, k) in kinds.iter().enumerate() {
            if *k == Kind::Interior {
                column[i] = bubble.len() as u32;
                bubble.push(i as u32);
            }
        }
        let m = bubble.len();
        let mut rows: Vec<Vec<(usize, usize)>> = (0..m).map(|c| vec![(c, usize::MAX)]).collect();
        for p in 0..nlist.len() {
            let (i, j) = nlist.pair(p);
            let (a, b) = (column[i as usize], column[j as usize]);
            if a != u32::MAX && b != u32::MAX {
                let (col, row) = (a.min(b) as usize, a.max(b) as usize);
                rows[col].push((row, p));
            }
        }
        let mut col_ptr = Vec::with_capacity(m + 1);
        let mut row_idx = Vec::new();
        let mut slot_col = Vec::new();
        let mut diag_pos = vec![0; m];
        let mut candidate_pos = vec![usize::MAX; nlist.len()];
        col_ptr.push(0);
        for (c, list) in rows.iter_mut().enumerate() {
            list.sort_unstable();
            for &(row, p) in list.iter() {
                if p == usize::MAX {
                    diag_pos[c] = row_idx.len();
                } else {
                    candidate_pos[p] = row_idx.len();
                }
                row_idx.push(row);
                slot_col.push(c as u32);
            }
            col_ptr.push(row_idx.len());
        }
        let pattern = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| DynamicsError::Solver(format!("symbolic Cholesky: {e:?}")))?;
        let nnz = slot_col.len();
        let len_l = symbolic.len_val() as f64;
        // sum over columns of L of (column count)^2; supernodal: its lower bound
        let factor_flops = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => s
                .col_ptr()
                .windows(2)
                .map(|w| ((w[1] - w[0]) as f64).powi(2))
                .sum(),
            SymbolicCholeskyRaw::Supernodal(_) => len_l * len_l / m.max(1) as f64,
        };
        Ok(Direct {
            list_build: nlist.builds(),
            values: vec![0.0; nnz],
            reference: Vec::new(),
            factor: vec![0.0; symbolic.len_val()],
            factor_scratch: MemBuffer::new(
                symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            ),
            solve_scratch: MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(2, Par::Seq)),
            bubble,
            pattern,
            slot_col,
            diag_pos,
            candidate_pos,
            rhs: Mat::zeros(m, 2),
            b: vec![[0.0; 2]; m],
            column: Mat::zeros(m, 0),
            z: Vec::new(),
            z_of_slot: vec![u32::MAX; nnz],
            terms: Vec::new(),
            missing: Vec::new(),
            diag_left: vec![0.0; m],
            cap: Vec::new(),
            cap_rhs: Vec::new(),
            spent: 0.0,
            // the ordering's permutation and the elimination-tree reach cost about as much
            // again as the arithmetic, and the low-rank solve's memory traffic makes its
            // flops dearer: a factor 4 over the arithmetic, calibrated on sheared runs at
            // 144 and 900 bubbles (BENCHMARKS.md)
            factor_cost: 4.0 * (factor_flops + 2.0 * nnz as f64),
            solve_cost: 2.0 * len_l + 2.0 * m as f64,
            symbolic,
            counts,
        })
    }

    /// Solves `A x = rhs` with pinned bubbles' rows and columns replaced by the identity
    /// (and their right-hand side by 0), which grounds each floating component. `fresh`:
    /// factorise `A` itself (see [`Direct`]).
    fn solve(
        &mut self,
        diag: &[f64],
        edges: &[(u32, u32, f64, u32)],
        pinned: &[bool],
        rhs: &[[f64; 2]],
        x: &mut [[f64; 2]],
        fresh: bool,
    ) -> Result<(), NotPositive> {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        for (c, &i) in self.bubble.iter().enumerate() {
            let i = i as usize;
            self.values[self.diag_pos[c]] = if pinned[i] { 1.0 } else { diag[i] };
            self.b[c] = if pinned[i] { [0.0; 2] } else { rhs[i] };
        }
        for &(i, j, w, p) in edges {
            if !(pinned[i as usize] || pinned[j as usize]) {
                self.values[self.candidate_pos[p as usize]] = -w;
            }
        }
        if fresh && self.values == self.reference {
            // A = A0: the factor is the one a fresh factorisation would make, bit for bit
            self.forget_updates();
            self.counts.reuses += 1;
            self.load_rhs();
            self.solve_factor_in_place();
            self.write(x);
            return Ok(());
        }
        if !(fresh || self.reference.is_empty()) && self.solve_with_reference() {
            self.write(x);
            return Ok(());
        }
        self.factorise()?;
        self.load_rhs();
        self.solve_factor_in_place();
        self.write(x);
        Ok(())
    }

    fn load_rhs(&mut self) {
        for (c, b) in self.b.iter().enumerate() {
            self.rhs[(c, 0)] = b[0];
            self.rhs[(c, 1)] = b[1];
        }
    }

    fn write(&self, x: &mut [[f64; 2]]) {
        for (c, &i) in self.bubble.iter().enumerate() {
            x[i as usize] = [self.rhs[(c, 0)], self.rhs[(c, 1)]];
        }
    }

    fn solve_factor_in_place(&mut self) {
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            self.rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.solve_scratch),
        );
    }

    /// Drops the cached columns of `Z` and the work spent on updates: the state a fresh
    /// factorisation leaves.
    fn forget_updates(&mut self) {
        self.z.clear();
        self.z_of_slot.iter_mut().for_each(|z| *z = u32::MAX);
        self.spent = 0.0;
    }

    /// `A0 := A`: a fresh numeric factorisation, the low-rank state reset.
    fn factorise(&mut self) -> Result<(), NotPositive> {
        self.counts.factorisations += 1;
        let a = SparseColMatRef::new(self.pattern.as_ref(), &self.values);
        let done = self
            .symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                a,
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut self.factor_scratch),
                Default::default(),
            )
            .map(|_| ());
        self.reference.clear();
        self.forget_updates();
        match done {
            Ok(()) => {
                self.reference.extend_from_slice(&self.values);
                Ok(())
            }
            Err(LltError::NonPositivePivot { index }) => {
                // `index` counts from 1 in the permuted order
                let p = index
                    .saturating_sub(1)
                    .min(self.bubble.len().saturating_sub(1));
                let column = self.symbolic.perm().map_or(p, |perm| perm.arrays().0[p]);
                Err(NotPositive { column })
            }
        }
    }

    /// The terms of `A - A0` (see [`Direct`]) into `self.terms`.
    fn collect_terms(&mut self) {
        self.terms.clear();
        for (c, &s) in self.diag_pos.iter().enumerate() {
            self.diag_left[c] = self.values[s] - self.reference[s];
        }
        let rows = self.pattern.row_idx();
        for (s, (&v, &v0)) in self.values.iter().zip(&self.reference).enumerate() {
            let (r, c) = (rows[s], self.slot_col[s] as usize);
            let d = v - v0;
            if r != c && d != 0.0 {
                self.terms.push(Term {
                    slot: s as u32,
                    gamma: -d,
                });
                self.diag_left[r] += d;
                self.diag_left[c] += d;
            }
        }
        for (c, &s) in self.diag_pos.iter().enumerate() {
            let left = self.diag_left[c];
            let scale = self.values[s].abs().max(self.reference[s].abs());
            if left.abs() > DIAG_ULPS * f64::EPSILON * scale {
                self.terms.push(Term {
                    slot: s as u32,
                    gamma: left,
                });
            }
        }
    }

    /// `(r, c)` of a term's vector `e_r - e_c` (`r == c`: `e_c`).
    fn term_rc(&self, t: Term) -> (usize, usize) {
        let s = t.slot as usize;
        (self.pattern.row_idx()[s], self.slot_col[s] as usize)
    }

    /// `u^T v` for a term's vector `u` and a column `v`.
    fn u_dot(&self, t: Term, v: &[f64]) -> f64 {
        let (r, c) = self.term_rc(t);
        if r == c {
            v[c]
        } else {
            v[r] - v[c]
        }
    }

    /// Solves with the reference factor, by the low-rank update if `A != A0`: `false` if it
    /// should not (too dear, see [`Direct`]) or could not; the result is left in `rhs`.
    fn solve_with_reference(&mut self) -> bool {
        self.collect_terms();
        let k = self.terms.len();
        self.load_rhs();
        if k == 0 {
            self.counts.reuses += 1;
            self.solve_factor_in_place();
            return true;
        }
        let m = self.bubble.len();
        let new = self
            .terms
            .iter()
            .filter(|t| self.z_of_slot[t.slot as usize] == u32::MAX)
            .count();
        // the new columns' solves, U^T Z, the small LU, x -= Z s, and the passes over the
        // pattern (difference, residual)
        let kf = k as f64;
        let extra = new as f64 * self.solve_cost
            + 2.0 * kf * kf
            + kf * kf * kf / 3.0
            + 4.0 * kf * m as f64
            + 6.0 * self.values.len() as f64;
        if self.spent + extra > self.factor_cost {
            return false;
        }
        self.spent += extra;
        self.counts.rank_sum += k as u64;
        self.counts.columns += new as u64;
        // missing columns of Z, solved together
        let mut missing = std::mem::take(&mut self.missing);
        missing.clear();
        missing.extend(
            self.terms
                .iter()
                .filter(|t| self.z_of_slot[t.slot as usize] == u32::MAX),
        );
        if !missing.is_empty() {
            let nb = missing.len();
            if self.column.ncols() < nb {
                self.column = Mat::zeros(m, nb);
                self.solve_scratch = MemBuffer::new(
                    self.symbolic
                        .solve_in_place_scratch::<f64>(nb.max(2), Par::Seq),
                );
            }
            for (j, &t) in missing.iter().enumerate() {
                for i in 0..m {
                    self.column[(i, j)] = 0.0;
                }
                let (r, c) = self.term_rc(t);
                if r == c {
                    self.column[(c, j)] = 1.0;
                } else {
                    self.column[(r, j)] = 1.0;
                    self.column[(c, j)] = -1.0;
                }
            }
            LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
                Conj::No,
                self.column.as_mut().subcols_mut(0, nb),
                Par::Seq,
                MemStack::new(&mut self.solve_scratch),
            );
            for (j, &t) in missing.iter().enumerate() {
                self.z_of_slot[t.slot as usize] = (self.z.len() / m) as u32;
                self.z.extend((0..m).map(|i| self.column[(i, j)]));
            }
        }
        self.missing = missing;
        // y = A0^-1 b
        self.solve_factor_in_place();
        // the small system (I + G U^T Z) s = G U^T y
        self.cap.clear();
        self.cap_rhs.clear();
        for p in 0..k {
            let t = self.terms[p];
            for q in 0..k {
                let zq = self.z_of_slot[self.terms[q].slot as usize] as usize;
                let dot = self.u_dot(t, &self.z[zq * m..(zq + 1) * m]);
                self.cap.push(f64::from(u8::from(p == q)) + t.gamma * dot);
            }
            let y = [0, 1].map(|j| {
                let (r, c) = self.term_rc(t);
                let yc = self.rhs[(c, j)];
                t.gamma * if r == c { yc } else { self.rhs[(r, j)] - yc }
            });
            self.cap_rhs.push(y);
        }
        if !lu_solve(&mut self.cap, &mut self.cap_rhs, k) {
            self.counts.fallbacks += 1;
            return false;
        }
        // x = y - Z s
        for q in 0..k {
            let zq = self.z_of_slot[self.terms[q].slot as usize] as usize;
            let s = self.cap_rhs[q];
            for (i, &zi) in self.z[zq * m..(zq + 1) * m].iter().enumerate() {
                self.rhs[(i, 0)] -= zi * s[0];
                self.rhs[(i, 1)] -= zi * s[1];
            }
        }
        if self.residual_ok() {
            self.counts.updates += 1;
            true
        } else {
            self.counts.fallbacks += 1;
            false
        }
    }

    /// `|b - A x| <= UPDATE_TOL |b|` for `x` in `rhs` (`A` symmetric, lower triangle stored).
    fn residual_ok(&mut self) -> bool {
        let rows = self.pattern.row_idx();
        let res = &mut self.cap_rhs;
        res.clear();
        res.extend_from_slice(&self.b);
        for (s, &v) in self.values.iter().enumerate() {
            let (r, c) = (rows[s], self.slot_col[s] as usize);
            let xc = [self.rhs[(c, 0)], self.rhs[(c, 1)]];
            res[r][0] -= v * xc[0];
            res[r][1] -= v * xc[1];
            if r != c {
                res[c][0] -= v * self.rhs[(r, 0)];
                res[c][1] -= v * self.rhs[(r, 1)];
            }
        }
        let norm2 = |v: &[[f64; 2]]| v.iter().map(|a| a[0] * a[0] + a[1] * a[1]).sum::<f64>();
        norm2(res) <= UPDATE_TOL * UPDATE_TOL * norm2(&self.b)
    }
}

/// Solves the dense `k x k` system `a s = rhs` (row-major `a`, two right-hand sides, `s`
/// left in `rhs`) by Gaussian elimination with partial pivoting; `false` if a pivot is zero
/// or not finite.
fn lu_solve(a: &mut [f64], rhs: &mut [[f64; 2]], k: usize) -> bool {
    for c in 0..k {
        let p = (c..k)
            .max_by(|&x, &y| a[x * k + c].abs().total_cmp(&a[y * k + c].abs()))
            .expect("c < k");
        let pivot = a[p * k + c];
        if !(pivot.is_finite() && pivot != 0.0) {
            return false;
        }
        if p != c {
            for j in 0..k {
                a.swap(p * k + j, c * k + j);
            }
            rhs.swap(p, c);
        }
        for r in c + 1..k {
            let f = a[r * k + c] / pivot;
            if f != 0.0 {
                for j in c..k {
                    a[r * k + j] -= f * a[c * k + j];
                }
                rhs[r][0] -= f * rhs[c][0];
                rhs[r][1] -= f * rhs[c][1];
            }
        }
    }
    for r in (0..k).rev() {
        let mut s = rhs[r];
        for j in r + 1..k {
            s[0] -= a[r * k + j] * rhs[j][0];
            s[1] -= a[r * k + j] * rhs[j][1];
        }
        let d = a[r * k + r];
        rhs[r] = [s[0] / d, s[1] / d];
    }
    rhs.iter().all(|s| s[0].is_finite() && s[1].is_finite())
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
    /// The local law solved by `method`, conjugate gradients stopping at relative residual
    /// `tol`; no background drag and the drag floor on until set.
    pub fn new(method: LocalSolver, tol: f64) -> LocalDrag {
        LocalDrag {
            method,
            background_drag: 0.0,
            floor: true,
            tol,
            last_iterations: 0,
            diag: Vec::new(),
            rhs: Vec::new(),
            x: Vec::new(),
            r: Vec::new(),
            z: Vec::new(),
            p: Vec::new(),
            ap: Vec::new(),
            edges: Vec::new(),
            parent: Vec::new(),
            anchored: Vec::new(),
            pinned: Vec::new(),
            comp_sum: Vec::new(),
            direct: None,
            at_rest: Vec::new(),
        }
    }

    /// The diagnosis of a system that is not positive definite at `bubble`'s pivot, naming
    /// the bubbles of its component (`parent` holds the components of the last solve).
    fn not_positive(&mut self, kinds: &[Kind], bubble: u32) -> DynamicsError {
        let root = find(&mut self.parent, bubble);
        let members: Vec<u32> = (0..kinds.len() as u32)
            .filter(|&i| kinds[i as usize] == Kind::Interior && find(&mut self.parent, i) == root)
            .collect();
        let shown: Vec<String> = members.iter().take(20).map(|i| i.to_string()).collect();
        DynamicsError::Solver(format!(
            "the local-drag matrix is not positive definite (a singular or indefinite \
             system) at the pivot of bubble {bubble}, in the component of {} interior \
             bubbles {}{}",
            members.len(),
            shown.join(", "),
            if members.len() > shown.len() {
                ", ..."
            } else {
                ""
            }
        ))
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
        for &(i, j, w, _) in &self.edges {
            let (i, j) = (i as usize, j as usize);
            out[i][0] -= w * x[j][0];
            out[i][1] -= w * x[j][1];
            out[j][0] -= w * x[i][0];
            out[j][1] -= w * x[i][1];
        }
    }
}

fn dot(a: &[[f64; 2]], b: &[[f64; 2]]) -> [f64; 2] {
    a.iter().zip(b).fold([0.0; 2], |s, (x, y)| {
        [s[0] + x[0] * y[0], s[1] + x[1] * y[1]]
    })
}

/// `dynamics.dissipation = "local"`.
pub const LAW: Law = Law {
    name: "local",
    bytes_per_bubble: 1024 + 1536,
    seconds_per_bubble_strain: 0.025,
    // each of ROS34PW2's stages is one SPD solve, which one explicit evaluation costs
    // anyway, and its steps are not bounded by the spectral radius: 1.2-4x cheaper than
    // RKC per unit strain at 144 and 900 bubbles, rates 1e-3 to 1e-7 (BENCHMARKS.md)
    method_at_rate: integrate::Method::Ros34pw2,
    build: |s| {
        let mut d = LocalDrag::new(s.local_solver, s.solver_tol);
        d.background_drag = s.background_drag;
        d.floor = s.floor;
        Box::new(d)
    },
};

impl Dissipation for LocalDrag {
    fn resistance(&self) -> Resistance {
        Resistance {
            pairwise: true,
            contacts: true,
            background_drag: self.background_drag,
            floor: self.floor,
        }
    }

    fn needs_pair_weights(&self) -> bool {
        true
    }

    fn carried_state(&self) -> Vec<[f64; 2]> {
        self.x.clone()
    }

    fn restore_carried_state(&mut self, state: Vec<[f64; 2]>) {
        self.x = state;
    }

    fn factor_counts(&self) -> FactorCounts {
        self.direct
            .as_ref()
            .map_or(FactorCounts::default(), |d| d.counts)
    }

    fn evaluate(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        observed: bool,
    ) -> Result<(), DynamicsError> {
        ev.interactions(pos, want)?;
        self.velocities(pos, ev.kinds, ev.nlist, ev.inter, ev.shear, vel, observed)
    }

    /// The velocities are linear in the plate's velocity `V`: `v = v0 + V u`, `v0` with
    /// the plate at rest, `u` the response to a plate at unit speed (the same matrix: the
    /// second solve reuses the factor). The plate's balance, with the drag `w (V - v_c,x)`
    /// of each of its contacts c (its bubbles with interior bubbles, interior bubbles with
    /// its wall; `b = 1`), `zeta L_x V + sum_c w_c (V - v_c,x) = sigma L_x + sum_top F_x`,
    /// then fixes `V`.
    fn evaluate_driven(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        observed: bool,
        drive: PlateDrive,
    ) -> Result<f64, DynamicsError> {
        ev.interactions(pos, want)?;
        let at = |rate| Shear { rate, ..ev.shear };
        let (kinds, nlist, inter) = (ev.kinds, &*ev.nlist, &*ev.inter);
        self.velocities(pos, kinds, nlist, inter, at(0.0), vel, observed)?;
        let mut v0 = std::mem::take(&mut self.at_rest);
        v0.clear();
        v0.extend_from_slice(vel);
        let unit = at(1.0 / ev.shear.ly);
        let solved = self.velocities(pos, kinds, nlist, inter, unit, vel, observed);
        let v = solved.and_then(|()| plate_velocity(kinds, nlist, inter, drive, &v0, vel));
        if let Ok(v) = v {
            for (u, r) in vel.iter_mut().zip(&v0) {
                // u holds v0 + 1 * (response): scale the response by V
                u[0] = r[0] + v * (u[0] - r[0]);
                u[1] = r[1] + v * (u[1] - r[1]);
            }
        }
        self.at_rest = v0;
        v
    }
}

/// The driven plate's velocity from its balance ([`LocalDrag`]'s `evaluate_driven`):
/// `v0` the velocities with the plate at rest, `unit` with the plate at unit speed.
fn plate_velocity(
    kinds: &[Kind],
    nlist: &NeighbourList,
    inter: &Interactions,
    drive: PlateDrive,
    v0: &[[f64; 2]],
    unit: &[[f64; 2]],
) -> Result<f64, DynamicsError> {
    let mut coefficient = drive.drag;
    let mut applied = drive.force;
    let mut contact = |c: usize, w: f64| {
        let u = unit[c][0] - v0[c][0];
        coefficient += w * (1.0 - u);
        applied += w * v0[c][0];
    };
    for (p, &w) in inter.pair_weights.iter().enumerate() {
        if w > 0.0 {
            let (i, j) = nlist.pair(p);
            let (i, j) = (i as usize, j as usize);
            match (kinds[i], kinds[j]) {
                (Kind::Top, Kind::Interior) => contact(j, w),
                (Kind::Interior, Kind::Top) => contact(i, w),
                _ => {}
            }
        }
    }
    for wc in inter.walls.iter().filter(|wc| wc.top) {
        contact(wc.i as usize, wc.weight);
    }
    let v = (applied + PlateDrive::foam_force(kinds, &inter.force)) / coefficient;
    if !v.is_finite() {
        return Err(DynamicsError::NonFinite("velocity of the top plate".into()));
    }
    Ok(v)
}

impl LocalDrag {
    /// The local velocities at the flow `shear` from the interactions `inter` computed on
    /// `nlist` (paper eqs. 3, 5).
    #[allow(clippy::too_many_arguments)]
    pub fn velocities(
        &mut self,
        pos: &[[f64; 2]],
        kinds: &[Kind],
        nlist: &NeighbourList,
        inter: &Interactions,
        shear: Shear,
        vel: &mut [[f64; 2]],
        observed: bool,
    ) -> Result<(), DynamicsError> {
        let n = pos.len();
        let v_top = shear.plate_velocity(true);
        for (v, k) in vel.iter_mut().zip(kinds) {
            match k {
                Kind::Bottom => *v = [0.0, 0.0],
                Kind::Top => *v = [v_top, 0.0],
                Kind::Interior => {}
            }
        }
        let (eps, floor) = (self.background_drag, self.floor);
        // the drag against the affine flow: the background's and the floor's (the floor's
        // is 0 at delta_w = 0, and then every value is what it was without it)
        let against_flow = |n: f64| eps + if floor { drag_floor(n) } else { 0.0 };
        self.diag.clear();
        self.diag
            .extend(inter.drag.iter().map(|&n| n + against_flow(n)));
        self.rhs.clear();
        self.rhs
            .extend(inter.force.iter().zip(kinds).zip(pos).zip(&inter.drag).map(
                |(((f, k), p), &n)| {
                    if *k == Kind::Interior {
                        [f[0] + against_flow(n) * shear.affine(p[1]), f[1]]
                    } else {
                        [0.0; 2]
                    }
                },
            ));
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.anchored.clear();
        self.anchored
            .extend(inter.drag.iter().map(|&n| against_flow(n) > 0.0));
        self.edges.clear();
        for (p, &w) in inter.pair_weights.iter().enumerate() {
            if w <= 0.0 {
                continue;
            }
            let (i, j) = nlist.pair(p);
            let p = p as u32;
            let (iu, ju) = (i as usize, j as usize);
            match (kinds[iu] == Kind::Interior, kinds[ju] == Kind::Interior) {
                (true, true) => {
                    // under Lees–Edwards j's partner may be an image n rows away, moving
                    // n gamma_dot L_y faster: w (v_i - v_j - n gamma_dot L_y) on i
                    let jump = shear.image_velocity(pos[iu][1], pos[ju][1]);
                    if jump != 0.0 {
                        self.rhs[iu][0] += w * jump;
                        self.rhs[ju][0] -= w * jump;
                    }
                    self.edges.push((i, j, w, p));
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
        // per component root: anchored?, and sums for the floating ones; the background
        // drag anchors every bubble, the floor every bubble it holds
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
        self.pinned.clear();
        self.pinned.resize(n, false);
        for i in 0..n {
            if floating(self, i) == Some(i) {
                self.pinned[i] = true;
            }
        }
        if self.x.len() != n {
            self.x = vec![[0.0; 2]; n];
        }
        match self.method {
            LocalSolver::Cg => self.solve_cg(kinds)?,
            LocalSolver::Cholesky => {
                let stale = self
                    .direct
                    .as_ref()
                    .is_none_or(|d| d.list_build != nlist.builds());
                if stale {
                    self.direct = Some(Direct::new(kinds, nlist, self.factor_counts())?);
                }
                let d = self.direct.as_mut().expect("built above");
                let solved = d.solve(
                    &self.diag,
                    &self.edges,
                    &self.pinned,
                    &self.rhs,
                    &mut self.x,
                    observed,
                );
                if let Err(NotPositive { column }) = solved {
                    let bubble = d.bubble[column];
                    return Err(self.not_positive(kinds, bubble));
                }
            }
        }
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
        super::check_finite(vel)
    }
}

impl LocalDrag {
    /// Jacobi-preconditioned CG on `A x = rhs` for both coordinates, from the previous `x`.
    fn solve_cg(&mut self, kinds: &[Kind]) -> Result<(), DynamicsError> {
        let n = kinds.len();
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::integrate::tests::{settings as limits, Stepper};
    use crate::dynamics::integrate::Method;
    use crate::dynamics::{MeanField, Model};
    use crate::model::geometry::SimBox;
    use crate::model::Foam;

    const SOLVERS: [LocalSolver; 2] = [LocalSolver::Cholesky, LocalSolver::Cg];

    fn model_with(method: LocalSolver, foam: &Foam, rate: f64, ramp: f64) -> Model {
        Model::new(
            foam,
            rate,
            ramp,
            0.3,
            1.0,
            Box::new(LocalDrag::new(method, 1e-12)),
        )
    }

    fn model(foam: &Foam, rate: f64, ramp: f64) -> Model {
        model_with(LocalSolver::Cholesky, foam, rate, ramp)
    }

    /// The overlapping pairs of the last evaluation with their drag weights.
    fn contacts(m: &Model) -> Vec<(usize, usize, f64)> {
        m.inter
            .pair_weights
            .iter()
            .enumerate()
            .filter(|(_, w)| **w > 0.0)
            .map(|(p, &w)| {
                let (i, j) = m.nlist.pair(p);
                (i as usize, j as usize, w)
            })
            .collect()
    }

    /// `b sum_j w_ij (v_i - v_j) + sum_p w_p (v_i - V_p) + c_i (v_i - v_affine) - F_i`, the
    /// local equations' residual, `c_i` the drag floor (on in these models).
    fn residual(m: &Model, pos: &[[f64; 2]], v: &[[f64; 2]]) -> f64 {
        let inter = &m.inter;
        let mut res: Vec<[f64; 2]> = (0..v.len())
            .map(|i| {
                let (f, c) = (inter.force[i], drag_floor(inter.drag[i]));
                let a = m.shear().affine(pos[i][1]);
                [c * (v[i][0] - a) - f[0], c * v[i][1] - f[1]]
            })
            .collect();
        for (i, j, w) in contacts(m) {
            for c in 0..2 {
                res[i][c] += w * (v[i][c] - v[j][c]);
                res[j][c] += w * (v[j][c] - v[i][c]);
            }
        }
        for wc in &inter.walls {
            let i = wc.i as usize;
            res[i][0] += wc.weight * (v[i][0] - m.shear().plate_velocity(wc.top));
            res[i][1] += wc.weight * v[i][1];
        }
        res.iter()
            .zip(&m.kinds)
            .filter(|(_, k)| **k == Kind::Interior)
            .map(|(r, _)| r[0].abs().max(r[1].abs()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn solved_velocities_satisfy_the_local_equations() {
        let mut spec = crate::model::packing::test_spec(100);
        for (seed, phi) in [(1, 1.0), (2, 0.85), (3, 0.9)] {
            spec.seed = seed;
            spec.phi = phi;
            let (foam, _) = crate::model::packing::generate(&spec, &mut |_, _, _| {}).unwrap();
            // perturb so that forces are large
            let pos: Vec<[f64; 2]> = foam
                .pos
                .iter()
                .enumerate()
                .map(|(i, p)| [p[0] + 0.05 * ((i * 7 % 11) as f64 / 11.0 - 0.5), p[1]])
                .collect();
            let mut solutions = Vec::new();
            for method in SOLVERS {
                let mut m = model_with(method, &foam, 1e-3, 1e-3);
                let mut v = vec![[0.0; 2]; foam.len()];
                m.eval(&pos, &mut v).unwrap();
                let fmax = m.inter.max_interior_force;
                assert!(
                    residual(&m, &pos, &v) < 1e-9 * fmax.max(1.0),
                    "seed {seed} {method:?}"
                );
                solutions.push(v);
            }
            let gap = solutions[0]
                .iter()
                .zip(&solutions[1])
                .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
                .fold(0.0, f64::max);
            assert!(gap < 1e-8, "Cholesky and CG differ by {gap}");
        }
    }

    #[test]
    fn free_pair_decays_at_half_the_mean_field_rate_and_moves_affinely() {
        let (r1, r2, d0, rate) = (1.0, 0.6, 1.2, 1e-2);
        let foam = Foam {
            bx: SimBox::new(40.0, 40.0),
            pos: vec![[20.0, 12.0], [20.0 + d0, 12.0]],
            radii: vec![r1, r2],
            kinds: vec![Kind::Interior; 2],
        };
        let mut m = model(&foam, rate, 1e-3);
        let mut v = vec![[0.0; 2]; 2];
        m.eval(&foam.pos, &mut v).unwrap();
        // mean velocity is the mean affine one: both at y = 12
        assert!(((v[0][0] + v[1][0]) / 2.0 - rate * 12.0).abs() < 1e-14);
        let mut y = foam.pos.clone();
        let mut it = Stepper::new(Method::Bs3, limits(), 1e-9, &mut m, &y);
        let k = 1.0 / (r1 + r2);
        let delta0 = r1 + r2 - d0;
        let mut t = 0.0;
        let mut worst: f64 = 0.0;
        // the pair also rotates a little in the shear; the overlap follows exp(-k t)
        while t < 5.0 {
            let cap = 5.0 - t;
            it.step(&mut m, &mut t, &mut y, cap).unwrap();
            let d = m.bx.separation(y[1], y[0]);
            let delta = r1 + r2 - (d[0] * d[0] + d[1] * d[1]).sqrt();
            worst = worst.max((delta - delta0 * (-k * t).exp()).abs());
        }
        assert!(worst < 1e-7, "{worst}");
        // below the ramp, without the floor: relative speed k delta_w, separation in
        // finite time 0.8 / k; with it each bubble has the drag `1 - w` against the flow
        // besides the contact's `w`, so `d delta/dt = -2 k delta / (1 + w)`, `w = delta /
        // delta_w`: `ln(delta / delta_0) + (delta - delta_0) / delta_w = -2 k t`, never 0
        let foam2 = Foam {
            pos: vec![[20.0, 12.0], [20.0 + 2.0 - 0.8e-3, 12.0]],
            radii: vec![1.0, 1.0],
            ..foam
        };
        for floor in [false, true] {
            let mut drag = LocalDrag::new(LocalSolver::Cholesky, 1e-12);
            drag.floor = floor;
            let mut m = Model::new(&foam2, 0.0, 1e-3, 0.3, 1.0, Box::new(drag));
            let mut y = foam2.pos.clone();
            let mut it = Stepper::new(Method::Bs3, limits(), 1e-12, &mut m, &y);
            let mut t = 0.0;
            while t < 1.7 {
                let cap = 1.7 - t;
                it.step(&mut m, &mut t, &mut y, cap).unwrap();
            }
            let overlap = 2.0 - (y[1][0] - y[0][0]);
            if floor {
                let (d0, dw, k) = (0.8e-3, 1e-3, 0.5);
                let g = |x: f64| (x / d0).ln() + (x - d0) / dw + 2.0 * k * t;
                let mut x = d0 * (-2.0 * k * t).exp();
                for _ in 0..50 {
                    x -= g(x) / (1.0 / x + 1.0 / dw);
                }
                assert!((overlap - x).abs() < 1e-9, "{overlap} vs {x}");
            } else {
                assert!(
                    m.inter.overlaps.is_empty(),
                    "pair did not separate by t = 1.7 > 1.6"
                );
            }
        }
    }

    /// The floor of MODEL.md §4 on a bubble pressed shallowly onto a bottom-plate bubble, in
    /// the shear: `w v + (1 - w)(v - gamma_dot y x_hat) = F`, so `v = F + (1 - w) gamma_dot
    /// y x_hat`, continuous at touching (`F, w -> 0`: the affine flow); off, `v = F / w`.
    #[test]
    fn the_floor_lifts_a_shallow_contact_to_one_against_the_flow() {
        let (ramp, rate, gap) = (1e-2, 0.05, 4e-3);
        let foam = Foam {
            bx: SimBox::new(30.0, 30.0),
            pos: vec![[10.0, 1.0], [10.0, 3.0 - gap]],
            radii: vec![1.0, 1.0],
            kinds: vec![Kind::Bottom, Kind::Interior],
        };
        let (w, f) = (gap / ramp, 0.5 * gap);
        let y = 3.0 - gap;
        for floor in [true, false] {
            let mut drag = LocalDrag::new(LocalSolver::Cholesky, 1e-12);
            drag.floor = floor;
            let mut m = Model::new(&foam, rate, ramp, 0.3, 1.0, Box::new(drag));
            let mut v = vec![[0.0; 2]; 2];
            m.eval(&foam.pos, &mut v).unwrap();
            let expect = if floor {
                [(1.0 - w) * rate * y, f]
            } else {
                [0.0, f / w]
            };
            for c in 0..2 {
                assert!(
                    (v[1][c] - expect[c]).abs() < 1e-14,
                    "floor {floor}: {:?} vs {expect:?}",
                    v[1]
                );
            }
        }
    }

    #[test]
    fn bubble_on_boundary_bubbles_of_one_plate_agrees_with_mean_field() {
        let foam = Foam {
            bx: SimBox::new(30.0, 30.0),
            pos: vec![[10.0, 1.0], [12.0, 1.0], [11.0, 2.4]],
            radii: vec![1.0, 1.0, 1.0],
            kinds: vec![Kind::Top, Kind::Top, Kind::Interior],
        };
        let rate = 1e-2;
        let mut v_local = vec![[0.0; 2]; 3];
        let mut m = model(&foam, rate, 1e-3);
        m.eval(&foam.pos, &mut v_local).unwrap();
        let f = m.inter.force[2];
        let v_plate = rate * 30.0;
        assert!((v_local[2][0] - (v_plate + f[0] / 2.0)).abs() < 1e-12);
        assert!((v_local[2][1] - f[1] / 2.0).abs() < 1e-12);
        // mean field with the plate's velocity as the affine flow at this height agrees
        let mut mf = Model::new(&foam, rate, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
        let mut v_mf = vec![[0.0; 2]; 3];
        mf.eval(&foam.pos, &mut v_mf).unwrap();
        assert!((v_mf[2][1] - v_local[2][1]).abs() < 1e-12);
        assert!((v_mf[2][0] - rate * 2.4 - f[0] / 2.0).abs() < 1e-12);
    }

    #[test]
    fn chain_between_the_plates_has_the_hand_solved_velocities() {
        // bottom - 1 - 2 - top, in a vertical line, every overlap above the ramp
        let foam = Foam {
            bx: SimBox::new(30.0, 7.4),
            pos: vec![[10.0, 1.0], [10.0, 2.8], [10.0, 4.5], [10.0, 6.4]],
            radii: vec![1.0, 1.0, 1.0, 1.0],
            kinds: vec![Kind::Bottom, Kind::Interior, Kind::Interior, Kind::Top],
        };
        let rate = 0.1;
        let v_top = rate * 7.4;
        let mut m = model(&foam, rate, 1e-3);
        let mut v = vec![[0.0; 2]; 4];
        m.eval(&foam.pos, &mut v).unwrap();
        // overlaps 0.2, 0.3, 0.1 with k = 1/2: F1 = 0.1 - 0.15, F2 = 0.15 - 0.05
        let (f1, f2) = (0.5 * 0.2 - 0.5 * 0.3, 0.5 * 0.3 - 0.5 * 0.1);
        // 2 v1 - v2 = F1, -v1 + 2 v2 = F2 + V (per coordinate)
        let v1 = [v_top / 3.0, (2.0 * f1 + f2) / 3.0];
        let v2 = [2.0 * v_top / 3.0, (f1 + 2.0 * f2) / 3.0];
        for c in 0..2 {
            assert!((v[1][c] - v1[c]).abs() < 1e-12, "{:?} vs {v1:?}", v[1]);
            assert!((v[2][c] - v2[c]).abs() < 1e-12, "{:?} vs {v2:?}", v[2]);
        }
    }

    /// Dense solve of `(A + eps I) v = rhs + eps v_affine` over interior bubbles.
    fn background_drag_solution(
        m: &Model,
        pos: &[[f64; 2]],
        v_known: &[[f64; 2]],
        eps: f64,
    ) -> Vec<[f64; 2]> {
        let n = pos.len();
        let mut a = vec![vec![0.0; n]; n];
        let mut b = vec![[0.0; 2]; n];
        for i in 0..n {
            a[i][i] = m.inter.drag[i] + eps;
            b[i] = [
                m.inter.force[i][0] + eps * m.shear().affine(pos[i][1]),
                m.inter.force[i][1],
            ];
        }
        for (i, j, w) in contacts(m) {
            a[i][j] -= w;
            a[j][i] -= w;
        }
        for i in 0..n {
            if m.kinds[i] != Kind::Interior {
                for r in 0..n {
                    a[r][i] = 0.0;
                }
                a[i] = vec![0.0; n];
                a[i][i] = 1.0;
                b[i] = v_known[i];
            }
        }
        // move known boundary columns to the right-hand side
        for (i, j, w) in contacts(m) {
            if m.kinds[i] == Kind::Interior && m.kinds[j] != Kind::Interior {
                b[i][0] += w * v_known[j][0];
                b[i][1] += w * v_known[j][1];
            }
            if m.kinds[j] == Kind::Interior && m.kinds[i] != Kind::Interior {
                b[j][0] += w * v_known[i][0];
                b[j][1] += w * v_known[i][1];
            }
        }
        // Gaussian elimination with partial pivoting
        for c in 0..n {
            let p = (c..n)
                .max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs()))
                .unwrap();
            a.swap(c, p);
            b.swap(c, p);
            for r in c + 1..n {
                let f = a[r][c] / a[c][c];
                if f != 0.0 {
                    for k in c..n {
                        a[r][k] -= f * a[c][k];
                    }
                    b[r][0] -= f * b[c][0];
                    b[r][1] -= f * b[c][1];
                }
            }
        }
        let mut x = vec![[0.0; 2]; n];
        for r in (0..n).rev() {
            let mut s = b[r];
            for k in r + 1..n {
                s[0] -= a[r][k] * x[k][0];
                s[1] -= a[r][k] * x[k][1];
            }
            x[r] = [s[0] / a[r][r], s[1] / a[r][r]];
        }
        x
    }

    #[test]
    fn floating_cluster_is_the_vanishing_background_drag_limit() {
        // a floating triangle, an isolated bubble, and an anchored pair on the bottom plate
        let foam = Foam {
            bx: SimBox::new(40.0, 30.0),
            pos: vec![
                [10.0, 15.0],
                [11.7, 15.2],
                [10.8, 16.6],
                [25.0, 20.0],
                [30.0, 1.0],
                [30.3, 2.7],
            ],
            radii: vec![1.0, 0.9, 1.1, 1.0, 1.0, 1.0],
            kinds: vec![
                Kind::Interior,
                Kind::Interior,
                Kind::Interior,
                Kind::Interior,
                Kind::Bottom,
                Kind::Interior,
            ],
        };
        let rate = 0.05;
        for method in SOLVERS {
            floating_cluster_case(&foam, rate, method);
        }
    }

    fn floating_cluster_case(foam: &Foam, rate: f64, method: LocalSolver) {
        let mut m = model_with(method, foam, rate, 1e-3);
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval(&foam.pos, &mut v).unwrap();
        let mean_affine = (15.0 + 15.2 + 16.6) / 3.0 * rate;
        assert!(((v[0][0] + v[1][0] + v[2][0]) / 3.0 - mean_affine).abs() < 1e-13);
        assert!((v[0][1] + v[1][1] + v[2][1]).abs() < 1e-13);
        assert_eq!(v[3], [rate * 20.0, 0.0]);
        let mut gaps = Vec::new();
        for eps in [1e-2, 1e-4, 1e-6] {
            let x = background_drag_solution(&m, &foam.pos, &v, eps);
            let gap = (0..foam.len())
                .filter(|&i| foam.kinds[i] == Kind::Interior)
                .map(|i| (x[i][0] - v[i][0]).abs().max((x[i][1] - v[i][1]).abs()))
                .fold(0.0, f64::max);
            gaps.push(gap);
        }
        assert!(
            gaps[0] > 10.0 * gaps[1] && gaps[1] > 10.0 * gaps[2],
            "{gaps:?}"
        );
        assert!(gaps[2] < 1e-6, "{gaps:?}");
    }

    /// A 100-bubble packing at phi = 1 and a model on it with a wide drag ramp (many pair
    /// weights inside it), its first evaluation (a fresh factorisation) made.
    fn ramped_foam() -> (Foam, Model, Vec<[f64; 2]>) {
        let mut spec = crate::model::packing::test_spec(100);
        spec.seed = 4;
        spec.phi = 1.0;
        let (foam, _) = crate::model::packing::generate(&spec, &mut |_, _, _| {}).unwrap();
        let mut m = model(&foam, 1e-3, 0.05);
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval_observed(&foam.pos, &mut v).unwrap();
        (foam, m, v)
    }

    /// Velocities at `pos` from a new model (a fresh factorisation).
    fn fresh_velocities(foam: &Foam, pos: &[[f64; 2]]) -> (Vec<[f64; 2]>, FactorCounts) {
        let mut m = model(foam, 1e-3, 0.05);
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval(pos, &mut v).unwrap();
        (v, m.factor_counts())
    }

    fn max_gap(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs()))
            .fold(0.0, f64::max)
    }

    #[test]
    fn low_rank_updates_give_the_velocities_of_a_fresh_factorisation() {
        let (foam, mut m, v0) = ramped_foam();
        assert_eq!(m.factor_counts().factorisations, 1);
        // interior bubbles of contacts inside the ramp: nudging them moves those weights
        let ramped: Vec<usize> = contacts(&m)
            .into_iter()
            .filter(|&(i, j, w)| {
                w < 1.0 && m.kinds[i] == Kind::Interior && m.kinds[j] == Kind::Interior
            })
            .map(|(i, _, _)| i)
            .collect();
        assert!(ramped.len() >= 6, "{} contacts in the ramp", ramped.len());
        let vmax = v0
            .iter()
            .map(|v| v[0].abs().max(v[1].abs()))
            .fold(0.0, f64::max);
        let mut pos = foam.pos.clone();
        for round in 0..3 {
            // a few more bubbles each round: the columns of Z of the earlier ones are reused
            for &i in &ramped[..round + 1] {
                pos[i][0] += 2e-4;
                pos[i][1] -= 1e-4;
            }
            let mut v = vec![[0.0; 2]; foam.len()];
            m.eval(&pos, &mut v).unwrap();
            let (vf, fresh) = fresh_velocities(&foam, &pos);
            assert_eq!(fresh.factorisations, 1);
            let gap = max_gap(&v, &vf);
            assert!(gap <= 1e-12 * vmax, "round {round}: {gap:e} of {vmax:e}");
        }
        let c = m.factor_counts();
        assert_eq!(c.fallbacks, 0, "{c:?}");
        assert!(c.updates >= 2 && c.rank_sum >= c.updates, "{c:?}");
        assert!(c.columns < c.rank_sum, "no cached column was reused: {c:?}");
        // back at the reference point: the reference factor alone, the first solve repeated
        assert_eq!(c.factorisations, 1, "{c:?}");
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval(&foam.pos, &mut v).unwrap();
        assert_eq!(m.factor_counts().reuses, c.reuses + 1);
        assert_eq!(v, v0);
    }

    #[test]
    fn a_change_of_high_rank_refactorises() {
        let (foam, mut m, _) = ramped_foam();
        // every bubble moves: the change is dearer than a factorisation
        let pos: Vec<[f64; 2]> = foam
            .pos
            .iter()
            .enumerate()
            .map(|(i, p)| [p[0] + 3e-4 * ((i * 7 % 11) as f64 / 11.0 - 0.5), p[1]])
            .collect();
        let mut v = vec![[0.0; 2]; foam.len()];
        m.eval(&pos, &mut v).unwrap();
        let c = m.factor_counts();
        assert_eq!((c.factorisations, c.updates), (2, 0), "{c:?}");
        // a fresh factorisation of the same matrix: the same numbers
        assert_eq!(v, fresh_velocities(&foam, &pos).0);
    }

    #[test]
    fn observed_evaluations_do_not_depend_on_the_solver_history() {
        // what a resumed run relies on: an observed point factorises afresh
        let (foam, mut m, v0) = ramped_foam();
        let mut pos = foam.pos.clone();
        let mut v = vec![[0.0; 2]; foam.len()];
        // the same matrix again: its factor is already the fresh one
        m.eval_observed(&pos, &mut v).unwrap();
        let c = m.factor_counts();
        assert_eq!((c.factorisations, c.reuses), (1, 1), "{c:?}");
        assert_eq!(v, v0);
        for i in 0..4 {
            pos[10 + i][0] += 1e-4;
            m.eval(&pos, &mut v).unwrap();
        }
        pos[3][1] += 1e-4;
        m.eval_observed(&pos, &mut v).unwrap();
        assert_eq!(v, fresh_velocities(&foam, &pos).0);
    }

    #[test]
    fn an_indefinite_system_is_diagnosed_with_its_bubbles() {
        let (foam, _, _) = ramped_foam();
        let mut drag = LocalDrag::new(LocalSolver::Cholesky, 1e-12);
        drag.background_drag = -50.0;
        let mut m = Model::new(&foam, 1e-3, 0.05, 0.3, 1.0, Box::new(drag));
        let mut v = vec![[0.0; 2]; foam.len()];
        match m.eval(&foam.pos, &mut v) {
            Err(DynamicsError::Solver(s)) => {
                assert!(
                    s.contains("not positive definite") && s.contains("bubble"),
                    "{s}"
                )
            }
            other => panic!("{other:?}"),
        }
    }
}
