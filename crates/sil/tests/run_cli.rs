//! `sil run` as CI calls it: exit code 0 when the criteria pass, 2 with the failing criteria
//! printed when they do not, 1 with a clear message when the processes cannot be found; the
//! per-process logs are in DIR/<law>/.

mod hover;
mod run_support;

use std::path::Path;
use std::process::{Command, Output};

fn sil(args: &[&str], cwd: &Path, bin_dir: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sil"));
    c.args(args).current_dir(cwd).env("RUST_LOG", "warn");
    if let Some(d) = bin_dir {
        c.env(sil::run::BIN_DIR_ENV, d);
    }
    c.output().expect("sil runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// 3 s at 500 Hz with a fault at 1 s, and a criterion no run can meet.
fn impossible() -> String {
    hover::hover_toml(
        "impossible",
        500.0,
        3.0,
        1.0,
        r#"
[[fault]]
motor = 2
kind = "offset"
start_s = 1.0
ramp_s = 0.5
bias_n = 1.0
[[criteria]]
controller = "dobc"
metric = "tracking.post_fault.h_m.rms"
min = 1000.0
"#,
    )
}

#[test]
fn sil_run_exits_2_and_names_the_failed_criterion_and_leaves_both_logs() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("impossible.toml"), impossible()).unwrap();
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
        for f in [
            "flight.csv",
            "truth.csv",
            "steps.csv",
            "plant-sim.json",
            "autopilot.json",
        ] {
            assert!(
                dir.path().join("r").join(law).join(f).is_file(),
                "{law}/{f}"
            );
        }
        // 3 s at 500 Hz: samples k = 0 … 1500, one header line.
        let rows = std::fs::read_to_string(dir.path().join("r").join(law).join("flight.csv"))
            .unwrap()
            .lines()
            .count();
        assert_eq!(rows, 1502, "{law}/flight.csv");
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
