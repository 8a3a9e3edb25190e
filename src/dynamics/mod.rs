//! Dynamics: how a foam moves. Overdamped equations of motion (MODEL.md §4), velocities from
//! forces, and the integrators that advance them in time ([`integrate`]).
//!
//! [`Model`] is the right-hand side `dr/dt = v(t, r)` the integrators advance. It hands
//! each evaluation to a [`Dissipation`], the seam between the drag laws ([`mean_field`],
//! [`local`], [`constant_drag`]): the law computes the interactions on the model's
//! neighbour list ([`Evaluation`]) and the velocities from them, and gives the integrators
//! its drag matrix and spectral bound.
//! Boundary bubbles always move with their plates: bottom at rest, top at
//! `V = gamma_dot L_y` in +x. Under Lees–Edwards there are none, and the time places the
//! images ([`Model::at_time`]). Uses the model layer only.

pub mod constant_drag;
pub mod implicit;
pub mod integrate;
pub mod local;
pub mod mean_field;

use crate::model::contacts::NeighbourList;
use crate::model::forces::{self, Interactions, Want};
use crate::model::geometry::SimBox;
use crate::model::StateError;
use crate::model::{Foam, Kind};
use serde::{Deserialize, Serialize};
use std::fmt;

pub use constant_drag::ConstantDrag;
pub use implicit::Resistance;
pub use local::{FactorCounts, LocalDrag, LocalSolver};
pub use mean_field::MeanField;

/// The law of the viscous drag (`dynamics.dissipation`, MODEL.md §4): a name for each
/// [`Law`]. Adding one is a module with its [`Dissipation`] and [`Law`] and an arm here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DissipationForm {
    /// Paper eq. 4: drag against the affine flow, in proportion to the contacts.
    #[default]
    MeanField,
    /// Paper eqs. 3, 5: drag against the overlapping neighbours (sparse solve).
    Local,
    /// Olsson & Teitel's RD0: a constant drag against the affine flow.
    ConstantDrag,
}

impl DissipationForm {
    /// Every form, in the order of the enum.
    pub const ALL: [DissipationForm; 3] = [
        DissipationForm::MeanField,
        DissipationForm::Local,
        DissipationForm::ConstantDrag,
    ];

    /// What is known of the law before it is built.
    pub fn law(self) -> &'static Law {
        match self {
            DissipationForm::MeanField => &mean_field::LAW,
            DissipationForm::Local => &local::LAW,
            DissipationForm::ConstantDrag => &constant_drag::LAW,
        }
    }

    /// The law itself, with its settings.
    pub fn build(self, settings: &DragSettings) -> Box<dyn Dissipation> {
        (self.law().build)(settings)
    }
}

impl fmt::Display for DissipationForm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.law().name)
    }
}

/// A drag law as the rest of the program sees it before a run: its name, the estimates of
/// its cost and memory, the integrator it runs best with, and its constructor.
pub struct Law {
    /// `dynamics.dissipation`'s value for it.
    pub name: &'static str,
    /// Bytes per bubble of a run with it, an upper estimate (positions, integrator stages,
    /// interactions, neighbour list, detectors, the law's own scratch and factor).
    pub bytes_per_bubble: u64,
    /// Seconds per bubble per unit strain at rate 1e-3 (cluster time estimates), rounded
    /// up from `foam run` on one core of a loaded 2-core machine.
    pub seconds_per_bubble_strain: f64,
    /// `integrator.method` by default at a constant rate (other protocols take RKC).
    pub method_at_rate: integrate::Method,
    /// Builds the law's [`Dissipation`] from the `[dynamics]` settings.
    pub build: fn(&DragSettings) -> Box<dyn Dissipation>,
}

/// The settings of `[dynamics]` a law is built with (the drag ramp belongs to the
/// interactions); a law ignores those that do not enter it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragSettings {
    /// `eps`, in units of the drag of one full contact.
    pub background_drag: f64,
    /// `N_i -> max(1, N_i)`.
    pub floor: bool,
    /// `dynamics.local_solver`: the linear solver of the local law (the others ignore it).
    pub local_solver: LocalSolver,
    /// `dynamics.solver_tol`: relative residual `|b - A v| / |b|` (in x and in y) at which
    /// conjugate gradients stop (local law with `cg` only).
    pub solver_tol: f64,
}

/// Why a right-hand side could not be evaluated.
#[derive(Debug, Clone, PartialEq)]
pub enum DynamicsError {
    /// A position or force is not finite.
    NonFinite(String),
    /// Two bubbles overlap by more than the allowed fraction of `R_i + R_j`.
    RunawayOverlap(f64),
    /// The linear solve of the local model failed.
    Solver(String),
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DynamicsError::NonFinite(s) => write!(f, "non-finite state: {s}"),
            DynamicsError::RunawayOverlap(r) => write!(
                f,
                "runaway overlap: a pair overlaps by {:.1}% of R_i + R_j (limit {:.0}%)",
                100.0 * r,
                100.0 * MAX_OVERLAP_RATIO
            ),
            DynamicsError::Solver(s) => write!(f, "local-dissipation solve failed: {s}"),
        }
    }
}

impl std::error::Error for DynamicsError {}

/// A pair overlapping by more than this fraction of `R_i + R_j` means the run blew up.
pub const MAX_OVERLAP_RATIO: f64 = 0.9;

/// The imposed flow: affine velocity `gamma_dot y x_hat`; the top plate moves at
/// `gamma_dot L_y`, or under Lees–Edwards the row of images above at that speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shear {
    /// The shear rate `gamma_dot` (units 1/tau_d).
    pub rate: f64,
    /// The box height `L_y` (units ⟨R⟩): the plates' separation, or the period in y under
    /// Lees–Edwards.
    pub ly: f64,
    /// Periodic in y with sheared images (no plates).
    pub lees_edwards: bool,
}

impl Shear {
    /// The affine x velocity `gamma_dot y` at height `y` (units ⟨R⟩/tau_d).
    #[inline(always)]
    pub fn affine(&self, y: f64) -> f64 {
        self.rate * y
    }

