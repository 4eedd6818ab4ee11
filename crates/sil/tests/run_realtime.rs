//! `sil run --realtime`: plant-sim steps on the wall clock and the autopilot runs its own
//! fixed-rate loop on the latest state; the flight still tracks, and the loop's timing is
//! measured and reported. (The timing goals themselves — p99 ≤ 100 µs, no overrun in 60 s — are
//! benchmarks, `scripts/bench-two-process`, not asserted here: CI machines are shared.)

mod hover;
mod run_support;

use dobc::Law;
use scenario::Scenario;
use sil::run::{FlightOptions, fly};
use std::time::{Duration, Instant};

/// 3 s at 500 Hz: hold 1 m, a 30 % loss on motor 2 ramped in from 1 s.
fn hold() -> String {
    hover::hover_toml(
        "realtime-hold",
        500.0,
        3.0,
        1.0,
        r#"
[[fault]]
motor = 2
kind = "offset"
start_s = 1.0
ramp_s = 0.5
bias_n = 1.4715
"#,
    )
}

#[test]
fn a_real_time_flight_tracks_and_reports_its_loop_timing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("hold.toml");
    std::fs::write(&path, hold()).unwrap();
    let scenario = Scenario::load(&path).unwrap();
    let mut options = FlightOptions::lockstep(&scenario);
    options.realtime = true;
    let t = Instant::now();
    let flight = fly(
        &run_support::bins(),
        &scenario,
        Some(&path),
        Law::Dobc,
        &dir.path().join("rt"),
        &options,
    )
    .unwrap();
    let wall = t.elapsed();
    // Real time: 3 s of flight take about 3 s (not the ~0.1 s of lockstep).
    assert!(wall >= Duration::from_millis(2900), "{wall:?}");

    let a = &flight.autopilot_summary;
    assert_eq!(a["mode"], "realtime", "{a}");
    // One control step per period of the autopilot's own clock, until plant-sim stops.
    let steps = a["steps"].as_u64().unwrap();
    assert!(
        (1400..=1560).contains(&steps),
        "{steps} steps in ~3 s at 500 Hz: {a}"
    );
    for key in ["period_error", "wake_lateness"] {
        let p = &a[key];
        // One wake-up per step, plus the last one that found the plant stopped.
        let count = p["count"].as_u64().unwrap();
        assert!(
            count == steps || count == steps + 1,
            "{key}: {count} for {steps} steps: {p}"
        );
        assert!(
            p["p50_us"].as_f64().unwrap() <= p["p99_us"].as_f64().unwrap(),
            "{key}: {p}"
        );
        assert!(
            p["p99_us"].as_f64().unwrap() <= p["max_us"].as_f64().unwrap() + 1.0,
            "{key}: {p}"
        );
        // Median error: a few µs on this machine even under load (sleep + spin); 500 µs
        // would mean the loop is not keeping its period at all.
        assert!(p["p50_us"].as_f64().unwrap() < 500.0, "{key}: {p}");
    }
    assert!(a["overruns"].is_u64(), "{a}");
    assert!(
        flight.plant_summary["step_lateness"]["count"]
            .as_u64()
            .unwrap()
            > 1400
    );

    // The fault was felt, and DOBC held the altitude through it. Measured: max |h − 1 m| =
    // 1.24 cm both in process (`sil batch`) and in real time (three runs, 1.237–1.238 cm); the
    // final estimate error of motor 2 at most 3e-4 N. Limits: 3 cm and 0.01 N.
    let samples = &flight.record.samples;
    let last = samples.last().unwrap();
    assert!(last.df_true_n[1] < -1.4, "{:?}", last.df_true_n);
    assert!(
        (last.df_hat_n[1] - last.df_true_n[1]).abs() < 0.01,
        "{:?} vs {:?}",
        last.df_hat_n,
        last.df_true_n
    );
    let worst = samples
        .iter()
        .map(|s| (s.true_state.xi1[3] - 1.0).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "max |h − 1 m| = {worst} m, final estimate error {} N",
        last.df_hat_n[1] - last.df_true_n[1]
    );
    assert!(worst < 0.03, "max |h − 1 m| = {worst}");
}
