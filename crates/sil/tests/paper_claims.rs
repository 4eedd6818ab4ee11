//! The paper's claims on the paper scenario (docs/paper-scenario.md), measured on the
//! in-process closed loop: the fault is felt, both controllers agree before it, DOBC keeps
//! tracking afterwards while backstepping drifts (worst in altitude), and the estimates follow
//! the faults with the lag set by A.
//!
//! Measured values quoted in comments are from `sil batch scenarios/paper.toml` at 1 kHz
//! (identical in debug and release: the run is deterministic).

mod common;

use common::{paper, rms};
use dobc::Law;
use scenario::{PAPER_TOML, Scenario};
use sil::metrics::run_metrics;
use sil::{RunRecord, run_in_process};

fn metrics(record: &RunRecord) -> sil::metrics::RunMetrics {
    let p = paper();
    run_metrics(record, p.scenario.fault_onset_s(), p.scenario.dt_s)
}

#[test]
fn the_fault_was_felt_backstepping_altitude_error_grows_after_onset() {
    let b = metrics(&paper().backstepping);
    // Measured: pre-fault RMS e_h = 6.4e-5 m, post-fault 0.32 m (max 0.47 m): ~5000×. The 100×
    // demanded here leaves a wide margin and still proves the faults reached the plant.
    let pre = b.tracking.pre_fault.h_m.rms;
    let post = b.tracking.post_fault.h_m.rms;
    assert!(
        post > 100.0 * pre,
        "backstepping e_h RMS: pre {pre} m, post {post} m"
    );
    assert!(
        post > 0.1,
        "post-fault backstepping e_h RMS {post} m: the faults were not felt"
    );
    // The true ΔF really is there: −1.962 N on motor 3 at the end (40 % of hover force).
    let last = paper().backstepping.samples.last().unwrap();
    assert!(
        (last.df_true_n[2] + 1.962).abs() < 1e-12,
        "{:?}",
        last.df_true_n
    );
}

#[test]
fn controllers_identical_before_the_first_fault_up_to_the_observer_residual() {
    // Not bitwise: before 8 s the two laws differ only by DOBC's −ΔF̂ term, and ΔF̂ is not exactly
    // zero without a fault. The forward-Euler observer integrates r(ξ_k, F_k) held over the
    // step while the plant's G(ξ1) and (∂P/∂ξ1)ξ2 vary within it, which leaves a residual of
    // order dt (measured max |ΔF̂| = 7.0e-6 N at 1 kHz, 1.4e-5 at 500 Hz, 3.5e-6 at 2 kHz).
    // DOBC feeds that back, so the states part at the 1e-6 level (measured max 2.55e-6 over
    // all components of ξ before 8 s), five orders of magnitude below the post-fault split.
    let p = paper();
    let onset = p.scenario.fault_onset_s().unwrap();
    let (mut max_df_hat, mut max_state) = (0.0f64, 0.0f64);
    for (d, b) in p
        .dobc
        .samples
        .iter()
        .zip(&p.backstepping.samples)
        .take_while(|(d, _)| d.t_s < onset)
    {
        assert_eq!(d.t_s, b.t_s);
        assert_eq!(d.reference, b.reference, "same reference at t = {}", d.t_s);
        assert_eq!(
            d.df_true_n,
            dobc::Vec4::zeros(),
            "no fault before the onset"
        );
        max_df_hat = max_df_hat.max(d.df_hat_n.amax()).max(b.df_hat_n.amax());
        max_state = max_state
            .max((d.true_state.xi1 - b.true_state.xi1).amax())
            .max((d.true_state.xi2 - b.true_state.xi2).amax());
    }
    assert!(
        max_df_hat < 1.5e-5,
        "pre-fault observer residual {max_df_hat} N (measured 7.0e-6)"
    );
    assert!(
        max_state < 5e-6,
        "pre-fault state difference {max_state} (measured 2.55e-6)"
    );
    // The first samples are bitwise identical: ΔF̂(0) = 0 exactly (ẑ(0) = −P(ξ(0))).
    assert_eq!(p.dobc.samples[0], p.backstepping.samples[0]);

    // And the difference is the observer's O(dt) residual: halving dt halves it.
    let fast = PAPER_TOML
        .replace("rate_hz = 1000.0", "rate_hz = 2000.0")
        .replace("duration_s = 25.0", "duration_s = 16.5");
    let fast = Scenario::from_toml_str(&fast, "paper at 2 kHz")
        .expect("valid variant of the paper scenario");
    let (d2, b2) = (
        run_in_process(&fast, Law::Dobc),
        run_in_process(&fast, Law::Backstepping),
    );
    let max_state_2khz = d2
        .samples
        .iter()
        .zip(&b2.samples)
        .take_while(|(d, _)| d.t_s < onset)
        .map(|(d, b)| {
            (d.true_state.xi1 - b.true_state.xi1)
                .amax()
                .max((d.true_state.xi2 - b.true_state.xi2).amax())
        })
        .fold(0.0, f64::max);
    let ratio = max_state / max_state_2khz;
    // Measured 2.0000 (2.5528e-6 / 1.2764e-6): first order in dt.
    assert!(
        (1.9..2.1).contains(&ratio),
        "1 kHz / 2 kHz pre-fault difference ratio {ratio}"
    );
}

