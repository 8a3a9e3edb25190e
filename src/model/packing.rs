//! The initial packing (MODEL.md §5): radii, box, random placement, equilibration at zero shear
//! with repulsive plates, then the boundary bubbles (under Lees–Edwards: periodic in both
//! directions, no plates, every bubble interior).

use super::cancel;
use super::contacts::{spatial_order, NeighbourList};
use super::forces::{self, Interactions, Want};
use super::geometry::{Boundary, SimBox};
use super::{Foam, Kind};
use crate::model::StateError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Triangular};
use serde::{Deserialize, Serialize};

/// Radius distribution of MODEL.md §2; all have mean `<R> = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RadiusDistribution {
    /// Uniform on `[1 - w, 1 + w]` (the paper's: w = 0.8).
    Flat,
    /// Symmetric triangle on `[1 - w, 1 + w]`, peak at 1.
    Triangular,
    /// Normal(1, sigma) truncated to `[1 - w, 1 + w]`.
    Gaussian,
    /// All radii 1.
    Mono,
}

/// What a packing is made from (MODEL.md §2, 5): the bubbles, the box and the equilibration.
#[derive(Debug, Clone, PartialEq)]
pub struct PackingSpec {
    /// Bubbles, `N_bub` (`system.n_bubbles`).
    pub n_bubbles: usize,
    /// Gas area fraction `phi = sum pi R_i^2 / (L_x L_y)`, which fixes the box's area.
    pub phi: f64,
    /// The distribution the radii are drawn from (`system.radii`).
    pub radii: RadiusDistribution,
    /// Radii lie in `[1 - w, 1 + w]`.
    pub radius_half_width: f64,
    /// Standard deviation of the gaussian distribution.
    pub radius_sigma: f64,
    /// `L_x / L_y`.
    pub aspect: f64,
    /// Plates or Lees–Edwards (`system.boundary`).
    pub boundary: Boundary,
    /// Seed of the radii and the random centres (`system.seed`).
    pub seed: u64,
    /// Equilibration ends when the largest interior force is below this (units F0).
    pub force_tol: f64,
    /// FIRE iterations allowed before the packing fails (`packing.max_iterations`).
    pub max_iterations: u64,
    /// Verlet-list skin (units `<R>`).
    pub skin: f64,
}

impl Default for PackingSpec {
    /// The default run's packing (`foam config`): 144 bubbles at phi = 1 between plates,
    /// flat radii in `[0.2, 1.8]`, relaxed to forces below 1e-7.
    fn default() -> PackingSpec {
        PackingSpec {
            n_bubbles: 144,
            phi: 1.0,
            radii: RadiusDistribution::Flat,
            radius_half_width: 0.8,
            radius_sigma: 0.4,
            aspect: 1.0,
            boundary: Boundary::Plates,
            seed: 1,
            force_tol: 1e-7,
            max_iterations: 2_000_000,
            skin: super::contacts::DEFAULT_SKIN,
        }
    }
}

/// Radii i.i.d. from the configured distribution, all with mean 1 (MODEL.md §2).
pub fn draw_radii(spec: &PackingSpec, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let w = spec.radius_half_width;
    let n = spec.n_bubbles;
    let (lo, hi) = (1.0 - w, 1.0 + w);
    match spec.radii {
        RadiusDistribution::Mono => vec![1.0; n],
        RadiusDistribution::Flat => (0..n).map(|_| rng.gen_range(lo..hi)).collect(),
        RadiusDistribution::Triangular => {
            let t = Triangular::new(lo, hi, 1.0).expect("valid triangle");
            (0..n).map(|_| t.sample(rng)).collect()
        }
        RadiusDistribution::Gaussian => {
            let g = Normal::new(1.0, spec.radius_sigma).expect("valid sigma");
            // symmetric truncation keeps the mean at 1
            (0..n)
                .map(|_| loop {
                    let r = g.sample(rng);
                    if (lo..=hi).contains(&r) {
                        break r;
                    }
                })
                .collect()
        }
    }
}

