//! The linear algebra of the linearly implicit integrators (Rosenbrock-W, MODEL.md §6), for both
//! drag forms: solves with `W = I - c T`, `T` standing in for the Jacobian `-M^-1 H` of the
//! equations of motion `M (v - v_flow) = F`.
//!
//! `M` is the drag matrix ([`Resistance`]): mean-field `diag(N~_i + eps)`, local the weighted
//! overlap-network Laplacian with the plate weights, the floor and `eps` on its diagonal.
//! `T = -M^-1 H` with the Hessian `H` of `E + E_wall` when `M + c H` is positive definite
//! (its Cholesky factorisation succeeds), and otherwise `T = -M^-1 K` with the normal
//! contact stiffness `K = sum_pairs k_ij n_ij n_ij^T` (plus `1/R_i` in `yy` for a wall): the
//! Hessian without its tangential part `-(k delta / d)(I - n n^T)`, which is negative for
//! compressed contacts and makes `H` indefinite during events, so `M + c K` is symmetric
//! positive definite for every `c > 0`. A W-method's order does not depend on the choice;
//! `H` is the better one where it can be had: along the soft modes of an event the
//! tangential part is what makes them soft, and with `K` alone the steps through the slow
//! events of low rates were 1.3-1.5x more (144 bubbles, rates 1e-5 and 1e-6, BENCHMARKS.md).
//! The derivatives of the drag weights and of the affine flow are left out of `T`.
//!
//! A contact the step is expected to make (the pair overlaps at `y + ahead`, not at `y`)
//! enters `T` with its stiffness at `y + ahead` and no drag: without it, the stiffness of a
//! contact that forms inside a step is missing from `T`, the step is as unstable in that
//! contact as an explicit one (`h k / N ~ 15` at rate 1e-5), and it is rejected.
//!
//! Boundary bubbles have prescribed velocities, so their rows of `T` vanish and `W x = b`
//! gives `x_B = b_B`; multiplying the interior rows by `M` leaves
//! `(M + c H)_II x_I = M_II b_I + c B_IB b_B` (`B_IB` the pair blocks of contacts with plate
//! bubbles: `H_IB = -B_IB`). The pattern holds every interior candidate pair (explicit zeros
//! for pairs not in contact), so the symbolic factorisation is redone only when the
//! neighbour list is. Under local drag a floating component (no path to a plate, no floor,
//! no background drag) leaves `M` singular on its mean motion, where `H` vanishes too: `M`
//! gets one unit of drag on each of its bubbles there, which changes `T` only on those
//! bubbles (its translation stays a zero mode of `T`, as of `J`).

use super::integrate::{LinearlyImplicit, V2};
use super::{DynamicsError, Model};
use crate::model::contacts::NeighbourList;
use crate::model::forces::{drag_floor, drag_weight};
use crate::model::hessian::{normal_block, pair_block, wall_stiffness, Block};
use crate::model::Kind;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, Par, Side};

/// Interior bubbles from which the factorisation is supernodal.
const SUPERNODAL_FROM: usize = 500;

/// The drag matrix of a dissipation law: `M (v - v_flow) = F` with `M = D + sum_contacts
/// w_ij P_ij + plates`, `P_ij = (e_i - e_j)(e_i - e_j)^T` when the drag acts between the
/// bubbles (`pairwise`, local) and `e_i e_i^T + e_j e_j^T` when each bubble's acts against
/// the flow (mean-field), `D` the floor and the background drag; without `contacts` the
/// sum is absent and `M = D` (constant drag).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resistance {
    /// The contact drag acts between the two bubbles, `P_ij = (e_i - e_j)(e_i - e_j)^T` (local),
    /// rather than each bubble's against the flow (mean-field).
    pub pairwise: bool,
    /// The contacts' drag weights enter `M`.
    pub contacts: bool,
    /// `eps` (`dynamics.background_drag`).
    pub background_drag: f64,
    /// `dynamics.drag_floor`.
    pub floor: bool,
}

