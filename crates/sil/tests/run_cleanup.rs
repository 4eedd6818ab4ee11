//! `sil run` never leaves a process behind: on success, on a timeout, when one process fails,
//! and when the code holding the processes panics (a failing test).

mod run_support;

use dobc::Law;
use run_support::{bins, paper_path, processes_mentioning};
use scenario::Scenario;
use sil::run::{ChildGuard, FlightOptions, fly};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Waits briefly for the processes mentioning `needle` to be gone (kill + reap is synchronous
/// in the guard, but /proc can lag a moment).
fn assert_none_left(needle: &str) {
    let t = Instant::now();
    while !processes_mentioning(needle).is_empty() && t.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        processes_mentioning(needle).is_empty(),
        "left running: {:?}",
        processes_mentioning(needle)
    );
}

#[test]
fn a_flight_that_times_out_is_stopped_and_leaves_no_process() {
    let scenario = Scenario::load(&paper_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let needle = dir.path().display().to_string();
    let mut options = FlightOptions::lockstep(&scenario);
    options.speed = 1.0; // 25 s of flight at 1x…
    options.timeout = Duration::from_millis(1500); // …cannot finish in 1.5 s.
    let t = Instant::now();
    let err = fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        dir.path(),
        &options,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("did not finish within"), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "took {:?}",
        t.elapsed()
    );
    assert_none_left(&needle);
}

#[test]
fn a_flight_whose_autopilot_fails_stops_plant_sim_at_once() {
    let scenario = Scenario::load(&paper_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let needle = dir.path().display().to_string();
    let mut options = FlightOptions::lockstep(&scenario);
    options.autopilot_args = vec!["--rate-hz=0".into()]; // refused at start-up
    let t = Instant::now();
    let err = fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        dir.path(),
        &options,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("flight failed") && err.contains("--rate-hz"),
        "{err}"
    );
    assert!(
        t.elapsed() < Duration::from_secs(10),
        "waited {:?} for a dead autopilot",
        t.elapsed()
    );
    assert_none_left(&needle);
}

#[test]
fn a_panic_while_holding_the_processes_still_stops_them() {
    let dir = tempfile::tempdir().unwrap();
    let marker = dir.path().join("marker-truth.csv");
    let needle = marker.display().to_string();
    let b = bins();
    let result = std::panic::catch_unwind(|| {
        let child = Command::new(&b.plant_sim)
            .args(["--sim", "udpin:127.0.0.1:0", "--truth-log"])
            .arg(&marker)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let guard = ChildGuard::new(child, "plant-sim");
        let t = Instant::now();
        while processes_mentioning(&needle).is_empty() && t.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(
            processes_mentioning(&needle),
            vec![guard.id()],
            "the guarded plant-sim is running"
        );
        panic!("a test assertion failed while plant-sim was running");
    });
    assert!(result.is_err());
    assert_none_left(&needle);
}