/// Radii, box and uniformly random centres from the run's seed; every bubble interior.
pub fn random_foam(spec: &PackingSpec) -> Result<Foam, StateError> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let radii = draw_radii(spec, &mut rng);
    let bx = SimBox::from_phi(&radii, spec.phi, spec.aspect).with_boundary(spec.boundary);
    let r_max = radii.iter().cloned().fold(0.0, f64::max);
    bx.check_width(r_max)?;
    let pos = (0..radii.len())
        .map(|_| [rng.gen_range(0.0..bx.lx), rng.gen_range(0.0..bx.ly)])
        .collect();
    Ok(Foam {
        bx,
        pos,
        kinds: vec![Kind::Interior; radii.len()],
        radii,
    })
}

/// Outcome of an equilibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibration {
    /// FIRE iterations made.
    pub iterations: u64,
    /// Largest force on an interior bubble at the end (units F0).
    pub max_force: f64,
    /// Elastic plus wall energy at the end.
    pub energy: f64,
    /// The largest force fell below the tolerance with a finite energy.
    pub converged: bool,
}

/// Relaxes `foam` at zero shear to `max_i |F_i| < force_tol` with FIRE 2.0 (Bitzek et al.,
/// PRL 97, 170201 (2006); Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020)) on the
/// total potential `E + E_wall`, unit masses: semi-implicit Euler steps, velocity mixed
/// toward the force, the step grown while the power `F.v` stays positive and, when it turns
/// negative, halved, the half step undone and the velocity zeroed.
///
/// An earlier variant also undid every move that raised the energy. Near convergence the
/// energy changes by less than its round-off (a force of 1e-7 moves E by ~1e-16 of itself),
/// so that test rejected good moves at random, halved the step without end and stalled just
/// above the tolerance (576 bubbles, seed 1: 3.9e-7 after 2e6 iterations); FIRE's own power
/// test needs no energy differences. `on_iter(iteration, energy, max_force)` sees each step
/// (the energy as of the last multiple of 50 iterations).
pub fn equilibrate(
    foam: &mut Foam,
    force_tol: f64,
    max_iterations: u64,
    skin: f64,
    on_iter: &mut dyn FnMut(u64, f64, f64),
) -> Equilibration {
    // Stable explicit steps are below ~2/sqrt(k_max z) ~ 0.35 for the stiffest (smallest)
    // bubbles; FIRE's power test catches the occasional overshoot of a longer step.
    const DT_START: f64 = 0.05;
    const DT_MAX: f64 = 0.5;
    const DT_MIN: f64 = 1e-3;
    const N_DELAY: u32 = 5;
    const F_INC: f64 = 1.1;
    const F_DEC: f64 = 0.5;
    const ALPHA0: f64 = 0.1;
    const F_ALPHA: f64 = 0.99;
    // bubbles are renumbered in spatial order now and then, so neighbours sit close in
    // memory (a random packing starts in random order); the packing's order is arbitrary
    const REORDER_EVERY: u64 = 500;
    // a stop asked for is seen within this many iterations (milliseconds at 10^4 bubbles)
    const CANCEL_EVERY: u64 = 16;
    let mut skins = AdaptiveSkin::new(skin);
    let mut nl = NeighbourList::new(skin, 1.0);
    let mut inter = Interactions::default();
    // the energy only reports progress and checks for a blow-up: every so often is enough
    const ENERGY_EVERY: u64 = 50;
    let evaluate = |foam: &Foam, nl: &mut NeighbourList, inter: &mut Interactions, energy| {
        if nl.reference().len() != foam.len() {
            nl.build(&foam.pos, &foam.radii, &foam.bx);
        }
        let want = Want {
            energy,
            ..Want::default()
        };
        // the list's staleness test made in the force pass; when it fails, rebuild and redo
        while forces::compute_into(
            &foam.pos,
            &foam.radii,
            &foam.kinds,
            &foam.bx,
            nl,
            0.0,
            want,
            inter,
            &mut [],
            None::<fn(usize, [f64; 2], f64) -> [f64; 2]>,
            Some(0.0),
        )
        .stale
        {
            nl.build(&foam.pos, &foam.radii, &foam.bx);
        }
        inter.energy + inter.wall_energy
    };
    let mut vel = vec![[0.0f64; 2]; foam.len()];
    reorder(foam, &mut vel);
    let mut energy = evaluate(foam, &mut nl, &mut inter, true);
    let (mut dt, mut alpha, mut n_pos) = (DT_START, ALPHA0, 0u32);
    let mut max_force = inter.max_interior_force;
    let mut it = 0;
    while it < max_iterations && max_force >= force_tol {
        if it % CANCEL_EVERY == 0 && cancel::requested() {
            break;
        }
        it += 1;
        let power: f64 = vel
            .iter()
            .zip(&inter.force)
            .map(|(v, f)| v[0] * f[0] + v[1] * f[1])
            .sum();
        if power > 0.0 {
            n_pos += 1;
            if n_pos > N_DELAY {
                dt = (dt * F_INC).min(DT_MAX);
                alpha *= F_ALPHA;
            }
        } else {
            n_pos = 0;
            dt = (dt * F_DEC).max(DT_MIN);
            alpha = ALPHA0;
            // undo half of the step that went uphill
            for (p, v) in foam.pos.iter_mut().zip(&vel) {
                p[0] -= 0.5 * dt * v[0];
                p[1] -= 0.5 * dt * v[1];
            }
            vel.iter_mut().for_each(|v| *v = [0.0; 2]);
        }
        for (v, f) in vel.iter_mut().zip(&inter.force) {
            v[0] += dt * f[0];
            v[1] += dt * f[1];
        }
        let norm = |x: &[[f64; 2]]| {
            x.iter()
                .map(|v| v[0] * v[0] + v[1] * v[1])
                .sum::<f64>()
                .sqrt()
        };
        let (vnorm, fnorm) = (norm(&vel), norm(&inter.force));
        if fnorm > 0.0 {
            let mix = alpha * vnorm / fnorm;
            for (v, f) in vel.iter_mut().zip(&inter.force) {
                v[0] = (1.0 - alpha) * v[0] + mix * f[0];
                v[1] = (1.0 - alpha) * v[1] + mix * f[1];
            }
        }
        for (p, v) in foam.pos.iter_mut().zip(&vel) {
            p[0] += dt * v[0];
            p[1] += dt * v[1];
        }
        if it % REORDER_EVERY == 0 {
            reorder(foam, &mut vel);
            // the list names bubbles by their old numbers
            nl.build(&foam.pos, &foam.radii, &foam.bx);
        }
        let builds = nl.builds();
        let with_energy = it % ENERGY_EVERY == 0;
        let e = evaluate(foam, &mut nl, &mut inter, with_energy);
        if with_energy {
            energy = e;
        }
        if nl.builds() != builds {
            if let Some(wider) = skins.rebuilt(it) {
                // the next evaluation builds the new list
                nl = NeighbourList::new(wider, 1.0);
            }
        }
        max_force = inter.max_interior_force;
        if !energy.is_finite() {
            break;
        }
        on_iter(it, energy, max_force);
    }
    if it % ENERGY_EVERY != 0 {
        energy = evaluate(foam, &mut nl, &mut inter, true);
    }
    for p in foam.pos.iter_mut() {
        *p = foam.bx.wrap(*p);
    }
    reorder(foam, &mut vel);
    Equilibration {
        iterations: it,
        max_force,
        energy,
        // the largest force skips NaN: a blown-up packing shows in its energy
        converged: max_force < force_tol && energy.is_finite(),
    }
}

