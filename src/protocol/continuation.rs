//! Following a stable branch of minima of `E + E_wall` in strain (MODEL.md §10): the
//! quasistatic foam between instabilities, by Newton's method on the energy.
//!
//! A minimum `y*(gamma)` of the interior positions with the plate bubbles (or the
//! Lees–Edwards images) placed by the strain satisfies `F(y*, gamma) = 0`. Along a stable
//! branch the Hessian `H` of the interior bubbles is positive definite and `dy*/dgamma = t`,
//! `H t = dF/dgamma` (at fixed interior positions; a finite difference of one force
//! evaluation). A step of strain `d` from a minimum is predicted by the tangent, `y + d t`,
//! and corrected by Newton's method, `A delta = F`, `A = H + D`, with an energy line search.
//!
//! `D` shifts the diagonal: by `10 force_tol` on the bubbles of the rigid network (the
//! 3-core of the contact graph, walls and plate bubbles counted as neighbours). The other
//! interior bubbles, the rattlers, whose contacts at a minimum are at zero overlap and
//! whose Hessian blocks are singular or (a compressed contact's tangential part) slightly
//! negative, keep their couplings to the network in `A` but have their own diagonal blocks
//! lifted to be positive definite (every eigenvalue below [`RATTLER_SHIFT`] raised to it):
//! Newton moves them mostly by their own blocks, the network by its Hessian, and the two
//! converge together. So a factorisation of `A` succeeds at a minimum
//! of the rigid network, and fails where `H` of that network is not positive definite.
//!
//! A step is *certified* (it stayed on the branch) when Newton converges to the force
//! tolerance from the prediction in at most [`MAX_NEWTON`] iterations, the factorisation
//! at the end succeeding, no correction moving a bubble of the network farther than
//! [`TRUST`], and the energy falling at every iteration. Where that fails an instability
//! lies between the last certified strain and the step's end, or the branch has a kink
//! that Newton did not get across (the caller tells them apart with the dynamics). The
//! smallest eigenvalue `lambda` of `A` (inverse iteration with the factor, warm-started)
//! is tracked along the branch: at a saddle-node it vanishes as `sqrt(gamma_c - gamma)`,
//! so two values predict `gamma_c`, and a step never reaches past half the distance to
//! it. The last certified strain and the first failed one bracket an instability, which
//! [`Branch::locate`] narrows to the resolution by bisection.

use crate::dynamics::integrate::V2;
use crate::dynamics::{DynamicsError, Model};
use crate::model::Kind;
use serde::{Deserialize, Serialize};

/// Newton iterations allowed for a certified step.
pub const MAX_NEWTON: usize = 12;

/// A Newton correction that moves a bubble farther than this (units `<R>`) left the
/// branch (an event moves bubbles by a good part of a radius).
pub const TRUST: f64 = 0.02;

/// A rattler's diagonal block in `A` has every eigenvalue below this raised to it (units
/// `F0 / <R>`; a contact's stiffness is `k ~ 1/2`).
pub const RATTLER_SHIFT: f64 = 0.05;

/// The Levenberg shifts tried for a Newton step where `A` is not positive definite (units
/// `F0 / <R>`, below a contact's stiffness: larger ones only walk away from the branch).
const LEVENBERG: [f64; 2] = [1e-3, 1e-2];

/// A pair open by less than this (units `<R>`) enters Newton's Hessian with its normal
/// stiffness: where the branch makes or breaks a contact the energy has a kink, and the
/// Hessian of the side without it may not be positive definite where the minimum is on
/// the side with it.
pub const NEAR_GAP: f64 = 1e-4;

/// A rattler's force may reach this many times the force tolerance at a minimum: at 100
/// its overlaps (`~ 2e-4`) moved an instability of the network by `1e-5` of strain (144
/// bubbles).
pub const RATTLER_FORCES: f64 = 10.0;