/// What stands beside `c H` in an [`ImplicitMatrix`]: the drag matrix of a dissipation form
/// (the integrators' `W`), or a diagonal shift per bubble (Newton's method on `E`).
#[derive(Debug, Clone, Copy)]
pub enum Mass<'a> {
    /// A dissipation law's drag matrix `M`: `W = M + c H` of the Rosenbrock-W integrators.
    Drag(Resistance),
    /// `shift[i]` on bubble i's diagonal; a bubble not `rigid` (off the rigid network) has
    /// instead each eigenvalue of its diagonal block below `shift[i]` raised to it; a pair open by less than `near` enters with its
    /// normal stiffness (a contact at the kink of the energy, see `protocol::continuation`).
    Shift {
        /// The shift added to each bubble's diagonal block (units of stiffness, F0/⟨R⟩).
        shift: &'a [f64],
        /// Per bubble, whether it is on the rigid network (else its block is lifted).
        rigid: &'a [bool],
        /// A gap (units ⟨R⟩): an open pair whose separation is below `R_i + R_j + near` enters
        /// with its normal stiffness.
        near: f64,
    },
}

/// `M + c H` (or `M + c K`) over the interior bubbles: pattern, symbolic and numeric
/// factor, `M` and the boundary couplings of the last `prepare`.
pub struct ImplicitMatrix {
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
    /// The diagonal of `M` at each interior rank.
    m_diag: Vec<f64>,
    /// `(bubble i, bubble j, w)`: the off-diagonal `-w` of `M` between interior bubbles
    /// (local drag).
    m_pairs: Vec<(u32, u32, f64)>,
    /// `(interior rank, boundary bubble, block of the pair)` of contacts with the plates'
    /// bubbles, for the right-hand side.
    coupling: Vec<(u32, u32, Block)>,
    c: f64,
    rhs: Mat<f64>,
    ready: bool,
    /// Per bubble: total drag weight, weight outside the interior network (plates, plate
    /// bubbles), `K`'s diagonal block; per rank the union-find parent and whether the
    /// component is anchored.
    weight: Vec<f64>,
    outside: Vec<f64>,
    k_diag: Vec<Block>,
    parent: Vec<u32>,
    anchored: Vec<bool>,
}