#[test]
fn dobc_post_fault_altitude_rms_is_a_small_fraction_of_backsteppings() {
    let d = metrics(&paper().dobc);
    let b = metrics(&paper().backstepping);
    // Measured: DOBC 0.0057 m, backstepping 0.322 m, ratio 0.018. Why 0.05: backstepping's
    // error is the steady offset (I + K1 K2)⁻¹ G B ΔF of the lost thrust (0.44 m with all three
    // faults in), which DOBC cancels; what DOBC keeps is the lag of its estimate (time constant
    // 1/a = 0.1 s) times the fault's rate of change, filtered by the tracking loop, i.e. of order
    // 1/a × dΔF/dt / (thrust per metre). That is a few per cent of the offset, not tens: a
    // ratio above 0.05 would mean the compensation is degraded (e.g. wrong sign, lag, or gain),
    // while 0.05 is ~2.8× the measured value, margin for any correct discretisation.
    let ratio = d.tracking.post_fault.h_m.rms / b.tracking.post_fault.h_m.rms;
    assert!(
        ratio < 0.05,
        "DOBC/backstepping post-fault e_h RMS = {ratio}"
    );
    // The same holds for every attitude axis (measured ratios φ 0.022, θ 0.065, ψ 0.072).
    for (name, dv, bv) in [
        (
            "phi",
            d.tracking.post_fault.phi_deg.rms,
            b.tracking.post_fault.phi_deg.rms,
        ),
        (
            "theta",
            d.tracking.post_fault.theta_deg.rms,
            b.tracking.post_fault.theta_deg.rms,
        ),
        (
            "psi",
            d.tracking.post_fault.psi_deg.rms,
            b.tracking.post_fault.psi_deg.rms,
        ),
    ] {
        assert!(
            dv < 0.15 * bv,
            "{name}: DOBC {dv} deg vs backstepping {bv} deg"
        );
    }
}

#[test]
fn dobc_final_errors_near_zero_while_backstepping_keeps_an_offset() {
    let d = metrics(&paper().dobc).tracking.final_2s_mean;
    let b = metrics(&paper().backstepping).tracking.final_2s_mean;
    // Measured over 23–25 s: DOBC e_h −1.4e-3 m, e_φ 3.8e-5°, e_θ 0.025°, e_ψ 0.104° (yaw is the
    // slow loop, poles −0.1 ± j); backstepping e_h −0.432 m, e_φ 2.72°, e_θ −1.97°, e_ψ 1.49°.
    assert!(d.h_m.abs() < 0.005, "DOBC final e_h {} m", d.h_m);
    assert!(
        b.h_m < -0.3,
        "backstepping final e_h {} m: expected to settle low",
        b.h_m
    );
    for (name, dv, bv) in [
        ("phi", d.phi_deg, b.phi_deg),
        ("theta", d.theta_deg, b.theta_deg),
        ("psi", d.psi_deg, b.psi_deg),
    ] {
        assert!(dv.abs() < 0.2, "DOBC final e_{name} {dv} deg");
        assert!(bv.abs() > 1.0, "backstepping final e_{name} {bv} deg");
        assert!(
            dv.abs() < 0.1 * bv.abs(),
            "{name}: DOBC {dv} deg vs backstepping {bv} deg"
        );
    }
}

