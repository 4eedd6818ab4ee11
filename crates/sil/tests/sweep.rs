//! `sil sweep`: samples as pure functions of (campaign, i), `--emit` flown by `sil batch` to the
//! same bits, `--only`, refusals before anything runs, invalid samples recorded, shards merged
//! into the very bytes of a single-process run (and every way a merge is refused), Ctrl-C.
//!
//! The campaign flies the paper scenario shortened to 6 s with one fault at 2-4 s: 12 002 steps
//! per sample, fast in a debug build.

use sil::sweep::campaign::Campaign;
use sil::sweep::table::{TableReader, metric_column, pass_column};
use sil::sweep::{TABLE_FILE, parse_shard, shard_range};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn sil(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_sil"));
    c.args(args).env("RUST_LOG", "warn");
    for var in sil::sweep::INDEX_VARS {
        c.env_remove(var);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("sil runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "sil failed: {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        text(&o.stdout),
        text(&o.stderr)
    );
}

const CAMPAIGN: &str = r#"
name = "small"
scenario = "paper"
samples = SAMPLES
seed = SEED

[set]
"sim.duration_s" = 6.0
fault = [{ motor = 1, kind = "partial", start_s = 2.0, ramp_s = 0.0 }]

[[vary]]
key = "fault[0].motor"
choice = [1, 2, 3, 4]

[[vary]]
key = "fault[0].kind"
choice = ["partial", "offset"]

[[vary]]
key = "fault[0].fraction"
name = "size"
when = { "fault[0].kind" = "partial" }
uniform = [0.05, 0.6]

[[vary]]
key = "fault[0].bias_n"
name = "size"
when = { "fault[0].kind" = "offset" }
uniform = [0.05, 0.6]
scale = 4.905

[[vary]]
key = "fault[0].start_s"
uniform = [2.0, 4.0]

[[vary]]
key = "vehicle.inertia_kg_m2[0]"
normal = { mean = 1.2416, std = 0.1 }

[[vary]]
key = "fault[0].ramp_s"
log_uniform = [0.01, 1.0]

[[criteria]]
controller = "dobc"
metric = "tracking.post_fault.h_m.max_abs"
max = 0.05

[[criteria]]
controller = "backstepping"
metric = "tracking.post_fault.h_m.max_abs"
max = 0.05
"#;

fn campaign_text(samples: u64, seed: u64) -> String {
    CAMPAIGN
        .replace("SAMPLES", &samples.to_string())
        .replace("SEED", &seed.to_string())
}

fn write_campaign(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_sample_is_a_pure_function_of_the_campaign_and_its_index() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "c.toml", &campaign_text(50, 7));
    let (a, b) = (Campaign::load(&p).unwrap(), Campaign::load(&p).unwrap());
    for i in [0, 1, 17, 49] {
        assert_eq!(a.sample(i).unwrap().table, b.sample(i).unwrap().table);
        assert_eq!(a.sample(i).unwrap().values, b.sample(i).unwrap().values);
    }
    assert_ne!(a.sample(0).unwrap().values, a.sample(1).unwrap().values);
    // Another seed, other samples.
    let p2 = write_campaign(dir.path(), "c2.toml", &campaign_text(50, 8));
    let c = Campaign::load(&p2).unwrap();
    assert_ne!(a.sample(3).unwrap().values, c.sample(3).unwrap().values);
    assert_ne!(a.hash, c.hash);
    // Every draw inside its distribution, and `when` honoured: the size column holds the
    // fraction for partial faults and bias_n / F_H for offset ones.
    for i in 0..50 {
        let t = a.sample(i).unwrap().table;
        let f = &t["fault"].as_array().unwrap()[0];
        let kind = f["kind"].as_str().unwrap();
        match kind {
            "partial" => {
                let x = f["fraction"].as_float().unwrap();
                assert!((0.05..0.6).contains(&x) && f.get("bias_n").is_none());
            }
            "offset" => {
                let x = f["bias_n"].as_float().unwrap() / 4.905;
                assert!((0.05..0.6 + 1e-12).contains(&x) && f.get("fraction").is_none());
            }
            k => panic!("kind {k}"),
        }
        let ramp = f["ramp_s"].as_float().unwrap();
        assert!((0.01..=1.0).contains(&ramp));
        let ix = t["vehicle"]["inertia_kg_m2"][0].as_float().unwrap();
        assert!(
            (1.2416 - 0.4..=1.2416 + 0.4).contains(&ix),
            "4-sigma truncation: {ix}"
        );
    }
}

#[test]
fn an_integer_draw_gives_each_sample_its_own_noise_seed_written_as_an_integer() {
    let dir = tempfile::tempdir().unwrap();
    let text = campaign_text(200, 3)
        .replace("choice = [1, 2, 3, 4]", "integer = [1, 4]")
        .replacen(
            "[[criteria]]",
            "[[vary]]\nkey = \"noise.seed\"\ninteger = [0, 4294967295]\n\n[[criteria]]",
            1,
        );
    let p = write_campaign(dir.path(), "c.toml", &text);
    let c = Campaign::load(&p).unwrap();
    let mut seeds = std::collections::BTreeSet::new();
    let mut motors = std::collections::BTreeSet::new();
    for i in 0..200 {
        let t = c.sample(i).unwrap().table;
        // Written as TOML integers (a seed or a motor number as a float would be refused).
        let seed = t["noise"]["seed"].as_integer().expect("an integer seed");
        assert!((0..=4_294_967_295).contains(&seed));
        seeds.insert(seed);
        let m = t["fault"][0]["motor"]
            .as_integer()
            .expect("an integer motor");
        motors.insert(m);
    }
    // 200 draws from 2^32 values: a repeat has probability ~5e-6.
    assert_eq!(seeds.len(), 200, "every sample its own seed");
    // Both ends of [1, 4] are drawn (each misses 200 draws with probability (3/4)^200).
    assert_eq!(motors, (1..=4).collect());
    // Malformed integer ranges and a scale on an integer are refused with the key.
    let base = campaign_text(4, 1).replacen(
        "[[criteria]]",
        "[[vary]]\nkey = \"noise.seed\"\ninteger = [5, 2]\n\n[[criteria]]",
        1,
    );
    let e = refusal(&base);
    assert!(
        e.contains("vary[7].integer") && e.contains("lo ≤ hi"),
        "{e}"
    );
    let e = refusal(&base.replace("integer = [5, 2]", "integer = [0, 9]\nscale = 2.0"));
    assert!(e.contains("vary[7].scale") && e.contains("as drawn"), "{e}");
    // The seed's own range is the scenario's: a negative seed is refused at load.
    let e = refusal(&base.replace("integer = [5, 2]", "integer = [-3, 9]"));
    assert!(e.contains("noise.seed"), "{e}");
}

/// Reads the metrics of `law` from a `sil batch` metrics.json, parsed to the bit
/// (serde_json's float_roundtrip is on for the tests).
fn batch_metrics(path: &Path, law: &str) -> Vec<f64> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let run = &v["runs"][law];
    scenario::METRIC_PATHS
        .iter()
        .map(|p| {
            sil::metrics::lookup(run, p)
                .and_then(serde_json::Value::as_f64)
                .unwrap_or(f64::NAN)
        })
        .collect()
}

