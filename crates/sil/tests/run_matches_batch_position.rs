//! `sil run` (plant-sim + autopilot over MAVLink in lockstep) flies a position scenario as
//! `sil batch` does: the autopilot's position loop (`scenario::PositionFrontEnd`, the one batch
//! uses) sets φd, θd from the NED position and velocity received in ODOMETRY, and the report's
//! `position.*` figures, read back from the flight ULog's `dobc_position`, agree with batch's.
//!
//! The square mission, shortened to keep the test fast: 9 s (the first leg, 20 m north at
//! 5 m/s, and its waypoint reached and held), with motor 1's 30 % abrupt loss moved to 3 s,
//! mid-leg.
//!
//! Why not bit-identical: the sim link carries f32 (see `run_matches_batch.rs`): the position
//! loop sees the position rounded to f32 (relative 6e-8: about 1e-6 m at 20 m, twenty times the
//! altitude's rounding in the paper scenario) and the plant applies forces rounded to f32; the
//! position loop turns that into attitude references, so forces differ more than in the paper
//! run. Tolerances, from the measured differences on this scenario (worst over both
//! controllers, in parentheses) with a margin of about 4×:
//! - forces and fault estimates (N): metrics 3e-4 (7.2e-5: backstepping's smallest force on
//!   motor 3, in the transient after the abrupt fault);
//! - angles: metrics 6e-6 deg (1.5e-6 deg); altitude: metrics 5e-8 m (9.2e-9 m);
//! - horizontal position figures: metrics 4e-6 m (8.1e-7 m), per-sample position 4e-6 m
//!   (9.8e-7 m); waypoint targets, reach times and counts exact (measured: equal).

mod run_support;

use dobc::Law;
use scenario::Scenario;
use sil::run::{FlightOptions, run_two_process};
use sil::{compute_report, run_in_process};

/// The category of the metric at `path` and its tolerance (module docs).
fn tolerance(path: &str) -> (&'static str, f64) {
    if path.contains(".position.") {
        if path.ends_with("_s")
            || path.contains("steps")
            || path.contains("waypoints_")
            || path.ends_with("complete")
        {
            ("position counts and times", 0.0)
        } else {
            ("position m", 4e-6)
        }
    } else if path.contains("_n") || path.contains("force") {
        ("N", 3e-4)
    } else if path.contains("_deg") {
        ("deg", 6e-6)
    } else if path.contains("h_m") {
        ("h m", 5e-8)
    } else {
        ("other", 0.0)
    }
}

#[test]
fn two_process_square_mission_matches_the_in_process_batch_run_to_f32_wire_precision() {
    let original = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/square-mission.toml");
    let text = std::fs::read_to_string(&original).unwrap();
    assert!(text.contains("duration_s = 45.0") && text.contains("start_s = 20.0"));
    let text = text
        .replace("duration_s = 45.0", "duration_s = 9.0")
        .replace("start_s = 20.0", "start_s = 3.0");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("square-short.toml");
    std::fs::write(&path, text).unwrap();
    let scenario = Scenario::load(&path).unwrap();
    assert!(scenario.horizontal.uses_position_loop());

    let (two, flights) = run_two_process(
        &run_support::bins(),
        &scenario,
        Some(&path),
        &dir.path().join("out"),
        &FlightOptions::lockstep(&scenario),
    )
    .unwrap();
    let batch_records = [
        run_in_process(&scenario, Law::Dobc),
        run_in_process(&scenario, Law::Backstepping),
    ];
    let one = compute_report(&scenario, &batch_records).unwrap();

    let runs = &two.json["runs"];
    let get = |law: &str, p: &[&str]| {
        p.iter()
            .fold(&runs[law], |v, k| &v[*k])
            .as_f64()
            .unwrap_or_else(|| panic!("{law}.{}", p.join(".")))
    };
    // The fault was felt: the DOBC estimates motor 1's loss (0.3 × ~4.4 N commanded), and
    // backstepping, which does not compensate it, is pushed off the leg.
    for (flight, law) in flights.iter().zip(["dobc", "backstepping"]) {
        let df1 = flight
            .record
            .samples
            .iter()
            .filter(|s| s.t_s > 4.0)
            .map(|s| s.df_true_n[0])
            .fold(0.0f64, f64::min);
        assert!(
            df1 < -1.0,
            "{law}: true ΔF1 min {df1} N: the fault was not applied"
        );
    }
    let dobc_df1 = flights[0]
        .record
        .samples
        .iter()
        .filter(|s| s.t_s > 4.0)
        .map(|s| s.df_hat_n[0])
        .fold(0.0f64, f64::min);
    assert!(
        dobc_df1 < -1.0,
        "DOBC ΔF̂1 min {dobc_df1} N: the fault was not estimated"
    );
    let (ct_dobc, ct_bs) = (
        get(
            "dobc",
            &["position", "mission", "post_fault_cross_track_m", "max_abs"],
        ),
        get(
            "backstepping",
            &["position", "mission", "post_fault_cross_track_m", "max_abs"],
        ),
    );
    assert!(
        ct_bs > 5.0 * ct_dobc,
        "post-fault cross-track max: backstepping {ct_bs} m, DOBC {ct_dobc} m"
    );
    // Handled: DOBC reached the first waypoint inside its acceptance radius.
    let reached = get("dobc", &["position", "mission", "waypoints_reached"]);
    assert!(reached >= 1.0, "DOBC reached {reached} waypoints");

    // The logs carry one position-loop row per control step, as batch records.
    for (flight, batch) in flights.iter().zip(&batch_records) {
        let law = flight.record.law.name();
        assert_eq!(flight.record.position.len(), batch.position.len(), "{law}");
        let mut pos = 0.0f64;
        for (a, b) in flight.record.position.iter().zip(&batch.position) {
            assert_eq!(a.target, b.target, "{law} at {} s", b.t_s);
            assert_eq!(a.reached, b.reached, "{law} at {} s", b.t_s);
            pos = pos
                .max((a.pos_ne_m[0] - b.pos_ne_m[0]).abs())
                .max((a.pos_ne_m[1] - b.pos_ne_m[1]).abs());
        }
        eprintln!("{law}: per-sample max |Δ| horizontal position {pos:e} m");
        assert!(
            pos <= 4e-6,
            "{law}: horizontal positions differ by {pos:e} m"
        );
    }

    let mut worst = Vec::new();
    run_support::compare_metrics(
        runs,
        &one.json["runs"],
        "runs",
        &|p: &str| tolerance(p).1,
        &mut worst,
    );
    for cat in [
        "N",
        "deg",
        "h m",
        "position m",
        "position counts and times",
        "other",
    ] {
        let w = worst
            .iter()
            .filter(|(p, ..)| tolerance(p).0 == cat)
            .map(|(_, d, _)| *d)
            .fold(0.0, f64::max);
        eprintln!("metrics in {cat}: max |two-process − batch| = {w:e}");
    }
    let mut sorted: Vec<_> = worst.iter().filter(|(_, d, _)| *d > 0.0).collect();
    sorted.sort_by(|a, b| (b.1 / b.2.max(1e-300)).total_cmp(&(a.1 / a.2.max(1e-300))));
    for (path, diff, tol) in sorted.iter().take(12) {
        eprintln!("{path}: {diff:e} (tolerance {tol:e})");
    }
    for (path, diff, tol) in &worst {
        assert!(
            diff <= tol,
            "{path}: two-process and batch differ by {diff:e} (tolerance {tol:e})"
        );
    }
}