#[test]
fn estimates_follow_the_faults_with_the_lag_set_by_a() {
    let p = paper();
    let m = metrics(&p.dobc);
    let a = p.scenario.gains.a;
    // Post-fault RMS of ΔF − ΔF̂ per motor, measured 0.078, 0.040, 0.054, 4.1e-6 N; bounds
    // ~1.3× above. Motor 4 has no fault: only the discretisation residual remains.
    let bounds = [0.1, 0.055, 0.07, 2e-5];
    for (i, bound) in bounds.iter().enumerate() {
        let r = m.fault_estimate.post_fault.rms_n[i];
        assert!(
            r < *bound,
            "motor {}: estimate error RMS {r} N ≥ {bound}",
            i + 1
        );
    }

    // Motor 1 after its ramp: ΔF1 = −(1 + 0.5 sin 2(t − 8)), and e obeys ė = −a e + dΔF/dt,
    // i.e. e = s/(s + a) ΔF: the constant part is rejected and the sinusoid leaves
    // |e1| = 0.5 ω / sqrt(a² + ω²) = 0.0981 N with ω = 2 rad/s, a = 10 /s. Measured max over
    // 12–25 s: 0.09759 N at 1 kHz (0.09783 at 2 kHz: the 0.5 % gap is discretisation).
    let omega = 2.0;
    let expected = 0.5 * omega / (a[0] * a[0] + omega * omega).sqrt();
    let amp = p
        .dobc
        .samples
        .iter()
        .filter(|s| s.t_s >= 12.0)
        .map(|s| s.estimate_error_n()[0].abs())
        .fold(0.0, f64::max);
    assert!(
        (amp / expected - 1.0).abs() < 0.01,
        "motor-1 steady lag amplitude {amp} N, first-order filter gives {expected} N"
    );

    // Motor 2 after its ramp ends at 13 s: ΔF2 is constant, so e2 decays as e^{−a t}. Least
    // squares on ln|e2| over 13.0–13.3 s (|e2| from 4.5e-2 to 2.2e-3 N, well above the 1e-5 N
    // residual floor). Forward Euler gives −ln(1 − a dt)/dt = 10.050 /s; measured 10.055.
    let pts: Vec<(f64, f64)> = p
        .dobc
        .samples
        .iter()
        .filter(|s| (13.0..=13.3).contains(&s.t_s))
        .map(|s| (s.t_s, s.estimate_error_n()[1].abs().ln()))
        .collect();
    let n = pts.len() as f64;
    let (mt, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mt).powi(2)).sum::<f64>();
    let rate = -slope;
    assert!(
        (rate / a[1] - 1.0).abs() < 0.02,
        "motor-2 estimate error decays at {rate} /s, a = {}",
        a[1]
    );
}

/// `ρ_ΔF = max_t Σ_i |dΔF_i/dt|` from the fault schedule (central differences on a 0.1 ms grid;
/// the paper's faults are offsets, independent of the command).
fn rho_df(scenario: &Scenario, norm: impl Fn(&dobc::Vec4) -> f64) -> f64 {
    let h = 1e-4;
    let f = dobc::Vec4::repeat(scenario.vehicle.hover_force_n());
    let n = (scenario.duration_s / h) as usize;
    (1..n)
        .map(|i| {
            let t = i as f64 * h;
            norm(
                &((scenario.faults.delta_f(t + h, &f) - scenario.faults.delta_f(t - h, &f))
                    / (2.0 * h)),
            )
        })
        .fold(0.0, f64::max)
}

#[test]
fn remark2_bound_holds_on_the_paper_scenario() {
    let p = paper();
    let rho_a = dobc::bounds::rho_a(&p.scenario.gains);
    // Σ|dΔF_i/dt| ≥ ‖dΔF/dt‖₂, so this ρ_ΔF bounds eq. (8) as Remark 2 needs. Measured 3.985 N/s
    // (at t ≈ 16.5 s, motor 3's ramp on top of motor 1's fluctuation): bound 0.398 N.
    let rho = rho_df(&p.scenario, |d| d.abs().sum());
    let bound = dobc::bounds::remark2_bound(rho, rho_a);
    assert!((3.9..4.1).contains(&rho), "ρ_ΔF = {rho} N/s");
    // The estimate starts exact (e(0) = 0 ≤ bound), so by Remark 3 there is no transient to
    // wait for: the bound holds from t = 0. Measured worst ‖e‖₂ / bound = 0.86 (t = 16.59 s).
    for run in [&p.dobc, &p.backstepping] {
        let worst = run
            .samples
            .iter()
            .map(|s| (s.estimate_error_n().norm() / bound, s.t_s))
            .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
        assert!(
            worst.0 <= 1.0,
            "{:?}: ‖ΔF − ΔF̂‖ = {} × the Remark 2 bound at t = {} s",
            run.law,
            worst.0,
            worst.1
        );
        assert!(
            worst.0 > 0.5,
            "{:?}: the bound is not approached ({}): is the estimate lag right?",
            run.law,
            worst.0
        );
    }
}

