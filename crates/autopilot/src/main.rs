//! `autopilot`: the fixed-rate DOBC loop against a plant over the MAVLink sim link.

use anyhow::Context;
use autopilot::flight_computer::Start;
use autopilot::{Ending, Options};
use clap::Parser;
use dobc::Law;
use link::{Endpoint, GeoOrigin};
use scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Exit code when the sim link went silent or closed before the scenario ended.
const EXIT_SIM_LOST: u8 = 3;

#[derive(Debug, Parser)]
#[command(
    name = "autopilot",
    version,
    about = "ftquad autopilot: the DOBC loop (Baldini et al. 2018) against a plant over the MAVLink sim link",
    long_about = "ftquad autopilot: the DOBC loop (Baldini et al. 2018) against a plant over the MAVLink sim link.\n\n\
        Lockstep (default): one control step per new state sample, on sim time; a repeated sample is \
        answered with the cached answer. --realtime: a fixed-rate loop on this machine's clock with the \
        latest state, period jitter and overruns reported at exit. With a scenario (default: the \
        embedded paper scenario) the autopilot arms at t = 0 and tracks the scenario's references.\n\n\
        Stops when the plant announces it stops, when the sim link has been quiet for --end-linger \
        after the scenario's last sample (or --sim-timeout before it), or on SIGINT/SIGTERM, with the \
        flight log flushed. Exit codes: 0 done, 3 the sim link was lost, 1 any other error."
)]
struct Args {
    /// Sim-link connection string (udpout:, tcpout:, udpin:, tcpin:).
    #[arg(long, default_value = "udpout:127.0.0.1:4560", value_name = "URL")]
    sim: String,
    /// Scenario file (TOML); default: the embedded paper scenario.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Control rate [Hz] (default: the scenario's).
    #[arg(long, value_name = "HZ")]
    rate_hz: Option<f64>,
    /// GCS link (repeatable): udpout:HOST:PORT sends to a ground station, udpin:HOST:PORT
    /// serves every peer that speaks. Default: PX4 SITL's udpout:127.0.0.1:14550 (QGC,
    /// MAVProxy) and udpout:127.0.0.1:14540 (MAVSDK); `--gcs none`: no GCS link.
    #[arg(long, value_name = "URL")]
    gcs: Vec<String>,
    /// Start disarmed on the ground in ALTCTL and wait for a ground station (what `sil up`
    /// runs). Default: armed at t = 0 in AUTO.MISSION on the scenario's trajectory.
    #[arg(long)]
    ground: bool,
    /// Parameter file: read at start (over the scenario's gains), rewritten atomically on
    /// every accepted PARAM_SET. Default with --ground: LOG_DIR/params.txt (./params.txt
    /// without --log-dir); without --ground: none (a scenario run is reproducible).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Directory for one .tlog per GCS link, the default parameter file, and the flight as a
    /// PX4 ULog (DIR/flight.ulg unless --ulog names another file).
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// DOBC_EN: 1 composite DOBC law (eq. 25), 0 plain backstepping (observer still runs).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(0..=1), value_name = "0|1")]
    dobc_en: u8,
    /// Real-time mode: fixed-rate loop on the wall clock, latest state.
    #[arg(long)]
    realtime: bool,
    /// Per-step flight log (CSV).
    #[arg(long, value_name = "FILE")]
    flight_log: Option<PathBuf>,
    /// The flight as a PX4 ULog file (docs/logs.md); default with --log-dir: LOG_DIR/flight.ulg.
    #[arg(long, value_name = "FILE")]
    ulog: Option<PathBuf>,
    /// Write a JSON summary of the run (counts, timing, CPU time) here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Stop when the sim link has been silent this long [s].
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    sim_timeout: f64,
    /// Lockstep: after the scenario's last sample, stop after this long without traffic [s].
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    end_linger: f64,
    /// tcpout: keep retrying the connection this long [s].
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    connect_timeout: f64,
    /// Busy-poll the socket this long before blocking while waiting for a sample [µs].
    #[arg(long, default_value_t = 0, value_name = "US")]
    spin_us: u64,
    /// Real time: stop sleeping this long before each deadline and spin [µs].
    #[arg(long, default_value_t = rt::DEFAULT_SPIN_MARGIN.as_micros() as u64, value_name = "US")]
    spin_margin_us: u64,
    /// Geodetic origin for HIL_STATE_QUATERNION as LAT_DEG,LON_DEG,ALT_M (default: the
    /// position of the first sample, h = 0 there).
    #[arg(long, value_name = "LAT,LON,ALT")]
    origin: Option<String>,
    /// MAVLink 2 signing on every GCS link: the 32-byte key as 64 hex digits in FILE. Every
    /// frame sent is signed; unsigned, badly signed and replayed frames are refused and
    /// counted (docs/reliability.md).
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Mission file (a QGroundControl .plan, or a QGC WPL 110 waypoint list): read at start,
    /// checked against home and GF_MAX_HOR_DIST, and stored as if a ground station had
    /// uploaded it (MISSION_REQUEST_LIST downloads it). A refused file stops the start with the
    /// file, the line or item, and the reason. Needs a GCS link.
    #[arg(long, value_name = "FILE")]
    mission: Option<PathBuf>,
}