fn table_metrics(t: &TableReader, row: usize, law: usize) -> Vec<f64> {
    (0..scenario::METRIC_PATHS.len())
        .map(|m| t.doubles(&metric_column(law, m)).unwrap()[row].unwrap())
        .collect()
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

#[test]
fn an_emitted_sample_flies_in_sil_batch_to_the_same_bits_and_only_reruns_it() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "c.toml", &campaign_text(6, 3));
    let out = dir.path().join("out");
    let o = sil(&["sweep", s(&p), "--out", s(&out), "--jobs", "2"], &[]);
    ok(&o);
    assert!(
        text(&o.stdout).contains("swept 6 samples (12 flights"),
        "{}",
        text(&o.stdout)
    );
    let t = TableReader::open(&out.join(TABLE_FILE)).unwrap();
    assert_eq!(t.samples().unwrap(), (0..6).collect::<Vec<u64>>());
    assert!(t.meta.complete);
    // The fault was felt: the backstepping run's post-fault altitude error is far above the
    // pre-fault one in every sample (measured: 0.02-0.4 m post-fault against < 2e-3 m before).
    let h_pre = scenario::METRIC_PATHS
        .iter()
        .position(|m| *m == "tracking.pre_fault.h_m.max_abs")
        .unwrap();
    let h_post = scenario::METRIC_PATHS
        .iter()
        .position(|m| *m == "tracking.post_fault.h_m.max_abs")
        .unwrap();
    for row in 0..6 {
        let bs = table_metrics(&t, row, 1);
        assert!(
            bs[h_post] > 5.0 * bs[h_pre],
            "sample {row}: {} vs {}",
            bs[h_post],
            bs[h_pre]
        );
    }

    for i in [2u64, 5] {
        let o = sil(
            &["sweep", s(&p), "--out", s(&out), "--emit", &i.to_string()],
            &[],
        );
        ok(&o);
        let file = out.join(format!("sample-{i}.toml"));
        assert_eq!(text(&o.stdout).trim(), file.display().to_string());
        let b = dir.path().join(format!("batch-{i}"));
        let o = sil(&["batch", s(&file), "--out", s(&b)], &[]);
        assert!(
            o.status.code() == Some(0) || o.status.code() == Some(2),
            "{}",
            text(&o.stderr)
        );
        let only = out.join(format!("sample-{i}"));
        let o2 = sil(
            &["sweep", s(&p), "--out", s(&out), "--only", &i.to_string()],
            &[],
        );
        assert_eq!(
            o2.status.code(),
            o.status.code(),
            "--only judges like sil batch"
        );
        for (law, name) in [(0usize, "dobc"), (1, "backstepping")] {
            let row = table_metrics(&t, i as usize, law);
            let batch = batch_metrics(&b.join("metrics.json"), name);
            assert!(
                same_bits(&row, &batch),
                "sample {i} {name}:\n{row:?}\n{batch:?}"
            );
            let rerun = batch_metrics(&only.join("metrics.json"), name);
            assert!(same_bits(&row, &rerun), "--only {i} {name}");
            // Pass/fail as sil batch judged it.
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(b.join("metrics.json")).unwrap())
                    .unwrap();
            let passed = v["runs"][name]["criteria"]["passed"].as_bool().unwrap();
            assert_eq!(t.bools(&pass_column(law)).unwrap()[i as usize], passed);
        }
    }
    // summary.json: counts agree with the table, intervals hold the rate.
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for (law, name) in [(0usize, "dobc"), (1, "backstepping")] {
        let passed = t
            .bools(&pass_column(law))
            .unwrap()
            .iter()
            .filter(|p| **p)
            .count() as u64;
        let c = &sum["controllers"][name];
        assert_eq!(c["passed"].as_u64(), Some(passed));
        let (lo, hi) = (
            c["wilson_95"][0].as_f64().unwrap(),
            c["wilson_95"][1].as_f64().unwrap(),
        );
        let rate = passed as f64 / 6.0;
        assert!(lo <= rate && rate <= hi);
    }
    for f in ["pass_fail.png", "cdf_post_fault_h.png"] {
        assert!(
            std::fs::metadata(out.join(f)).unwrap().len() > 10_000,
            "{f}"
        );
    }
    let worst = sum["worst"].as_array().unwrap();
    assert_eq!(worst.len(), 5);
    assert!(out.join(worst[0]["scenario"].as_str().unwrap()).exists());
}