/// The Verlet skin of the packing, adapted to how far bubbles move per iteration. From
/// random centres they move far and a list of skin 0.3 was rebuilt almost every iteration
/// (54% of the time of a 10^5 packing went into rebuilds): a wider skin costs more pairs per
/// force pass and saves rebuilds, a thinner one the reverse. The packing does not depend on
/// the skin, bit for bit: a listed pair out of reach adds exactly zero to every sum, and the
/// pairs of a row are in index order whatever the list holds.
#[derive(Debug, Clone, Copy)]
struct AdaptiveSkin {
    base: f64,
    skin: f64,
    last_build: u64,
    /// The next build is the one a new skin asks for: it measures nothing.
    changed: bool,
}

impl AdaptiveSkin {
    /// Rebuilds fewer iterations apart than this widen the skin ...
    const CLOSE: u64 = 20;
    /// ... and further apart than this make it thinner (down to the configured skin).
    const FAR: u64 = 80;
    const FACTOR: f64 = 1.25;
    /// Widest skin, in units `<R>`: beyond it the pair pass costs more than rebuilds save.
    const MAX: f64 = 1.0;

    fn new(base: f64) -> Self {
        AdaptiveSkin {
            base,
            skin: base,
            last_build: 0,
            changed: false,
        }
    }

