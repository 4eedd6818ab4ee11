//! `sil run` (plant-sim + autopilot over MAVLink in lockstep) reproduces `sil batch` (one
//! process) on the paper scenario, to the precision of the wire.
//!
//! Why not bit-identical: the sim link carries f32 (ODOMETRY position, velocity, quaternion and
//! rates; HIL_ACTUATOR_CONTROLS controls). The autopilot sees the state rounded to f32
//! (relative 6e-8: about 3e-7 m of altitude at 5 m, 1e-8 rad of attitude) and the plant
//! applies forces rounded to f32 (about 5e-7 N at 7 N). Everything else is the same
//! computation: same plant, RK4, observer, law, reference, fault schedule.
//!
//! Tolerances, from the measured differences on this scenario (worst over both controllers,
//! in parentheses) with a margin of about 4×:
//! - forces and fault estimates (N): per sample 4e-6 (measured 1.06e-6 over all samples and
//!   motors: commanded, estimated and true ΔF), metrics 2.5e-6 (6e-7);
//! - angles: metrics 2e-7 deg (3e-8 deg), per-sample true angles 5e-9 rad (7.4e-10 rad);
//! - altitude: metrics 5e-8 m (8e-9 m), per-sample true h 5e-8 m (1.2e-8 m).

mod run_support;

use dobc::Law;
use scenario::Scenario;
use sil::run::{FlightOptions, run_two_process};
use sil::{compute_report, run_in_process};

fn tolerance(path: &str) -> f64 {
    if path.contains("_n") || path.contains("force") {
        2.5e-6
    } else if path.contains("_deg") {
        2e-7
    } else if path.contains("h_m") {
        5e-8
    } else {
        0.0
    }
}

#[test]
fn two_process_paper_run_matches_the_in_process_batch_run_to_f32_wire_precision() {
    let scenario = Scenario::load(&run_support::paper_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (two, flights) = run_two_process(
        &run_support::bins(),
        &scenario,
        Some(&run_support::paper_path()),
        dir.path(),
        &FlightOptions::lockstep(&scenario),
    )
    .unwrap();
    let batch_records = [
        run_in_process(&scenario, Law::Dobc),
        run_in_process(&scenario, Law::Backstepping),
    ];
    let one = compute_report(&scenario, &batch_records).unwrap();

    // The faults were felt: without compensation the altitude drifts (docs/paper-scenario.md).
    let bs = &two.json["runs"]["backstepping"]["tracking"]["post_fault"]["h_m"]["max_abs"];
    assert!(
        bs.as_f64().unwrap() > 0.2,
        "backstepping post-fault |e_h| max = {bs}: the faults were not felt"
    );
    assert!(
        two.passed(),
        "criteria: {:?}",
        two.failures().collect::<Vec<_>>()
    );

    let mut worst = Vec::new();
    run_support::compare_metrics(
        &two.json["runs"],
        &one.json["runs"],
        "runs",
        &tolerance,
        &mut worst,
    );
    for unit in ["_n", "_deg", "h_m"] {
        let w = worst
            .iter()
            .filter(|(p, ..)| p.contains(unit))
            .map(|(_, d, _)| *d)
            .fold(0.0, f64::max);
        eprintln!("metrics with `{unit}`: max |two-process − batch| = {w:e}");
    }
    for (path, diff, tol) in &worst {
        assert!(
            diff <= tol,
            "{path}: two-process and batch differ by {diff:e} (tolerance {tol:e})"
        );
    }

    for (flight, batch) in flights.iter().zip(&batch_records) {
        let law = flight.record.law.name();
        assert_eq!(flight.record.samples.len(), batch.samples.len(), "{law}");
        let (mut df, mut angle, mut h) = (0.0f64, 0.0f64, 0.0f64);
        for (a, b) in flight.record.samples.iter().zip(&batch.samples) {
            assert!(
                (a.t_s - b.t_s).abs() < 1e-12,
                "{law}: t {} vs {}",
                a.t_s,
                b.t_s
            );
            df = df
                .max((a.force_n - b.force_n).amax())
                .max((a.df_hat_n - b.df_hat_n).amax())
                .max((a.df_true_n - b.df_true_n).amax());
            angle = angle.max(
                (a.true_state.xi1 - b.true_state.xi1)
                    .fixed_rows::<3>(0)
                    .amax(),
            );
            h = h.max((a.true_state.xi1[3] - b.true_state.xi1[3]).abs());
        }
        eprintln!(
            "{law}: per-sample max |Δ| forces/estimates {df:e} N, true angles {angle:e} rad, true h {h:e} m"
        );
        assert!(df <= 4e-6, "{law}: forces / estimates differ by {df:e} N");
        assert!(angle <= 5e-9, "{law}: true angles differ by {angle:e} rad");
        assert!(h <= 5e-8, "{law}: true altitude differs by {h:e} m");
    }
}
