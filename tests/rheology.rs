//! `foam rheology`: a small flow curve runs, writes its table, fit and figure, a second
//! invocation reuses the runs, and bad input is refused with the option named; likewise
//! the oscillation, jamming, creep and critical-scaling commands.

use foam::io::run_folder;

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
        (&["--set", "shear.rate=1e-3"][..], "sets shear.rate itself"),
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

/// `foam rheology collapse` on tiny foams either side of jamming: Lees–Edwards by default,
/// a table with the scaled coordinates, the fit beside Olsson & Teitel's, the figure; too
/// few gas fractions are refused.
#[test]
fn a_collapse_runs_either_side_of_jamming() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("collapse");
    let o = common::foam(&[
        "rheology",
        "collapse",
        "--out",
        out.to_str().unwrap(),
        "--n-bubbles",
        "36",
        "--strain",
        "0.3",
        "--seeds",
        "1",
        "--phis",
        "0.78,0.84,0.92",
        "--rates",
        "1e-3,1e-2,1e-1",
        "--jobs",
        "2",
    ]);
    common::ok(&o);
    let csv = std::fs::read_to_string(out.join("collapse.csv")).unwrap();
    assert!(csv.starts_with(
        "phi,rate,stress_xy_mean,stress_xy_sem,scaled_stress,scaled_fluidity,above,runs\n"
    ));
    assert_eq!(csv.lines().count(), 1 + 9);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("collapse.json")).unwrap()).unwrap();
    assert_eq!(json["boundary"], "lees-edwards");
    assert_eq!(json["olsson_teitel"][0], 0.8415);
    if let Some(phi_c) = json["fit"]["phi_c"].as_f64() {
        assert!((0.78..=0.92).contains(&phi_c), "{json}");
    }
    // the denser foam carries more stress at every rate
    let stress = |phi: f64, rate: f64| {
        json["points"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["phi"] == phi && p["rate"] == rate)
            .and_then(|p| p["stress_xy_mean"].as_f64())
            .unwrap()
    };
    for rate in [1e-3, 1e-2, 1e-1] {
        assert!(stress(0.92, rate) > stress(0.78, rate), "{json}");
    }
    for f in ["collapse.png", "collapse.svg"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    let o = common::foam(&[
        "rheology",
        "collapse",
        "--out",
        out.to_str().unwrap(),
        "--phis",
        "0.8,0.9",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at least 3 gas fractions"));
}

fn oscillation(out: &std::path::Path, omega: &str) -> Vec<String> {
    // 36 bubbles at phi = 1, amplitude 1e-3 (no rearrangement): one cycle (4e-3 of
    // accumulated strain) of transient, three measured
    common::run_args(
        out,
        &[
            "system.n_bubbles=36",
            "shear.protocol=oscillatory",
            "shear.amplitude=1e-3",
            &format!("shear.frequency={omega}"),
            "shear.transient=0.004",
            "shear.strain=0.012",
            "output.interval=0.0002",
            "output.checkpoint_interval=0.002",
            "output.trajectory_interval=0.001",
        ],
    )
}

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join(foam::io::summary::FILE)).unwrap())
        .unwrap()
}

/// An elastic solid with a viscous part: G' stays, G'' vanishes with the frequency.
#[test]
fn a_small_oscillation_is_elastic_as_the_frequency_goes_to_zero() {
    let d = tempfile::tempdir().unwrap();
    let moduli: Vec<(f64, f64)> = ["1e-2", "1e-3"]
        .iter()
        .map(|w| {
            let out = d.path().join(w);
            common::ok(&common::foam(&oscillation(&out, w)));
            let s = summary(&out);
            assert_eq!(s["cycles_measured"], 3, "{s}");
            assert_eq!(s["t1_total"], 0, "a rearrangement: not the elastic regime");
            (
                s["storage_modulus"].as_f64().unwrap(),
                s["loss_modulus"].as_f64().unwrap(),
            )
        })
        .collect();
    let [(g1, l1), (g2, l2)] = [moduli[0], moduli[1]];
    assert!(g1 > 0.0 && g2 > 0.0 && l1 > 0.0 && l2 > 0.0, "{moduli:?}");
    assert!(
        (g1 - g2).abs() < 0.1 * g2,
        "G' changes with omega: {moduli:?}"
    );
    // G'' ~ eta omega: a tenth of the frequency, about a tenth of the loss
    assert!(l2 < 0.2 * l1, "{moduli:?}");
    assert!(l2 < 0.05 * g2, "{moduli:?}");
}