impl ImplicitMatrix {
    fn new(kinds: &[Kind], list: &NeighbourList) -> Result<ImplicitMatrix, DynamicsError> {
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
            // the lower triangle: rows of the higher rank
            let (a, b) = (a.min(b) as usize, a.max(b) as usize);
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
        // supernodal from 500 interior bubbles: measured at 900, a factorisation 1,049 ->
        // 724 us and a solve 65 -> 101 us (at 2,500: 5.0 -> 2.4 ms), where faer's own choice
        // is simplicial
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if m >= SUPERNODAL_FROM {
                SupernodalThreshold::FORCE_SUPERNODAL
            } else {
                SupernodalThreshold::AUTO
            },
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(pattern.as_ref(), Side::Lower, Default::default(), params)
                .map_err(|e| {
                    DynamicsError::Solver(format!("symbolic Cholesky of M + cK: {e:?}"))
                })?;
        let n = kinds.len();
        Ok(ImplicitMatrix {
            list_build: list.builds(),
            values: vec![0.0; pattern.row_idx().len()],
            factor: vec![0.0; symbolic.len_val()],
            factor_scratch: MemBuffer::new(
                symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
            ),
            solve_scratch: MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq)),
            rank,
            pattern,
            symbolic,
            diag_pos,
            pair_pos,
            m_diag: vec![0.0; m],
            m_pairs: Vec::new(),
            coupling: Vec::new(),
            c: 0.0,
            rhs: Mat::zeros(2 * m, 1),
            ready: false,
            weight: vec![0.0; n],
            outside: vec![0.0; n],
            k_diag: vec![[0.0; 3]; n],
            parent: Vec::with_capacity(m),
            anchored: Vec::with_capacity(m),
        })
    }

    /// The values of `M + c H` at `y` (`tangential`), or of `M + c K` (see the module doc).
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        &mut self,
        y: &[V2],
        ahead: Option<&[V2]>,
        radii: &[f64],
        bx: &crate::model::geometry::SimBox,
        list: &NeighbourList,
        drag_ramp: f64,
        mass: Mass,
        c: f64,
        tangential: bool,
    ) {
        let (law, near) = match mass {
            Mass::Drag(law) => (law, 0.0),
            // no drag: the shift alone on the diagonal
            Mass::Shift { near, .. } => (
                Resistance {
                    pairwise: false,
                    contacts: true,
                    background_drag: 0.0,
                    floor: false,
                },
                near,
            ),
        };
        self.ready = false;
        self.c = c;
        self.values.iter_mut().for_each(|v| *v = 0.0);
        self.coupling.clear();
        self.m_pairs.clear();
        self.weight.iter_mut().for_each(|w| *w = 0.0);
        self.outside.iter_mut().for_each(|w| *w = 0.0);
        self.k_diag.iter_mut().for_each(|b| *b = [0.0; 3]);
        let m = self.m_diag.len();
        self.parent.clear();
        self.parent.extend(0..m as u32);
        for p in 0..list.len() {
            let (i, j) = list.pair(p);
            let (iu, ju) = (i as usize, j as usize);
            let d = bx.separation(y[iu], y[ju]);
            let (sum_r, k) = (list.sum_r()[p], list.stiffness()[p]);
            let block = if tangential {
                pair_block(d[0], d[1], sum_r, k)
            } else {
                normal_block(d[0], d[1], sum_r, k)
            };
            let (b, w) = match block {
                Some(b) if law.contacts => {
                    let overlap = sum_r - (d[0] * d[0] + d[1] * d[1]).sqrt();
                    (b, drag_weight(overlap, drag_ramp))
                }
                Some(b) => (b, 0.0),
                None if near > 0.0 => match normal_block(d[0], d[1], sum_r + near, k) {
                    Some(b) => (b, 0.0),
                    None => continue,
                },
                None => {
                    // a contact the step is expected to make: its stiffness in T already
                    // (no drag yet)
                    let Some(ahead) = ahead else {
                        continue;
                    };
                    let (ai, aj) = (ahead[iu], ahead[ju]);
                    let at = |p: V2, a: V2| [p[0] + a[0], p[1] + a[1]];
                    let e = bx.separation(at(y[iu], ai), at(y[ju], aj));
                    match normal_block(e[0], e[1], sum_r, k) {
                        Some(b) => (b, 0.0),
                        None => continue,
                    }
                }
            };
            for q in [iu, ju] {
                self.weight[q] += w;
                for e in 0..3 {
                    self.k_diag[q][e] += b[e];
                }
            }
            let (ra, rb) = (self.rank[iu], self.rank[ju]);
            match (ra != u32::MAX, rb != u32::MAX) {
                (true, true) => {
                    let s = self.pair_pos[p];
                    // the off-diagonal block of K is -b: W gets -c b, and -w from M
                    let between = if law.pairwise { w } else { 0.0 };
                    for (e, v) in [b[0], b[1], b[1], b[2]].into_iter().enumerate() {
                        let diagonal = e == 0 || e == 3;
                        self.values[s[e]] = -c * v - if diagonal { between } else { 0.0 };
                    }
                    if law.pairwise && w > 0.0 {
                        self.m_pairs.push((i, j, w));
                        let (x, z) = (find(&mut self.parent, ra), find(&mut self.parent, rb));
                        if x != z {
                            self.parent[x.max(z) as usize] = x.min(z);
                        }
                    }
                }
                (true, false) => {
                    self.outside[iu] += w;
                    self.coupling.push((ra, j, b));
                }
                (false, true) => {
                    self.outside[ju] += w;
                    self.coupling.push((rb, i, b));
                }
                (false, false) => {}
            }
        }
        for (i, &a) in self.rank.iter().enumerate() {
            if a == u32::MAX {
                continue;
            }
            let kw = wall_stiffness(y[i][1], radii[i], bx.ly);
            if kw > 0.0 && bx.has_plates() {
                let r = radii[i];
                let depth = (r - y[i][1]).max(y[i][1] - (bx.ly - r));
                let w = if law.contacts {
                    drag_weight(depth, drag_ramp)
                } else {
                    0.0
                };
                self.weight[i] += w;
                self.outside[i] += w;
                self.k_diag[i][2] += kw;
            }
            let n = self.weight[i];
            let lift = if law.floor { drag_floor(n) } else { 0.0 };
            self.outside[i] += lift + law.background_drag;
            self.m_diag[a as usize] = match mass {
                Mass::Drag(_) => n + lift + law.background_drag,
                Mass::Shift { shift, .. } => shift[i],
            };
        }
        match mass {
            Mass::Shift { .. } => {}
            Mass::Drag(law) if law.pairwise => {
                self.anchored.clear();
                self.anchored.resize(m, false);
                for (i, &a) in self.rank.iter().enumerate() {
                    if a != u32::MAX && self.outside[i] > 0.0 {
                        let root = find(&mut self.parent, a) as usize;
                        self.anchored[root] = true;
                    }
                }
                for a in 0..m as u32 {
                    let root = find(&mut self.parent, a) as usize;
                    if !self.anchored[root] {
                        self.m_diag[a as usize] += 1.0;
                    }
                }
            }
            Mass::Drag(_) => {
                // a bubble touching nothing: T's row is zero whatever M is
                for d in self.m_diag.iter_mut().filter(|d| **d <= 0.0) {
                    *d = 1.0;
                }
            }
        }
        for (i, &a) in self.rank.iter().enumerate() {
            if a == u32::MAX {
                continue;
            }
            let (a, kd) = (a as usize, self.k_diag[i]);
            let s = self.diag_pos[a];
            let block = match mass {
                Mass::Shift { rigid, .. } if !rigid[i] => {
                    lifted([c * kd[0], c * kd[1], c * kd[2]], self.m_diag[a])
                }
                _ => [
                    self.m_diag[a] + c * kd[0],
                    c * kd[1],
                    self.m_diag[a] + c * kd[2],
                ],
            };
            self.values[s[0]] = block[0];
            self.values[s[1]] = block[1];
            self.values[s[2]] = block[2];
        }
    }

    /// With `mass`, `W^-1 b`: `b_I <- (M + c H)^-1 (M_II b_I + c B_IB b_B)`, `b_B` kept; else
    /// `b_I <- (M + c H)^-1 b_I` and `b_B <- 0`.
    fn solve_in_place(&mut self, b: &mut [V2], mass: bool) -> Result<(), DynamicsError> {
        for (i, &a) in self.rank.iter().enumerate() {
            if a != u32::MAX {
                let a = a as usize;
                let m = if mass { self.m_diag[a] } else { 1.0 };
                self.rhs[(2 * a, 0)] = m * b[i][0];
                self.rhs[(2 * a + 1, 0)] = m * b[i][1];
            }
        }
        if mass {
            for &(i, j, wt) in &self.m_pairs {
                let (i, j) = (i as usize, j as usize);
                let (a, c) = (self.rank[i] as usize, self.rank[j] as usize);
                self.rhs[(2 * a, 0)] -= wt * b[j][0];
                self.rhs[(2 * a + 1, 0)] -= wt * b[j][1];
                self.rhs[(2 * c, 0)] -= wt * b[i][0];
                self.rhs[(2 * c + 1, 0)] -= wt * b[i][1];
            }
            // H_IB = -block: the known boundary rows move to the right-hand side as
            // +c block b_B
            for &(a, q, blk) in &self.coupling {
                let (a, bq) = (a as usize, b[q as usize]);
                self.rhs[(2 * a, 0)] += self.c * (blk[0] * bq[0] + blk[1] * bq[1]);
                self.rhs[(2 * a + 1, 0)] += self.c * (blk[1] * bq[0] + blk[2] * bq[1]);
            }
        }
        LltRef::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            self.rhs.as_mut(),
            Par::Seq,
            MemStack::new(&mut self.solve_scratch),
        );
        for (i, &a) in self.rank.iter().enumerate() {
            if a != u32::MAX {
                let a = a as usize;
                b[i] = [self.rhs[(2 * a, 0)], self.rhs[(2 * a + 1, 0)]];
            } else if !mass {
                b[i] = [0.0; 2];
            }
        }
        if b.iter().any(|v| !(v[0].is_finite() && v[1].is_finite())) {
            return Err(DynamicsError::Solver(
                "the solve with M + cH is not finite".into(),
            ));
        }
        Ok(())
    }

    fn factorise(&mut self) -> Result<(), DynamicsError> {
        let a = SparseColMatRef::new(self.pattern.as_ref(), &self.values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                a,
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut self.factor_scratch),
                Default::default(),
            )
            .map_err(|e| DynamicsError::Solver(format!("Cholesky of M + cK failed: {e:?}")))?;
        self.ready = true;
        Ok(())
    }
}

