//! Helpers shared by the scenario tests.
#![allow(dead_code)]

use scenario::{Problem, Scenario, ScenarioError};
use std::path::PathBuf;

/// The repository's `scenarios/` directory.
pub fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// The text of `scenarios/paper.toml`.
pub fn paper_text() -> String {
    std::fs::read_to_string(scenarios_dir().join("paper.toml"))
        .expect("scenarios/paper.toml is readable")
}

/// The paper scenario text with `from` (which must occur exactly once) replaced by `to`.
pub fn paper_with(from: &str, to: &str) -> String {
    let text = paper_text();
    assert_eq!(
        text.matches(from).count(),
        1,
        "`{from}` must occur exactly once in paper.toml"
    );
    text.replacen(from, to, 1)
}

/// Parses `text` as `origin`, expecting success.
pub fn parse(text: &str) -> Scenario {
    match Scenario::from_toml_str(text, "test.toml") {
        Ok(s) => s,
        Err(e) => panic!("expected the scenario to load, got: {e}"),
    }
}

/// Parses `text`, expecting a refusal of `key` with `problem`, and checks that the message
/// names the file, the key and contains every string of `reason_parts`. Returns the message.
pub fn refuse(text: &str, key: &str, problem: Problem, reason_parts: &[&str]) -> String {
    let err: ScenarioError = match Scenario::from_toml_str(text, "scenarios/bad.toml") {
        Ok(_) => panic!("expected a refusal of `{key}`, but the scenario loaded"),
        Err(e) => e,
    };
    let msg = err.to_string();
    assert_eq!(err.key(), Some(key), "wrong key in: {msg}");
    assert_eq!(err.problem(), Some(problem), "wrong problem in: {msg}");
    assert!(
        msg.starts_with("scenarios/bad.toml: "),
        "message does not name the file: {msg}"
    );
    assert!(
        msg.contains(&format!("key `{key}`")),
        "message does not name the key: {msg}"
    );
    assert!(
        msg.contains(problem.label()),
        "message does not name the problem: {msg}"
    );
    for part in reason_parts {
        assert!(msg.contains(part), "message lacks `{part}`: {msg}");
    }
    msg
}

/// A small valid scenario with no faults and no criteria: hover at 1 m on the paper vehicle.
/// Sections can be appended (array tables) or swapped with `str::replace`.
pub const MINIMAL: &str = r#"
name = "minimal"

[vehicle]
preset = "paper"

[plant]
model = "paper"

[controller]
k1 = [2.0, 2.0, 0.1, 2.0]
k2 = [2.0, 2.0, 0.1, 2.0]
a = [10.0, 10.0, 10.0, 10.0]
rate_hz = 1000

[sim]
duration_s = 10.0

[initial]

[reference.phi_rad]
terms = []
[reference.theta_rad]
terms = []
[reference.psi_rad]
terms = []
[reference.h_m]
terms = [{ amp = 1.0 }]
"#;
