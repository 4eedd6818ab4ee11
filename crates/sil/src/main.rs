//! `sil`: runs ftquad scenarios and writes their reports.
//!
//! Each subcommand is one variant of [`Command`] holding its `clap::Args` struct, and one
//! module of the `sil` library with a `main(&Args) -> anyhow::Result<ExitCode>` entry point
//! (`sil::batch`). Adding `run` or `up` is one variant and one module each.

use clap::{Parser, Subcommand};
use scenario::Scenario;
use std::path::Path;
use std::process::ExitCode;

/// Where `sil` with no arguments writes the paper scenario's report.
const DEFAULT_OUT: &str = "out/paper";

#[derive(Debug, Parser)]
#[command(
    name = "sil",
    version,
    about = "Run ftquad scenarios (DOBC and plain backstepping) and write metrics, logs and plots",
    long_about = "Run ftquad scenarios (DOBC and plain backstepping) and write metrics, logs and plots.\n\n\
        With no subcommand, flies the embedded paper scenario (scenarios/paper.toml, built in) \
        like `sil run` (plant-sim + autopilot in lockstep) and writes the report into ./out/paper.\n\n\
        Exit codes: 0 criteria passed, 2 a pass criterion failed, 1 any other error.\n\
        Logs go to standard error; set RUST_LOG (e.g. RUST_LOG=debug) to change their level."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario in this process with both controllers, print the comparison table and
    /// write the report (metrics.json, per-step CSV, PNG figures) into --out.
    Batch(sil::batch::BatchArgs),
    /// Fly a scenario through the two processes, plant-sim and autopilot, over MAVLink in
    /// lockstep (or --realtime), once per controller, and write the same report as `batch`
    /// plus each flight's flight.ulg and truth.ulg (PX4 ULog; --logs) into --out.
    Run(sil::run::RunArgs),
    /// Start plant-sim and autopilot for ground stations: the vehicle disarmed on the ground,
    /// lockstep paced at real time (--speed X), GCS links to udp 14550 and 14540 (--gcs URL),
    /// until Ctrl-C. See docs/ground-station.md.
    Up(sil::up::UpArgs),
    /// Fly a campaign: many samples of a scenario with random faults and model errors, both
    /// controllers, on every core (or one --shard K/N of it); write samples.parquet,
    /// summary.json and figures into --out. `sil sweep merge DIR` joins shards. See
    /// docs/campaigns.md.
    Sweep(sil::sweep::SweepArgs),
    /// The parameters `sil up` flies with, to and from QGroundControl .params files:
    /// `sil params export`, `sil params import FILE.params`. See docs/parameters.md.
    Params(sil::params_cmd::ParamsArgs),
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Some(Command::Batch(args)) => sil::batch::main(&args),
        Some(Command::Run(args)) => sil::run::main(&args),
        Some(Command::Up(args)) => sil::up::main(&args),
        Some(Command::Sweep(args)) => sil::sweep::main(&args),
        Some(Command::Params(args)) => sil::params_cmd::main(&args),
        None => {
            let scenario = Scenario::paper();
            tracing::info!(
                "no subcommand: flying the embedded paper scenario through plant-sim + autopilot into ./{DEFAULT_OUT}"
            );
            let options = sil::run::FlightOptions::lockstep(&scenario);
            sil::run::run_and_report(&scenario, None, Path::new(DEFAULT_OUT), &options, false)
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        // Colour only on a terminal: CI logs and files get plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