/// Inverse iterations per estimate of the smallest eigenvalue.
const EIGEN_ITERATIONS: usize = 3;

/// Relative finite-difference step of the strain for the tangent.
const TANGENT_STEP: f64 = 1e-7;

/// What the saddle-node prediction remembers of a branch; saved in checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct BranchState {
    /// The last two `(strain, lambda)` of the branch, older first.
    pub lambdas: Vec<(f64, f64)>,
    /// The eigenvector estimate of the smallest eigenvalue (warm start).
    pub eigenvector: Vec<V2>,
}

/// Work done following a branch, counted since the follower was built.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Work {
    /// Newton iterations (one solve with the factor of `A` each).
    pub newton_iterations: u64,
    /// Evaluations of the interactions (forces and energy) at a configuration.
    pub force_evaluations: u64,
    /// Attempted factorisations of `A` (those with a Levenberg shift included).
    pub factorisations: u64,
}

/// How a branch was followed towards a target strain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Followed {
    /// The branch reaches the target; the state is its minimum there.
    Reached,
    /// The step from the last certified minimum, at `strain`, to `tried` failed: an
    /// instability lies between, or the branch has a kink Newton did not get across.
    Stuck {
        /// Strain of the last certified minimum, where the state is left.
        strain: f64,
        /// Strain the failed step aimed at.
        tried: f64,
    },
    /// The state followed from is no minimum to be certified.
    Unrelaxed,
}

/// The branch follower with its scratch space (sized on first use).
#[derive(Debug, Clone, Default)]
pub struct Branch {
    /// Strain within which an instability is located.
    pub resolution: f64,
    /// A minimum has no interior force above this (units F0).
    pub force_tol: f64,
    /// What the saddle-node prediction remembers (saved in checkpoints).
    pub state: BranchState,
    /// Work done so far.
    pub work: Work,
    /// The strain of the minimum whose factor of `A` the model holds, certified by the
    /// last [`Branch::follow`] (none after anything else moved the foam).
    certified: Option<f64>,
    /// The strain of a minimum certified before a checkpoint that the model, read back,
    /// no longer holds the factor of: certified again without counting the work, so a
    /// resumed run counts what an uninterrupted one does.
    reload: Option<f64>,
    shift: Vec<f64>,
    tangent: Vec<V2>,
    probe: Vec<V2>,
    start: Vec<V2>,
    origin: Vec<V2>,
    trial: Vec<V2>,
    delta: Vec<V2>,
    force: Vec<V2>,
    degree: Vec<u32>,
    offsets: Vec<u32>,
    adjacent: Vec<u32>,
    queue: Vec<u32>,
    core: Vec<bool>,
}

/// `E + E_wall` of the model's last evaluation.
pub fn energy(model: &Model) -> f64 {
    model.inter.energy + model.inter.wall_energy
}

/// Shears the foam affinely by a strain `d`: every interior bubble by `d y` in x, the top
/// plate's bubbles by `d L_y`, and the strain of the model's clock (the Lees–Edwards
/// images). A rattler, which no force moves, goes where the dynamics of the model take it
/// at any rate: with the affine flow (the drag in both forms is against it).
pub fn shear_affine(y: &mut [V2], model: &mut Model, d: f64) {
    let ly = model.bx.ly;
    for (p, k) in y.iter_mut().zip(&model.kinds) {
        match k {
            Kind::Interior => p[0] += d * p[1],
            Kind::Top => p[0] += d * ly,
            Kind::Bottom => {}
        }
    }
    let mut drive = model.drive();
    drive.clock.strain0 += d;
    model.set_drive(drive);
}

impl Branch {
    /// A follower that locates instabilities to `resolution` in strain and certifies
    /// minima whose rigid network has no force above `force_tol` (units F0); no branch yet.
    pub fn new(resolution: f64, force_tol: f64) -> Branch {
        Branch {
            resolution,
            force_tol,
            ..Branch::default()
        }
    }

