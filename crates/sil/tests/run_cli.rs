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
fn sil_run_refuses_a_position_scenario_and_points_to_sil_batch() {
    let dir = tempfile::tempdir().unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/square-mission.toml");
    let o = sil(
        &["run", &path.display().to_string(), "--out", "r"],
        dir.path(),
        None,
    );
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr:\n{stderr}");
    assert!(
        stderr.contains("square-mission.toml") && stderr.contains("`sil batch` only"),
        "{stderr}"
    );
    assert!(!dir.path().join("r").exists(), "nothing was flown");
}