    /// The x velocity of the image of a bubble at `yb` nearest to a bubble at `ya`
    /// relative to the bubble itself: `n gamma_dot L_y` for the image `n` rows up
    /// (Lees–Edwards), 0 between plates. Unwrapped positions make `gamma_dot y` continuous
    /// along a trajectory, so this jump appears only between a bubble and an image.
    #[inline]
    pub fn image_velocity(&self, ya: f64, yb: f64) -> f64 {
        if self.lees_edwards {
            crate::model::geometry::nearest_row(ya - yb, self.ly) * self.rate * self.ly
        } else {
            0.0
        }
    }

    /// The x velocity of the top plate (`top`, `gamma_dot L_y`) or of the bottom one (0), units
    /// ⟨R⟩/tau_d.
    pub fn plate_velocity(&self, top: bool) -> f64 {
        if top {
            self.rate * self.ly
        } else {
            0.0
        }
    }
}

/// A top plate driven by a force instead of a rate (stress-controlled shear, MODEL.md §10): an
/// overdamped rigid body whose velocity balances the applied force, the foam's forces on
/// its bubbles and its own drag, `drag V = force + sum_{i in top} F_i,x` (plus, under local
/// drag, the drag of its contacts: `Model::driven_local`). The imposed flow is the
/// plate's: `gamma_dot = V / L_y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlateDrive {
    /// Applied force `sigma L_x` (units F0).
    pub force: f64,
    /// Drag coefficient of the plate `zeta L_x` (units b).
    pub drag: f64,
}

impl PlateDrive {
    /// The foam's force on the plate in x: the sum over its bubbles of `force` (units F0).
    pub fn foam_force(kinds: &[Kind], force: &[[f64; 2]]) -> f64 {
        kinds
            .iter()
            .zip(force)
            .filter(|(k, _)| **k == Kind::Top)
            .map(|(_, f)| f[0])
            .sum()
    }
}

/// Each bubble's non-affine power `P_i = F_i . (v_i - gamma_dot y_i x_hat)` (units
/// F0 ⟨R⟩ / tau_d): the work rate of its elastic and wall forces `F_i` along its motion
/// relative to the imposed flow. Under mean-field drag `F_i = b (N_i + eps)(v_i - v_aff)`,
/// so `P_i = b (N_i + eps) |v_i - v_aff|^2`, the drag's dissipation rate; under local drag
/// it is the elastic energy a bubble feeds into non-affine motion. Between rearrangements
/// it is small, in one it marks the bubbles that release energy: the per-bubble
/// dissipation of issue 12. Plate bubbles get 0 (they move with the plates).
pub fn nonaffine_power(
    pos: &[[f64; 2]],
    vel: &[[f64; 2]],
    force: &[[f64; 2]],
    kinds: &[Kind],
    shear: Shear,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.extend((0..pos.len()).map(|i| match kinds[i] {
        Kind::Interior => {
            let dvx = vel[i][0] - shear.affine(pos[i][1]);
            force[i][0] * dvx + force[i][1] * vel[i][1]
        }
        Kind::Bottom | Kind::Top => 0.0,
    }));
}

/// What a law's evaluation works on: the model's bubbles and box (read), its neighbour
/// list and interactions (written), and the imposed flow of this evaluation.
pub struct Evaluation<'a> {
    /// The bubbles' radii (units ⟨R⟩).
    pub radii: &'a [f64],
    /// Interior, bottom or top, per bubble.
    pub kinds: &'a [Kind],
    /// The box, its images placed for this evaluation's time.
    pub bx: &'a SimBox,
    /// `delta_w` (`dynamics.drag_ramp`).
    pub drag_ramp: f64,
    /// The imposed flow of this evaluation (under a plate drive the plates at rest, the
    /// plate's rate added by [`Dissipation::evaluate_driven`]).
    pub shear: Shear,
    /// A bubble glued to the top plate ([`Model::shear_since`]).
    plate_probe: Option<usize>,
    /// The model's neighbour list, refreshed by the evaluation when stale.
    pub nlist: &'a mut NeighbourList,
    /// The interactions at the evaluated point, on return.
    pub inter: &'a mut Interactions,
}

impl Evaluation<'_> {
    /// [`Model::shear_since`] the neighbour list's build.
    fn shear_since_build(&self, pos: &[[f64; 2]]) -> f64 {
        let list = &*self.nlist;
        imposed_shear(
            self.bx,
            list.reference_tilt(),
            self.plate_probe,
            pos,
            list.reference(),
        )
    }

    /// The interactions at `pos` into [`Evaluation::inter`], the neighbour list refreshed
    /// first; an observed point (`want.overlaps`) is checked for a runaway overlap.
    pub fn interactions(&mut self, pos: &[[f64; 2]], want: Want) -> Result<(), DynamicsError> {
        let shift = self.shear_since_build(pos);
        self.nlist.update_sheared(pos, self.radii, self.bx, shift);
        forces::compute(
            pos,
            self.radii,
            self.kinds,
            self.bx,
            self.nlist,
            self.drag_ramp,
            want,
            self.inter,
        );
        self.checked(want)
    }

    /// The interactions and, in the same pass, each bubble's velocity
    /// `law(i, F_i, N_i)` for a law in which it follows from that bubble's force and drag
    /// count alone, applied while the bubble's data are still in cache. The list's
    /// staleness test ([`NeighbourList::update`]) is made in the pass: when it fails, the
    /// list is rebuilt and the pass made again.
    pub fn pointwise(
        &mut self,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        law: impl Fn(usize, [f64; 2], f64) -> [f64; 2] + Sync,
    ) -> Result<(), DynamicsError> {
        if self.nlist.reference().len() != pos.len() {
            self.nlist.build(pos, self.radii, self.bx);
        }
        let pass = loop {
            let shift = self.shear_since_build(pos);
            let pass = forces::compute_into(
                pos,
                self.radii,
                self.kinds,
                self.bx,
                self.nlist,
                self.drag_ramp,
                want,
                self.inter,
                vel,
                Some(&law),
                Some(shift),
            );
            if !pass.stale {
                break pass;
            }
            self.nlist.build(pos, self.radii, self.bx);
        };
        if !pass.finite {
            check_finite(vel)?;
        }
        self.checked(want)
    }

    fn checked(&self, want: Want) -> Result<(), DynamicsError> {
        if want.overlaps && self.inter.max_overlap_ratio > MAX_OVERLAP_RATIO {
            return Err(DynamicsError::RunawayOverlap(self.inter.max_overlap_ratio));
        }
        Ok(())
    }

    /// The mean-field bound's inputs ([`mean_field::spectral_bound`]) at the evaluated
    /// point, for a law whose drag is `1 / (resistance(N_i) + eps)` per bubble.
    pub fn jacobian_inputs<'b>(
        &'b self,
        drag: &'b [f64],
        drag_ramp: f64,
        background_drag: f64,
        floor: bool,
    ) -> mean_field::JacobianInputs<'b> {
        mean_field::JacobianInputs {
            radii: self.radii,
            kinds: self.kinds,
            bx: self.bx,
            force: &self.inter.force,
            drag,
            drag_ramp,
            background_drag,
            floor,
            rate: self.shear.rate,
        }
    }
}