    /// Forgets the branch (after an event, or when the foam was moved from outside): no
    /// saddle-node prediction across it, and the next [`Branch::follow`] certifies its
    /// start afresh.
    pub fn forget(&mut self) {
        self.state.lambdas.clear();
        self.certified = None;
        self.reload = None;
    }

    /// The strain of the certified minimum the next [`Branch::follow`] may start from
    /// without certifying it (for a checkpoint).
    pub fn certified(&self) -> Option<f64> {
        self.certified
    }

    /// Continues from a checkpoint: its branch `state`, and the strain of its certified
    /// minimum.
    pub fn resume(&mut self, state: BranchState, certified: Option<f64>) {
        self.forget();
        self.state = state;
        self.reload = certified;
    }

    /// The diagonal shift `D` from the contacts of the last evaluation: the rigid
    /// network's bubbles (the 3-core, walls and plate bubbles counted) get
    /// `10 force_tol`, the rattlers [`RATTLER_SHIFT`].
    fn shifts(&mut self, model: &Model) {
        let n = model.kinds.len();
        let interior = |i: usize| model.kinds[i] == Kind::Interior;
        let overlaps = &model.inter.overlaps;
        // contact lists (CSR) and degrees, walls counted
        self.degree.clear();
        self.degree.resize(n + 1, 0);
        for &(i, j) in overlaps {
            self.degree[i as usize] += 1;
            self.degree[j as usize] += 1;
        }
        self.offsets.clear();
        self.offsets.push(0);
        for i in 0..n {
            let next = self.offsets[i] + self.degree[i];
            self.offsets.push(next);
        }
        self.adjacent.clear();
        self.adjacent.resize(self.offsets[n] as usize, 0);
        let mut fill: Vec<u32> = std::mem::take(&mut self.queue);
        fill.clear();
        fill.extend_from_slice(&self.offsets[..n]);
        for &(i, j) in overlaps {
            for (a, b) in [(i, j), (j, i)] {
                self.adjacent[fill[a as usize] as usize] = b;
                fill[a as usize] += 1;
            }
        }
        for w in &model.inter.walls {
            self.degree[w.i as usize] += 1;
        }
        // peel the 3-core: plate bubbles stay, an interior bubble with fewer than three
        // holding contacts goes, and takes one from each of its neighbours
        self.core.clear();
        self.core.resize(n, true);
        let mut queue = fill;
        queue.clear();
        for i in 0..n {
            if interior(i) && self.degree[i] < 3 {
                self.core[i] = false;
                queue.push(i as u32);
            }
        }
        while let Some(a) = queue.pop() {
            let a = a as usize;
            for k in self.offsets[a]..self.offsets[a + 1] {
                let b = self.adjacent[k as usize] as usize;
                if interior(b) && self.core[b] {
                    self.degree[b] -= 1;
                    if self.degree[b] < 3 {
                        self.core[b] = false;
                        queue.push(b as u32);
                    }
                }
            }
        }
        self.queue = queue;
        let core_shift = 10.0 * self.force_tol;
        self.shift.clear();
        self.shift.extend((0..n).map(|i| {
            if self.core[i] {
                core_shift
            } else {
                RATTLER_SHIFT
            }
        }));
    }

    /// Factorises `A = H + D + mu I` at `y` (the last evaluation was there); `false` if it
    /// is not positive definite.
    fn factorise(&mut self, model: &mut Model, y: &[V2], mu: f64) -> Result<bool, DynamicsError> {
        self.shifts(model);
        if mu > 0.0 {
            self.shift.iter_mut().for_each(|s| *s += mu);
        }
        self.work.factorisations += 1;
        model.factor_hessian(y, &self.shift, &self.core, NEAR_GAP)
    }