fn refusal(text_of_campaign: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "bad.toml", text_of_campaign);
    let out = dir.path().join("out");
    let o = sil(&["sweep", s(&p), "--out", s(&out)], &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stdout));
    assert!(
        !out.join(TABLE_FILE).exists(),
        "nothing runs before the refusal"
    );
    let e = text(&o.stderr);
    assert!(e.contains(&p.display().to_string()), "names the file: {e}");
    e
}

#[test]
fn a_bad_campaign_is_refused_with_file_key_and_reason_before_anything_runs() {
    let base = campaign_text(4, 1);
    // A key no scenario has.
    let e = refusal(&base.replace(
        "key = \"vehicle.inertia_kg_m2[0]\"",
        "key = \"vehicle.inertia_lb\"",
    ));
    assert!(
        e.contains("key `vary[5] (vehicle.inertia_lb)`") && e.contains("unknown key"),
        "{e}"
    );
    // A distribution reaching outside the key's valid range: fractions are (0, 1].
    let e = refusal(&base.replace(
        "uniform = [0.05, 0.6]\n\n[[vary]]\nkey = \"fault[0].bias_n\"",
        "uniform = [0.05, 1.2]\n\n[[vary]]\nkey = \"fault[0].bias_n\"",
    ));
    assert!(
        e.contains("vary[2] (fault[0].fraction)")
            && e.contains("= 1.2")
            && e.contains("out of range"),
        "{e}"
    );
    // A normal reaching negative inertia at its 4-sigma bound.
    let e = refusal(&base.replace("std = 0.1", "std = 0.5"));
    assert!(
        e.contains("vary[5] (vehicle.inertia_kg_m2[0])") && e.contains("must be > 0"),
        "{e}"
    );
    // A malformed distribution and an unknown campaign key.
    let e = refusal(&base.replace("log_uniform = [0.01, 1.0]", "log_uniform = [0.0, 1.0]"));
    assert!(
        e.contains("key `vary[6].log_uniform`") && e.contains("0 < lo < hi"),
        "{e}"
    );
    let e = refusal(&base.replace("seed = 1", "seed = 1\nsampels = 3"));
    assert!(e.contains("unknown field `sampels`"), "{e}");
    // A path that does not fit the scenario's shape.
    let e = refusal(&base.replace("key = \"fault[0].start_s\"", "key = \"fault[3].start_s\""));
    assert!(e.contains("index past the end"), "{e}");
}

