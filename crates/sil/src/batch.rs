//! `sil batch SCENARIO --out DIR`: runs a scenario in this process with both controllers
//! (DOBC, then plain backstepping, same scenario and gains), writes the report, prints the
//! side-by-side table, and exits 2 when the scenario's pass criteria fail.

use crate::closed_loop::run_in_process_with_progress;
use crate::flight_logs::LogChoice;
use crate::progress::SimProgress;
use crate::report::{self, Report};
use anyhow::Context;
use dobc::Law;
use scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit code of a run whose pass criteria failed.
pub const EXIT_CRITERIA_FAILED: u8 = 2;

/// The controllers a batch run flies, in order.
pub const LAWS: [Law; 2] = [Law::Dobc, Law::Backstepping];

/// Arguments of `sil batch`.
#[derive(Debug, Clone, clap::Args)]
pub struct BatchArgs {
    /// Scenario file (TOML; keys in docs/scenarios.md), e.g. scenarios/paper.toml.
    pub scenario: PathBuf,
    /// Directory to write the report into (created if needed; files in it are overwritten).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Per-step logs to keep besides the metrics and figures: csv or all write each run's
    /// steps.csv; ulog (default) and none write no per-step file (no autopilot process runs).
    #[arg(long, value_enum, default_value_t = LogChoice::Ulog)]
    pub logs: LogChoice,
}

/// Runs `scenario` with both controllers and writes the report into `out`. Logs progress;
/// prints nothing (see [`print_outcome`]).
pub fn run_batch(scenario: &Scenario, out: &Path) -> anyhow::Result<Report> {
    run_batch_with(scenario, out, LogChoice::All)
}

/// [`run_batch`], keeping the per-step logs `logs` says.
pub fn run_batch_with(scenario: &Scenario, out: &Path, logs: LogChoice) -> anyhow::Result<Report> {
    // The bar follows the sim time of each flight in turn (a call every second of flight).
    let mut progress = SimProgress::new("batch", scenario.duration_s * LAWS.len() as f64);
    let mut done_s = 0.0;
    let runs: Vec<_> = LAWS
        .iter()
        .map(|&law| {
            tracing::info!(scenario = %scenario.name, law = law.name(), steps = scenario.steps, "running in process");
            let before_s = done_s;
            let record =
                run_in_process_with_progress(scenario, law, &mut |t_s| progress.set(before_s + t_s));
            tracing::info!(law = law.name(), wall_s = %format!("{:.2}", record.wall_s), steps_per_s = %format!("{:.3e}", record.steps_per_s()), "run done");
            done_s += scenario.duration_s;
            progress.set(done_s);
            record
        })
        .collect();
    progress.finish();
    report::write_report_with(out, scenario, &runs, logs.csv())
}

/// Prints the table, the report's location and every failed criterion; returns the exit code
/// (0 when the criteria pass, [`EXIT_CRITERIA_FAILED`] otherwise).
pub fn print_outcome(report: &Report) -> ExitCode {
    report::print_table(report);
    if let Some(dir) = &report.out_dir {
        println!("report written to {}", dir.display());
        println!("  {}", dir.join(report::METRICS_FILE).display());
    }
    if report.passed() {
        ExitCode::SUCCESS
    } else {
        println!("pass criteria FAILED:");
        for f in report.failures() {
            println!("  {f}");
        }
        ExitCode::from(EXIT_CRITERIA_FAILED)
    }
}

/// Entry point of `sil batch`.
pub fn main(args: &BatchArgs) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario).context("refused scenario")?;
    let report = run_batch_with(&scenario, &args.out, args.logs)?;
    Ok(print_outcome(&report))
}