/// The simple shear imposed between `reference` and `pos` ([`Model::shear_since`]);
/// `reference_tilt` is the images' offset when the neighbour list was built.
fn imposed_shear(
    bx: &SimBox,
    reference_tilt: f64,
    plate_probe: Option<usize>,
    pos: &[[f64; 2]],
    reference: &[[f64; 2]],
) -> f64 {
    if bx.periodic_y() {
        return (bx.tilt - reference_tilt) / bx.ly;
    }
    match plate_probe {
        Some(k) if reference.len() == pos.len() => (pos[k][0] - reference[k][0]) / bx.ly,
        _ => 0.0,
    }
}

/// A law of the viscous drag (MODEL.md §4): velocities from the interactions, and what the
/// integrators need of it. Sets every bubble's velocity (boundary bubbles move with their
/// plates) and fails on a non-finite one. The laws are named by [`DissipationForm`]; each
/// lives in its own module with its [`Law`] description.
pub trait Dissipation: Send {
    /// Whether it needs [`Interactions::pair_weights`].
    fn needs_pair_weights(&self) -> bool {
        false
    }

    /// Its drag matrix `M` of `M (v - v_flow) = F`, for the linearly implicit integrators'
    /// `W` ([`implicit`]).
    fn resistance(&self) -> Resistance;

    /// The interactions at `pos` (into `ev.inter`, with [`Evaluation::interactions`] or
    /// [`Evaluation::pointwise`]) and the velocities `vel` at the flow `ev.shear`.
    /// `observed`: the point may become an accepted (and checkpointed) state, so its
    /// velocities must not depend on the evaluations before it (a resumed run repeats them
    /// bit for bit).
    fn evaluate(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        observed: bool,
    ) -> Result<(), DynamicsError>;

    /// As [`Dissipation::evaluate`] with a force-driven top plate (`ev.shear` with the
    /// plates at rest); returns the plate's velocity `V` (units ⟨R⟩/tau_d) and leaves
    /// `vel` at the flow `gamma_dot = V / L_y`. This default is that of a law in which
    /// each velocity is the affine flow plus a function of the bubble's force: linear in
    /// the reference flow, so the plate's rate adds `gamma_dot y` to every interior
    /// bubble, and the plate's balance holds its own drag and the foam's force alone.
    fn evaluate_driven(
        &mut self,
        ev: &mut Evaluation,
        pos: &[[f64; 2]],
        want: Want,
        vel: &mut [[f64; 2]],
        observed: bool,
        drive: PlateDrive,
    ) -> Result<f64, DynamicsError> {
        self.evaluate(ev, pos, want, vel, observed)?;
        let v = (drive.force + PlateDrive::foam_force(ev.kinds, &ev.inter.force)) / drive.drag;
        if !v.is_finite() {
            return Err(DynamicsError::NonFinite("velocity of the top plate".into()));
        }
        let shear = Shear {
            rate: v / ev.shear.ly,
            ..ev.shear
        };
        for ((u, p), k) in vel.iter_mut().zip(pos).zip(ev.kinds) {
            match k {
                Kind::Interior => u[0] += shear.affine(p[1]),
                Kind::Top => u[0] = v,
                Kind::Bottom => {}
            }
        }
        Ok(v)
    }

    /// Whether it has a bound on the spectral radius of `dv/dr` cheaper than RKC's power
    /// iteration (MODEL.md §6): [`Dissipation::spectral_bound`] is asked only then.
    fn has_spectral_bound(&self) -> bool {
        false
    }

    /// That bound at `pos`, the point `ev` was last evaluated at.
    fn spectral_bound(&mut self, _ev: &Evaluation, _pos: &[[f64; 2]]) -> Option<f64> {
        None
    }

    /// The factorisations and solves of a direct solver so far (zero for none).
    fn factor_counts(&self) -> FactorCounts {
        FactorCounts::default()
    }

    /// State carried from one evaluation to the next (an iterative solver's warm start),
    /// saved in checkpoints so a resumed run is bit-identical.
    fn carried_state(&self) -> Vec<[f64; 2]> {
        Vec::new()
    }

    /// Takes back the state [`Dissipation::carried_state`] gave (checkpoint restore); empty for
    /// a law that carries none.
    fn restore_carried_state(&mut self, _state: Vec<[f64; 2]>) {}
}

/// The imposed strain as a function of time on the current stretch of constant rate:
/// `gamma(t) = strain0 + gamma_dot (t - t0)`. Under Lees–Edwards it places the images at
/// every evaluation (an integrator's stages lie at different times); protocols whose rate
/// changes set it where it does.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    /// The time at which the stretch began (units tau_d).
    pub t0: f64,
    /// The imposed strain at `t0`, counted from the strain the model started at.
    pub strain0: f64,
}

