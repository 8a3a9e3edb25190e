//! (d): RKC's power-iteration spectral radius, and the stage count that follows it.

use crate::common::*;
use foam::dynamics::integrate::rkc::{self, stability_boundary, stages_for, Rkc};
use foam::dynamics::integrate::Tolerance;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn safety() -> f64 {
    rkc::Settings::default().rho_safety
}

/// The (b) system: spectrum log-spaced in [1, 1e3], `A = M^{-1} H` not symmetric.
fn modal_system() -> (Linear, Vec<foam::dynamics::integrate::V2>) {
    let modal = Modal::new(log_spaced(1.0, 1e3, 20), 7);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let y0: Vec<f64> = (0..20).map(|_| rng.gen_range(-1.0..1.0)).collect();
    (Linear::new(modal.a(), 20), to_v2(&y0))
}

#[test]
fn d_power_iteration_finds_the_largest_eigenvalue_and_stages_follow() {
    let (mut sys, mut y) = modal_system();
    let mut it = Rkc::new(10, rkc::Settings::default());
    let mut t = 0.0;
    let mut table = Vec::new();
    while t < 3.0 {
        let cap = 3.0 - t;
        let h = it
            .step(&mut sys, &mut t, &mut y, cap, Tolerance::absolute(1e-4))
            .unwrap();
        let st = it.state();
        let (sigma, converged) = it.raw_spectral_radius();
        assert!(converged, "power iteration did not converge at t = {t}");
        assert!(
            (sigma / 1e3 - 1.0).abs() < 0.05,
            "σ = {sigma} for λ_max = 1000"
        );
        assert_eq!(st.rho, safety() * sigma);
        let s = it.last_stages();
        assert_eq!(s, stages_for(h, st.rho), "stages at h = {h}");
        // The true radius is inside the stability interval.
        assert!(
            h * 1e3 <= stability_boundary(s),
            "h λ = {} > β({s})",
            h * 1e3
        );
        if table.last().is_none_or(|&(_, s0, _)| s0 != s) {
            table.push((h * 1e3, s, sigma));
        }
    }
    let c = it.counters();
    println!("(d) h·λ_max -> stages (σ): {table:.3?}");
    println!(
        "(d) {c:?}, of which {} evaluations for ρ",
        it.rho_evaluations()
    );
    // Every 25 accepted steps plus once per rejection, plus the first.
    assert!(c.spectral_estimates > c.accepted / 25);
    assert!(c.spectral_estimates <= 1 + c.accepted / 25 + c.rejected);
    assert!(
        table.iter().any(|&(_, s, _)| s >= 8),
        "the run never needed many stages"
    );
}

#[test]
fn d_stage_count_against_h_rho_with_fixed_steps() {
    let lambda = log_spaced(1.0, 1e4, 16);
    let mut rows = Vec::new();
    for h in [1e-4, 1e-3, 1e-2, 0.1, 0.5] {
        let mut sys = Linear::diagonal(&lambda);
        let mut it = Rkc::new(8, rkc::Settings::default());
        let mut y = vec![[1.0, 1.0]; 8];
        fixed_steps(&mut it, &mut sys, &mut y, h, 3);
        let rho = it.spectral_radius().unwrap();
        assert!((rho / (safety() * 1e4) - 1.0).abs() < 0.05, "ρ = {rho}");
        let s = it.last_stages();
        assert_eq!(s, 1 + (1.0 + 1.54 * h * rho).sqrt().floor() as usize);
        assert!(
            y.as_flattened().iter().all(|v| v.abs() <= 1.0),
            "unstable at h = {h}"
        );
        rows.push((h * 1e4, s));
    }
    println!("(d) fixed h: (h·λ_max, stages) = {rows:?}");
    // s ~ sqrt(h ρ): a factor 100 in h is a factor ~10 in stages.
    assert!(rows[4].1 > 5 * rows[2].1);

    // Beyond max_stages the step is shortened to (s² - 1)/(1.54 ρ).
    let mut sys = Linear::diagonal(&lambda);
    let settings = rkc::Settings {
        max_stages: 20,
        ..Default::default()
    };
    let mut it = Rkc::new(8, settings);
    it.set_proposed_step(1.0);
    let (mut t, mut y) = (0.0, vec![[1.0, 1.0]; 8]);
    let h = it
        .step(&mut sys, &mut t, &mut y, 1.0, Tolerance::FIXED)
        .unwrap();
    let rho = it.spectral_radius().unwrap();
    assert_eq!(it.last_stages(), 20);
    assert!((h - 399.0 / (1.54 * rho)).abs() < 1e-15, "h = {h}");
}

