//! `sil up [SCENARIO]`: the simulated vehicle for interactive use — `plant-sim` and `autopilot`
//! in lockstep, paced at real time (`--speed X` to change), the vehicle disarmed on the ground
//! at home and waiting for ground stations on the GCS links (PX4 SITL's defaults: it sends to
//! udp 14550 for QGroundControl / MAVProxy and 14540 for MAVSDK; `--gcs URL` replaces them).
//! Ctrl-C (SIGINT or SIGTERM) stops both. `docs/ground-station.md` is the user's guide.
//!
//! Without SCENARIO the vehicle is the built-in `interactive` scenario
//! (`crates/sil/assets/interactive.toml`: the paper's quadrotor as a rigid body with ground
//! contact, no scheduled faults, no noise). With one, its vehicle, plant, gains, rate, noise and
//! scheduled faults are used as written; its trajectory is what AUTO.MISSION flies.
//!
//! Files in `--log-dir` (default `out/up`): `gcsN-….tlog` per GCS link, `params.txt` (unless
//! `--params`), `plant-sim.log` and `autopilot.log`, and with `--logs` the per-step
//! `flight.csv` and `truth.csv`.
//!
//! `--mission FILE` (a QGroundControl `.plan` or a `QGC WPL 110` list, `scenario::mission_file`)
//! is checked before anything starts and passed to the autopilot, which stores it as an upload.

use crate::run::{Binaries, ChildGuard, tail};
use anyhow::{Context, bail};
use scenario::Scenario;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// The built-in scenario of `sil up`.
pub const INTERACTIVE_SCENARIO: &str = include_str!("../assets/interactive.toml");

/// What `sil up` prints on standard output once both processes run (scripts wait for it).
pub const READY_LINE: &str = "sil up: ready";

/// How long the processes get to stop after SIGINT before they are killed.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// Arguments of `sil up`.
#[derive(Debug, Clone, clap::Args)]
pub struct UpArgs {
    /// Scenario file (TOML) giving the vehicle, plant, gains, rate, noise and scheduled
    /// faults; default: the built-in `interactive` one (the paper's quadrotor as a rigid body
    /// on the ground, no scheduled faults).
    pub scenario: Option<PathBuf>,
    /// Sim speed: the lockstep is paced at X times real time (0 = as fast as the machine
    /// goes).
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "X",
        allow_negative_numbers = true
    )]
    pub speed: f64,
    /// Real time instead of lockstep: plant-sim steps on the wall clock, the autopilot runs
    /// its own fixed-rate loop (--speed does not apply).
    #[arg(long)]
    pub realtime: bool,
    /// GCS link for the autopilot (repeatable): udpout:HOST:PORT or udpin:HOST:PORT.
    /// Default: udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540, as PX4 SITL.
    #[arg(long, value_name = "URL")]
    pub gcs: Vec<String>,
    /// Sim link plant-sim listens on (udpin:127.0.0.1:0 picks a free port).
    #[arg(long, default_value = "udpin:127.0.0.1:4560", value_name = "URL")]
    pub sim: String,
    /// Parameter file (read at start, written on every accepted change); default
    /// LOG_DIR/params.txt, so parameters persist across `sil up` runs.
    #[arg(long, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Directory for the tlogs, the parameter file and the processes' logs.
    #[arg(long, default_value = "out/up", value_name = "DIR")]
    pub log_dir: PathBuf,
    /// Also write the per-step flight and truth logs (about 30 MB per simulated minute each
    /// at 1 kHz).
    #[arg(long)]
    pub logs: bool,
    /// Directory holding plant-sim and autopilot (default: $FTQUAD_BIN_DIR, else next to sil).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// MAVLink 2 signing on the GCS links, passed to the autopilot: the 32-byte key as 64 hex
    /// digits in FILE (docs/reliability.md).
    #[arg(long, value_name = "FILE")]
    pub signing_key: Option<PathBuf>,
    /// Mission file, a QGroundControl .plan or a QGC WPL 110 waypoint list: checked here
    /// before anything starts, then stored by the autopilot as if a ground station had
    /// uploaded it. Arm and switch to AUTO.MISSION (or send MAV_CMD_MISSION_START) to fly it.
    #[arg(long, value_name = "FILE")]
    pub mission: Option<PathBuf>,
}