/// The symmetric block `[xx, xy, yy]` with every eigenvalue below `floor` raised to it.
fn lifted([xx, xy, yy]: Block, floor: f64) -> Block {
    let mid = 0.5 * (xx + yy);
    let radius = (0.25 * (xx - yy) * (xx - yy) + xy * xy).sqrt();
    let (low, high) = (mid - radius, mid + radius);
    // the eigenvector of `low`
    let (vx, vy) = if xy != 0.0 {
        let (vx, vy) = (xy, low - xx);
        let norm = (vx * vx + vy * vy).sqrt();
        (vx / norm, vy / norm)
    } else if xx <= yy {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    // B = high (I - v v^T) + low v v^T, each eigenvalue raised
    let (l, h) = (low.max(floor), high.max(floor));
    [
        h + (l - h) * vx * vx,
        (l - h) * vx * vy,
        h + (l - h) * vy * vy,
    ]
}

#[derive(Clone, Copy)]
enum Tag {
    Diag(usize, usize),
    Pair(usize, usize),
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let up = parent[parent[a as usize] as usize];
        parent[a as usize] = up;
        a = up;
    }
    a
}

/// The matrix in `slot`, made anew when the neighbour list was rebuilt since.
fn current<'a>(
    slot: &'a mut Option<Box<ImplicitMatrix>>,
    kinds: &[Kind],
    list: &NeighbourList,
) -> Result<&'a mut ImplicitMatrix, DynamicsError> {
    if slot.as_ref().is_none_or(|s| s.list_build != list.builds()) {
        *slot = Some(Box::new(ImplicitMatrix::new(kinds, list)?));
    }
    Ok(slot.as_mut().expect("made above"))
}

