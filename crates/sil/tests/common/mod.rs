//! Shared by the integration tests: the two paper runs, computed once per test binary.
#![allow(dead_code)]

use dobc::Law;
use scenario::Scenario;
use sil::{RunRecord, run_in_process};
use std::sync::OnceLock;

/// The paper scenario and its two runs (DOBC, plain backstepping).
pub struct PaperRuns {
    pub scenario: Scenario,
    pub dobc: RunRecord,
    pub backstepping: RunRecord,
}

pub fn paper() -> &'static PaperRuns {
    static RUNS: OnceLock<PaperRuns> = OnceLock::new();
    RUNS.get_or_init(|| {
        let scenario = Scenario::paper();
        let dobc = run_in_process(&scenario, Law::Dobc);
        let backstepping = run_in_process(&scenario, Law::Backstepping);
        PaperRuns {
            scenario,
            dobc,
            backstepping,
        }
    })
}

/// RMS of `values`.
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (n, sq) = values.fold((0usize, 0.0), |(n, sq), v| (n + 1, sq + v * v));
    (sq / n as f64).sqrt()
}
