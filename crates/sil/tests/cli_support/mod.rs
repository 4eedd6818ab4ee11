//! What the tests of the `sil` binary share: running it, reading its output, and a scenario
//! whose criteria cannot pass.

use super::hover;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `sil` with `args` in `cwd` (warnings only in its log); `bin_dir`, if given, is where
/// it looks for `plant-sim` and `autopilot` (`sil::run::BIN_DIR_ENV`).
pub fn sil(args: &[&str], cwd: &Path, bin_dir: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sil"));
    c.args(args).current_dir(cwd).env("RUST_LOG", "warn");
    if let Some(d) = bin_dir {
        c.env(sil::run::BIN_DIR_ENV, d);
    }
    c.output().expect("sil runs")
}

/// Process output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A 3 s hover at 500 Hz with one fault at 1 s, a DOBC criterion no run can meet, and `more`
/// TOML after it (further criteria).
pub fn impossible(more: &str) -> String {
    hover::hover_toml(
        "impossible",
        500.0,
        3.0,
        1.0,
        &format!(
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
{more}"#
        ),
    )
}