impl Model {
    /// Factorises `A = H + diag(shift)` over the interior bubbles at `pos`, with `H` the
    /// Hessian of `E + E_wall` and the plate bubbles held (the images where the clock puts
    /// them at time 0), each bubble off the `rigid` network with its block lifted (see [`Mass::Shift`]):
    /// `Ok(false)` if `A` is not positive definite. Newton's method on the
    /// energy and the stability of a minimum (MODEL.md §10) rest on it. Its factor is kept apart
    /// from the integrators' `W`.
    pub fn factor_hessian(
        &mut self,
        pos: &[V2],
        shift: &[f64],
        rigid: &[bool],
        near: f64,
    ) -> Result<bool, DynamicsError> {
        self.at_time(0.0);
        let moved = self.shear_since(pos, self.nlist.reference());
        self.nlist.update_sheared(pos, &self.radii, &self.bx, moved);
        let w = current(&mut self.hessian, &self.kinds, &self.nlist)?;
        w.assemble(
            pos,
            None,
            &self.radii,
            &self.bx,
            &self.nlist,
            self.drag_ramp,
            Mass::Shift { shift, rigid, near },
            1.0,
            true,
        );
        Ok(w.factorise().is_ok())
    }

    /// `b <- A^-1 b` on the interior rows with the factor of the last
    /// [`Model::factor_hessian`]; the rows of plate bubbles are set to 0 (held).
    pub fn solve_hessian(&mut self, b: &mut [V2]) -> Result<(), DynamicsError> {
        let w = match self.hessian.as_mut() {
            Some(w) if w.ready => w,
            _ => {
                return Err(DynamicsError::Solver(
                    "Hessian solve before its factorisation".into(),
                ))
            }
        };
        w.solve_in_place(b, false)
    }
}