/// How the foam is driven, as its protocol sets it ([`Model::set_drive`]): the plates'
/// shear rate, the clock of the imposed strain, or a force on the top plate. The model
/// reads it and never writes it; under a plate drive the rate that follows from the
/// plate's balance is the evaluation's result ([`Model::shear`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Drive {
    /// The imposed shear rate `gamma_dot` (units 1/tau_d): 0 at fixed strain (AQS) and
    /// under a plate drive.
    pub rate: f64,
    /// The imposed strain as a function of time, which places the Lees–Edwards images.
    pub clock: Clock,
    /// A force-driven top plate instead of an imposed rate.
    pub plate: Option<PlateDrive>,
}

impl Drive {
    /// Constant-rate shear from time 0.
    pub fn rate(rate: f64) -> Drive {
        Drive {
            rate,
            ..Drive::default()
        }
    }

    /// A top plate driven by a force.
    pub fn plate(plate: PlateDrive) -> Drive {
        Drive {
            plate: Some(plate),
            ..Drive::default()
        }
    }
}

/// The saved state of a [`Model`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    /// The positions the neighbour list was last built from (units ⟨R⟩).
    pub nlist_reference: Vec<[f64; 2]>,
    /// The images' offset at that build (Lees–Edwards).
    #[serde(default)]
    pub nlist_tilt: f64,
    /// Neighbour-list builds so far (they enter [`Model::structure_version`]).
    pub nlist_builds: u64,
    /// The law's carried state ([`Dissipation::carried_state`]); empty for none.
    pub dissipation: Vec<[f64; 2]>,
    /// Changes of the contact network seen at observed evaluations so far.
    pub contact_changes: u64,
    /// The hash of the last observed contact list.
    pub contact_hash: u64,
}

/// The right-hand side of the equations of motion, with its scratch space sized once.
pub struct Model {
    /// The bubbles' radii (units ⟨R⟩).
    pub radii: Vec<f64>,
    /// Interior, bottom or top, per bubble (boundary bubbles move with their plates).
    pub kinds: Vec<Kind>,
    /// The box; under Lees–Edwards its offset is that of the last evaluation's time.
    pub bx: SimBox,
    /// Set by the protocol alone.
    drive: Drive,
    /// The flow of the last evaluation: the drive's rate, or the driven plate's.
    shear: Shear,
    /// The strain the foam's images had when the model was built (a Lees–Edwards start
    /// taken from a sheared configuration): the clock's strain counts from it.
    start_strain: f64,
    /// `delta_w` (`dynamics.drag_ramp`, units ⟨R⟩): contacts enter the drag with weight
    /// `min(1, overlap / delta_w)` (MODEL.md §4).
    pub drag_ramp: f64,
    /// The neighbour list of the interactions, its staleness tested in the sheared frame
    /// ([`Model::shear_since`]).
    pub nlist: NeighbourList,
    /// The interactions of the last evaluation (after an accepted step: at its end point).
    pub inter: Interactions,
    dissipation: Box<dyn Dissipation>,
    /// Changes of the contact network seen at observed evaluations, and the last network's
    /// hash: with the neighbour-list builds, what [`Model::structure_version`] counts.
    contact_changes: u64,
    contact_hash: u64,
    /// `M + c H` of the linearly implicit integrators, built on first use.
    implicit: Option<Box<implicit::ImplicitMatrix>>,
    /// `H + D` of Newton's method on the energy (quasistatic continuation), apart from
    /// the integrators' `W`.
    hessian: Option<Box<implicit::ImplicitMatrix>>,
    /// A bubble glued to the top plate: its displacement over `L_y` is the strain imposed
    /// since a neighbour list was built.
    plate_probe: Option<usize>,
    /// Velocities of an evaluation made for the spectral bound alone (scratch).
    at_rest: Vec<[f64; 2]>,
}

impl Model {
    /// The right-hand side for `foam` with the drag law `dissipation` (MODEL.md §3, 4):
    /// contacts within `reach` times `R_i + R_j` on a neighbour list of skin `skin`
    /// (units ⟨R⟩), sheared at `rate` from time 0 until a protocol sets another
    /// [`Drive`].
    pub fn new(
        foam: &Foam,
        rate: f64,
        drag_ramp: f64,
        skin: f64,
        reach: f64,
        dissipation: Box<dyn Dissipation + Send>,
    ) -> Model {
        Model {
            radii: foam.radii.clone(),
            kinds: foam.kinds.clone(),
            bx: foam.bx,
            drive: Drive::rate(rate),
            shear: Shear {
                rate,
                ly: foam.bx.ly,
                lees_edwards: foam.bx.periodic_y(),
            },
            start_strain: foam.bx.tilt / foam.bx.ly,
            drag_ramp,
            nlist: NeighbourList::new(skin, reach),
            inter: Interactions::default(),
            dissipation,
            contact_changes: 0,
            contact_hash: 0,
            implicit: None,
            hessian: None,
            plate_probe: foam.kinds.iter().position(|&k| k == Kind::Top),
            at_rest: Vec::new(),
        }
    }

    /// The simple shear imposed between `reference` (a list's build) and `pos`: the top
    /// plate's displacement over `L_y` (every top bubble moves with the plate, so this is
    /// exact), under Lees–Edwards the images' displacement; 0 without either. Neighbour
    /// lists test staleness in this co-moving frame ([`NeighbourList::update_sheared`]),
    /// so affine motion alone does not rebuild them: under shear at rate 1e-3 the
    /// lab-frame test rebuilt every few steps.
    pub fn shear_since(&self, pos: &[[f64; 2]], reference: &[[f64; 2]]) -> f64 {
        let tilt = self.nlist.reference_tilt();
        imposed_shear(&self.bx, tilt, self.plate_probe, pos, reference)
    }

    /// The law and what its evaluation works on, borrowed apart.
    fn split(&mut self, shear: Shear) -> (&mut dyn Dissipation, Evaluation<'_>) {
        (
            self.dissipation.as_mut(),
            Evaluation {
                radii: &self.radii,
                kinds: &self.kinds,
                bx: &self.bx,
                drag_ramp: self.drag_ramp,
                shear,
                plate_probe: self.plate_probe,
                nlist: &mut self.nlist,
                inter: &mut self.inter,
            },
        )
    }

