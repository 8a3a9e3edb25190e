//! The sheared 144-bubble foam under local dissipation (issue: local dissipation).

use foam::config::{Config, DissipationForm};
use foam::run::{run, Silent};

#[test]
fn local_dissipation_shears_144_bubbles_to_strain_2() {
    let mut cfg = Config::default();
    cfg.dynamics.dissipation = DissipationForm::Local;
    cfg.shear.transient = 0.5;
    cfg.shear.strain = 1.5;
    let dir = tempfile::tempdir().unwrap();
    let s = run(&cfg, None, dir.path(), &mut Silent).unwrap();
    assert_eq!(s.status, "completed");
    let text = std::fs::read_to_string(dir.path().join("timeseries.csv")).unwrap();
    let e: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
        .collect();
    assert_eq!(e.len(), 201);
    assert!(e.iter().all(|x| x.is_finite() && *x > 0.0));
    // saw-tooth: E rises most of the time, and falls in drops of several E_b
    let rises = e.windows(2).filter(|w| w[1] > w[0]).count();
    assert!(rises > e.len() / 2, "{rises} rises");
    let drops = std::fs::read_to_string(dir.path().join("drops.csv")).unwrap();
    let largest = drops
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    assert!(
        s.drops_counted >= 1 && largest > 2.0,
        "largest drop {largest} E_b"
    );
}