    /// The interactions at `y`; `false` where `y` is no foam (a runaway overlap, a
    /// non-finite position: a probe gone wrong, not a failure of the run).
    fn evaluate(&mut self, model: &mut Model, y: &[V2]) -> Result<bool, DynamicsError> {
        self.work.force_evaluations += 1;
        match model.forces_at(y) {
            Ok(()) => Ok(true),
            Err(DynamicsError::RunawayOverlap(_) | DynamicsError::NonFinite(_)) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// Whether the last evaluation is a minimum: no force on a bubble of the rigid network
    /// above the tolerance, none on a rattler above [`RATTLER_FORCES`] times it. A rattler
    /// wedged between two neighbours is balanced only when its contacts are in line, and
    /// its force along the wedge hardly changes as it moves: the dynamics takes
    /// `~ 10^5 tau_d` to bring it below `1e-6`, Newton as many iterations. (The core is
    /// that of the last factorisation.)
    fn converged(&self, model: &Model) -> bool {
        let tol = self.force_tol;
        model
            .inter
            .force
            .iter()
            .zip(&model.kinds)
            .zip(&self.core)
            .all(|((f, k), &core)| {
                let limit = if core { tol } else { RATTLER_FORCES * tol };
                *k != Kind::Interior || f[0].hypot(f[1]) < limit
            })
    }

    /// Newton's method on the energy from `y` at the model's strain. `Ok(true)`: certified
    /// (see the module doc), `y` the minimum, the factor of `A` at it loaded and the
    /// model's interactions those at `y`. `Ok(false)`: not certified, `y` wherever it went.
    /// With `chord`, the first iteration uses the factor already loaded (a nearby
    /// minimum's: a chord step, which saves a factorisation per step along a branch).
    ///
    /// Where `A` is not positive definite (past a contact that formed, or off the branch)
    /// the step is taken with a Levenberg shift `mu I` added, and where the full step
    /// raises the energy (a kink of a contact) it is halved: a minimum is certified only
    /// where `A` itself factorises.
    pub fn newton(
        &mut self,
        model: &mut Model,
        y: &mut [V2],
        chord: bool,
    ) -> Result<bool, DynamicsError> {
        if !self.evaluate(model, y)? {
            return Ok(false);
        }
        self.start.clear();
        self.start.extend_from_slice(y);
        for iteration in 0..MAX_NEWTON {
            if !(chord && iteration == 0) {
                let definite = self.factorise(model, y, 0.0)?;
                if definite && self.converged(model) {
                    return Ok(true);
                }
                if !definite && !self.levenberg(model, y)? {
                    return Ok(false);
                }
            }
            self.work.newton_iterations += 1;
            self.delta.clone_from(&model.inter.force);
            model.solve_hessian(&mut self.delta)?;
            if !self.line_search(model, y)? {
                return Ok(false);
            }
            // how far the rigid network moved (rattlers may roll off a ridge)
            let reach = y
                .iter()
                .zip(&self.start)
                .zip(&self.core)
                .filter(|(_, &core)| core)
                .map(|((p, q), _)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
                .fold(0.0, f64::max);
            if reach.is_nan() || reach > TRUST {
                return Ok(false);
            }
        }
        Ok(false)
    }

    /// Factorises `A + mu I` for the smallest `mu` of [`LEVENBERG`] that makes it positive
    /// definite; `false` if none does.
    fn levenberg(&mut self, model: &mut Model, y: &[V2]) -> Result<bool, DynamicsError> {
        for mu in LEVENBERG {
            if self.factorise(model, y, mu)? {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// `y += alpha delta` with the largest `alpha` of `1, 1/2, ..., 1/8` that does not
    /// raise the energy; `false` if none.
    fn line_search(&mut self, model: &mut Model, y: &mut [V2]) -> Result<bool, DynamicsError> {
        self.trial.clear();
        self.trial.extend_from_slice(y);
        let e0 = energy(model);
        let mut alpha = 1.0;
        while alpha >= 1.0 / 8.0 {
            for ((p, d), q) in y.iter_mut().zip(&self.delta).zip(&self.trial) {
                *p = [q[0] + alpha * d[0], q[1] + alpha * d[1]];
            }
            if self.evaluate(model, y)? && energy(model) <= e0 + 1e-12 * e0.abs() {
                return Ok(true);
            }
            alpha *= 0.5;
        }
        Ok(false)
    }

    /// The smallest eigenvalue of `H` on the rigid network (`A`'s, less the shift) by
    /// inverse iteration with the loaded factor from the saved eigenvector estimate.
    fn smallest_eigenvalue(&mut self, model: &mut Model) -> Result<f64, DynamicsError> {
        let n = model.kinds.len();
        let v = &mut self.state.eigenvector;
        if v.len() != n {
            // a deterministic start with a component along every interior coordinate
            *v = (0..n)
                .map(|i| {
                    let s = ((i * 7919) % 97) as f64 / 97.0 - 0.5;
                    [s, 0.3 - s * s]
                })
                .collect();
        }
        let mut mu = 0.0;
        for _ in 0..EIGEN_ITERATIONS {
            // on the rigid network: A keeps it apart from the rattlers
            for (x, &core) in v.iter_mut().zip(&self.core) {
                if !core {
                    *x = [0.0; 2];
                }
            }
            let norm = dot(v, v).sqrt();
            if norm.is_nan() || norm <= 0.0 {
                return Ok(f64::INFINITY);
            }
            v.iter_mut().for_each(|x| {
                x[0] /= norm;
                x[1] /= norm;
            });
            self.delta.clone_from(v);
            model.solve_hessian(&mut self.delta)?;
            mu = dot(v, &self.delta);
            v.clone_from(&self.delta);
        }
        Ok(1.0 / mu - 10.0 * self.force_tol)
    }

    /// The branch's tangent `t = H^-1 dF/dgamma` at the certified minimum `y` into
    /// `self.tangent` (interior rows; the plate bubbles move with the boundary).
    fn tangent(&mut self, model: &mut Model, y: &[V2]) -> Result<(), DynamicsError> {
        let eta = TANGENT_STEP;
        self.force.clone_from(&model.inter.force);
        let mut probe = std::mem::take(&mut self.probe);
        probe.clear();
        probe.extend_from_slice(y);
        let drive = model.drive();
        shear_affine(&mut probe, model, eta);
        let moved = self.evaluate(model, &probe);
        self.probe = probe;
        model.set_drive(drive);
        if !moved? {
            return Err(DynamicsError::NonFinite("the tangent's probe".into()));
        }
        self.tangent.clear();
        self.tangent.extend(
            model
                .inter
                .force
                .iter()
                .zip(&self.force)
                .map(|(a, b)| [(a[0] - b[0]) / eta, (a[1] - b[1]) / eta]),
        );
        model.solve_hessian(&mut self.tangent)
    }

    /// From the certified minimum `y` at `strain` (factor loaded, tangent in
    /// `self.tangent`), one predicted and corrected step of `d`. On failure `y` is
    /// restored to the start and the model's clock to `strain`.
    fn step(&mut self, model: &mut Model, y: &mut [V2], d: f64) -> Result<bool, DynamicsError> {
        self.origin.clear();
        self.origin.extend_from_slice(y);
        let drive = model.drive();
        for (p, t) in y.iter_mut().zip(&self.tangent) {
            p[0] += d * t[0];
            p[1] += d * t[1];
        }
        shear_affine(y, model, d);
        if self.newton(model, y, true)? {
            return Ok(true);
        }
        // the tangent may point past a kink of the branch (a contact made or broken on
        // the way): from the minimum itself, sheared affinely
        y.copy_from_slice(&self.origin);
        model.set_drive(drive);
        shear_affine(y, model, d);
        if self.newton(model, y, false)? {
            return Ok(true);
        }
        y.copy_from_slice(&self.origin);
        model.set_drive(drive);
        Ok(false)
    }

    /// Follows the branch through the minimum `y` at `strain` (the model's clock there) to
    /// `target`, in steps of at most `target - strain`, shorter near a predicted
    /// saddle-node. On [`Followed::Stuck`] `y` is the last certified minimum and the
    /// model's clock at its strain, the factor of `A` at it loaded.
    pub fn follow(
        &mut self,
        model: &mut Model,
        y: &mut [V2],
        strain: f64,
        target: f64,
    ) -> Result<Followed, DynamicsError> {
        let mut known = self.certified.take() == Some(strain);
        if self.reload.take() == Some(strain) {
            let work = self.work;
            known = self.newton(model, y, false)?;
            self.work = work;
        }
        if !known && !self.newton(model, y, false)? {
            return Ok(Followed::Unrelaxed);
        }
        let mut at = strain;
        loop {
            let lambda = self.smallest_eigenvalue(model)?;
            self.remember(at, lambda);
            if at >= target {
                return Ok(Followed::Reached);
            }
            let mut d = target - at;
            if let Some(c) = self.predicted_instability() {
                d = d.min((0.5 * (c - at)).max(self.resolution));
            }
            self.tangent(model, y)?;
            if !self.step(model, y, d)? {
                return Ok(Followed::Stuck {
                    strain: at,
                    tried: at + d,
                });
            }
            at = if d == target - at { target } else { at + d };
            if at == target {
                // its eigenvalue comes with the next follow, from the same factor
                self.certified = Some(at);
                return Ok(Followed::Reached);
            }
        }
    }

    /// Narrows an instability between the certified minimum `y` at `strain` and the
    /// failed step to `failed` by bisection, to the resolution: returns `(lo, hi)`, `y`
    /// the last certified minimum, at `lo`, and the model's clock there. The minimum is
    /// certified again first: what ran since (the dynamics trying the step, Newton inside
    /// it) leaves another factor loaded.
    pub fn locate(
        &mut self,
        model: &mut Model,
        y: &mut [V2],
        strain: f64,
        failed: f64,
    ) -> Result<(f64, f64), DynamicsError> {
        self.recertify(model, y)?;
        let (mut lo, mut hi) = (strain, failed);
        while hi - lo > self.resolution {
            let d = 0.5 * (hi - lo);
            self.tangent(model, y)?;
            if self.step(model, y, d)? {
                lo += d;
                let lambda = self.smallest_eigenvalue(model)?;
                self.remember(lo, lambda);
            } else {
                hi = lo + d;
                // the factor is of the failed point: make it that of the minimum again
                self.recertify(model, y)?;
            }
        }
        Ok((lo, hi))
    }

    /// Certifies the minimum `y` once more, which loads its factor again.
    fn recertify(&mut self, model: &mut Model, y: &mut [V2]) -> Result<(), DynamicsError> {
        if self.newton(model, y, false)? {
            Ok(())
        } else {
            Err(DynamicsError::Solver(
                "a certified minimum did not certify again".into(),
            ))
        }
    }

    /// Whether `y` at a strain `d` past the minimum `origin` (whose tangent is known) is
    /// still on its branch: no bubble of the rigid network farther than [`TRUST`] from
    /// the tangent's prediction.
    pub fn continues(&self, origin: &[V2], y: &[V2], d: f64) -> bool {
        origin
            .iter()
            .zip(y)
            .zip(&self.tangent)
            .zip(&self.core)
            .filter(|(_, &core)| core)
            .all(|(((o, p), t), _)| {
                let e = [p[0] - o[0] - d * t[0], p[1] - o[1] - d * t[1]];
                e[0].abs().max(e[1].abs()) <= TRUST
            })
    }

    fn remember(&mut self, strain: f64, lambda: f64) {
        let l = &mut self.state.lambdas;
        if l.last().is_some_and(|&(s, _)| s == strain) {
            l.pop();
        }
        l.push((strain, lambda));
        if l.len() > 2 {
            l.remove(0);
        }
    }

    /// The strain where the smallest eigenvalue extrapolates to zero on a saddle-node,
    /// `lambda^2 ~ (gamma_c - gamma)`, from the last two estimates, if it falls.
    fn predicted_instability(&self) -> Option<f64> {
        match self.state.lambdas[..] {
            [(g1, l1), (g2, l2)] if l2 < l1 && l2 > 0.0 && g2 > g1 => {
                Some(g2 + l2 * l2 * (g2 - g1) / (l1 * l1 - l2 * l2))
            }
            _ => None,
        }
    }
}

fn dot(a: &[V2], b: &[V2]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| x[0] * y[0] + x[1] * y[1])
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::MeanField;
    use crate::io::config::Config;
    use crate::model::packing;

    /// A packed foam of 64 bubbles (seed 1) as a mean-field model at rest.
    fn foam() -> (Model, Vec<V2>) {
        let mut cfg = Config::default();
        cfg.system.n_bubbles = 64;
        let (foam, _) = packing::generate(&cfg.packing_spec(), &mut |_, _, _| {}).unwrap();
        let model = Model::new(&foam, 0.0, 1e-4, 0.3, 1.0, Box::new(MeanField::default()));
        (model, foam.pos)
    }

    /// Overdamped steepest descent `dy/dt = F` at the model's strain for `time` (explicit
    /// Euler far below its stability limit): a dynamics independent of the branch's.
    fn descend(model: &mut Model, y: &mut [V2], time: f64) {
        let dt = 0.05;
        for _ in 0..(time / dt) as usize {
            model.forces_at(y).unwrap();
            for ((p, f), k) in y.iter_mut().zip(&model.inter.force).zip(&model.kinds) {
                if *k == Kind::Interior {
                    p[0] += dt * f[0];
                    p[1] += dt * f[1];
                }
            }
        }
    }

    #[test]
    fn the_first_instability_is_located_to_the_resolution() {
        let resolution = 1e-6;
        let (mut model, mut y) = foam();
        let mut branch = Branch::new(resolution, 1e-8);
        assert!(branch.newton(&mut model, &mut y, false).unwrap());
        let mut strain = 0.0;
        let (lo, hi) = loop {
            match branch
                .follow(&mut model, &mut y, strain, strain + 1e-3)
                .unwrap()
            {
                Followed::Reached => strain += 1e-3,
                Followed::Stuck { strain: s, tried } => {
                    break branch.locate(&mut model, &mut y, s, tried).unwrap()
                }
                Followed::Unrelaxed => panic!("the branch was lost at strain {strain}"),
            }
            assert!(strain < 0.1, "no instability up to strain 0.1");
        };
        assert!(hi > lo && hi - lo <= resolution, "[{lo}, {hi}]");
        // not a saddle-node: the smallest eigenvalue is still 0.01 at lo, and the branch
        // ends where a contact changes (the Hessian jumps): the location must not rely on
        // the eigenvalue's square root
        let lambda = branch.state.lambdas.last().unwrap().1;
        assert!(lambda > 1e-3, "{:?}", branch.state.lambdas);

        // another dynamics agrees: from the minimum at lo, sheared to 20 resolutions before
        // it, the foam stays; 20 resolutions past hi it goes
        let at_lo = y.clone();
        let drive = model.drive();
        let d = 20.0 * resolution;
        for (shift, leaves) in [(-d, false), (hi - lo + d, true)] {
            let mut z = at_lo.clone();
            model.set_drive(drive);
            shear_affine(&mut z, &mut model, shift);
            let mut predicted = at_lo.clone();
            model.set_drive(drive);
            shear_affine(&mut predicted, &mut model, shift);
            descend(&mut model, &mut z, 2e4);
            let moved = z
                .iter()
                .zip(&predicted)
                .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
                .fold(0.0, f64::max);
            assert_eq!(moved > 0.05, leaves, "strain {}: moved {moved}", lo + shift);
        }
    }
}
