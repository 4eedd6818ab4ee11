//! The `sil` binary as a user meets it: exit codes, what it prints, what it refuses.

mod cli_support;
mod hover;

use cli_support::{impossible, sil, text};

use std::path::Path;

/// A second criterion, on backstepping, that every run meets.
const BACKSTEPPING_PASSES: &str = r#"
[[criteria]]
controller = "backstepping"
metric = "saturated_steps"
max = 0
"#;

#[test]
fn failing_criteria_exit_2_and_name_metric_bound_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("impossible.toml");
    std::fs::write(&file, impossible(BACKSTEPPING_PASSES)).unwrap();
    let out = dir.path().join("report");
    let o = sil(
        &[
            "batch",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
        None,
    );
    let stdout = text(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(2),
        "stdout:\n{stdout}\nstderr:\n{}",
        text(&o.stderr)
    );
    let line = stdout
        .lines()
        .find(|l| l.contains("tracking.post_fault.h_m.rms"))
        .unwrap_or_else(|| panic!("no failure line:\n{stdout}"));
    assert!(
        line.contains("dobc") && line.contains("1000") && line.contains(" = "),
        "{line}"
    );
    // The criterion that holds is not reported.
    assert!(!stdout.contains("saturated_steps ="), "{stdout}");
    // The report is still written, with the verdict in it.
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["criteria"]["passed"], false);
    assert_eq!(
        m["runs"]["dobc"]["criteria"]["failures"][0]["metric"],
        "tracking.post_fault.h_m.rms"
    );
    assert_eq!(m["runs"]["backstepping"]["criteria"]["passed"], true);
    assert!(
        stdout.contains(&out.display().to_string()),
        "report path printed:\n{stdout}"
    );
}

#[test]
fn a_broken_scenario_is_refused_with_file_and_key_without_panicking() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.toml");
    std::fs::write(
        &file,
        impossible(BACKSTEPPING_PASSES)
            .replace("k1 = [2.0, 2.0, 0.1, 2.0]", "k1 = [2.0, 2.0, 0.1]"),
    )
    .unwrap();
    let o = sil(
        &[
            "batch",
            file.to_str().unwrap(),
            "--out",
            dir.path().join("r").to_str().unwrap(),
        ],
        dir.path(),
        None,
    );
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "stderr:\n{stderr}");
    assert!(
        stderr.contains("broken.toml") && stderr.contains("controller.k1"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        !dir.path().join("r").exists(),
        "nothing written for a refused scenario"
    );

    let o = sil(
        &["batch", "no-such-file.toml", "--out", "r"],
        dir.path(),
        None,
    );
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no-such-file.toml") && !stderr.contains("panicked"),
        "{stderr}"
    );
}

#[test]
fn sil_without_arguments_runs_the_paper_scenario_into_out_paper() {
    let dir = tempfile::tempdir().unwrap();
    let o = sil(&[], dir.path(), None);
    let stdout = text(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "stdout:\n{stdout}\nstderr:\n{}",
        text(&o.stderr)
    );
    assert!(
        stdout.contains("out/paper"),
        "says where the report is:\n{stdout}"
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("out/paper/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["scenario"], "paper");
    assert_eq!(m["origin"], scenario::EMBEDDED_PAPER_ORIGIN);
    for f in [
        "dobc/flight.ulg",
        "backstepping/truth.ulg",
        "fig2_fault_estimates.png",
        "fig3_tracking.png",
        "fig4_forces.png",
    ] {
        assert!(dir.path().join("out/paper").join(f).is_file(), "{f}");
    }
}

#[test]
fn help_says_what_no_arguments_do() {
    let o = sil(&["--help"], Path::new("."), None);
    let stdout = text(&o.stdout);
    assert!(o.status.success());
    assert!(
        stdout.contains("paper scenario")
            && stdout.contains("./out/paper")
            && stdout.contains("batch"),
        "{stdout}"
    );
}
