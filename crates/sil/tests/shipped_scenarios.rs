//! What a CI pipeline relies on: every scenario shipped in `scenarios/` flies in process with
//! both controllers and meets its own pass criteria, and each one has criteria to meet. A
//! scenario whose thresholds drift out of reach (a regression in the observer, the law, the
//! plant or the report) fails here before it fails in someone's pipeline.

use dobc::Law;
use scenario::Scenario;
use sil::{compute_report, run_in_process};
use std::path::Path;

#[test]
fn every_shipped_scenario_meets_its_own_criteria() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .expect("scenarios/ exists")
        .map(|e| e.expect("readable entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 6,
        "expected the shipped scenarios, found {files:?}"
    );
    let mut failures = Vec::new();
    for path in &files {
        let sc = Scenario::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            !sc.criteria.is_empty(),
            "{}: a shipped scenario must say what passing means",
            path.display()
        );
        let runs = [
            run_in_process(&sc, Law::Dobc),
            run_in_process(&sc, Law::Backstepping),
        ];
        let report = compute_report(&sc, &runs).expect("report");
        for f in report.failures() {
            failures.push(format!(
                "{}: {} {} = {:?} outside [{:?}, {:?}]",
                path.display(),
                f.controller,
                f.metric,
                f.value,
                f.min,
                f.max
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "criteria failed:\n{}",
        failures.join("\n")
    );
}
