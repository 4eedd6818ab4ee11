//! Scenario files the tests fly (written into the test's temporary directory).

use std::path::{Path, PathBuf};

/// `scenarios/hover.toml` (hold 1 m, level, on the paper's model, 1 kHz; motor 2 loses 30 % of
/// its commanded force abruptly at 2 s, so the loop has something to do) with `duration_s` of
/// sim time, written into `dir`.
pub fn hover(dir: &Path, duration_s: f64) -> PathBuf {
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/hover.toml");
    let text = std::fs::read_to_string(&shipped).expect("scenarios/hover.toml is readable");
    let mut t: toml::Table = text.parse().expect("scenarios/hover.toml is TOML");
    let mut sim = t["sim"].as_table().cloned().expect("[sim] in hover.toml");
    sim.insert("duration_s".into(), duration_s.into());
    t.insert("sim".into(), sim.into());
    let p = dir.join("hover.toml");
    std::fs::write(&p, toml::to_string(&t).expect("serialises")).expect("writing hover.toml");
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