#[test]
fn estimation_error_is_the_same_whichever_controller_flies() {
    // ė = −A e + dΔF/dt (eq. 18) does not contain the control, so ΔF − ΔF̂ must be the same
    // in both runs, though their states differ by up to 0.47 m and 4° after the faults. What
    // differs is the observer's O(dt) discretisation residual, which depends on the trajectory:
    // measured max |e_dobc − e_backstepping| = 1.61e-5 N at 1 kHz (3.2e-5 at 500 Hz, 8.1e-6 at
    // 2 kHz), against a max |e| of 0.34 N.
    let p = paper();
    let mut max_diff = 0.0f64;
    let mut max_e = 0.0f64;
    for (d, b) in p.dobc.samples.iter().zip(&p.backstepping.samples) {
        max_diff = max_diff.max((d.estimate_error_n() - b.estimate_error_n()).amax());
        max_e = max_e.max(d.estimate_error_n().amax());
    }
    assert!(max_diff < 3e-5, "max |e_dobc − e_bs| = {max_diff} N");
    assert!(
        max_e > 0.3,
        "max |e| = {max_e} N: the faults did not excite the observer"
    );
    // And both are the discrete first-order filter of the true fault alone, with no knowledge
    // of the plant or the controller: the forward-Euler observer gives
    // ΔF̂_{k+1} = ΔF̂_k + a dt (ū_k − ΔF̂_k), ū_k the mean of ΔF over [t_k, t_k + dt] (what the
    // change of ξ2 over the step integrates), up to the same O(dt) residual.
    let a = p.scenario.gains.a;
    let dt = p.scenario.dt_s;
    let f = dobc::Vec4::repeat(p.scenario.vehicle.hover_force_n());
    let df = |t: f64| p.scenario.faults.delta_f(t, &f);
    let mut filt = dobc::Vec4::zeros();
    let mut max_filter_diff = 0.0f64;
    for (k, (d, b)) in p
        .dobc
        .samples
        .iter()
        .zip(&p.backstepping.samples)
        .enumerate()
    {
        for run in [d, b] {
            max_filter_diff = max_filter_diff.max((run.df_hat_n - filt).amax());
        }
        let t = p.scenario.time_of_step(k as u64);
        let mean = (df(t) + 4.0 * df(t + dt / 2.0) + df(t + dt)) / 6.0; // Simpson
        filt += (mean - filt).component_mul(&a) * dt;
    }
    // Measured 1.87e-5 N, the residual again (the continuous filter a/(s + a) is 1.6e-3 N
    // away: forward Euler's a dt / 2 relative lag on a 0.34 N error).
    assert!(
        max_filter_diff < 4e-5,
        "max |ΔF̂ − discrete filter of ΔF| = {max_filter_diff} N"
    );
}

#[test]
fn estimate_error_rms_within_samples_matches_metrics() {
    // The report's fault-estimate RMS is the RMS of ΔF − ΔF̂ over t ≥ onset (cross-check of the
    // metric's window with an independent computation).
    let p = paper();
    let m = metrics(&p.dobc);
    let onset = p.scenario.fault_onset_s().unwrap();
    for i in 0..4 {
        let direct = rms(p
            .dobc
            .samples
            .iter()
            .filter(|s| s.t_s >= onset)
            .map(|s| s.estimate_error_n()[i]));
        assert!(
            (direct - m.fault_estimate.post_fault.rms_n[i]).abs() <= 1e-12 * direct.max(1e-12),
            "motor {}",
            i + 1
        );
    }
}
