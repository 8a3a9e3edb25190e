//! The linear algebra of linearly implicit integration (ROS2) under mean-field drag:
//! solves with `W = I - c J`, `J ~ -M^-1 H` the Jacobian of `v = gamma_dot y x_hat + F/N`
//! without the derivatives of the drag weights and of the affine flow (a W-method needs
//! only an approximation; its order does not depend on it).
//!
//! Boundary bubbles have prescribed velocities, so their rows of `J` vanish and `W x = b`
//! gives `x_B = b_B`. Multiplying the interior rows by `M = diag(N_i)` leaves the symmetric
//! system `(M + c H)_II x_I = M_I b_I - c H_IB b_B`, solved by a sparse LDL^T factorisation
//! (faer) over the pattern of every interior candidate pair (explicit zeros for pairs not in
//! contact), so the symbolic factorisation is redone only when the neighbour list is.
//! `M + c H` is positive definite near a stable equilibrium; where it is not (an event
//! under way, a long step), the factorisation or the step fails and the integrator shortens
//! the step. An interior bubble without any contact has `J = 0`: its row is the identity.

use super::integrate::{LinearlyImplicit, V2};
use super::{DynamicsError, Model};
use crate::model::contacts::NeighbourList;
use crate::model::forces::drag_weight;
use crate::model::hessian::{pair_block, wall_stiffness, Block};
use crate::model::Kind;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::ldlt::factor::LdltRegularization;
use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, LdltRef, SymbolicCholesky};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};

/// `(M + c H)_II`: pattern, symbolic and numeric factor, and the boundary couplings of the
/// last `prepare`.
pub struct ImplicitMeanField {
    /// `NeighbourList::builds()` of the list the pattern was made from.
    list_build: u64,
    /// Interior rank of each bubble (`u32::MAX` for boundary bubbles).
    rank: Vec<u32>,
    pattern: SymbolicSparseColMat<usize>,
    symbolic: SymbolicCholesky<usize>,
    values: Vec<f64>,
    factor: Vec<f64>,
    factor_scratch: MemBuffer,
    solve_scratch: MemBuffer,
    /// Value slots `(xx, yx, yy)` of each interior bubble's diagonal block.
    diag_pos: Vec<[usize; 3]>,
    /// Value slots `(xx, yx, xy, yy)` of each candidate pair between interior bubbles
    /// (rows of the second bubble, columns of the first).
    pair_pos: Vec<[usize; 4]>,
    /// `M_i` of each interior rank.
    m: Vec<f64>,
    /// `(interior rank, boundary bubble, block of the pair)` of contacts with the plates'
    /// bubbles, for the right-hand side.
    coupling: Vec<(u32, u32, Block)>,
    c: f64,
    rhs: Mat<f64>,
    ready: bool,
}

impl ImplicitMeanField {
    fn new(kinds: &[Kind], list: &NeighbourList) -> Result<ImplicitMeanField, DynamicsError> {
        let mut rank = vec![u32::MAX; kinds.len()];
        let mut m = 0usize;
        for (i, k) in kinds.iter().enumerate() {
            if *k == Kind::Interior {
                rank[i] = m as u32;
                m += 1;
            }
        }
        // lower triangle, column by column: (row, slot tag)
        let mut cols: Vec<Vec<(usize, Tag)>> = (0..2 * m).map(|_| Vec::new()).collect();
        for a in 0..m {
            cols[2 * a].push((2 * a, Tag::Diag(a, 0)));
            cols[2 * a].push((2 * a + 1, Tag::Diag(a, 1)));
            cols[2 * a + 1].push((2 * a + 1, Tag::Diag(a, 2)));
        }
        for p in 0..list.len() {
            let (i, j) = list.pair(p);
            let (a, b) = (rank[i as usize], rank[j as usize]);
            if a == u32::MAX || b == u32::MAX {
                continue;
            }
            let (a, b) = (a as usize, b as usize);
            for (k, (row, col)) in [
                (2 * b, 2 * a),
                (2 * b + 1, 2 * a),
                (2 * b, 2 * a + 1),
                (2 * b + 1, 2 * a + 1),
            ]
            .into_iter()
            .enumerate()
            {
                cols[col].push((row, Tag::Pair(p, k)));
            }
        }
        let mut col_ptr = Vec::with_capacity(2 * m + 1);
        let mut row_idx = Vec::new();
        let mut diag_pos = vec![[0; 3]; m];
        let mut pair_pos = vec![[usize::MAX; 4]; list.len()];
        col_ptr.push(0);
        for col in cols.iter_mut() {
            col.sort_unstable_by_key(|e| e.0);
            for &(row, tag) in col.iter() {
                match tag {
                    Tag::Diag(a, k) => diag_pos[a][k] = row_idx.len(),
                    Tag::Pair(p, k) => pair_pos[p][k] = row_idx.len(),
                }
                row_idx.push(row);
            }
            col_ptr.push(row_idx.len());
        }
        let pattern = SymbolicSparseColMat::new_checked(2 * m, 2 * m, col_ptr, None, row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern.as_ref(),
            Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| DynamicsError::Solver(format!("symbolic LDLT: {e:?}")))?;
        Ok(ImplicitMeanField {
            list_build: list.builds(),
            values: vec![0.0; pattern.row_idx().len()],
            factor: vec![0.0; symbolic.len_val()],
            factor_scratch: MemBuffer::new(
                symbolic.factorize_numeric_ldlt_scratch::<f64>(Par::Seq, Default::default()),
            ),
            solve_scratch: MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)),
            rank,
            pattern,
            symbolic,
            diag_pos,
            pair_pos,
            m: vec![0.0; m],
            coupling: Vec::new(),
            c: 0.0,
            rhs: Mat::zeros(2 * m, 1),
            ready: false,
        })
    }
}

