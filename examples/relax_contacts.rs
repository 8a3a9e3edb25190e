//! Relax a random packing and read its contact network: 256 bubbles at area fraction 0.9
//! in a periodic (Lees–Edwards, unsheared) box, relaxed by FIRE to forces below 1e-10, then
//! the contacts, the coordination number with and without rattlers, the pressure and the
//! distribution of contact numbers.
//!
//! `cargo run --release --example relax_contacts`

use foam::dynamics::{MeanField, Model};
use foam::model::contacts::DEFAULT_SKIN;
use foam::model::forces::bubble_energies;
use foam::model::geometry::Boundary;
use foam::model::packing::{self, PackingSpec};
use foam::model::Kind;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = PackingSpec {
        n_bubbles: 256,
        phi: 0.9,
        boundary: Boundary::LeesEdwards,
        force_tol: 1e-10,
        ..PackingSpec::default()
    };
    let (foam, eq) = packing::generate(&spec, &mut |_, _, _| {})?;
    println!(
        "relaxed in {} FIRE iterations to max |F| = {:.1e} (converged: {})",
        eq.iterations, eq.max_force, eq.converged
    );

    // the interactions at the relaxed positions (no drag solve)
    let mut model = Model::new(
        &foam,
        0.0,
        1e-4,
        DEFAULT_SKIN,
        1.0,
        Box::new(MeanField::default()),
    );
    model.forces_at(&foam.pos)?;
    let inter = &model.inter;
    let n = foam.len();
    let mut z = vec![0usize; n];
    for &(i, j) in &inter.overlaps {
        z[i as usize] += 1;
        z[j as usize] += 1;
    }
    // rattlers: bubbles with fewer than d + 1 = 3 contacts (one pass: removing them may
    // leave new ones, which a careful count repeats)
    let rattlers = (0..n)
        .filter(|&i| foam.kinds[i] == Kind::Interior && z[i] < 3)
        .count();
    let contacts_backbone: usize = inter
        .overlaps
        .iter()
        .filter(|&&(i, j)| z[i as usize] >= 3 && z[j as usize] >= 3)
        .count();
    let mut energies = Vec::new();
    let pressure = bubble_energies(
        &foam.pos,
        &foam.radii,
        &foam.bx,
        &inter.overlaps,
        &mut energies,
    );
    println!(
        "{} contacts: Z = {:.3}",
        inter.contacts(),
        2.0 * inter.contacts() as f64 / n as f64
    );
    println!(
        "{rattlers} rattlers; without them Z = {:.3}",
        2.0 * contacts_backbone as f64 / (n - rattlers) as f64
    );
    println!(
        "energy {:.4e} F0 <R>, pressure {:.4e} F0/<R>, stress_xy {:+.2e}",
        inter.energy,
        pressure,
        inter.stress_xy(&foam.bx)
    );
    println!("contacts per bubble: count");
    for k in 0..=z.iter().copied().max().unwrap_or(0) {
        let count = z.iter().filter(|&&c| c == k).count();
        if count > 0 {
            println!("{k:2}: {count}");
        }
    }
    println!(
        "first contacts (i, j): {:?}",
        &inter.overlaps[..inter.overlaps.len().min(8)]
    );
    Ok(())
}