#[test]
fn d_reestimates_after_refresh_and_when_the_structure_changes() {
    let (mut sys, mut y) = modal_system();
    let mut it = Rkc::new(10, rkc::Settings::default());
    let h = 0.05;
    fixed_steps(&mut it, &mut sys, &mut y, h, 3);
    let (before, s_before) = (it.counters().spectral_estimates, it.last_stages());
    assert_eq!(before, 1);
    // The stiffness jumps 16-fold from outside (a new shear rate, say): refresh.
    sys.scale = 16.0;
    it.refresh(&mut sys, 0.0, &y).unwrap();
    let mut t = 0.0;
    it.step(&mut sys, &mut t, &mut y, h, Tolerance::FIXED)
        .unwrap();
    assert_eq!(it.counters().spectral_estimates, before + 1);
    let (sigma, _) = it.raw_spectral_radius();
    assert!((sigma / 16e3 - 1.0).abs() < 0.05, "σ = {sigma}");
    let s_after = it.last_stages();
    println!("(d) stiffness x16 at h = {h}: stages {s_before} -> {s_after}");
    assert!((3.7..4.3).contains(&(s_after as f64 / s_before as f64)));
    // Nothing changed: no new estimate.
    it.step(&mut sys, &mut t, &mut y, h, Tolerance::FIXED)
        .unwrap();
    assert_eq!(it.counters().spectral_estimates, before + 1);
    // The system reports a structural change: new estimate.
    sys.version += 1;
    it.step(&mut sys, &mut t, &mut y, h, Tolerance::FIXED)
        .unwrap();
    assert_eq!(it.counters().spectral_estimates, before + 2);
    // And every rho_interval accepted steps (25): steps 1, 26, 51, 76 of 100.
    let mut it = Rkc::new(10, rkc::Settings::default());
    let (mut sys, mut y) = modal_system();
    fixed_steps(&mut it, &mut sys, &mut y, 1e-3, 100);
    assert_eq!(it.counters().spectral_estimates, 4);
}

#[test]
fn d_stages_follow_a_stiffness_jump_seen_by_the_system() {
    // Rates jump 16-fold once τ > 0.5; the system bumps structure_version when it sees it.
    let lambda = log_spaced(1.0, 1e3, 10);
    let mut sys = Switching::new(lambda, 16.0, 0.5);
    let mut it = Rkc::new(6, rkc::Settings::default());
    let (mut t, mut y) = (0.0, vec![[0.0, 0.0]; 6]);
    let mut ratio = Vec::new();
    while t < 1.0 {
        let cap = 1.0 - t;
        let h = it
            .step(&mut sys, &mut t, &mut y, cap, Tolerance::absolute(1e-4))
            .unwrap();
        let st = it.state();
        assert_eq!(it.last_stages(), stages_for(h, st.rho));
        let lmax = if y[5][0] > 0.5 { 16e3 } else { 1e3 };
        assert!(
            h * lmax <= stability_boundary(it.last_stages()),
            "unstable step at t = {t}"
        );
        if t > 0.6 {
            ratio.push(it.raw_spectral_radius().0 / 16e3);
        }
    }
    assert!(
        ratio.iter().all(|r| (r - 1.0).abs() < 0.05),
        "σ/λ_max after the jump: {ratio:?}"
    );
}

#[test]
fn d_a_structure_change_updates_the_radius_with_one_iteration() {
    let (mut sys, mut y) = modal_system();
    let mut it = Rkc::new(10, rkc::Settings::default());
    let h = 1e-3;
    fixed_steps(&mut it, &mut sys, &mut y, h, 3);
    let (rho, spent) = (it.spectral_radius().unwrap(), it.rho_evaluations());
    // The structure changes and the stiffness with it: one evaluation raises the radius.
    sys.scale = 16.0;
    sys.version += 1;
    let mut t = 0.0;
    it.step(&mut sys, &mut t, &mut y, h, Tolerance::FIXED)
        .unwrap();
    assert_eq!(it.rho_evaluations(), spent + 1);
    let raised = it.spectral_radius().unwrap();
    assert!(raised > 10.0 * rho, "ρ {rho} -> {raised}");
    // A change that softens the system may not lower it: only a full estimate does.
    sys.scale = 1.0;
    sys.version += 1;
    it.step(&mut sys, &mut t, &mut y, h, Tolerance::FIXED)
        .unwrap();
    assert_eq!(it.rho_evaluations(), spent + 2);
    assert_eq!(it.spectral_radius(), Some(raised));
}

#[test]
fn d_a_system_bound_replaces_the_power_iteration() {
    let (mut sys, mut y) = modal_system();
    let mut it = Rkc::new(10, rkc::Settings::default());
    fixed_steps(&mut it, &mut sys, &mut y, 1e-3, 2);
    assert!(it.rho_evaluations() > 0);
    let (sigma, _) = it.raw_spectral_radius();
    assert_eq!(it.spectral_radius(), Some(safety() * sigma));
    let spent = it.rho_evaluations();
    // A loose bound is used as it is (the system offers one only where it pays), with no
    // evaluation spent on an estimate.
    sys.bound = Some(5e3);
    it.refresh(&mut sys, 0.0, &y).unwrap();
    fixed_steps(&mut it, &mut sys, &mut y, 1e-3, 1);
    assert_eq!(it.spectral_radius(), Some(5e3));
    assert_eq!(it.last_stages(), stages_for(1e-3, 5e3));
    assert_eq!(it.rho_evaluations(), spent);
}