#[test]
fn a_sample_the_scenario_refuses_is_recorded_invalid_with_its_reason() {
    // A second fault whose onset is sometimes before the first one's: out of order.
    let text_c = campaign_text(8, 2)
        + r#"
[[vary]]
key = "fault[1].motor"
choice = [3]
[[vary]]
key = "fault[1].kind"
choice = ["total"]
[[vary]]
key = "fault[1].ramp_s"
choice = [0.5]
[[vary]]
key = "fault[1].start_s"
uniform = [1.0, 5.0]
"#;
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "c.toml", &text_c);
    let out = dir.path().join("out");
    ok(&sil(&["sweep", s(&p), "--out", s(&out)], &[]));
    let t = TableReader::open(&out.join(TABLE_FILE)).unwrap();
    let valid = t.bools("valid").unwrap();
    let reasons = t.strings("invalid_reason").unwrap();
    let starts0 = t.doubles("fault[0].start_s").unwrap();
    let starts1 = t.doubles("fault[1].start_s").unwrap();
    assert!(
        valid.iter().any(|v| *v) && valid.iter().any(|v| !*v),
        "{valid:?}"
    );
    for k in 0..8 {
        let in_order = starts1[k].unwrap() >= starts0[k].unwrap();
        assert_eq!(valid[k], in_order, "sample {k}");
        let r = reasons[k].as_deref().unwrap();
        if valid[k] {
            assert!(r.is_empty());
        } else {
            assert!(
                r.contains("sample") && r.contains("fault[1].start_s") && r.contains("invalid"),
                "{r}"
            );
            assert!(
                t.doubles(&metric_column(0, 0)).unwrap()[k]
                    .unwrap()
                    .is_nan()
            );
        }
    }
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        sum["invalid"].as_u64(),
        Some(valid.iter().filter(|v| !**v).count() as u64)
    );
}

#[test]
fn shard_indices_come_from_the_flag_or_the_array_job() {
    let env = |pairs: &'static [(&'static str, &'static str)]| {
        move |k: &str| {
            pairs
                .iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    };
    assert_eq!(parse_shard("2/4", env(&[])).unwrap(), (2, 4));
    assert_eq!(
        parse_shard("4", env(&[("SLURM_ARRAY_TASK_ID", "3")])).unwrap(),
        (3, 4)
    );
    // Arrays count from 0: a task id past the count is refused, not wrapped.
    assert!(parse_shard("4", env(&[("SLURM_ARRAY_TASK_ID", "4")])).is_err());
    assert_eq!(
        parse_shard("4", env(&[("JOB_COMPLETION_INDEX", "0")])).unwrap(),
        (0, 4)
    );
    assert_eq!(
        parse_shard("4", env(&[("AWS_BATCH_JOB_ARRAY_INDEX", "2")])).unwrap(),
        (2, 4)
    );
    assert!(parse_shard("4/4", env(&[])).is_err());
    assert!(
        parse_shard("4", env(&[]))
            .unwrap_err()
            .to_string()
            .contains("SLURM_ARRAY_TASK_ID")
    );
    assert!(parse_shard("4", env(&[("JOB_COMPLETION_INDEX", "9")])).is_err());
    // Contiguous slices covering every sample once.
    let mut covered = Vec::new();
    for k in 0..7 {
        let (a, b) = shard_range(100, k, 7);
        covered.extend(a..b);
    }
    assert_eq!(covered, (0..100).collect::<Vec<u64>>());
}