impl LinearlyImplicit for Model {
    /// A factorisation stays a valid `W` after contacts change and after the neighbour list
    /// is rebuilt (its pattern and ranks are its own), so it never expires.
    fn jacobian_version(&self) -> u64 {
        0
    }

    fn prepare(&mut self, t: f64, y: &[V2], ahead: &[V2], c: f64) -> Result<(), DynamicsError> {
        if self.drive().plate.is_some() {
            return Err(DynamicsError::Solver(
                "the linearly implicit integrators have no Jacobian for a force-driven plate"
                    .into(),
            ));
        }
        self.at_time(t);
        let law = self.dissipation.resistance();
        let shift = self.shear_since(y, self.nlist.reference());
        self.nlist.update_sheared(y, &self.radii, &self.bx, shift);
        let w = current(&mut self.implicit, &self.kinds, &self.nlist)?;
        for tangential in [true, false] {
            w.assemble(
                y,
                Some(ahead),
                &self.radii,
                &self.bx,
                &self.nlist,
                self.drag_ramp,
                Mass::Drag(law),
                c,
                tangential,
            );
            match w.factorise() {
                Err(_) if tangential => continue,
                done => return done,
            }
        }
        unreachable!("the second pass returns")
    }

    fn solve(&mut self, b: &mut [V2]) -> Result<(), DynamicsError> {
        let w = match self.implicit.as_mut() {
            Some(w) if w.ready => w,
            _ => return Err(DynamicsError::Solver("solve before prepare".into())),
        };
        w.solve_in_place(b, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Dissipation, LocalDrag, LocalSolver, MeanField};
    use crate::model::forces::tests::random_foam;
    use crate::model::geometry::SimBox;
    use crate::model::hessian;
    use crate::model::Foam;

    /// A random overlapping foam between plates (every fifth bubble on a plate) with a wide
    /// drag ramp, so that weights, the floor and plate contacts all enter `M`; and a
    /// floating pair far above it (for the local form's anchoring).
    fn foam(seed: u64) -> Foam {
        let (mut pos, mut radii, bx) = random_foam(40, seed);
        let bx = SimBox::new(bx.lx, bx.ly + 12.0);
        pos.extend([[3.0, bx.ly - 4.0], [4.5, bx.ly - 4.0]]);
        radii.extend([1.0, 0.8]);
        let kinds = (0..pos.len())
            .map(|i| match i % 5 {
                0 if i < 40 => Kind::Bottom,
                1 if i < 40 => Kind::Top,
                _ => Kind::Interior,
            })
            .collect();
        Foam {
            bx,
            pos,
            radii,
            kinds,
        }
    }

    /// Solves the dense symmetric system `a x = b` by Cholesky; `None` if `a` is not
    /// positive definite.
    fn dense_cholesky_solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
        let n = b.len();
        let mut l = vec![vec![0.0; n]; n];
        for j in 0..n {
            let d = a[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
            if d <= 0.0 {
                return None;
            }
            l[j][j] = d.sqrt();
            for i in j + 1..n {
                l[i][j] = (a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / l[j][j];
            }
        }
        let mut z = b.to_vec();
        for i in 0..n {
            z[i] = (z[i] - (0..i).map(|k| l[i][k] * z[k]).sum::<f64>()) / l[i][i];
        }
        for i in (0..n).rev() {
            z[i] = (z[i] - (i + 1..n).map(|k| l[k][i] * z[k]).sum::<f64>()) / l[i][i];
        }
        Some(z)
    }

    /// `W^-1 b` written out densely: `x_B = b_B`, `(M + c S)_II x_I = M_II b_I - c S_IB b_B`
    /// with `S` the Hessian `H` where `M + c H` is positive definite, else the normal
    /// stiffness `K`; `M` built from its definition (weights, plates, floor, floating
    /// components anchored by one unit of drag).
    fn dense_w_solve(
        f: &Foam,
        ramp: f64,
        law: Resistance,
        c: f64,
        b: &[[f64; 2]],
    ) -> Vec<[f64; 2]> {
        let n = f.len();
        let mut list = NeighbourList::new(0.3, 1.0);
        list.build(&f.pos, &f.radii, &f.bx);
        let h = hessian::dense(&f.pos, &f.radii, &f.kinds, &f.bx, &list);
        let mut k = vec![vec![0.0; 2 * n]; 2 * n];
        let mut m = vec![vec![0.0; 2 * n]; 2 * n];
        let mut weight = vec![0.0; n];
        let mut outside = vec![0.0; n];
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                i = p[i];
            }
            i
        }
        for p in 0..list.len() {
            let (i, j) = list.pair(p);
            let (i, j) = (i as usize, j as usize);
            let d = f.bx.separation(f.pos[i], f.pos[j]);
            let Some(blk) = normal_block(d[0], d[1], list.sum_r()[p], list.stiffness()[p]) else {
                continue;
            };
            let mat = [[blk[0], blk[1]], [blk[1], blk[2]]];
            for a in 0..2 {
                for e in 0..2 {
                    k[2 * i + a][2 * i + e] += mat[a][e];
                    k[2 * j + a][2 * j + e] += mat[a][e];
                    k[2 * i + a][2 * j + e] -= mat[a][e];
                    k[2 * j + a][2 * i + e] -= mat[a][e];
                }
            }
            let w = drag_weight(list.sum_r()[p] - (d[0] * d[0] + d[1] * d[1]).sqrt(), ramp);
            weight[i] += w;
            weight[j] += w;
            let both = f.kinds[i] == Kind::Interior && f.kinds[j] == Kind::Interior;
            if both && law.pairwise {
                for a in 0..2 {
                    m[2 * i + a][2 * j + a] -= w;
                    m[2 * j + a][2 * i + a] -= w;
                }
                let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                parent[ri.max(rj)] = ri.min(rj);
            } else if !both {
                outside[i] += w;
                outside[j] += w;
            }
        }
        for i in 0..n {
            if f.kinds[i] != Kind::Interior {
                continue;
            }
            let kw = hessian::wall_stiffness(f.pos[i][1], f.radii[i], f.bx.ly);
            k[2 * i + 1][2 * i + 1] += kw;
            if kw > 0.0 {
                let r = f.radii[i];
                let depth = (r - f.pos[i][1]).max(f.pos[i][1] - (f.bx.ly - r));
                weight[i] += drag_weight(depth, ramp);
                outside[i] += drag_weight(depth, ramp);
            }
            let lift = if law.floor {
                drag_floor(weight[i])
            } else {
                0.0
            };
            outside[i] += lift + law.background_drag;
        }
        let mut anchored = vec![false; n];
        for i in 0..n {
            if f.kinds[i] == Kind::Interior && outside[i] > 0.0 {
                let r = root(&mut parent, i);
                anchored[r] = true;
            }
        }
        for i in 0..n {
            if f.kinds[i] != Kind::Interior {
                continue;
            }
            let lift = if law.floor {
                drag_floor(weight[i])
            } else {
                0.0
            };
            let mut d = weight[i] + lift + law.background_drag;
            let floating = law.pairwise && !anchored[root(&mut parent, i)];
            if floating || (!law.pairwise && d <= 0.0) {
                d += 1.0;
            }
            m[2 * i][2 * i] += d;
            m[2 * i + 1][2 * i + 1] += d;
        }
        let interior: Vec<usize> = (0..2 * n)
            .filter(|&r| f.kinds[r / 2] == Kind::Interior)
            .collect();
        let bf = b.as_flattened();
        let solve_with = |s: &[Vec<f64>]| {
            let a: Vec<Vec<f64>> = interior
                .iter()
                .map(|&r| interior.iter().map(|&q| m[r][q] + c * s[r][q]).collect())
                .collect();
            let rhs: Vec<f64> = interior
                .iter()
                .map(|&r| {
                    let mb: f64 = interior.iter().map(|&q| m[r][q] * bf[q]).sum();
                    let sb: f64 = (0..2 * n)
                        .filter(|q| f.kinds[q / 2] != Kind::Interior)
                        .map(|q| s[r][q] * bf[q])
                        .sum();
                    mb - c * sb
                })
                .collect();
            dense_cholesky_solve(&a, &rhs)
        };
        let x_i = solve_with(&h)
            .or_else(|| solve_with(&k))
            .expect("M + cK is SPD");
        let mut x = b.to_vec();
        for (&r, v) in interior.iter().zip(x_i) {
            x[r / 2][r % 2] = v;
        }
        x
    }