    /// The drive its protocol set.
    pub fn drive(&self) -> Drive {
        self.drive
    }

    /// Drives the foam as `drive` says from the next evaluation on (protocols call it, on
    /// every change of rate, clock or plate).
    pub fn set_drive(&mut self, drive: Drive) {
        self.drive = drive;
        self.shear.rate = drive.rate;
    }

    /// The imposed flow of the last evaluation: the drive's rate, or under a plate drive
    /// the rate `V / L_y` that the plate's balance gave.
    pub fn shear(&self) -> Shear {
        self.shear
    }

    /// Places the images for time `t` ([`Drive::clock`]); nothing between plates, where
    /// the plate bubbles' positions carry the strain.
    #[inline]
    pub fn at_time(&mut self, t: f64) {
        let Drive { rate, clock, .. } = self.drive;
        self.bx
            .set_strain(self.start_strain + clock.strain0 + rate * (t - clock.t0));
    }

    /// The top plate's velocity in `vel` (`None` without plate bubbles).
    pub fn top_plate_velocity(&self, vel: &[[f64; 2]]) -> Option<f64> {
        self.plate_probe.and_then(|k| vel.get(k)).map(|v| v[0])
    }

    /// The dissipation's factorisations and solves so far ([`Dissipation::factor_counts`]).
    pub fn factor_counts(&self) -> FactorCounts {
        self.dissipation.factor_counts()
    }

    /// Changes whenever the Jacobian may have jumped: the neighbour list was rebuilt, or
    /// the contacts at an observed state differ from those at the previous one.
    pub fn structure_version(&self) -> u64 {
        self.nlist.builds() + self.contact_changes
    }

    /// A bound on the spectral radius of `dv/dr` at `pos` ([`Dissipation::spectral_bound`])
    /// at an imposed rate; `None` for a law without one or a force-driven plate. Evaluates
    /// the interactions at `pos` unless `evaluated` says the last evaluation was there.
    pub fn spectral_bound(&mut self, pos: &[[f64; 2]], evaluated: bool) -> Option<f64> {
        if !self.dissipation.has_spectral_bound() || self.drive.plate.is_some() {
            return None;
        }
        if !evaluated {
            let mut vel = std::mem::take(&mut self.at_rest);
            vel.resize(pos.len(), [0.0; 2]);
            let ok = self.eval(pos, &mut vel).is_ok();
            self.at_rest = vel;
            if !ok {
                return None;
            }
        }
        let shear = self.shear;
        let (law, ev) = self.split(shear);
        law.spectral_bound(&ev, pos)
    }

    /// What a checkpoint needs to make the next evaluation bit-identical: the positions the
    /// neighbour list was built from (it is a function of them) and the dissipation's
    /// carried state.
    pub fn save(&self) -> ModelState {
        ModelState {
            nlist_reference: self.nlist.reference().to_vec(),
            nlist_tilt: self.nlist.reference_tilt(),
            nlist_builds: self.nlist.builds(),
            dissipation: self.dissipation.carried_state(),
            contact_changes: self.contact_changes,
            contact_hash: self.contact_hash,
        }
    }

    /// Restores a saved state, refusing one that does not fit this model.
    pub fn restore(&mut self, s: ModelState) -> Result<(), StateError> {
        let n = self.radii.len();
        let finite = |v: &[[f64; 2]]| v.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        if s.nlist_reference.len() != n || !finite(&s.nlist_reference) {
            return Err(format!(
                "neighbour-list reference of {} positions (finite: {}), the model has {n} bubbles",
                s.nlist_reference.len(),
                finite(&s.nlist_reference)
            )
            .into());
        }
        if !(s.dissipation.is_empty() || s.dissipation.len() == n) || !finite(&s.dissipation) {
            return Err(format!(
                "dissipation state of {} entries, the model has {n} bubbles",
                s.dissipation.len()
            )
            .into());
        }
        let at_build = SimBox {
            tilt: s.nlist_tilt,
            ..self.bx
        };
        self.nlist
            .restore(&s.nlist_reference, &self.radii, &at_build, s.nlist_builds);
        self.dissipation.restore_carried_state(s.dissipation);
        self.contact_changes = s.contact_changes;
        self.contact_hash = s.contact_hash;
        Ok(())
    }

    /// `vel = dr/dt` at `pos`, for an intermediate stage of an integrator: forces and
    /// velocities only.
    pub fn eval(&mut self, pos: &[[f64; 2]], vel: &mut [[f64; 2]]) -> Result<(), DynamicsError> {
        self.eval_with(pos, vel, false)
    }

    /// `vel = dr/dt` at a point that may become the observed state: also the energies,
    /// stress and overlap list in [`Model::inter`], and checks for a blow-up.
    pub fn eval_observed(
        &mut self,
        pos: &[[f64; 2]],
        vel: &mut [[f64; 2]],
    ) -> Result<(), DynamicsError> {
        self.eval_with(pos, vel, true)
    }

    fn eval_with(
        &mut self,
        pos: &[[f64; 2]],
        vel: &mut [[f64; 2]],
        observed: bool,
    ) -> Result<(), DynamicsError> {
        // a stage's NaN shows in its velocities; an observed state checks the positions too
        if observed {
            check_positions(pos)?;
        }
        let want = Want {
            pair_weights: self.dissipation.needs_pair_weights(),
            energy: observed,
            overlaps: observed,
        };
        let drive = self.drive.plate;
        // under a plate drive, velocities relative to a plate at rest first; the plate's
        // own rate after
        let shear = Shear {
            rate: self.drive.rate,
            ..self.shear
        };
        let (law, mut ev) = self.split(shear);
        match drive {
            None => law.evaluate(&mut ev, pos, want, vel, observed)?,
            Some(plate) => {
                let v = law.evaluate_driven(&mut ev, pos, want, vel, observed, plate)?;
                self.shear.rate = v / self.shear.ly;
            }
        }
        if observed {
            let h = contact_hash(&self.inter.overlaps);
            if h != self.contact_hash {
                self.contact_hash = h;
                self.contact_changes += 1;
            }
        }
        Ok(())
    }

