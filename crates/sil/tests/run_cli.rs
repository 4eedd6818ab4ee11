//! `sil run` as CI calls it: exit code 0 when the criteria pass, 2 with the failing criteria
//! printed when they do not, 1 with a clear message when the processes cannot be found; the
//! per-process logs are in DIR/<law>/.

mod cli_support;
mod hover;
mod run_support;

use cli_support::{impossible, sil, text};

#[test]
fn sil_run_exits_2_and_names_the_failed_criterion_and_leaves_both_logs() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("impossible.toml"), impossible("")).unwrap();
    let o = sil(&["run", "impossible.toml", "--out", "r"], dir.path(), None);
    let stdout = text(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout:\n{stdout}\nstderr:\n{}",
        text(&o.stderr)
    );
    assert!(
        stdout.contains("pass criteria FAILED") && stdout.contains("tracking.post_fault.h_m.rms"),
        "{stdout}"
    );
    for law in ["dobc", "backstepping"] {
        // The default logs: the two processes' ULogs, no CSV, no steps.csv.
        for f in [
            "flight.ulg",
            "truth.ulg",
            "plant-sim.json",
            "autopilot.json",
        ] {
            assert!(
                dir.path().join("r").join(law).join(f).is_file(),
                "{law}/{f}"
            );
        }
        for f in ["flight.csv", "truth.csv", "steps.csv"] {
            assert!(
                !dir.path().join("r").join(law).join(f).exists(),
                "{law}/{f}"
            );
        }
        // 3 s at 500 Hz: samples k = 0 … 1500, one row per control step.
        let log = sil::flight_logs::read_ulog(&dir.path().join("r").join(law).join("flight.ulg"))
            .unwrap();
        let rows = log.topic("dobc_state").unwrap().rows.len();
        assert_eq!(rows, 1501, "{law}/flight.ulg");
    }
    assert!(dir.path().join("r/metrics.json").is_file());
}

#[test]
fn sil_run_without_the_binaries_says_where_it_looked() {
    let dir = tempfile::tempdir().unwrap();
    let o = sil(
        &[
            "run",
            &run_support::paper_path().display().to_string(),
            "--out",
            "r",
        ],
        dir.path(),
        Some("/nonexistent-bin-dir"),
    );
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/nonexistent-bin-dir/plant-sim") && stderr.contains(sil::run::BIN_DIR_ENV),
        "{stderr}"
    );
}

#[test]
fn sil_run_flies_a_position_scenario_and_reports_its_position_figures_from_the_ulog() {
    // hover-position, shortened to 17 s (its last fault starts at 16 s): what is checked is the
    // CLI path (no refusal, the position rows logged, the figures in metrics.json); the
    // agreement with batch is `run_matches_batch_position.rs`. `--logs csv`: the report still
    // reads the position loop from the flight ULog, then deletes it.
    let dir = tempfile::tempdir().unwrap();
    let original = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/hover-position.toml");
    let toml = std::fs::read_to_string(original).unwrap();
    assert!(toml.contains("duration_s = 25.0"));
    std::fs::write(
        dir.path().join("short.toml"),
        toml.replace("duration_s = 25.0", "duration_s = 17.0"),
    )
    .unwrap();
    let o = sil(
        &["run", "short.toml", "--out", "r", "--logs", "csv"],
        dir.path(),
        None,
    );
    let stderr = text(&o.stderr);
    assert!(
        matches!(o.status.code(), Some(0 | 2)),
        "stdout:\n{}\nstderr:\n{stderr}",
        text(&o.stdout)
    );
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("r/metrics.json")).unwrap())
            .unwrap();
    for law in ["dobc", "backstepping"] {
        let e = &metrics["runs"][law]["position"]["pre_fault"]["horizontal_error_m"]["max_abs"];
        // Holding the origin from rest at the origin, before the faults: well under a
        // millimetre (the position error of a fault-free hover is ~0; docs/position.md).
        assert!(e.as_f64().is_some_and(|e| e < 1e-3), "{law}: {e}");
        let d = dir.path().join("r").join(law);
        assert!(d.join("flight.csv").is_file(), "{law}/flight.csv");
        assert!(
            !d.join("flight.ulg").exists(),
            "{law}/flight.ulg kept with --logs csv"
        );
    }
}