    /// The sparse `W` solve of both forms against the dense formula, with the floor on and
    /// off, for a short step (where `M + c H` is positive definite) and a long one.
    #[test]
    fn w_solves_are_the_dense_formula() {
        let ramp = 0.05;
        for seed in 0..3 {
            let f = foam(seed);
            let n = f.len();
            let b: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    [
                        ((i * 7) % 11) as f64 / 11.0 - 0.5,
                        ((i * 3) % 5) as f64 / 5.0,
                    ]
                })
                .collect();
            for pairwise in [false, true] {
                for floor in [true, false] {
                    for c in [0.2, 40.0] {
                        let law: Box<dyn Dissipation + Send> = if pairwise {
                            let mut d = LocalDrag::new(LocalSolver::Cholesky, 1e-12);
                            d.floor = floor;
                            Box::new(d)
                        } else {
                            Box::new(MeanField {
                                floor,
                                ..MeanField::default()
                            })
                        };
                        let r = law.resistance();
                        let mut m = Model::new(&f, 0.0, ramp, 0.3, 1.0, law);
                        let zero = vec![[0.0; 2]; n];
                        m.prepare(0.0, &f.pos, &zero, c).unwrap();
                        let mut x = b.clone();
                        m.solve(&mut x).unwrap();
                        let expect = dense_w_solve(&f, ramp, r, c, &b);
                        let scale = expect.iter().flatten().fold(1.0f64, |s, v| s.max(v.abs()));
                        let gap = x
                            .iter()
                            .flatten()
                            .zip(expect.iter().flatten())
                            .fold(0.0f64, |g, (a, e)| g.max((a - e).abs()));
                        assert!(
                            gap < 1e-10 * scale,
                            "seed {seed} pairwise {pairwise} floor {floor} c {c}: {gap:e}"
                        );
                    }
                }
            }
        }
    }

    /// A pair the step is expected to close enters `T` with its normal stiffness: with
    /// `ahead` bringing two free bubbles into contact, `W^-1` damps their approach; with
    /// none, `T = 0` and `W^-1 = I`.
    #[test]
    fn a_contact_ahead_enters_w() {
        let f = Foam {
            bx: SimBox::new(30.0, 30.0),
            pos: vec![[10.0, 15.0], [12.1, 15.0]],
            radii: vec![1.0, 1.0],
            kinds: vec![Kind::Interior; 2],
        };
        let mut m = Model::new(&f, 0.0, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
        let b = vec![[1.0, 0.0], [-1.0, 0.0]];
        let c = 2.0;
        for (ahead, expect) in [(0.0, 1.0), (0.1, 1.0 / (1.0 + 2.0 * c * 0.5))] {
            let a = vec![[ahead, 0.0], [-ahead, 0.0]];
            m.prepare(0.0, &f.pos, &a, c).unwrap();
            let mut x = b.clone();
            m.solve(&mut x).unwrap();
            // relative mode: (1 + c 2k / M) x = b with k = 1/2, M = 1 (the floor)
            assert!(
                (x[0][0] - expect).abs() < 1e-14,
                "ahead {ahead}: {:?}",
                x[0]
            );
            assert!((x[0][0] + x[1][0]).abs() < 1e-14 && x[0][1].abs() < 1e-14);
        }
    }
}