#[test]
fn shards_merge_into_the_bytes_of_one_process_and_bad_shards_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "c.toml", &campaign_text(7, 5));
    let single = dir.path().join("single");
    ok(&sil(
        &["sweep", s(&p), "--out", s(&single), "--jobs", "2"],
        &[],
    ));
    let sh = dir.path().join("shards");
    ok(&sil(
        &[
            "sweep",
            s(&p),
            "--out",
            s(&sh),
            "--shard",
            "0/3",
            "--jobs",
            "1",
        ],
        &[],
    ));
    ok(&sil(
        &["sweep", s(&p), "--out", s(&sh), "--shard", "3"],
        &[("SLURM_ARRAY_TASK_ID", "1")],
    ));
    // Missing shard 2: named, nothing written.
    let o = sil(&["sweep", "merge", s(&sh)], &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("missing shards 2 of 3"),
        "{}",
        text(&o.stderr)
    );
    assert!(!sh.join(TABLE_FILE).exists());
    ok(&sil(
        &["sweep", s(&p), "--out", s(&sh), "--shard", "3"],
        &[("JOB_COMPLETION_INDEX", "2")],
    ));
    let merge = || sil(&["sweep", "merge", s(&sh)], &[]);
    ok(&merge());
    let single_bytes = std::fs::read(single.join(TABLE_FILE)).unwrap();
    assert_eq!(
        std::fs::read(sh.join(TABLE_FILE)).unwrap(),
        single_bytes,
        "merged table = one-process table, byte for byte"
    );
    let summary = |d: &Path| std::fs::read_to_string(d.join("summary.json")).unwrap();
    // Same summary but for the campaign file's path.
    assert_eq!(summary(&sh), summary(&single));
    // Idempotent, and a rerun shard replaces its old result.
    ok(&sil(
        &["sweep", s(&p), "--out", s(&sh), "--shard", "1/3"],
        &[],
    ));
    ok(&merge());
    assert_eq!(std::fs::read(sh.join(TABLE_FILE)).unwrap(), single_bytes);

    // Corrupt: a truncated shard is named and refused; the merged outputs stay.
    let shard1 = sh.join("shard-1-of-3.parquet");
    let good = std::fs::read(&shard1).unwrap();
    std::fs::write(&shard1, &good[..good.len() / 2]).unwrap();
    let o = merge();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr).contains("shard-1-of-3.parquet: corrupt"),
        "{}",
        text(&o.stderr)
    );
    assert_eq!(
        std::fs::read(sh.join(TABLE_FILE)).unwrap(),
        single_bytes,
        "nothing merged lost"
    );
    std::fs::write(&shard1, &good).unwrap();
    // Duplicated: a copy of shard 1 under another name.
    std::fs::write(sh.join("shard-1-of-3-copy.parquet"), &good).unwrap();
    let o = merge();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o.stderr)
            .contains("duplicated shard 1: shard-1-of-3-copy.parquet, shard-1-of-3.parquet"),
        "{}",
        text(&o.stderr)
    );
    std::fs::remove_file(sh.join("shard-1-of-3-copy.parquet")).unwrap();
    // Foreign: shard 2 of another campaign (another seed).
    let other = write_campaign(dir.path(), "other.toml", &campaign_text(7, 6));
    let foreign_dir = dir.path().join("foreign");
    ok(&sil(
        &[
            "sweep",
            s(&other),
            "--out",
            s(&foreign_dir),
            "--shard",
            "2/3",
        ],
        &[],
    ));
    let shard2 = sh.join("shard-2-of-3.parquet");
    let mine = std::fs::read(&shard2).unwrap();
    std::fs::copy(foreign_dir.join("shard-2-of-3.parquet"), &shard2).unwrap();
    let o = merge();
    assert_eq!(o.status.code(), Some(1));
    let e = text(&o.stderr);
    assert!(
        e.contains("shard-2-of-3.parquet: foreign") && e.contains("missing shards 2 of 3"),
        "{e}"
    );
    assert_eq!(std::fs::read(sh.join(TABLE_FILE)).unwrap(), single_bytes);
    std::fs::write(&shard2, &mine).unwrap();
    ok(&merge());
    assert_eq!(std::fs::read(sh.join(TABLE_FILE)).unwrap(), single_bytes);
}

#[test]
fn ctrl_c_ends_a_sweep_with_what_is_done_written() {
    let dir = tempfile::tempdir().unwrap();
    let p = write_campaign(dir.path(), "c.toml", &campaign_text(100_000, 1));
    let out = dir.path().join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_sil"))
        .args(["sweep", s(&p), "--out", s(&out), "--jobs", "2"])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let some samples finish (a sample takes ~10-50 ms here), then interrupt it by its PID.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = child.id().to_string();
    let kill = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("interrupted:"),
        "{}",
        text(&o.stderr)
    );
    let t = TableReader::open(&out.join(TABLE_FILE)).unwrap();
    let samples = t.samples().unwrap();
    assert!(!samples.is_empty() && samples.len() < 100_000);
    assert_eq!(
        samples,
        (0..samples.len() as u64).collect::<Vec<_>>(),
        "the first samples, in order"
    );
    assert!(!t.meta.complete);
    let sum: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(sum["done"].as_u64(), Some(samples.len() as u64));
    assert_eq!(sum["complete"].as_bool(), Some(false));
}
