//! Shared by the `run_*` tests: where the binaries are, the paper scenario file, and a look at
//! which processes are still alive. (Link faults go through the `netem` crate.)
#![allow(dead_code)]

use sil::run::Binaries;
use std::path::{Path, PathBuf};

/// plant-sim and autopilot from the same target directory as this test's `sil`
/// (`scripts/test` builds every binary before the tests).
pub fn bins() -> Binaries {
    let dir = Path::new(env!("CARGO_BIN_EXE_sil"))
        .parent()
        .expect("target dir")
        .to_path_buf();
    Binaries::in_dir(&dir).expect("plant-sim and autopilot are built (cargo build --bins)")
}

/// `scenarios/paper.toml`.
pub fn paper_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper.toml")
}

/// PIDs of the processes whose command line mentions `needle` (e.g. a unique temp dir).
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        // (A killed but unreaped child would be a zombie with an empty command line: the
        // guards reap what they kill, so the command line is the test.)
        let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        if String::from_utf8_lossy(&cmdline).contains(needle) {
            out.push(pid);
        }
    }
    out
}

/// The sim times in column `t_s` of a CSV log, as written (parsed exactly).
pub fn times(path: &Path) -> Vec<f64> {
    reliability::logs::Log::read(path).col("t_s")
}

/// Asserts that `times` are t_k = k dt for k = 0 … n − 1 exactly as the wire carries them
/// (integer microseconds k · dt_us), in order, with none missing or repeated.
pub fn assert_times_are_k_dt(times: &[f64], dt_us: u64, n: usize, what: &str) {
    assert_eq!(times.len(), n, "{what}: {} rows, expected {n}", times.len());
    for (k, &v) in times.iter().enumerate() {
        let t = v;
        let us = (v * 1e6).round() as u64;
        assert_eq!(
            us,
            k as u64 * dt_us,
            "{what}: row {k} has t_s = {t}, expected {} µs",
            k as u64 * dt_us
        );
        assert_eq!(
            v,
            us as f64 / 1e6,
            "{what}: row {k}: t_s = {t} is not the wire time µs / 1e6"
        );
    }
}

/// Walks two `metrics.json` values side by side (the wall-clock `perf` left out), asserting the
/// same keys, lengths and non-numbers, and records every pair of numbers as (path, |difference|,
/// `tolerance(path)`) for the caller to judge.
pub fn compare_metrics(
    a: &serde_json::Value,
    b: &serde_json::Value,
    path: &str,
    tolerance: &dyn Fn(&str) -> f64,
    worst: &mut Vec<(String, f64, f64)>,
) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                if k == "perf" {
                    continue; // wall-clock figures
                }
                let w = y
                    .get(k)
                    .unwrap_or_else(|| panic!("batch has no `{path}.{k}`"));
                compare_metrics(v, w, &format!("{path}.{k}"), tolerance, worst);
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}");
            for (i, (v, w)) in x.iter().zip(y).enumerate() {
                compare_metrics(v, w, &format!("{path}.{i}"), tolerance, worst);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            worst.push((path.to_string(), (x - y).abs(), tolerance(path)));
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}