#[test]
fn an_oscillation_resumes_exactly_and_its_keys_belong_to_it() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    common::ok(&common::foam(&oscillation(&a, "1e-2")));
    common::crash_and_resume(&oscillation(&b, "1e-2"), &b, "3,7");
    common::same_files(
        &a,
        &b,
        &[
            run_folder::FINAL,
            run_folder::TIMESERIES,
            run_folder::TRAJECTORY,
            foam::io::summary::FILE,
        ],
    );
    // keys of another protocol, and bad values, are refused with the key named
    for (sets, needle) in [
        (
            &["shear.amplitude=0.1"][..],
            "shear.amplitude belongs to shear.protocol = \"oscillatory\", not \"rate\"",
        ),
        (
            &["shear.protocol=oscillatory", "shear.frequency=-1"][..],
            "shear.frequency",
        ),
        (
            &["shear.protocol=oscillatory", "shear.aqs_step=1e-3"][..],
            "shear.aqs_step belongs",
        ),
    ] {
        let o = common::foam(&common::run_args(&d.path().join("bad"), sets));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sets:?}: {err}");
        assert!(err.contains(needle), "{sets:?}: `{err}` lacks `{needle}`");
    }
}

/// A small and a large amplitude: solid (G' > G'') and yielded (G'' > G'), with the
/// crossing between them, from `foam rheology oscillation`.
#[test]
fn an_amplitude_sweep_finds_the_yielding_crossing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("osc");
    let o = common::foam(&[
        "rheology",
        "oscillation",
        "--out",
        out.to_str().unwrap(),
        "--n-bubbles",
        "36",
        "--frequency",
        "1e-2",
        "--amplitudes",
        "1e-3,1",
        "--cycles",
        "2",
        "--seeds",
        "1",
    ]);
    common::ok(&o);
    let csv = std::fs::read_to_string(out.join("oscillation.csv")).unwrap();
    assert!(
        csv.starts_with(
            "amplitude,frequency,storage_modulus,storage_sem,loss_modulus,loss_sem,runs\n"
        ),
        "{csv}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("oscillation.json")).unwrap())
            .unwrap();
    let p = &json["points"];
    let g = |i: usize, k: &str| p[i][k].as_f64().unwrap();
    assert!(
        g(0, "storage_modulus") > 3.0 * g(0, "loss_modulus"),
        "{json}"
    );
    assert!(g(1, "loss_modulus") > g(1, "storage_modulus"), "{json}");
    let c = json["crossing_amplitude"].as_f64().unwrap();
    assert!(c > 1e-3 && c < 1.0, "{c}");
    assert!(out.join("oscillation.png").is_file() && out.join("oscillation.svg").is_file());
    let o = common::foam(&[
        "rheology",
        "oscillation",
        "--out",
        out.to_str().unwrap(),
        "--amplitudes",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--amplitudes: 0"));
}

/// `foam rheology jamming` on small foams: unjammed below phi_c (G = 0), G and Z grow
/// above; and G matches the finite difference of the stress under quasistatic steps from
/// the same packing.
#[test]
fn jamming_measures_a_modulus_that_matches_the_quasistatic_stress_slope() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("jam");
    let o = common::foam(&[
        "rheology",
        "jamming",
        "--out",
        out.to_str().unwrap(),
        "--n-bubbles",
        "36",
        "--phis",
        "0.7,0.9,1.0",
        "--seeds",
        "1",
        "--frequency",
        "1e-2",
        "--slow-rate",
        "1e-3",
        "--slow-strain",
        "0.3",
    ]);
    common::ok(&o);
    let csv = std::fs::read_to_string(out.join("jamming.csv")).unwrap();
    assert!(csv.starts_with("phi,shear_modulus,shear_modulus_sem,yield_stress,yield_stress_sem,pressure,contact_number,rattler_fraction,runs\n"), "{csv}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("jamming.json")).unwrap()).unwrap();
    let p = &json["points"];
    let v = |i: usize, k: &str| p[i][k].as_f64().unwrap();
    // unjammed at 0.7: nothing but transient contacts of the flow
    assert!(
        v(0, "shear_modulus") < 1e-2 * v(2, "shear_modulus")
            && v(0, "pressure") < 1e-3 * v(2, "pressure"),
        "{json}"
    );
    assert!(
        v(1, "shear_modulus") > 0.0 && v(2, "shear_modulus") > 0.0,
        "{json}"
    );
    assert!(
        v(2, "pressure") > v(1, "pressure") && v(2, "contact_number") > v(1, "contact_number"),
        "{json}"
    );
    assert!(
        v(2, "contact_number") > 4.0 && v(2, "yield_stress") > 0.0,
        "{json}"
    );
    assert!(out.join("jamming.png").is_file() && out.join("jamming.svg").is_file());
    // the finite difference: quasistatic steps of 1e-4 from the packing at phi = 1
    let start = out.join("phi=1_modulus/base/seed=1/start.csv");
    let aqs = d.path().join("aqs");
    common::ok(&common::foam(&[
        "run",
        "-q",
        "--start",
        start.to_str().unwrap(),
        "--out",
        aqs.to_str().unwrap(),
        "--set",
        "shear.protocol=aqs",
        "--set",
        "shear.transient=0",
        "--set",
        "shear.strain=3e-4",
        "--set",
        "output.trajectory_interval=0",
    ]));
    let mut rows = csv::Reader::from_path(aqs.join(run_folder::AQS)).unwrap();
    let stress: Vec<f64> = rows
        .records()
        .map(|r| r.unwrap()[2].parse::<f64>().unwrap())
        .collect();
    assert_eq!(stress.len(), 3);
    let slope = (stress[2] - stress[0]) / 2e-4;
    let g = v(2, "shear_modulus");
    assert!(
        (slope - g).abs() < 0.1 * g,
        "G {g} vs d sigma / d gamma {slope}"
    );
}

/// `foam rheology creep`: a stress far below the yield stress stops, one far above flows;
/// the table, the bracket of the yield stress and the figure are written.
#[test]
fn a_creep_sweep_stops_below_and_flows_above_the_yield_stress() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("creep");
    let o = common::foam(&[
        "rheology",
        "creep",
        "--out",
        out.to_str().unwrap(),
        "--n-bubbles",
        "36",
        "--stresses",
        "1e-3,3e-2",
        "--duration",
        "5e3",
        "--strain",
        "1",
        "--seeds",
        "1",
        "--jobs",
        "2",
    ]);
    common::ok(&o);
    let csv = std::fs::read_to_string(out.join("creep.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "stress,rate_measured,rate_sem,stress_xy_time_mean,strain_final,time_end,flowing,runs"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2);
    // the stopped run never reached its measured part; the flowing one's foam carries
    // part of the applied stress
    assert!(
        rows[0][3].is_nan() && rows[1][3] > 0.0 && rows[1][3] < 3e-2,
        "{rows:?}"
    );
    let rows: Vec<Vec<f64>> = rows
        .into_iter()
        .map(|mut r| {
            r.remove(3);
            r
        })
        .collect();
    // stopped: the whole duration, a small strain; flowing: the whole strain, early
    assert_eq!((rows[0][4], rows[0][5]), (5e3, 0.0), "{rows:?}");
    assert!(rows[0][3] > 0.0 && rows[0][3] < 0.2, "{rows:?}");
    assert!(
        rows[1][4] < 5e3 && rows[1][5] == 1.0 && rows[1][3] == 1.0,
        "{rows:?}"
    );
    assert!(rows[1][1] > 100.0 * rows[0][1], "{rows:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("creep.json")).unwrap()).unwrap();
    assert_eq!(json["stopped_below"].as_f64(), Some(1e-3));
    assert_eq!(json["flowing_above"].as_f64(), Some(3e-2));
    for f in ["creep.png", "creep.svg"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    // its own keys are its options
    let o = common::foam(&[
        "rheology",
        "creep",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "shear.stress=0.1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("creep sets shear.stress itself"));
}