/// The GCS links of `--gcs`: PX4's pair when none is given, nothing for `none`.
fn gcs_links(urls: &[String]) -> anyhow::Result<Vec<Endpoint>> {
    if urls.is_empty() {
        return Ok(link::gcs::GcsConfig::default_links());
    }
    if urls.iter().any(|u| u == "none") {
        anyhow::ensure!(
            urls.len() == 1,
            "--gcs none cannot be combined with other --gcs links"
        );
        return Ok(Vec::new());
    }
    urls.iter()
        .map(|u| Endpoint::parse(u).map_err(anyhow::Error::from))
        .collect()
}

fn seconds(name: &str, v: f64) -> anyhow::Result<Duration> {
    rt::process::seconds_arg(name, v).map_err(anyhow::Error::msg)
}

fn parse_origin(text: &str) -> anyhow::Result<GeoOrigin> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .with_context(|| format!("--origin: `{p}` is not a number"))
        })
        .collect::<anyhow::Result<_>>()?;
    let [lat, lon, alt] = parts[..] else {
        anyhow::bail!("--origin: expected LAT_DEG,LON_DEG,ALT_M, got `{text}`")
    };
    anyhow::ensure!(
        (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) && alt.is_finite(),
        "--origin: out of range: `{text}`"
    );
    Ok(GeoOrigin {
        lat_e7: (lat * 1e7).round() as i32,
        lon_e7: (lon * 1e7).round() as i32,
        alt_mm: (alt * 1000.0).round() as i32,
    })
}

fn run(args: Args, shutdown: &rt::Shutdown) -> anyhow::Result<ExitCode> {
    let scenario = match &args.scenario {
        Some(path) => Scenario::load(path).context("refused scenario")?,
        None => Scenario::paper(),
    };
    let rate_hz = args.rate_hz.unwrap_or(scenario.rate_hz);
    anyhow::ensure!(
        rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 100_000.0,
        "--rate-hz must be in (0, 100000], got {rate_hz}"
    );
    let options = Options {
        sim: Endpoint::parse(&args.sim)?,
        realtime: args.realtime,
        rate_hz,
        law: if args.dobc_en == 1 {
            Law::Dobc
        } else {
            Law::Backstepping
        },
        flight_log: args.flight_log.clone(),
        ulog: args
            .ulog
            .clone()
            .or_else(|| args.log_dir.as_ref().map(|d| d.join("flight.ulg"))),
        gcs: gcs_links(&args.gcs)?,
        sim_timeout: seconds("sim-timeout", args.sim_timeout)?,
        end_linger: seconds("end-linger", args.end_linger)?,
        connect_timeout: seconds("connect-timeout", args.connect_timeout)?,
        spin: Duration::from_micros(args.spin_us),
        origin: args.origin.as_deref().map(parse_origin).transpose()?,
        spin_margin: Duration::from_micros(args.spin_margin_us),
        start: if args.ground {
            Start::Ground
        } else {
            Start::Mission
        },
        params_path: args.params.clone().or_else(|| {
            args.ground.then(|| {
                args.log_dir
                    .clone()
                    .unwrap_or_else(|| PathBuf::from("."))
                    .join("params.txt")
            })
        }),
        tlog_dir: args.log_dir.clone(),
        home: None,
        signing_key: args
            .signing_key
            .as_deref()
            .map(link::gcs::SigningKey::load)
            .transpose()?,
        mission: args.mission.clone(),
    };
    if let Some(dir) = &args.log_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    eprintln!(
        "autopilot: scenario `{}` ({}), {} at {rate_hz} Hz, DOBC_EN={}, sim link {}",
        scenario.name,
        scenario.origin,
        if options.realtime {
            "real time"
        } else {
            "lockstep"
        },
        args.dobc_en,
        options.sim
    );
    if !options.gcs.is_empty() {
        let links: Vec<String> = options.gcs.iter().map(|e| e.to_string()).collect();
        eprintln!(
            "autopilot: GCS links {}; {}; parameters {}",
            links.join(", "),
            if args.ground {
                "disarmed on the ground (ALTCTL)"
            } else {
                "armed on the scenario trajectory (AUTO.MISSION)"
            },
            options
                .params_path
                .as_ref()
                .map_or_else(|| "not persisted".to_string(), |p| p.display().to_string()),
        );
    }
    let summary = autopilot::run(&scenario, &options, shutdown)?;
    eprintln!(
        "autopilot: {:?}: {} steps to t = {} s in {:.3} s wall ({:.1}x real time), {} repeated samples answered from cache, \
         {} stale, {} clock gaps, {} refused, {} dropped at framing, cpu {:.3} s",
        summary.ending,
        summary.steps,
        summary.sim_time_s,
        summary.wall_s,
        summary.speed,
        summary.duplicates,
        summary.stale,
        summary.clock_gaps,
        summary.refused,
        summary.link_dropped,
        summary.cpu_s.unwrap_or(f64::NAN),
    );
    if let (Some(p), Some(l)) = (summary.period_error, summary.wake_lateness) {
        eprintln!(
            "autopilot: real-time period error p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.1} µs; wake lateness p99 {} µs, max {:.1} µs; {} overruns in {} steps",
            p.p50_us,
            p.p99_us,
            p.p999_us,
            p.max_us,
            l.p99_us,
            l.max_us,
            summary.overruns,
            summary.steps
        );
    }
    if let Some(path) = &args.summary {
        let json = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(match summary.ending {
        Ending::PlantStopped | Ending::Completed | Ending::Signal => ExitCode::SUCCESS,
        Ending::SimSilent | Ending::LinkClosed => ExitCode::from(EXIT_SIM_LOST),
    })
}

fn main() -> ExitCode {
    let args = Args::parse();
    rt::process::main("autopilot", |shutdown| run(args, shutdown))
}