    /// Forces, energies and contacts at `pos` without velocities (no drag solve), at the
    /// images' place for the clock's time 0: what a minimiser of `E + E_wall` needs.
    pub fn forces_at(&mut self, pos: &[[f64; 2]]) -> Result<(), DynamicsError> {
        check_positions(pos)?;
        self.at_time(0.0);
        let shear = self.shear;
        self.split(shear).1.interactions(pos, Want::OBSERVED)
    }
}

/// The first bubble whose position is not finite, as an error.
fn check_positions(pos: &[[f64; 2]]) -> Result<(), DynamicsError> {
    match pos
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        Some(i) => Err(DynamicsError::NonFinite(format!("position of bubble {i}"))),
        None => Ok(()),
    }
}

/// A hash of a contact list (order-sensitive, so equal lists give equal hashes).
fn contact_hash(pairs: &[(u32, u32)]) -> u64 {
    pairs.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &(i, j)| {
        (h ^ ((i as u64) << 32 | j as u64)).wrapping_mul(0x100_0000_01b3)
    })
}

/// The first bubble whose velocity is not finite, as an error.
pub(crate) fn check_finite(vel: &[[f64; 2]]) -> Result<(), DynamicsError> {
    match vel
        .iter()
        .position(|v| !(v[0].is_finite() && v[1].is_finite()))
    {
        Some(i) => Err(DynamicsError::NonFinite(format!("velocity of bubble {i}"))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two interior bubbles of radii 1 and 0.5 at `pos` in a 40 x 40 box.
    fn m_foam(pos: &[[f64; 2]]) -> Foam {
        Foam {
            bx: SimBox::new(40.0, 40.0),
            pos: pos.to_vec(),
            radii: vec![1.0, 0.5],
            kinds: vec![Kind::Interior; 2],
        }
    }

    fn pair(r1: f64, r2: f64, d: f64, drag_ramp: f64) -> (Model, Vec<[f64; 2]>) {
        let foam = Foam {
            bx: SimBox::new(40.0, 40.0),
            pos: vec![[20.0 - d / 2.0, 20.0], [20.0 + d / 2.0, 20.0]],
            radii: vec![r1, r2],
            kinds: vec![Kind::Interior; 2],
        };
        let m = Model::new(
            &foam,
            0.0,
            drag_ramp,
            0.3,
            1.0,
            Box::new(MeanField::default()),
        );
        (m, foam.pos)
    }

    #[test]
    fn nonaffine_power_is_the_mean_field_dissipation_rate() {
        // the pair off the centre line, so the affine flow differs between the bubbles
        let (mut m, mut pos) = pair(1.0, 0.5, 1.2, 0.0);
        pos[1] = [pos[1][0] - 0.1, 20.7];
        m.set_drive(Drive::rate(0.01));
        let mut v = vec![[0.0; 2]; 2];
        m.eval_observed(&pos, &mut v).unwrap();
        let mut p = Vec::new();
        nonaffine_power(&pos, &v, &m.inter.force, &m.kinds, m.shear(), &mut p);
        for i in 0..2 {
            let dv = [v[i][0] - m.shear().affine(pos[i][1]), v[i][1]];
            let rate = m.inter.drag[i] * (dv[0] * dv[0] + dv[1] * dv[1]);
            assert!(
                rate > 1e-4 && (p[i] - rate).abs() < 1e-14,
                "{i}: {} vs {rate}",
                p[i]
            );
        }
        // the affine motion alone releases nothing
        let affine: Vec<[f64; 2]> = pos.iter().map(|q| [m.shear().affine(q[1]), 0.0]).collect();
        nonaffine_power(&pos, &affine, &m.inter.force, &m.kinds, m.shear(), &mut p);
        assert_eq!(p, [0.0, 0.0]);
    }

    #[test]
    fn mean_field_pair_velocity_is_force_over_count() {
        let (mut m, pos) = pair(1.0, 0.5, 1.2, 1e-3);
        let mut v = vec![[0.0; 2]; 2];
        m.eval(&pos, &mut v).unwrap();
        let k = 1.0 / 1.5;
        assert!((v[0][0] + k * 0.3).abs() < 1e-14 && (v[1][0] - k * 0.3).abs() < 1e-14);
        // below the ramp: with the floor the drag of one full contact, relative speed
        // 2 k delta -> 0 at touching; without, k delta_w each, independent of the overlap
        let (mut m, pos) = pair(1.0, 0.5, 1.5 - 4e-4, 1e-3);
        m.eval(&pos, &mut v).unwrap();
        assert!((v[1][0] - v[0][0] - 2.0 * k * 4e-4).abs() < 1e-13);
        let unfloored = MeanField {
            floor: false,
            ..MeanField::default()
        };
        let mut m = Model::new(&m_foam(&pos), 0.0, 1e-3, 0.3, 1.0, Box::new(unfloored));
        m.eval(&pos, &mut v).unwrap();
        assert!((v[1][0] - v[0][0] - 2.0 * k * 1e-3).abs() < 1e-12);
    }

    #[test]
    fn isolated_bubble_follows_affine_flow_and_boundaries_follow_plates() {
        let foam = Foam {
            bx: SimBox::new(30.0, 20.0),
            pos: vec![[5.0, 7.0], [10.0, 0.5], [15.0, 19.5]],
            radii: vec![1.0, 1.0, 1.0],
            kinds: vec![Kind::Interior, Kind::Bottom, Kind::Top],
        };
        let mut m = Model::new(&foam, 0.01, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
        let mut v = vec![[9.0; 2]; 3];
        m.eval(&foam.pos, &mut v).unwrap();
        assert_eq!(v, vec![[0.07, 0.0], [0.0, 0.0], [0.2, 0.0]]);
    }

    /// A force-driven plate: its velocity balances the applied force, the force of the one
    /// interior bubble pressing on its bubble, and its drag; the interior bubble moves
    /// against its contact plus the plate's affine flow.
    #[test]
    fn a_driven_plate_moves_as_its_force_balance_says() {
        let foam = Foam {
            bx: SimBox::new(30.0, 20.0),
            // the interior bubble below and to the left of the top bubble, overlapping it
            pos: vec![[10.0, 0.5], [15.0, 19.5], [14.0, 18.0]],
            radii: vec![1.0, 1.0, 1.0],
            kinds: vec![Kind::Bottom, Kind::Top, Kind::Interior],
        };
        let mut m = Model::new(&foam, 0.0, 0.0, 0.3, 1.0, Box::new(MeanField::default()));
        let drive = PlateDrive {
            force: 0.004 * 30.0,
            drag: 0.05 * 30.0,
        };
        m.set_drive(Drive::plate(drive));
        let mut v = vec![[0.0; 2]; 3];
        m.eval_observed(&foam.pos, &mut v).unwrap();
        // F on the top bubble: k (2 - d) along (top - interior), k = 1/2
        let (dx, dy) = (1.0f64, 1.5f64);
        let d = (dx * dx + dy * dy).sqrt();
        let f = 0.5 * (2.0 - d) / d;
        let plate = (drive.force + f * dx) / drive.drag;
        assert!((v[1][0] - plate).abs() < 1e-15, "{} vs {plate}", v[1][0]);
        assert_eq!(v[1][1], 0.0);
        assert_eq!(v[0], [0.0, 0.0]);
        let rate = plate / 20.0;
        assert!((m.shear().rate - rate).abs() < 1e-17);
        // one contact: v = -F + rate y (mean-field, one neighbour)
        let expect = [-f * dx + rate * 18.0, -f * dy];
        assert!(
            (v[2][0] - expect[0]).abs() < 1e-15 && (v[2][1] - expect[1]).abs() < 1e-15,
            "{:?} vs {expect:?}",
            v[2]
        );
        // a stage evaluation gives the same velocities
        let mut w = vec![[9.0; 2]; 3];
        m.eval(&foam.pos, &mut w).unwrap();
        assert_eq!(v, w);
    }

    /// Local drag with a force-driven plate: an interior bubble held between a bottom and
    /// a top plate bubble (forces along y only) moves at V/2, and the plate at
    /// `sigma L_x / (zeta L_x + 1/2)` (its drag `zeta L_x V` plus the contact's
    /// `V - V/2`). Off that line the velocities are those of a rate-driven evaluation at
    /// the plate's rate (the solve is linear in it) and the plate's balance holds.
    #[test]
    fn a_driven_plate_under_local_drag_balances_its_contacts() {
        let local = || Box::new(LocalDrag::new(LocalSolver::Cholesky, 1e-10));
        let stack = |x: f64| Foam {
            bx: SimBox::new(30.0, 5.6),
            pos: vec![[15.0, 1.0], [x, 2.8], [15.0, 4.6]],
            radii: vec![1.0; 3],
            kinds: vec![Kind::Bottom, Kind::Interior, Kind::Top],
        };
        let drive = PlateDrive {
            force: 0.004 * 30.0,
            drag: 0.05 * 30.0,
        };
        let foam = stack(15.0);
        let mut m = Model::new(&foam, 0.0, 0.0, 0.3, 1.0, local());
        m.set_drive(Drive::plate(drive));
        let mut v = vec![[0.0; 2]; 3];
        m.eval_observed(&foam.pos, &mut v).unwrap();
        let plate = drive.force / (drive.drag + 0.5);
        assert!((v[2][0] - plate).abs() < 1e-14, "{} vs {plate}", v[2][0]);
        assert!((v[1][0] - plate / 2.0).abs() < 1e-14, "{:?}", v[1]);
        assert!(v[1][1].abs() < 1e-14 && v[0] == [0.0, 0.0]);
        assert!((m.shear().rate - plate / 5.6).abs() < 1e-15);

        let foam = stack(14.3);
        let mut m = Model::new(&foam, 0.0, 0.0, 0.3, 1.0, local());
        m.set_drive(Drive::plate(drive));
        m.eval_observed(&foam.pos, &mut v).unwrap();
        let mut rated = Model::new(&foam, m.shear().rate, 0.0, 0.3, 1.0, local());
        let mut w = vec![[0.0; 2]; 3];
        rated.eval_observed(&foam.pos, &mut w).unwrap();
        for (a, b) in v.iter().zip(&w) {
            assert!((a[0] - b[0]).abs() < 1e-14 && (a[1] - b[1]).abs() < 1e-14);
        }
        // zeta L_x V + w (V - v_interior) = sigma L_x + F_top,x
        let f_top = m.inter.force[2][0];
        assert!(f_top.abs() > 1e-3, "the contact has an x-force: {f_top}");
        let residual = drive.drag * v[2][0] + (v[2][0] - v[1][0]) - drive.force - f_top;
        assert!(residual.abs() < 1e-14, "{residual}");
    }

    #[test]
    fn bubble_pressed_on_a_plate_relaxes_away_from_it() {
        let foam = Foam {
            bx: SimBox::new(30.0, 20.0),
            pos: vec![[5.0, 0.8]],
            radii: vec![1.0],
            kinds: vec![Kind::Interior],
        };
        let mut m = Model::new(&foam, 0.0, 1e-3, 0.3, 1.0, Box::new(MeanField::default()));
        let mut v = vec![[0.0; 2]];
        m.eval(&foam.pos, &mut v).unwrap();
        // wall force (R - y)/R = 0.2 over one plate neighbour
        assert!((v[0][1] - 0.2).abs() < 1e-14);
    }

    #[test]
    fn runaway_overlap_and_nan_are_diagnosed() {
        let (mut m, mut pos) = pair(1.0, 1.0, 0.1, 1e-3);
        let mut v = vec![[0.0; 2]; 2];
        assert!(matches!(
            m.eval_observed(&pos, &mut v),
            Err(DynamicsError::RunawayOverlap(_))
        ));
        // a stage may not see a NaN position (a pair with no finite distance is not a
        // contact); the state the integrator accepts always does
        pos[1][0] = f64::NAN;
        assert!(matches!(
            m.eval_observed(&pos, &mut v),
            Err(DynamicsError::NonFinite(_))
        ));
        // a non-finite velocity is caught in any evaluation
        pos[1] = [20.5, f64::INFINITY];
        assert!(matches!(
            m.eval(&pos, &mut v),
            Err(DynamicsError::NonFinite(_))
        ));
    }

    /// Lees–Edwards tests: both drag forms.
    fn drags() -> [(&'static str, Box<dyn Dissipation + Send>); 2] {
        [
            ("mean-field", Box::new(MeanField::default())),
            (
                "local",
                Box::new(LocalDrag::new(LocalSolver::Cholesky, 1e-10)),
            ),
        ]
    }

    /// A compressed triangular crystal (spacing 1.9, radius 1) filling a Lees–Edwards box,
    /// sheared affinely to strain `gamma` with its images.
    fn sheared_crystal(gamma: f64) -> Foam {
        use crate::model::geometry::Boundary;
        let (a, cols, rows) = (1.9, 8, 8);
        let h = a * 3f64.sqrt() / 2.0;
        let mut bx =
            SimBox::new(cols as f64 * a, rows as f64 * h).with_boundary(Boundary::LeesEdwards);
        bx.set_strain(gamma);
        let pos = (0..rows * cols)
            .map(|k| {
                let (i, j) = (k % cols, k / cols);
                let y = (j as f64 + 0.5) * h;
                [(i as f64 + 0.5 * (j % 2) as f64) * a + gamma * y, y]
            })
            .collect();
        Foam {
            bx,
            pos,
            radii: vec![1.0; rows * cols],
            kinds: vec![Kind::Interior; rows * cols],
        }
    }

    /// Every bubble of a Bravais lattice sits in the same centrosymmetric surroundings,
    /// across the sheared boundary too, so the forces vanish and the affine flow is the
    /// solution: the crystal follows the imposed shear and its images exactly, under both
    /// drag forms.
    #[test]
    fn an_affine_crystal_is_stationary_in_the_sheared_frame() {
        use crate::dynamics::integrate::{rkc::Rkc, rkc::Settings, System, Tolerance};
        let (gamma0, rate) = (0.07, 1e-2);
        for (name, drag) in drags() {
            let foam = sheared_crystal(gamma0);
            let mut m = Model::new(&foam, rate, 1e-3, 0.3, 1.0, drag);
            let mut v = vec![[0.0; 2]; foam.len()];
            System::eval_final(&mut m, 0.0, &foam.pos, &mut v).unwrap();
            assert!(
                m.inter.contacts() == 3 * foam.len(),
                "{name}: {}",
                m.inter.contacts()
            );
            for (p, u) in foam.pos.iter().zip(&v) {
                assert!(
                    (u[0] - rate * p[1]).abs() < 1e-12 && u[1].abs() < 1e-12,
                    "{name}: {u:?}"
                );
            }
            // and it stays so: strain 0.3 later every bubble has moved affinely
            let mut it = Rkc::new(foam.len(), Settings::default());
            let (mut t, mut y) = (0.0, foam.pos.clone());
            while t < 30.0 {
                let cap = 30.0 - t;
                it.step(&mut m, &mut t, &mut y, cap, Tolerance::absolute(1e-6))
                    .unwrap();
            }
            for (p0, p) in foam.pos.iter().zip(&y) {
                assert!(
                    (p[0] - p0[0] - 0.3 * p0[1]).abs() < 1e-8 && (p[1] - p0[1]).abs() < 1e-8,
                    "{name}"
                );
            }
            assert!((m.bx.tilt - (gamma0 + 0.3) * m.bx.ly).abs() < 1e-12);
        }
    }

    /// A pair touching across the sheared boundary moves relative to the image it touches
    /// as the same pair inside the box: the image's own velocity (`gamma_dot L_y` more)
    /// enters the local drag.
    #[test]
    fn a_pair_across_the_sheared_boundary_moves_as_the_pair_inside() {
        use crate::model::geometry::Boundary;
        let rate = 1e-2;
        let relative = |drag: Box<dyn Dissipation + Send>, across: bool| {
            let mut bx = SimBox::new(12.0, 10.0).with_boundary(Boundary::LeesEdwards);
            bx.set_strain(0.4);
            let (d, y_a) = ([0.6, 1.3], if across { 9.5 } else { 4.0 });
            let b = [3.0 + d[0], y_a + d[1]];
            // across: b's image one row down, where the file would put it
            let b = if across {
                [b[0] - bx.tilt, b[1] - bx.ly]
            } else {
                b
            };
            let foam = Foam {
                bx,
                pos: vec![[3.0, y_a], b],
                radii: vec![1.0, 0.8],
                kinds: vec![Kind::Interior; 2],
            };
            let mut m = Model::new(&foam, rate, 0.0, 0.3, 1.0, drag);
            let mut v = vec![[0.0; 2]; 2];
            m.eval(&foam.pos, &mut v).unwrap();
            let jump = m.shear().image_velocity(foam.pos[0][1], foam.pos[1][1]);
            assert_eq!(jump != 0.0, across);
            // relative to the mean affine flow of the pair (the whole network floats)
            let mean_affine = rate * (foam.pos[0][1] + foam.pos[1][1]) / 2.0;
            let mean = [
                (v[0][0] + v[1][0]) / 2.0 - mean_affine,
                (v[0][1] + v[1][1]) / 2.0,
            ];
            ([v[0][0] - v[1][0] - jump, v[0][1] - v[1][1]], mean)
        };
        for (name, _) in drags() {
            let make = || -> Box<dyn Dissipation + Send> {
                if name == "local" {
                    Box::new(LocalDrag::new(LocalSolver::Cholesky, 1e-10))
                } else {
                    Box::new(MeanField::default())
                }
            };
            let (inside, _) = relative(make(), false);
            let (across, mean) = relative(make(), true);
            assert!(inside[0].abs() > 1e-3, "{name}: a pushing pair");
            for c in 0..2 {
                assert!(
                    (inside[c] - across[c]).abs() < 1e-12,
                    "{name}: {inside:?} vs {across:?}"
                );
            }
            if name == "local" {
                assert!(mean[0].abs() < 1e-12 && mean[1].abs() < 1e-12, "{mean:?}");
            }
        }
    }
}