    /// The list was rebuilt at iteration `it`: the new skin, if it changes.
    fn rebuilt(&mut self, it: u64) -> Option<f64> {
        let gap = it - self.last_build;
        self.last_build = it;
        if std::mem::take(&mut self.changed) {
            return None;
        }
        let next = if gap < Self::CLOSE {
            (self.skin * Self::FACTOR).min(Self::MAX.max(self.base))
        } else if gap > Self::FAR {
            (self.skin / Self::FACTOR).max(self.base)
        } else {
            self.skin
        };
        (next != self.skin).then(|| {
            self.skin = next;
            self.changed = true;
            next
        })
    }
}

/// Renumbers the bubbles (and their velocities) along [`spatial_order`].
fn reorder(foam: &mut Foam, vel: &mut Vec<[f64; 2]>) {
    let order = spatial_order(&foam.pos, &foam.bx, 2.0);
    let take = |v: &mut Vec<[f64; 2]>| *v = order.iter().map(|&o| v[o as usize]).collect();
    take(&mut foam.pos);
    take(vel);
    foam.radii = order.iter().map(|&o| foam.radii[o as usize]).collect();
    foam.kinds = order.iter().map(|&o| foam.kinds[o as usize]).collect();
}

/// MODEL.md §5 steps 1-3: a random foam, equilibrated, with its boundary bubbles assigned.
pub fn generate(
    spec: &PackingSpec,
    on_iter: &mut dyn FnMut(u64, f64, f64),
) -> Result<(Foam, Equilibration), StateError> {
    let mut foam = random_foam(spec)?;
    let eq = equilibrate(
        &mut foam,
        spec.force_tol,
        spec.max_iterations,
        spec.skin,
        on_iter,
    );
    if !eq.converged && cancel::requested() {
        return Err(format!(
            "the packing was interrupted after {} iterations",
            eq.iterations
        )
        .into());
    }
    if !eq.converged {
        return Err(format!(
            "equilibration did not reach packing.force_tol = {} within packing.max_iterations = {} (largest force {:.3e}); raise max_iterations or force_tol",
            spec.force_tol, spec.max_iterations, eq.max_force
        ).into());
    }
    if foam.bx.has_plates() {
        foam.assign_boundaries();
    }
    Ok((foam, eq))
}

