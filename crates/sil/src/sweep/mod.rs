//! `sil sweep CAMPAIGN --out DIR`: a fault-tolerance campaign. Thousands of samples of a base
//! scenario with random faults and model errors, each flown by both controllers in this
//! process on every core, one table row per sample (Parquet), `summary.json` and two figures.
//! `--shard K/N` flies one slice into a shard file; `sil sweep merge DIR` joins the shards
//! into the same outputs. docs/campaigns.md is the user's guide.
//!
//! - [`campaign`]: the campaign file, checked, and sample i as a pure function of (campaign, i).
//! - [`runner`]: one sample through `sil batch`'s loop and report; a range on N threads.
//! - [`table`]: the Parquet table (streamed in row groups) and its metadata.
//! - [`summary`]: pass rates with Wilson intervals, percentiles, influence, worst samples.
//! - [`plots`]: pass/fail over the two most influential values; CDF of post-fault |e_h|.

pub mod campaign;
pub mod plots;
pub mod runner;
pub mod summary;
pub mod table;

use crate::batch::LAWS;
use anyhow::{Context, anyhow, bail};
use campaign::Campaign;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use table::{TableMeta, TableReader, TableWriter};

/// The table of a whole campaign in its output directory.
pub const TABLE_FILE: &str = "samples.parquet";
/// The summary in its output directory.
pub const SUMMARY_FILE: &str = "summary.json";
/// Directory of the worst samples' scenario files.
pub const WORST_DIR: &str = "worst";
/// Exit code of a sweep ended by Ctrl-C (what is done is written).
pub const EXIT_INTERRUPTED: u8 = 130;

/// Environment variables an array job gives its task index in, tried in order.
pub const INDEX_VARS: [&str; 3] = [
    "SLURM_ARRAY_TASK_ID",
    "JOB_COMPLETION_INDEX",
    "AWS_BATCH_JOB_ARRAY_INDEX",
];

/// Arguments of `sil sweep`.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    /// `merge DIR`: join the shard files in DIR into the campaign's outputs.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// Campaign file (TOML; keys in docs/campaigns.md), e.g. campaigns/single-fault.toml.
    #[arg(required = true)]
    pub campaign: Option<PathBuf>,
    /// Output directory (created if needed): samples.parquet, summary.json, figures, worst/.
    /// Default: out/<campaign name>.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Fly only sample I, as `sil batch` flies a scenario: full report into DIR/sample-I/.
    #[arg(long, value_name = "I", conflicts_with_all = ["emit", "shard"])]
    pub only: Option<u64>,
    /// Write sample I as a scenario file, DIR/sample-I.toml (`sil batch` flies it to the same
    /// bits), and run nothing.
    #[arg(long, value_name = "I", conflicts_with = "shard")]
    pub emit: Option<u64>,
    /// Fly shard K of N (K from 0) into DIR/shard-K-of-N.parquet. With N alone, K is read from
    /// SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX or AWS_BATCH_JOB_ARRAY_INDEX (arrays from 0).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Worker threads (default: the CPUs this process may run on).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
}

/// Subcommands of `sil sweep`.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SweepCommand {
    /// Join DIR/shard-*-of-N.parquet into DIR/samples.parquet, summary.json and the figures
    /// (idempotent; refuses missing, incomplete, corrupt, foreign or duplicated shards and then
    /// changes nothing).
    Merge {
        /// The directory the shards were written into.
        dir: PathBuf,
    },
}

/// Samples `first..end` of shard `k` of `n` over `samples` samples: contiguous slices.
pub fn shard_range(samples: u64, k: u64, n: u64) -> (u64, u64) {
    let at = |j: u64| ((samples as u128 * j as u128) / n as u128) as u64;
    (at(k), at(k + 1))
}

/// The shard file name of shard `k` of `n`.
pub fn shard_file(k: u64, n: u64) -> String {
    format!("shard-{k}-of-{n}.parquet")
}