#[derive(Clone, Copy)]
enum Tag {
    Diag(usize, usize),
    Pair(usize, usize),
}

impl LinearlyImplicit for Model {
    fn prepare(&mut self, y: &[V2], c: f64) -> Result<(), DynamicsError> {
        let Some(law) = self.dissipation.as_mean_field() else {
            return Err(DynamicsError::Solver(
                "the ros2 integrator needs mean-field dissipation".into(),
            ));
        };
        let shift = self.shear_since(y, self.nlist.reference());
        self.nlist.update_sheared(y, &self.radii, &self.bx, shift);
        let stale = self
            .implicit
            .as_ref()
            .is_none_or(|s| s.list_build != self.nlist.builds());
        if stale {
            self.implicit = Some(Box::new(ImplicitMeanField::new(&self.kinds, &self.nlist)?));
        }
        let w = self.implicit.as_mut().expect("built above");
        w.ready = false;
        w.c = c;
        w.values.iter_mut().for_each(|v| *v = 0.0);
        w.coupling.clear();
        let (kinds, radii, bx, list) = (&self.kinds, &self.radii, &self.bx, &self.nlist);
        let mut n_drag = vec![0.0; kinds.len()];
        let mut h_diag = vec![[0.0; 3]; kinds.len()];
        for p in 0..list.len() {
            let (i, j) = list.pair(p);
            let (iu, ju) = (i as usize, j as usize);
            let d = bx.separation(y[iu], y[ju]);
            let Some(b) = pair_block(d[0], d[1], list.sum_r()[p], list.stiffness()[p]) else {
                continue;
            };
            let overlap = list.sum_r()[p] - (d[0] * d[0] + d[1] * d[1]).sqrt();
            let wt = drag_weight(overlap, self.drag_ramp);
            for q in [iu, ju] {
                n_drag[q] += wt;
                for k in 0..3 {
                    h_diag[q][k] += b[k];
                }
            }
            match (w.rank[iu] != u32::MAX, w.rank[ju] != u32::MAX) {
                (true, true) => {
                    let s = w.pair_pos[p];
                    // the off-diagonal block of H is -b: W gets -c b
                    for (k, v) in [b[0], b[1], b[1], b[2]].into_iter().enumerate() {
                        w.values[s[k]] = -c * v;
                    }
                }
                (true, false) => w.coupling.push((w.rank[iu], j, b)),
                (false, true) => w.coupling.push((w.rank[ju], i, b)),
                (false, false) => {}
            }
        }
        for i in 0..kinds.len() {
            let a = w.rank[i];
            if a == u32::MAX {
                continue;
            }
            let a = a as usize;
            let kw = wall_stiffness(y[i][1], radii[i], bx.ly);
            if kw > 0.0 {
                let r = radii[i];
                let depth = (r - y[i][1]).max(y[i][1] - (bx.ly - r));
                n_drag[i] += drag_weight(depth, self.drag_ramp);
                h_diag[i][2] += kw;
            }
            let n = super::mean_field::resistance(n_drag[i], law.floor, law.background_drag);
            let m = if n > 0.0 { n } else { 1.0 };
            w.m[a] = m;
            let s = w.diag_pos[a];
            w.values[s[0]] = m + c * h_diag[i][0];
            w.values[s[1]] = c * h_diag[i][1];
            w.values[s[2]] = m + c * h_diag[i][2];
        }
        let a = SparseColMatRef::new(w.pattern.as_ref(), &w.values);
        w.symbolic
            .factorize_numeric_ldlt(
                &mut w.factor,
                a,
                Side::Lower,
                LdltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut w.factor_scratch),
                Default::default(),
            )
            .map_err(|e| DynamicsError::Solver(format!("LDLT of M + cH failed: {e:?}")))?;
        if w.factor.iter().any(|v| !v.is_finite()) {
            return Err(DynamicsError::Solver("M + cH is singular".into()));
        }
        w.ready = true;
        Ok(())
    }

    fn solve(&mut self, b: &mut [V2]) -> Result<(), DynamicsError> {
        let w = match self.implicit.as_mut() {
            Some(w) if w.ready => w,
            _ => return Err(DynamicsError::Solver("solve before prepare".into())),
        };
        for (i, &a) in w.rank.iter().enumerate() {
            if a != u32::MAX {
                let a = a as usize;
                w.rhs[(2 * a, 0)] = w.m[a] * b[i][0];
                w.rhs[(2 * a + 1, 0)] = w.m[a] * b[i][1];
            }
        }
        // H_IB = -block: the known boundary rows move to the right-hand side as +c block b_B
        for &(a, q, blk) in &w.coupling {
            let (a, bq) = (a as usize, b[q as usize]);
            w.rhs[(2 * a, 0)] += w.c * (blk[0] * bq[0] + blk[1] * bq[1]);
            w.rhs[(2 * a + 1, 0)] += w.c * (blk[1] * bq[0] + blk[2] * bq[1]);
        }
        LdltRef::new(&w.symbolic, &w.factor).solve_in_place_with_conj(
            Conj::No,
            w.rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut w.solve_scratch),
        );
        for (i, &a) in w.rank.iter().enumerate() {
            if a != u32::MAX {
                let a = a as usize;
                b[i] = [w.rhs[(2 * a, 0)], w.rhs[(2 * a + 1, 0)]];
            }
        }
        if b.iter().any(|v| !(v[0].is_finite() && v[1].is_finite())) {
            return Err(DynamicsError::Solver(
                "the solve with M + cH is not finite".into(),
            ));
        }
        Ok(())
    }
}