fn stderr_to(path: &Path) -> anyhow::Result<Stdio> {
    Ok(Stdio::from(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    ))
}

/// Sends SIGINT to `pid` (as Ctrl-C would), so the process flushes its logs and exits.
fn interrupt(pid: u32) {
    // std only offers SIGKILL; `kill` is in every POSIX system.
    let _ = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

/// Waits up to `grace` for both children to exit.
fn wait_both(a: &mut ChildGuard, b: &mut ChildGuard, grace: Duration) {
    let end = Instant::now() + grace;
    while Instant::now() < end {
        let done_a = !matches!(a.try_wait(), Ok(None));
        let done_b = !matches!(b.try_wait(), Ok(None));
        if done_a && done_b {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Checks the mission file at `path` as the autopilot will (`autopilot --mission`): against
/// home (PX4 SITL's, where `sil up` puts the vehicle) and the `GF_MAX_HOR_DIST` the autopilot
/// will start with (the scenario's parameters, then the parameter file's if it reads).
/// Returns the number of items.
fn check_mission(path: &Path, scenario: &Scenario, params_path: &Path) -> anyhow::Result<usize> {
    let (mut params, _) = scenario::initial_params(scenario, dobc::Law::Dobc);
    if let Ok(text) = std::fs::read_to_string(params_path) {
        // A file the autopilot refuses stops it with its own message; here only its limit.
        let _ = params.load_text(&text);
    }
    let limit = params.f64(fcs::params::Param::GF_MAX_HOR_DIST);
    let home = link::gcs::mission::home_of(&link::GeoOrigin::PX4_SITL_HOME);
    let m = scenario::mission_file::load(path, &home, limit).context("refused mission file")?;
    Ok(m.items.len())
}

/// Runs `sil up` until SIGINT/SIGTERM or until one of the processes ends.
pub fn main(args: &UpArgs) -> anyhow::Result<ExitCode> {
    crate::run::check_speed(args.speed)?;
    let shutdown = rt::Shutdown::install().context("installing signal handlers")?;
    let bins = match &args.bin_dir {
        Some(dir) => Binaries::in_dir(dir)?,
        None => Binaries::locate()?,
    };
    let log_dir = &args.log_dir;
    std::fs::create_dir_all(log_dir).with_context(|| format!("creating {}", log_dir.display()))?;
    let scenario_path = match &args.scenario {
        Some(p) => p.clone(),
        None => {
            let p = log_dir.join("interactive.toml");
            std::fs::write(&p, INTERACTIVE_SCENARIO)
                .with_context(|| format!("writing {}", p.display()))?;
            p
        }
    };
    // Refuse a bad file here, with the scenario crate's message, rather than in two children.
    let scenario = Scenario::load(&scenario_path).context("refused scenario")?;
    let params = args
        .params
        .clone()
        .unwrap_or_else(|| log_dir.join("params.txt"));
    let mission = args
        .mission
        .as_deref()
        .map(|path| check_mission(path, &scenario, &params))
        .transpose()?;
    let (plant_log, autopilot_log) = (log_dir.join("plant-sim.log"), log_dir.join("autopilot.log"));

    let mut plant_cmd = crate::run::child_command(&bins.plant_sim);
    plant_cmd
        .args(["--sim", &args.sim])
        .arg("--scenario")
        .arg(&scenario_path)
        .arg("--serve");
    if args.realtime {
        plant_cmd.arg("--realtime");
    } else {
        plant_cmd.args(["--speed", &args.speed.to_string()]);
    }
    if args.logs {
        plant_cmd.arg("--truth-log").arg(log_dir.join("truth.csv"));
    }
    plant_cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(stderr_to(&plant_log)?);
    let (mut plant, addr) =
        crate::run::start_plant_sim(&mut plant_cmd, &bins.plant_sim, &plant_log)?;

    let mut autopilot_cmd = crate::run::child_command(&bins.autopilot);
    autopilot_cmd
        .arg("--sim")
        .arg(format!("udpout:{addr}"))
        .arg("--scenario")
        .arg(&scenario_path)
        .arg("--ground")
        .arg("--log-dir")
        .arg(log_dir)
        .arg("--params")
        .arg(&params)
        // Interactive: a ground station may take its time; the plant never stops on its own.
        .args(["--sim-timeout", "3600"]);
    if args.realtime {
        autopilot_cmd.arg("--realtime");
    }
    for g in &args.gcs {
        autopilot_cmd.args(["--gcs", g]);
    }
    if let Some(key) = &args.signing_key {
        autopilot_cmd.arg("--signing-key").arg(key); // reliability: signing
    }
    if let Some(path) = &args.mission {
        autopilot_cmd.arg("--mission").arg(path);
    }
    if args.logs {
        autopilot_cmd
            .arg("--flight-log")
            .arg(log_dir.join("flight.csv"));
    }
    autopilot_cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(stderr_to(&autopilot_log)?);
    let mut autopilot = ChildGuard::new(
        autopilot_cmd
            .spawn()
            .with_context(|| format!("starting {}", bins.autopilot.display()))?,
        "autopilot",
    );
    // Ready only once the autopilot has opened its links (a busy GCS port stops it here, with
    // its log, instead of after "ready").
    crate::run::announced(
        &mut autopilot,
        "autopilot",
        rt::process::AUTOPILOT_READY_LINE,
        "ready (its links open)",
        &autopilot_log,
    )?;

    let links = if args.gcs.is_empty() {
        "udpout:127.0.0.1:14550 (QGroundControl, MAVProxy), udpout:127.0.0.1:14540 (MAVSDK)"
            .to_string()
    } else {
        args.gcs.join(", ")
    };
    eprintln!(
        "sil up: scenario `{}` ({}), {}; plant-sim on {addr} (pid {}), autopilot pid {}",
        scenario.name,
        scenario_path.display(),
        if args.realtime {
            "real time".to_string()
        } else {
            format!("lockstep at {}x real time", args.speed)
        },
        plant.id(),
        autopilot.id()
    );
    eprintln!(
        "sil up: vehicle disarmed on the ground at home (47.3977420 N, 8.5455940 E, 488 m); GCS links: {links}"
    );
    if let (Some(path), Some(n)) = (&args.mission, mission) {
        eprintln!(
            "sil up: mission {} ({n} items) stored as uploaded: arm, then AUTO.MISSION or MAV_CMD_MISSION_START flies it",
            path.display()
        );
    }
    eprintln!(
        "sil up: logs and parameters in {}; Ctrl-C stops",
        log_dir.display()
    );
    println!("{READY_LINE}");

    loop {
        if shutdown.requested() {
            eprintln!("sil up: stopping");
            interrupt(autopilot.id());
            interrupt(plant.id());
            wait_both(&mut autopilot, &mut plant, STOP_GRACE);
            return Ok(ExitCode::SUCCESS);
        }
        let ended = match (plant.try_wait()?, autopilot.try_wait()?) {
            (Some(status), _) => Some(("plant-sim", status, &plant_log)),
            (None, Some(status)) => Some(("autopilot", status, &autopilot_log)),
            (None, None) => None,
        };
        if let Some((name, status, log)) = ended {
            interrupt(plant.id());
            interrupt(autopilot.id());
            wait_both(&mut autopilot, &mut plant, STOP_GRACE);
            bail!(
                "{name} exited ({status}); its log ({}):\n{}",
                log.display(),
                tail(log, 20)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}
