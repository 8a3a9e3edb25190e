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
    // saw-tooth: slow rises interrupted by sudden drops of at least 5% of E
    let big_drops = e.windows(2).filter(|w| w[1] < 0.95 * w[0]).count();
    let rises = e.windows(2).filter(|w| w[1] > w[0]).count();
    assert!(big_drops >= 1 && rises > e.len() / 2, "{big_drops} drops, {rises} rises");
    assert!(s.drops_counted >= 1);
}
