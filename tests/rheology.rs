//! `foam rheology flow-curve`: a small flow curve runs, writes its table, fit and figure,
//! a second invocation reuses the runs, and bad input is refused with the option named.

mod common;

#[test]
fn a_flow_curve_runs_fits_and_resumes() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("fc");
    let args = [
        "rheology",
        "flow-curve",
        "--out",
        out.to_str().unwrap(),
        "--n-bubbles",
        "36",
        "--strain",
        "0.3",
        "--seeds",
        "2",
        "--rates",
        "1e-3,3e-3,1e-2,3e-2,1e-1",
        "--set",
        "shear.transient=0.2",
        "--jobs",
        "2",
    ];
    let o = common::foam(&args);
    common::ok(&o);
    let csv = std::fs::read_to_string(out.join("flow_curve.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "phi,rate,stress_xy_mean,stress_xy_sem,pressure_mean,runs"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 5);
    for r in &rows {
        assert!(
            r[2] > 0.0 && r[2].is_finite() && r[3] >= 0.0 && r[5] == 2.0,
            "{r:?}"
        );
    }
    // the stress grows with the rate over two decades (viscous part)
    assert!(rows[4][2] > rows[0][2], "{rows:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("flow_curve.json")).unwrap())
            .unwrap();
    for key in ["yield_stress", "consistency", "exponent"] {
        assert!(
            json[key].as_f64().is_some_and(f64::is_finite),
            "{key}: {json}"
        );
    }
    assert!(json["yield_stress"].as_f64().unwrap() >= 0.0);
    for f in ["flow_curve.png", "flow_curve.svg"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    // again: every run is done already, same numbers
    let again = common::foam(&args);
    common::ok(&again);
    assert!(String::from_utf8_lossy(&again.stderr).contains("done already"));
    assert_eq!(
        std::fs::read_to_string(out.join("flow_curve.csv")).unwrap(),
        csv
    );
}

#[test]
fn bad_flow_curve_input_is_refused_with_the_option_named() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("fc");
    for (extra, needle) in [
        (&["--rates", "1e-3,-1e-2,1e-2,0.1"][..], "--rates: -0.01"),
        (&["--rates", "1e-3,1e-2,1e-1"][..], "at least 4"),
        (&["--phi", "0"][..], "system.phi"),
        (&["--set", "shear.rate=1e-3"][..], "--rates"),
        (&["--set", "shear.rat=1"][..], "rat"),
    ] {
        let mut args = vec!["rheology", "flow-curve", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = common::foam(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: `{err}` lacks `{needle}`");
        assert!(!err.contains("panicked"), "{err}");
    }
}