/// The paper's packing of `n` bubbles (flat radii on [0.2, 1.8], phi = 1, seed 1), for tests.
#[cfg(test)]
pub(crate) fn test_spec(n: usize) -> PackingSpec {
    PackingSpec {
        n_bubbles: n,
        ..PackingSpec::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radii_have_mean_one_and_stay_in_range() {
        let mut sys = test_spec(20000);
        for dist in [
            RadiusDistribution::Flat,
            RadiusDistribution::Triangular,
            RadiusDistribution::Gaussian,
        ] {
            sys.radii = dist;
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let r = draw_radii(&sys, &mut rng);
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            assert!((mean - 1.0).abs() < 0.01, "{dist:?} mean {mean}");
            assert!(r.iter().all(|&x| (0.2..=1.8).contains(&x)));
        }
    }

    #[test]
    fn equilibration_ends_force_balanced_and_is_reproducible() {
        let mut foam = random_foam(&test_spec(64)).unwrap();
        let mut energies = Vec::new();
        let eq = equilibrate(&mut foam, 1e-8, 1_000_000, 0.3, &mut |_, e, _| {
            energies.push(e)
        });
        assert!(eq.converged && eq.max_force < 1e-8, "{eq:?}");
        assert!(energies[0] > 10.0 * eq.energy);
        // the result is a force-balanced configuration: recompute independently
        let mut nl = NeighbourList::new(0.3, 1.0);
        nl.build(&foam.pos, &foam.radii, &foam.bx);
        let mut inter = Interactions::default();
        forces::compute(
            &foam.pos,
            &foam.radii,
            &foam.kinds,
            &foam.bx,
            &nl,
            0.0,
            Want::OBSERVED,
            &mut inter,
        );
        assert!(inter.max_interior_force < 1e-8);
        // same seed, same packing, bit for bit
        let mut again = random_foam(&test_spec(64)).unwrap();
        equilibrate(&mut again, 1e-8, 1_000_000, 0.3, &mut |_, _, _| {});
        assert_eq!(again, foam);
    }

    /// The stall of the energy-monotone variant (576 bubbles, seed 1, stuck at 3.9e-7 after
    /// 2e6 iterations) is gone, and 10^4 bubbles converge in a bounded number of iterations.
    #[test]
    fn packings_that_stalled_converge_in_bounded_iterations() {
        let (_, eq) = generate(&test_spec(576), &mut |_, _, _| {}).unwrap();
        assert!(eq.converged && eq.iterations < 10_000, "{eq:?}");
        let (_, eq) = generate(&test_spec(10_000), &mut |_, _, _| {}).unwrap();
        assert!(eq.converged && eq.iterations < 10_000, "{eq:?}");
    }

    /// The skin (configured, then adapted) changes how often the list is rebuilt, never the
    /// packing.
    #[test]
    fn the_packing_does_not_depend_on_the_skin() {
        let pack = |skin| {
            let mut foam = random_foam(&test_spec(400)).unwrap();
            let eq = equilibrate(&mut foam, 1e-7, 1_000_000, skin, &mut |_, _, _| {});
            (foam, eq)
        };
        let (thin, eq) = pack(0.1);
        assert!(eq.converged, "{eq:?}");
        for skin in [0.3, 1.0] {
            assert!(pack(skin) == (thin.clone(), eq), "skin {skin}");
        }
    }

    #[test]
    fn boundary_bubbles_touch_the_plates() {
        let (foam, _) = generate(&test_spec(64), &mut |_, _, _| {}).unwrap();
        let n_bottom = foam.kinds.iter().filter(|k| **k == Kind::Bottom).count();
        let n_top = foam.kinds.iter().filter(|k| **k == Kind::Top).count();
        assert!(n_bottom > 0 && n_top > 0);
        for i in 0..foam.len() {
            let touches =
                foam.pos[i][1] < foam.radii[i] || foam.pos[i][1] > foam.bx.ly - foam.radii[i];
            assert_eq!(touches, foam.kinds[i] != Kind::Interior);
        }
    }

    #[test]
    fn too_narrow_box_is_refused() {
        let e = random_foam(&test_spec(4)).unwrap_err();
        assert!(e.0.contains("too narrow"), "{e}");
    }
}