/// Parses `--shard`: `K/N`, or `N` with K from the environment (`env` looks a variable up).
pub fn parse_shard(spec: &str, env: impl Fn(&str) -> Option<String>) -> anyhow::Result<(u64, u64)> {
    let bad =
        || anyhow!("--shard {spec}: expected K/N (0 ≤ K < N) or N with K from {INDEX_VARS:?}");
    let (k, n) = match spec.split_once('/') {
        Some((k, n)) => (
            k.trim().parse::<u64>().map_err(|_| bad())?,
            n.trim().parse::<u64>().map_err(|_| bad())?,
        ),
        None => {
            let n = spec.trim().parse::<u64>().map_err(|_| bad())?;
            let (var, value) = INDEX_VARS
                .iter()
                .find_map(|v| env(v).map(|x| (*v, x)))
                .ok_or_else(|| {
                    anyhow!(
                        "--shard {spec}: no shard index given and none of {INDEX_VARS:?} is set"
                    )
                })?;
            let k: u64 = value
                .trim()
                .parse()
                .map_err(|_| anyhow!("{var}={value} is not a shard index"))?;
            (k, n)
        }
    };
    if n == 0 || k >= n {
        return Err(bad());
    }
    Ok((k, n))
}

/// Writes sample `index` as a scenario file `dir/sample-<index>.toml`; returns its path.
pub fn emit(campaign: &Campaign, index: u64, dir: &Path) -> anyhow::Result<PathBuf> {
    if index >= campaign.samples {
        bail!(
            "sample {index} is past the campaign's {} samples",
            campaign.samples
        );
    }
    let s = campaign
        .sample(index)
        .map_err(|e| anyhow!("sample {index} cannot be written: {e}"))?;
    let text = scenario::to_toml_text(&s.table).map_err(|e| anyhow!("sample {index}: {e}"))?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!("sample-{index}.toml"));
    let header = format!(
        "# Sample {index} of campaign `{}` ({}), written by `sil sweep --emit {index}`.\n# `sil batch` flies it to the same bits as the sweep did.\n",
        campaign.name, campaign.origin
    );
    std::fs::write(&path, header + &text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Flies `first..end` into the table at `path`; returns the metadata written and whether a
/// signal cut it short. Prints the timing line.
fn fly(
    campaign: &Campaign,
    path: &Path,
    meta: TableMeta,
    threads: usize,
) -> anyhow::Result<(TableMeta, bool)> {
    let (first, end) = (meta.first, meta.end);
    let shutdown = rt::Shutdown::install().context("installing the Ctrl-C handler")?;
    let mut writer = TableWriter::create(path, campaign, meta)?;
    let bar = crate::progress::count_bar(end - first, "samples");
    let (start, cpu0) = (Instant::now(), rt::cpu_time_s());
    let stop = || shutdown.requested();
    let outcome = runner::run_range(campaign, first, end, threads, &stop, |row| {
        writer.push(row)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    let (wall_s, cpu_s) = (start.elapsed().as_secs_f64(), rt::cpu_time_s() - cpu0);
    let meta = writer.finish()?;
    let flights = outcome.steps as f64 / (campaign_steps_per_flight(campaign).max(1) as f64);
    println!(
        "swept {} samples ({} flights, {} steps) in {wall_s:.2} s wall on {threads} threads: {:.0} flights/s, {:.2} M steps/s (CPU {cpu_s:.2} s)",
        outcome.done,
        flights.round(),
        outcome.steps,
        flights / wall_s.max(1e-9),
        outcome.steps as f64 / wall_s.max(1e-9) / 1e6,
    );
    let interrupted = shutdown.requested() && !meta.complete;
    Ok((meta, interrupted))
}

/// Steps of one flight of sample 0 (for the flights count of the timing line).
fn campaign_steps_per_flight(c: &Campaign) -> u64 {
    c.sample(0)
        .ok()
        .and_then(|s| scenario::Scenario::from_table(&s.table, "steps").ok())
        .map_or(1, |s| s.steps + 1)
}

/// Writes summary.json, the figures and the worst samples' scenario files from the table in
/// `dir`, and prints the comparison table.
pub fn write_outputs(dir: &Path, campaign: &Campaign) -> anyhow::Result<Value> {
    let t = TableReader::open(&dir.join(TABLE_FILE))?;
    let worst = summary::worst(&t, &campaign.worst_metric, campaign.worst_count)?;
    let worst_dir = dir.join(WORST_DIR);
    let mut files = Vec::new();
    for (s, _) in &worst {
        let p = emit(campaign, *s, &worst_dir)?;
        files.push(format!(
            "{WORST_DIR}/{}",
            p.file_name()
                .map(|f| f.to_string_lossy())
                .unwrap_or_default()
        ));
    }
    let json = summary::summary(&t, campaign, &worst, &files)?;
    let text = serde_json::to_string_pretty(&json)?;
    std::fs::write(dir.join(SUMMARY_FILE), text + "\n")?;

    // Figures.
    let (_, influence) = summary::influence(&t, campaign)?;
    let valid = t.bools("valid")?;
    let numeric: Vec<&String> = influence.iter().map(|(c, _)| c).collect();
    if let Some(xcol) = numeric.first() {
        let x = t.doubles(xcol)?;
        let (y, ylabel) = match numeric.get(1) {
            Some(ycol) => (t.doubles(ycol)?, ycol.to_string()),
            None => (
                t.samples()?.into_iter().map(|s| Some(s as f64)).collect(),
                "sample".to_owned(),
            ),
        };
        let mut points = Vec::new();
        for law in 0..LAWS.len() {
            let pass = t.bools(&table::pass_column(law))?;
            points.push(
                (0..valid.len())
                    .filter(|&k| valid[k])
                    .filter_map(|k| Some((x[k]?, y[k]?, pass[k])))
                    .collect::<Vec<_>>(),
            );
        }
        plots::pass_fail(
            &dir.join(plots::PASS_FAIL_FILE),
            &format!(
                "{}: pass/fail over the two most influential sampled values",
                campaign.name
            ),
            (xcol, &ylabel),
            &points,
        )?;
    }
    let h = scenario::METRIC_PATHS
        .iter()
        .position(|p| *p == "tracking.post_fault.h_m.max_abs")
        .ok_or_else(|| anyhow!("metric path list lost tracking.post_fault.h_m.max_abs"))?;
    let sorted: Vec<Vec<f64>> = (0..LAWS.len())
        .map(|law| summary::sorted_metric(&t, &table::metric_column(law, h)).map(|v| v.0))
        .collect::<anyhow::Result<_>>()?;
    plots::cdf(
        &dir.join(plots::CDF_FILE),
        &format!(
            "{}: CDF of the post-fault altitude error max |e_h|",
            campaign.name
        ),
        "post-fault max |h − h_d| [m]",
        &sorted,
    )?;
    print_table(&json);
    Ok(json)
}

/// The DOBC-against-backstepping table of a summary.
pub fn format_table(s: &Value) -> String {
    let mut out = String::new();
    let g = |p: &str| crate::metrics::lookup(s, p).cloned().unwrap_or(Value::Null);
    out.push_str(&format!(
        "campaign {}: {} of {} samples done ({} valid, {} invalid){}\n",
        g("campaign").as_str().unwrap_or("?"),
        g("done"),
        g("samples"),
        g("valid"),
        g("invalid"),
        if g("complete").as_bool() == Some(true) {
            ""
        } else {
            ", INCOMPLETE"
        }
    ));
    out.push_str(&format!("{:<34}", ""));
    for law in LAWS {
        out.push_str(&format!("{:>26}", law.name()));
    }
    out.push('\n');
    out.push_str(&format!("{:<34}", "pass rate [Wilson 95 %]"));
    for law in LAWS {
        let c = g(&format!("controllers.{}", law.name()));
        let cell = match (c["pass_rate"].as_f64(), c["wilson_95"].as_array()) {
            (Some(p), Some(ci)) if c["criteria"].as_u64().unwrap_or(0) > 0 => format!(
                "{:.1} % [{:.1}, {:.1}]",
                100.0 * p,
                100.0 * ci[0].as_f64().unwrap_or(f64::NAN),
                100.0 * ci[1].as_f64().unwrap_or(f64::NAN)
            ),
            _ => "no criteria".to_owned(),
        };
        out.push_str(&format!("{cell:>26}"));
    }
    out.push('\n');
    let rows = [
        (
            "post-fault max |e_h| p50 [m]",
            "tracking.post_fault.h_m.max_abs",
            "p50",
        ),
        (
            "post-fault max |e_h| p95 [m]",
            "tracking.post_fault.h_m.max_abs",
            "p95",
        ),
        (
            "post-fault max |e_h| max [m]",
            "tracking.post_fault.h_m.max_abs",
            "max",
        ),
        (
            "post-fault RMS e_h p95 [m]",
            "tracking.post_fault.h_m.rms",
            "p95",
        ),
        (
            "post-fault max |e_φ| p95 [deg]",
            "tracking.post_fault.phi_deg.max_abs",
            "p95",
        ),
        (
            "post-fault max |e_θ| p95 [deg]",
            "tracking.post_fault.theta_deg.max_abs",
            "p95",
        ),
        (
            "final 2 s mean e_h p50 [m]",
            "tracking.final_2s_mean.h_m",
            "p50",
        ),
        ("saturated steps p95", "saturated_steps", "p95"),
    ];
    for (label, metric, stat) in rows {
        out.push_str(&format!("{label:<34}"));
        for law in LAWS {
            let m = s["metrics"].get(format!("{}.{metric}", law.name()));
            let cell = m
                .and_then(|m| m[stat].as_f64())
                .map_or("-".to_owned(), |v| format!("{v:.4}"));
            out.push_str(&format!("{cell:>26}"));
        }
        out.push('\n');
    }
    out
}

fn print_table(s: &Value) {
    print!("{}", format_table(s));
}

fn threads(args: &SweepArgs) -> usize {
    args.jobs
        .filter(|j| *j > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Entry point of `sil sweep`.
pub fn main(args: &SweepArgs) -> anyhow::Result<ExitCode> {
    if let Some(SweepCommand::Merge { dir }) = &args.command {
        return merge(dir);
    }
    let Some(path) = &args.campaign else {
        bail!("sil sweep needs a campaign file (or `sil sweep merge DIR`)");
    };
    let campaign = Campaign::load(path).context("refused campaign")?;
    let out = &args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("out").join(&campaign.name));
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    if let Some(i) = args.emit {
        let p = emit(&campaign, i, out)?;
        println!("{}", p.display());
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(i) = args.only {
        if i >= campaign.samples {
            bail!(
                "sample {i} is past the campaign's {} samples",
                campaign.samples
            );
        }
        let s = campaign
            .sample(i)
            .map_err(|e| anyhow!("sample {i} is invalid: {e}"))?;
        let scenario = scenario::Scenario::from_table(&s.table, &campaign.sample_origin(i))
            .map_err(|e| anyhow!("sample {i} is invalid: {e}"))?;
        let report = crate::batch::run_batch(&scenario, &out.join(format!("sample-{i}")))?;
        return Ok(crate::batch::print_outcome(&report));
    }
    let threads = threads(args);
    if let Some(spec) = &args.shard {
        let (k, n) = parse_shard(spec, |v| std::env::var(v).ok())?;
        let (first, end) = shard_range(campaign.samples, k, n);
        let path = out.join(shard_file(k, n));
        let meta = TableMeta::new(&campaign, first, end, Some((k, n)));
        let (meta, interrupted) = fly(&campaign, &path, meta, threads)?;
        println!(
            "shard {k} of {n} (samples {first}..{end}) written to {}",
            path.display()
        );
        if interrupted || !meta.complete {
            eprintln!(
                "interrupted: {} of {} samples of the shard written; merge will refuse it until it is rerun",
                meta.rows,
                end - first
            );
            return Ok(ExitCode::from(EXIT_INTERRUPTED));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let meta = TableMeta::new(&campaign, 0, campaign.samples, None);
    let (meta, interrupted) = fly(&campaign, &out.join(TABLE_FILE), meta, threads)?;
    write_outputs(out, &campaign)?;
    println!("outputs written to {}", out.display());
    if interrupted || !meta.complete {
        eprintln!(
            "interrupted: {} of {} samples written (the table and summary hold those)",
            meta.rows, campaign.samples
        );
        return Ok(ExitCode::from(EXIT_INTERRUPTED));
    }
    Ok(ExitCode::SUCCESS)
}

/// `sil sweep merge DIR`.
pub fn merge(dir: &Path) -> anyhow::Result<ExitCode> {
    let start = Instant::now();
    let (campaign, shards) = check_shards(dir)?;
    let path = dir.join(TABLE_FILE);
    let mut writer = TableWriter::create(
        &path,
        &campaign,
        TableMeta::new(&campaign, 0, campaign.samples, None),
    )?;
    let mut rows = 0u64;
    let result = (|| -> anyhow::Result<()> {
        for (file, reader) in &shards {
            for g in 0..reader.row_groups() {
                for row in reader
                    .row_group_rows(g, &campaign)
                    .with_context(|| format!("{}: corrupt", file.display()))?
                {
                    writer
                        .push(row)
                        .with_context(|| format!("{}: corrupt", file.display()))?;
                    rows += 1;
                }
            }
        }
        Ok(())
    })();
    if let Err(e) = result {
        // Nothing replaced: the partial file is dropped, an earlier merge stays as it was.
        let _ = std::fs::remove_file(path.with_extension("parquet.partial"));
        return Err(e.context("merge refused; nothing was changed"));
    }
    let meta = writer.finish()?;
    if !meta.complete {
        bail!("merged {rows} rows, expected {}", campaign.samples);
    }
    println!(
        "merged {} shards ({rows} samples) into {} in {:.2} s",
        shards.len(),
        path.display(),
        start.elapsed().as_secs_f64()
    );
    write_outputs(dir, &campaign)?;
    Ok(ExitCode::SUCCESS)
}

/// Opens and checks every shard file of `dir`; returns the campaign and the shards in order,
/// or one error naming every problem found.
fn check_shards(dir: &Path) -> anyhow::Result<(Campaign, Vec<(PathBuf, TableReader)>)> {
    let mut problems = Vec::new();
    let mut opened = Vec::new();
    let mut partial = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
    let mut names: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    names.sort();
    for p in names {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !name.starts_with("shard-") {
            continue;
        }
        if name.ends_with(".parquet.partial") {
            partial.push(name);
            continue;
        }
        if !name.ends_with(".parquet") {
            continue;
        }
        match TableReader::open(&p) {
            Ok(r) if r.meta.shard.is_none() => problems.push(format!(
                "{name}: not a shard file (no shard index in its metadata)"
            )),
            Ok(r) => opened.push((p, r)),
            Err(e) => problems.push(format!("{name}: corrupt: {e:#}")),
        }
    }
    if opened.is_empty() && problems.is_empty() {
        bail!(
            "{}: no shard files (shard-K-of-N.parquet) to merge",
            dir.display()
        );
    }
    // The campaign is the one most shards belong to; the others are foreign.
    let mut hashes: Vec<(String, usize)> = Vec::new();
    for (_, r) in &opened {
        match hashes.iter_mut().find(|(h, _)| *h == r.meta.hash) {
            Some((_, n)) => *n += 1,
            None => hashes.push((r.meta.hash.clone(), 1)),
        }
    }
    hashes.sort_by_key(|h| std::cmp::Reverse(h.1));
    let mut campaign = None;
    if let Some((hash, _)) = hashes.first() {
        let (_, r) = opened
            .iter()
            .find(|(_, r)| &r.meta.hash == hash)
            .ok_or_else(|| anyhow!("lost a shard"))?;
        match Campaign::from_texts(&r.meta.campaign_text, &r.meta.campaign_origin, &r.meta.base_text, &r.meta.base_origin) {
            Ok(c) if &c.hash == hash => campaign = Some(c),
            Ok(_) => problems.push(format!("the campaign stored in the shards (hash {hash}) rebuilds to another hash: shards from another version of sil")),
            Err(e) => problems.push(format!("the campaign stored in the shards is refused: {e}")),
        }
    }
    let mut by_k: std::collections::BTreeMap<u64, Vec<usize>> = Default::default();
    let mut n_of = None;
    for (i, (p, r)) in opened.iter().enumerate() {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some((k, n)) = r.meta.shard else { continue };
        if Some(&r.meta.hash) != hashes.first().map(|h| &h.0) {
            problems.push(format!(
                "{name}: foreign: from another campaign (hash {}…, the others {}…)",
                &r.meta.hash[..12.min(r.meta.hash.len())],
                hashes.first().map_or("", |h| &h.0[..12.min(h.0.len())])
            ));
            continue;
        }
        match n_of {
            None => n_of = Some(n),
            Some(m) if m != n => {
                problems.push(format!("{name}: a shard of {n}, the others are of {m}"));
                continue;
            }
            _ => {}
        }
        if !r.meta.complete {
            problems.push(format!(
                "{name}: incomplete: {} of {} samples (interrupted); rerun shard {k}/{n}",
                r.meta.rows,
                r.meta.end - r.meta.first
            ));
            continue;
        }
        if let Some(c) = &campaign {
            if (r.meta.first, r.meta.end) != shard_range(c.samples, k, n) {
                problems.push(format!(
                    "{name}: holds samples {}..{}, shard {k}/{n} is {:?}",
                    r.meta.first,
                    r.meta.end,
                    shard_range(c.samples, k, n)
                ));
                continue;
            }
        }
        by_k.entry(k).or_default().push(i);
    }
    for (k, files) in &by_k {
        if files.len() > 1 {
            let list: Vec<String> = files
                .iter()
                .map(|&i| {
                    opened[i]
                        .0
                        .file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default()
                })
                .collect();
            problems.push(format!("duplicated shard {k}: {}", list.join(", ")));
        }
    }
    if let Some(n) = n_of {
        let missing: Vec<String> = (0..n)
            .filter(|k| !by_k.contains_key(k))
            .map(|k| k.to_string())
            .collect();
        if !missing.is_empty() {
            let unfinished = if partial.is_empty() {
                String::new()
            } else {
                format!(" (unfinished: {})", partial.join(", "))
            };
            problems.push(format!(
                "missing shards {} of {n}{unfinished}",
                missing.join(", ")
            ));
        }
    }
    if !problems.is_empty() {
        bail!(
            "{}: merge refused; nothing was changed:\n  {}",
            dir.display(),
            problems.join("\n  ")
        );
    }
    let campaign = campaign.ok_or_else(|| anyhow!("no campaign"))?;
    let mut shards: Vec<(u64, PathBuf, TableReader)> = Vec::new();
    let mut opened: Vec<Option<(PathBuf, TableReader)>> = opened.into_iter().map(Some).collect();
    for (k, files) in by_k {
        if let Some((p, r)) = opened[files[0]].take() {
            shards.push((k, p, r));
        }
    }
    shards.sort_by_key(|s| s.0);
    Ok((
        campaign,
        shards.into_iter().map(|(_, p, r)| (p, r)).collect(),
    ))
}
