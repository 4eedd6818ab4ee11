//! `scenarios/noisy-estimator.toml`: the paper's references and faults on the rigid body, flown
//! on the onboard estimator (noisy IMU, magnetometer, barometer at 1 kHz, PX4 SIH GPS at 8 Hz)
//! against the same file flown on the full state (`sim.state = "odometry"`, noisy.toml's state
//! noise). Measured numbers and the command behind them: docs/math.md, "The onboard estimator".

use dobc::{Law, Vec4};
use fcs::detector::{DetectorParams, FaultDetector};
use plant::{FaultEvent, FaultKind, FaultSchedule};
use scenario::{Scenario, StateSource};
use sil::record::RunRecord;
use sil::run_in_process;
use std::path::Path;

fn load() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/noisy-estimator.toml");
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// RMS of the true tracking error per axis after `from_s` [rad, rad, rad, m].
fn tracking_rms(run: &RunRecord, from_s: f64) -> Vec4 {
    let mut sum = Vec4::zeros();
    let mut n = 0.0;
    for s in run.samples.iter().filter(|s| s.t_s >= from_s) {
        sum += s.tracking_error().component_mul(&s.tracking_error());
        n += 1.0;
    }
    (sum / n).map(f64::sqrt)
}

/// RMS of ΔF − ΔF̂ per motor after `from_s` [N].
fn estimate_rms(run: &RunRecord, from_s: f64) -> Vec4 {
    let mut sum = Vec4::zeros();
    let mut n = 0.0;
    for s in run.samples.iter().filter(|s| s.t_s >= from_s) {
        let e = s.estimate_error_n();
        sum += e.component_mul(&e);
        n += 1.0;
    }
    (sum / n).map(f64::sqrt)
}

/// The fault detector (default parameters, as the autopilot runs it) over a run: the first
/// flag as (time, motor), if any.
fn first_flag(sc: &Scenario, run: &RunRecord) -> Option<(f64, usize)> {
    let params =
        DetectorParams::from_params(&fcs::params::ParamStore::new(), sc.vehicle.hover_force_n());
    let mut d = FaultDetector::new();
    for s in &run.samples {
        d.update(s.t_s, &s.df_hat_n, &s.force_n, &params);
        if let Some(i) = d.flagged().iter().position(|f| *f) {
            return Some((s.t_s, i));
        }
    }
    None
}

#[test]
fn estimator_tracks_within_1_5x_of_the_full_state_and_estimates_the_faults() {
    let sc = load();
    assert_eq!(sc.state_source, StateSource::Estimator);
    let full = Scenario {
        state_source: StateSource::Odometry,
        ..sc.clone()
    };
    let est = run_in_process(&sc, Law::Dobc);
    let odo = run_in_process(&full, Law::Dobc);
    // Felt: motor 2 has lost its 1.47 N (30 % of hover) by 13 s, in both runs.
    for run in [&est, &odo] {
        let s = run.samples.iter().find(|s| s.t_s >= 14.0).unwrap();
        assert!((s.df_true_n[1] + 1.4715).abs() < 0.01, "{:?}", s.df_true_n);
    }
    let (te, to) = (tracking_rms(&est, 8.0), tracking_rms(&odo, 8.0));
    let (fe, fo) = (estimate_rms(&est, 8.0), estimate_rms(&odo, 8.0));
    eprintln!("tracking rms after 8 s, estimator {te:?}, full state {to:?}");
    eprintln!("fault-estimate rms after 8 s, estimator {fe:?}, full state {fo:?}");
    // Measured (seed 1): ratios 1.28, 0.94, 1.45, 1.41 (φ, θ, ψ, h); the goal is 1.5.
    for i in 0..4 {
        assert!(te[i] <= 1.5 * to[i], "axis {i}: {} vs {}", te[i], to[i]);
    }
    // Measured: 0.125, 0.105, 0.112, 0.097 N on the estimator, 0.67–0.68 N on the full state;
    // the goal is 0.15 N (3 % of hover force).
    for i in 0..4 {
        assert!(fe[i] <= 0.15, "motor {}: {} N", i + 1, fe[i]);
    }
}

#[test]
fn a_15_percent_loss_is_isolated_on_the_estimator() {
    let mut sc = load();
    sc.faults = FaultSchedule::new(vec![FaultEvent {
        motor: 1,
        start_s: 10.0,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Partial { fraction: 0.15 },
    }]);
    let run = run_in_process(&sc, Law::Dobc);
    // Felt: 15 % of motor 2's command is gone after the onset.
    let s = run.samples.iter().find(|s| s.t_s >= 12.0).unwrap();
    assert!(
        (s.df_true_n[1] / s.force_n[1] + 0.15).abs() < 1e-3,
        "{:?}",
        s.df_true_n
    );
    let flag = first_flag(&sc, &run);
    eprintln!("first flag {flag:?}");
    let (t, motor) = flag.expect("the loss is detected");
    assert_eq!(motor, 1, "flagged the wrong motor at {t} s");
    // Measured: motor 2 flagged at 10.225 s; the goal is within 0.3 s.
    assert!((10.0..=10.3).contains(&t), "flagged at {t} s");
}

/// Ten simulated minutes on the estimator without a fault: no flag.
/// Behind FTQUAD_SLOW=1 (600,000 steps).
#[test]
fn no_false_alarm_in_10_minutes_on_the_estimator() {
    let minutes = if std::env::var_os("FTQUAD_SLOW").is_some() {
        10.0
    } else {
        1.0
    };
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/noisy-estimator.toml"),
    )
    .unwrap();
    let mut table: toml::Table = text.parse().unwrap();
    table.remove("fault");
    table.remove("criteria");
    scenario::set_key(
        &mut table,
        "sim.duration_s",
        toml::Value::Float(minutes * 60.0),
    )
    .unwrap();
    let sc = Scenario::from_table(&table, "noisy-estimator without faults").unwrap();
    assert!(sc.faults.events().is_empty());
    let run = run_in_process(&sc, Law::Dobc);
    assert_eq!(first_flag(&sc, &run), None);
}
