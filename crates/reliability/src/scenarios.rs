//! Scenario files the tests fly (written into the test's temporary directory).

use std::path::{Path, PathBuf};

/// A hover at 1 m on the paper's model (eq. 1/7), no noise: the vehicle starts at rest at
/// h = 1 m, level, and holds there; motor 2 loses 30 % of its commanded force abruptly at
/// 2 s (so the loop has something to do). `duration_s` of sim time at 1 kHz.
pub fn hover(dir: &Path, duration_s: f64) -> PathBuf {
    let text = format!(
        r#"name = "hover"
description = "Hold 1 m, level, on the paper's model; no faults (reliability tests)."
output = "normalized_force"

[vehicle]
preset = "paper"

[plant]
model = "paper"

[controller]
k1 = [2.0, 2.0, 0.1, 2.0]
k2 = [2.0, 2.0, 0.1, 2.0]
a = [10.0, 10.0, 10.0, 10.0]
rate_hz = 1000.0

[sim]
duration_s = {duration_s}

[initial]
h_m = 1.0

[reference.phi_rad]
terms = []
[reference.theta_rad]
terms = []
[reference.psi_rad]
terms = []
[reference.h_m]
terms = [{{ amp = 1.0 }}]

[[fault]]
motor = 2
kind = "partial"
fraction = 0.3
start_s = 2.0
ramp_s = 0.0
"#
    );
    let p = dir.join("hover.toml");
    std::fs::write(&p, text).expect("writing hover.toml");
    p
}

/// The paper scenario (`scenarios/paper.toml`).
pub fn paper() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper.toml")
}

/// What `sil up` flies: the paper's quadrotor as a rigid body standing on the ground
/// (`crates/sil/assets/interactive.toml`).
pub fn interactive() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../sil/assets/interactive.toml")
}
