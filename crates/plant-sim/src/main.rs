//! `plant-sim`: the physics server of the two-process SIL. See `docs/sim-link.md`.

use anyhow::Context;
use clap::Parser;
use link::Endpoint;
use plant_sim::{Ending, Options};
use scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Exit code when the autopilot stopped answering (peer timeout).
const EXIT_PEER_LOST: u8 = 3;

#[derive(Debug, Parser)]
#[command(
    name = "plant-sim",
    version,
    about = "ftquad plant simulator: serves the MAVLink sim link in lockstep (default) or real time",
    long_about = "ftquad plant simulator: serves the MAVLink sim link in lockstep (default) or real time.\n\n\
        Prints `plant-sim: listening on ADDR` on stdout once bound (use udpin:127.0.0.1:0 for a free port). \
        In lockstep it sends sample k only after the answer to sample k-1 arrived, resending a sample whose \
        answer is late; it stops after the scenario's last sample (or --duration), sends a POWEROFF \
        heartbeat and exits 0 (--serve keeps stepping until SIGINT/SIGTERM).\n\n\
        Exit codes: 0 done or stopped by a signal, 3 the autopilot stopped answering, 1 any other error."
)]
struct Args {
    /// Sim-link connection string (udpin:, udpout:, tcpin:, tcpout:).
    #[arg(long, default_value = "udpin:127.0.0.1:4560", value_name = "URL")]
    sim: String,
    /// Scenario file (TOML); default: the embedded paper scenario.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Simulated duration [s] (default: the scenario's).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Keep stepping past the duration until stopped.
    #[arg(long)]
    serve: bool,
    /// Lockstep pacing: at most X times real time (0 = as fast as possible).
    #[arg(long, default_value_t = 0.0, value_name = "X")]
    speed: f64,
    /// Step on the wall clock at the scenario rate, holding the latest command.
    #[arg(long)]
    realtime: bool,
    /// Per-step truth log (CSV).
    #[arg(long, value_name = "FILE")]
    truth_log: Option<PathBuf>,
    /// The truth as a PX4 ULog (docs/logs.md).
    #[arg(long, value_name = "FILE")]
    truth_ulog: Option<PathBuf>,
    /// Write a JSON summary of the run (counts, speed, CPU time) here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Lockstep: resend a sample whose answer has not come after this long [ms].
    #[arg(long, default_value_t = 20.0, value_name = "MS")]
    resend_timeout_ms: f64,
    /// Give up (exit 3) when the autopilot has been silent this long [s]; 0 = never.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    peer_timeout: f64,
    /// tcpout: keep retrying the connection this long [s].
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    connect_timeout: f64,
    /// Busy-poll the socket this long before blocking while waiting for an answer [µs].
    #[arg(long, default_value_t = 0, value_name = "US")]
    spin_us: u64,
}

fn seconds(name: &str, v: f64) -> anyhow::Result<Duration> {
    rt::process::seconds_arg(name, v).map_err(anyhow::Error::msg)
}

fn run(args: Args, shutdown: &rt::Shutdown) -> anyhow::Result<ExitCode> {
    let scenario = match &args.scenario {
        Some(path) => Scenario::load(path).context("refused scenario")?,
        None => Scenario::paper(),
    };
    anyhow::ensure!(
        args.speed.is_finite() && args.speed >= 0.0,
        "--speed must be ≥ 0, got {}",
        args.speed
    );
    anyhow::ensure!(
        !(args.realtime && args.speed > 0.0),
        "--speed paces lockstep; --realtime runs at 1x"
    );
    let steps = if args.serve {
        None
    } else {
        let duration_s = args.duration.unwrap_or(scenario.duration_s);
        anyhow::ensure!(
            duration_s.is_finite() && duration_s >= 0.0,
            "--duration must be ≥ 0, got {duration_s}"
        );
        Some((duration_s / scenario.dt_s).round() as u64)
    };
    let options = Options {
        sim: Endpoint::parse(&args.sim)?,
        realtime: args.realtime,
        speed: args.speed,
        steps,
        resend_timeout: seconds("resend-timeout-ms", args.resend_timeout_ms / 1000.0)?
            .max(Duration::from_micros(100)),
        peer_timeout: (args.peer_timeout > 0.0)
            .then(|| seconds("peer-timeout", args.peer_timeout))
            .transpose()?,
        connect_timeout: seconds("connect-timeout", args.connect_timeout)?,
        spin: Duration::from_micros(args.spin_us),
        truth_log: args.truth_log.clone(),
        truth_ulog: args.truth_ulog.clone(),
    };
    eprintln!(
        "plant-sim: scenario `{}` ({}), {} at {} Hz, {}",
        scenario.name,
        scenario.origin,
        if options.realtime {
            "real time"
        } else {
            "lockstep"
        },
        scenario.rate_hz,
        steps.map_or_else(|| "until stopped".to_string(), |n| format!("{n} steps")),
    );
    let summary = plant_sim::run(&scenario, &options, shutdown)?;
    eprintln!(
        "plant-sim: {:?}: {} samples to t = {} s in {:.3} s wall ({:.1}x real time), {} resends, {} stale answers, \
         {} refused, {} dropped at framing, cpu {:.3} s",
        summary.ending,
        summary.samples,
        summary.sim_time_s,
        summary.wall_s,
        summary.speed,
        summary.resends,
        summary.stale_answers,
        summary.refused,
        summary.link_dropped,
        summary.cpu_s.unwrap_or(f64::NAN),
    );
    if let Some(p) = summary.step_lateness {
        eprintln!(
            "plant-sim: step lateness p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.1} µs, {} overruns",
            p.p50_us, p.p99_us, p.p999_us, p.max_us, summary.overruns
        );
    }
    if let Some(path) = &args.summary {
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(match summary.ending {
        Ending::Completed | Ending::Signal => ExitCode::SUCCESS,
        Ending::PeerLost => ExitCode::from(EXIT_PEER_LOST),
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    rt::process::main("plant-sim", |shutdown| run(args, shutdown))
}
