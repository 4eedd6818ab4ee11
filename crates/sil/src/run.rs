//! `sil run SCENARIO --out DIR`: flies a scenario through the two processes, `plant-sim` and
//! `autopilot`, over the MAVLink sim link on free loopback ports, once per controller (DOBC,
//! then plain backstepping via `--dobc-en`), and writes the same report as `sil batch`
//! (`metrics.json`, per-run `steps.csv`, figures, table) plus each process's own log:
//!
//! ```text
//! DIR/<law>/flight.ulg        the autopilot's flight as a PX4 ULog (--logs ulog, all; default)
//! DIR/<law>/truth.ulg         plant-sim's truth as a ULog (--logs ulog, all)
//! DIR/<law>/flight.csv        the autopilot's per-step flight log (--logs csv, all)
//! DIR/<law>/truth.csv         plant-sim's per-step truth log (--logs csv, all)
//! DIR/<law>/plant-sim.json    plant-sim's run summary (speed, resends, drops, CPU)
//! DIR/<law>/autopilot.json    the autopilot's run summary (duplicates, gaps, drops, CPU, jitter)
//! DIR/<law>/plant-sim.log     their standard error
//! DIR/<law>/autopilot.log
//! ```
//!
//! The report's samples are the two ULogs (with `--logs csv`, the two CSV logs) joined on sim
//! time (`t_s`; in `--realtime`, the
//! flight row's `state_t_s`, the sample it used). Only the report sees both logs: the
//! autopilot never reads the plant's faults.
//!
//! Processes are always stopped: each child is held by a guard that kills it (by PID) and
//! reaps it when dropped, on success, error, timeout or panic.
//!
//! The binaries are looked up in `$FTQUAD_BIN_DIR` if set, else next to the `sil` executable
//! (the same cargo target directory).

use crate::batch::{LAWS, print_outcome};
use crate::flight_logs::{FLIGHT_ULOG_FILE, LogChoice, TRUTH_ULOG_FILE, join_ulogs};
use crate::progress::{SimProgress, TruthLogTail};
use crate::record::{RunRecord, Sample};
use crate::report::{self, Report};
use crate::steps_csv::{CsvTable, TIME_COLUMN, join_on, samples_from_table};
use anyhow::{Context, bail};
use dobc::Law;
use scenario::Scenario;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

/// Environment variable naming the directory with `plant-sim` and `autopilot`.
pub const BIN_DIR_ENV: &str = "FTQUAD_BIN_DIR";
/// The autopilot's flight log in each run directory.
pub const FLIGHT_FILE: &str = "flight.csv";
/// plant-sim's truth log in each run directory.
pub const TRUTH_FILE: &str = "truth.csv";
/// Flight-log column with the sim time of the state sample a step used.
pub const STATE_TIME_COLUMN: &str = "state_t_s";

/// Arguments of `sil run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML; keys in docs/scenarios.md), e.g. scenarios/paper.toml.
    pub scenario: PathBuf,
    /// Directory to write the report into (created if needed; files in it are overwritten).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Lockstep pacing: at most X times real time (0 = as fast as possible).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "X",
        allow_negative_numbers = true
    )]
    pub speed: f64,
    /// Real time: plant-sim steps on the wall clock, the autopilot runs its own fixed-rate
    /// loop on the latest state.
    #[arg(long)]
    pub realtime: bool,
    /// Also print the benchmark figures (sim speed, CPU use of each process, real-time
    /// jitter) and write them to DIR/bench.json.
    #[arg(long)]
    pub bench: bool,
    /// Wall-clock limit per flight [s] (default: 60 s plus twice the expected duration).
    #[arg(long, value_name = "S")]
    pub timeout: Option<f64>,
    /// Start both processes under SCHED_FIFO at this priority (1–99, through `chrt -f`), so
    /// the real-time loops keep their deadlines on a loaded machine. Real time only: lockstep
    /// is fastest under the default scheduler (docs/performance.md).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub rt_priority: Option<u8>,
    /// Start both processes at this niceness (through `nice -n`; negative values need root).
    /// On a machine loaded by other work, `--nice -10` keeps lockstep fast: the two processes
    /// wake each other ~25 000 times per simulated second (docs/performance.md).
    #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = clap::value_parser!(i8).range(-20..=19))]
    pub nice: Option<i8>,
    /// Pin both processes to this CPU (each pins itself with `sched_setaffinity` at start; an
    /// error if the kernel refuses). Lockstep default: both on one
    /// CPU chosen from sil's PID, because on an idle VM a wake-up across CPUs costs ~90 µs
    /// (the idle CPU's exit) and on one CPU it is a plain context switch: measured 10× vs 90×
    /// real time (docs/performance.md).
    #[arg(long, value_name = "N", conflicts_with = "no_pin")]
    pub cpu: Option<usize>,
    /// Do not pin the two processes to one CPU (the real-time default).
    #[arg(long)]
    pub no_pin: bool,
    /// Per-step logs to keep besides the metrics and figures: ulog (default: flight.ulg and
    /// truth.ulg per run), csv (flight.csv and truth.csv), all (both, and steps.csv), none.
    #[arg(long, value_enum, default_value_t = LogChoice::Ulog)]
    pub logs: LogChoice,
}

/// The CPU both lockstep processes share by default: chosen from this process's PID so that
/// parallel runs (a test suite) spread over the CPUs.
pub fn default_lockstep_cpu() -> Option<usize> {
    Some(std::process::id() as usize % rt::process::available_cpus())
}

/// A command for one of `sil`'s children: it dies with this process (`rt::process::start`
/// in the child asks for `PR_SET_PDEATHSIG`; the thread that spawns it waits for it).
pub(crate) fn child_command(program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut c = Command::new(program);
    c.env(rt::process::PARENT_PID_ENV, std::process::id().to_string());
    c
}

/// Refuses a `--speed` outside [0, ∞) with the valid range.
pub(crate) fn check_speed(speed: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        speed.is_finite() && speed >= 0.0,
        "--speed {speed}: must be a finite number ≥ 0 (times real time; 0 = as fast as the machine goes)"
    );
    Ok(())
}

/// Maps plant-sim's address to the address the autopilot is told to send to (tests put a
/// lossy relay in between).
pub type Relay = std::sync::Arc<
    dyn Fn(std::net::SocketAddr) -> anyhow::Result<std::net::SocketAddr> + Send + Sync,
>;

/// How the two processes fly.
#[derive(Clone)]
pub struct FlightOptions {
    /// Lockstep pacing (0 = as fast as possible).
    pub speed: f64,
    /// Real-time mode for both.
    pub realtime: bool,
    /// Wall-clock limit per flight.
    pub timeout: Duration,
    /// Extra arguments for plant-sim (tests: `--resend-timeout-ms`, …).
    pub plant_args: Vec<String>,
    /// Extra arguments for the autopilot.
    pub autopilot_args: Vec<String>,
    /// Put something between the two (`None`: the autopilot talks to plant-sim directly).
    pub relay: Option<Relay>,
    /// Run both under SCHED_FIFO at this priority (`chrt -f N`).
    pub rt_priority: Option<u8>,
    /// Run both at this niceness (`nice -n N`).
    pub nice: Option<i8>,
    /// Pin both to this CPU (each child pins itself: `rt::process::CPU_ENV`).
    pub cpu: Option<usize>,
    /// Per-step logs kept in each run directory.
    pub logs: LogChoice,
}

impl std::fmt::Debug for FlightOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FlightOptions")
            .field("speed", &self.speed)
            .field("realtime", &self.realtime)
            .field("timeout", &self.timeout)
            .field("plant_args", &self.plant_args)
            .field("autopilot_args", &self.autopilot_args)
            .field("relay", &self.relay.is_some())
            .field("rt_priority", &self.rt_priority)
            .field("nice", &self.nice)
            .field("cpu", &self.cpu)
            .field("logs", &self.logs)
            .finish()
    }
}

impl FlightOptions {
    /// Lockstep as fast as possible, with the default timeout for `scenario`.
    pub fn lockstep(scenario: &Scenario) -> Self {
        Self {
            speed: 0.0,
            realtime: false,
            timeout: default_timeout(scenario, 0.0, false),
            plant_args: Vec::new(),
            autopilot_args: Vec::new(),
            relay: None,
            rt_priority: None,
            nice: None,
            cpu: default_lockstep_cpu(),
            logs: LogChoice::default(),
        }
    }
}

/// 60 s plus twice the expected wall duration of one flight.
pub fn default_timeout(scenario: &Scenario, speed: f64, realtime: bool) -> Duration {
    let expected_s = if realtime {
        scenario.duration_s
    } else if speed > 0.0 {
        scenario.duration_s / speed
    } else {
        // Lockstep runs ≥ 25× real time in release builds; leave room for debug builds.
        scenario.duration_s / 5.0
    };
    Duration::from_secs_f64(60.0 + 2.0 * expected_s)
}

/// Paths of the two binaries.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Binaries {
    /// `plant-sim`.
    pub plant_sim: PathBuf,
    /// `autopilot`.
    pub autopilot: PathBuf,
}

impl Binaries {
    /// In `$FTQUAD_BIN_DIR`, else beside the running executable.
    pub fn locate() -> anyhow::Result<Self> {
        let dir = match std::env::var_os(BIN_DIR_ENV) {
            Some(d) => PathBuf::from(d),
            None => std::env::current_exe()
                .context("locating the sil executable")?
                .parent()
                .context("the sil executable has no directory")?
                .to_path_buf(),
        };
        Self::in_dir(&dir)
    }

    /// In `dir`; an error names what is missing and how to build it.
    pub fn in_dir(dir: &Path) -> anyhow::Result<Self> {
        let exe = |name: &str| dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
        let b = Self {
            plant_sim: exe("plant-sim"),
            autopilot: exe("autopilot"),
        };
        for p in [&b.plant_sim, &b.autopilot] {
            if !p.is_file() {
                bail!(
                    "{} not found (set {BIN_DIR_ENV} to the directory holding plant-sim and autopilot, or build them: \
                     cargo build --bins -p ftquad-plant-sim -p ftquad-autopilot, with --release for a release sil)",
                    p.display()
                );
            }
        }
        Ok(b)
    }
}

/// A child process that is killed (by its PID) and reaped when the guard is dropped.
#[derive(Debug)]
pub struct ChildGuard {
    child: Option<Child>,
    name: &'static str,
}

impl ChildGuard {
    /// Guards `child`, called `name` in messages.
    pub fn new(child: Child, name: &'static str) -> Self {
        Self {
            child: Some(child),
            name,
        }
    }

    /// The PID.
    pub fn id(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// The exit status if it has exited.
    pub fn try_wait(&mut self) -> anyhow::Result<Option<std::process::ExitStatus>> {
        match &mut self.child {
            Some(c) => c
                .try_wait()
                .with_context(|| format!("waiting for {}", self.name)),
            None => Ok(None),
        }
    }

    /// Mutable access to the process (for its pipes).
    pub fn child_mut(&mut self) -> Option<&mut Child> {
        self.child.as_mut()
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take()
            && matches!(child.try_wait(), Ok(None))
        {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// What one two-process flight left.
#[derive(Debug, Clone)]
pub struct Flight {
    /// The joined record.
    pub record: RunRecord,
    /// plant-sim's `--summary`.
    pub plant_summary: serde_json::Value,
    /// The autopilot's `--summary`.
    pub autopilot_summary: serde_json::Value,
}

/// The last `lines` lines of a log file (empty if it cannot be read), for error messages.
pub(crate) fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

fn read_json(path: &Path) -> anyhow::Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Flies `scenario` (loaded from `scenario_path`, or the embedded paper scenario when `None`)
/// with `law` through the two processes, logs into `dir`, and returns the joined record.
pub fn fly(
    bins: &Binaries,
    scenario: &Scenario,
    scenario_path: Option<&Path>,
    law: Law,
    dir: &Path,
    options: &FlightOptions,
) -> anyhow::Result<Flight> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let (flight_path, truth_path) = (dir.join(FLIGHT_FILE), dir.join(TRUTH_FILE));
    let (flight_ulog, truth_ulog) = (dir.join(FLIGHT_ULOG_FILE), dir.join(TRUTH_ULOG_FILE));
    // The report reads the ULogs unless only CSV is asked for; `none` deletes them after. The
    // position loop's samples are in the flight ULog only: a scenario flying positions always
    // writes the ULogs (deleted after unless kept).
    let use_ulog = options.logs != LogChoice::Csv || scenario.horizontal.uses_position_loop();
    let mut plant_log_args: Vec<std::ffi::OsString> = Vec::new();
    let mut autopilot_log_args: Vec<std::ffi::OsString> = Vec::new();
    if options.logs.csv() {
        plant_log_args.extend(["--truth-log".into(), truth_path.clone().into()]);
        autopilot_log_args.extend(["--flight-log".into(), flight_path.clone().into()]);
    }
    if use_ulog {
        plant_log_args.extend(["--truth-ulog".into(), truth_ulog.clone().into()]);
        autopilot_log_args.extend(["--ulog".into(), flight_ulog.clone().into()]);
    }
    let (plant_json, autopilot_json) = (dir.join("plant-sim.json"), dir.join("autopilot.json"));
    let (plant_log, autopilot_log) = (dir.join("plant-sim.log"), dir.join("autopilot.log"));
    for p in [&plant_json, &autopilot_json] {
        let _ = std::fs::remove_file(p);
    }
    let scenario_args: Vec<String> = match scenario_path {
        Some(p) => vec!["--scenario".into(), p.display().to_string()],
        None => Vec::new(),
    };
    let mode_args: Vec<String> = if options.realtime {
        vec!["--realtime".into()]
    } else {
        Vec::new()
    };
    let stderr_file = |p: &Path| -> anyhow::Result<Stdio> {
        Ok(Stdio::from(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        ))
    };

    // Under SCHED_FIFO through chrt, at a niceness through nice: both exec the program, so
    // the PID the guard holds is the program's.
    let command = |program: &Path| {
        let mut prefix: Vec<String> = Vec::new();
        if let Some(p) = options.rt_priority {
            prefix.extend(["chrt".into(), "-f".into(), p.to_string()]);
        }
        if let Some(n) = options.nice {
            prefix.extend(["nice".into(), "-n".into(), n.to_string()]);
        }
        let mut c = match prefix.split_first() {
            Some((first, rest)) => {
                let mut c = child_command(first);
                c.args(rest).arg(program);
                c
            }
            None => child_command(program),
        };
        if let Some(cpu) = options.cpu {
            c.env(rt::process::CPU_ENV, cpu.to_string());
        }
        c
    };
    let mut plant_cmd = command(&bins.plant_sim);
    plant_cmd
        .args(["--sim", "udpin:127.0.0.1:0"])
        .args(&scenario_args)
        .args(&mode_args)
        .args(&plant_log_args)
        .arg("--summary")
        .arg(&plant_json)
        .args(&options.plant_args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(stderr_file(&plant_log)?);
    if options.speed > 0.0 {
        plant_cmd.args(["--speed", &options.speed.to_string()]);
    }
    let started = Instant::now();
    let (mut plant, addr) = start_plant_sim(&mut plant_cmd, &bins.plant_sim, &plant_log)?;
    let mut addr = addr;
    if let Some(relay) = &options.relay {
        addr = relay(addr)?;
    }

    let mut autopilot_cmd = command(&bins.autopilot);
    autopilot_cmd
        .arg("--sim")
        .arg(format!("udpout:{addr}"))
        .args(&scenario_args)
        .args(&mode_args)
        .args(["--dobc-en", if law == Law::Dobc { "1" } else { "0" }])
        .args(&autopilot_log_args)
        .arg("--summary")
        .arg(&autopilot_json)
        .args(&options.autopilot_args)
        // A scenario flight needs no ground station: no telemetry to PX4's well-known ports
        // (unless the caller asked for GCS links).
        .args(
            if options
                .autopilot_args
                .iter()
                .any(|a| a.starts_with("--gcs"))
            {
                &[][..]
            } else {
                &["--gcs", "none"][..]
            },
        )
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr_file(&autopilot_log)?);
    let mut autopilot = ChildGuard::new(
        autopilot_cmd
            .spawn()
            .with_context(|| format!("starting {}", bins.autopilot.display()))?,
        "autopilot",
    );

    let (mut plant_status, mut autopilot_status) = (None, None);
    // Progress from the sim time of plant-sim's truth log, read only when a bar can show.
    let mut progress = SimProgress::new(law.name(), scenario.duration_s);
    let mut truth_tail =
        TruthLogTail::new(if use_ulog { &truth_ulog } else { &truth_path }, use_ulog);
    let mut polled = Instant::now();
    while plant_status.is_none() || autopilot_status.is_none() {
        if progress.drawable() && polled.elapsed() >= Duration::from_millis(100) {
            progress.set(truth_tail.poll());
            polled = Instant::now();
        }
        if plant_status.is_none() {
            plant_status = plant.try_wait()?;
        }
        if autopilot_status.is_none() {
            autopilot_status = autopilot.try_wait()?;
        }
        if plant_status.is_some_and(|s: std::process::ExitStatus| !s.success())
            || autopilot_status.is_some_and(|s: std::process::ExitStatus| !s.success())
        {
            break; // the other one is stopped by its guard
        }
        if started.elapsed() > options.timeout {
            bail!(
                "{} flight did not finish within {:?} (plant-sim {}, autopilot {}); logs:\n--- plant-sim\n{}\n--- autopilot\n{}",
                law.name(),
                options.timeout,
                plant_status.map_or("running".into(), |s| s.to_string()),
                autopilot_status.map_or("running".into(), |s| s.to_string()),
                tail(&plant_log, 20),
                tail(&autopilot_log, 20)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    progress.finish();
    let ok = |s: Option<std::process::ExitStatus>| s.is_some_and(|s| s.success());
    if !ok(plant_status) || !ok(autopilot_status) {
        let show = |s: Option<std::process::ExitStatus>| {
            s.map_or("still running (stopped)".to_string(), |s| s.to_string())
        };
        let (plant_status, autopilot_status) = (show(plant_status), show(autopilot_status));
        drop(autopilot);
        drop(plant);
        bail!(
            "{} flight failed: plant-sim {plant_status}, autopilot {autopilot_status}; logs:\n--- plant-sim\n{}\n--- autopilot\n{}",
            law.name(),
            tail(&plant_log, 20),
            tail(&autopilot_log, 20)
        );
    }
    let plant_summary = read_json(&plant_json)?;
    let autopilot_summary = read_json(&autopilot_json)?;
    let (samples, position) = if use_ulog {
        join_ulogs(&flight_ulog, &truth_ulog, options.realtime)?
    } else {
        (
            join_logs(&flight_path, &truth_path, options.realtime)?,
            Vec::new(),
        )
    };
    if !options.logs.ulog() {
        for p in [&flight_ulog, &truth_ulog] {
            let _ = std::fs::remove_file(p);
        }
    }
    anyhow::ensure!(
        samples.len() as u64 == scenario.steps + 1 || options.realtime,
        "{} flight: {} joined samples, expected {} (t_k = k dt, k = 0 … {})",
        law.name(),
        samples.len(),
        scenario.steps + 1,
        scenario.steps
    );
    anyhow::ensure!(
        !scenario.horizontal.uses_position_loop()
            || position.len() == samples.len()
            || options.realtime,
        "{} flight: {} position-loop rows in the flight log, expected one per step ({})",
        law.name(),
        position.len(),
        samples.len()
    );
    let wall_s = plant_summary
        .get("wall_s")
        .and_then(serde_json::Value::as_f64)
        .unwrap_or(0.0);
    Ok(Flight {
        record: RunRecord {
            law,
            samples,
            wall_s,
            position,
        },
        plant_summary,
        autopilot_summary,
    })
}

/// Joins the autopilot's flight log and plant-sim's truth log into samples: each flight row
/// with the truth row of the same sim time (`t_s`, or `state_t_s` with `by_state_time`, for
/// real-time runs where the autopilot's clock is its own). Every flight row must find its truth
/// row.
pub fn join_logs(
    flight_path: &Path,
    truth_path: &Path,
    by_state_time: bool,
) -> anyhow::Result<Vec<Sample>> {
    let flight = CsvTable::read(flight_path)?;
    let truth = CsvTable::read(truth_path)?;
    let key = if by_state_time {
        STATE_TIME_COLUMN
    } else {
        TIME_COLUMN
    };
    // Both carry the wire time µs / 1e6: equal times are equal bits.
    let joined = join_on(&flight, key, &truth, 0.0)
        .with_context(|| format!("{} ⋈ {}", flight_path.display(), truth_path.display()))?;
    samples_from_table(&joined).with_context(|| {
        format!(
            "joining {} and {}",
            flight_path.display(),
            truth_path.display()
        )
    })
}

/// Flies `scenario` with both controllers through the two processes and writes the report.
/// Returns the report and each flight's summaries.
pub fn run_two_process(
    bins: &Binaries,
    scenario: &Scenario,
    scenario_path: Option<&Path>,
    out: &Path,
    options: &FlightOptions,
) -> anyhow::Result<(Report, Vec<Flight>)> {
    let mut flights = Vec::new();
    for law in LAWS {
        tracing::info!(scenario = %scenario.name, law = law.name(), realtime = options.realtime, "flying through plant-sim + autopilot");
        let flight = fly(
            bins,
            scenario,
            scenario_path,
            law,
            &out.join(law.name()),
            options,
        )?;
        let speed = flight
            .plant_summary
            .get("speed")
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(0.0);
        tracing::info!(
            law = law.name(),
            wall_s = %format!("{:.2}", flight.record.wall_s),
            speed = %format!("{speed:.1}x"),
            "flight done"
        );
        flights.push(flight);
    }
    let records: Vec<RunRecord> = flights.iter().map(|f| f.record.clone()).collect();
    // steps.csv repeats flight.csv and truth.csv: only with --logs all.
    let report =
        report::write_report_with(out, scenario, &records, options.logs == LogChoice::All)?;
    Ok((report, flights))
}

fn num(v: &serde_json::Value, path: &[&str]) -> f64 {
    let mut v = v;
    for p in path {
        match v.get(p) {
            Some(x) => v = x,
            None => return f64::NAN,
        }
    }
    v.as_f64().unwrap_or(f64::NAN)
}

/// The benchmark figures of `flights` (printed and written to `out/bench.json`).
pub fn bench(flights: &[Flight], out: &Path) -> anyhow::Result<serde_json::Value> {
    let mut runs = serde_json::Map::new();
    for f in flights {
        let (p, a) = (&f.plant_summary, &f.autopilot_summary);
        let wall = num(p, &["wall_s"]);
        let speed = num(p, &["speed"]);
        let round_trip_us = if num(p, &["samples"]) > 0.0 {
            wall / num(p, &["samples"]) * 1e6
        } else {
            f64::NAN
        };
        let plant_cpu = num(p, &["cpu_s"]) / wall * 100.0;
        let autopilot_cpu = num(a, &["cpu_s"]) / num(a, &["wall_s"]) * 100.0;
        println!(
            "bench {}: {:.1}x real time ({:.1} µs per step), plant-sim CPU {:.0} %, autopilot CPU {:.0} %, {} resends",
            f.record.law.name(),
            speed,
            round_trip_us,
            plant_cpu,
            autopilot_cpu,
            p.get("resends").unwrap_or(&serde_json::Value::Null)
        );
        if a.get("period_error").is_some_and(|v| !v.is_null()) {
            println!(
                "bench {}: autopilot period error p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.1} µs, {} overruns",
                f.record.law.name(),
                num(a, &["period_error", "p50_us"]),
                num(a, &["period_error", "p99_us"]),
                num(a, &["period_error", "p999_us"]),
                num(a, &["period_error", "max_us"]),
                a.get("overruns").unwrap_or(&serde_json::Value::Null)
            );
        }
        runs.insert(
            f.record.law.name().into(),
            serde_json::json!({
                "speed": speed, "step_wall_us": round_trip_us,
                "plant_cpu_percent": plant_cpu, "autopilot_cpu_percent": autopilot_cpu,
                "plant_sim": p, "autopilot": a,
            }),
        );
    }
    let json = serde_json::Value::Object(runs);
    let path = out.join("bench.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(json)
}

/// Runs `scenario` two-process, prints the table and outcome; the exit code says whether the
/// criteria passed.
pub fn run_and_report(
    scenario: &Scenario,
    scenario_path: Option<&Path>,
    out: &Path,
    options: &FlightOptions,
    bench_too: bool,
) -> anyhow::Result<ExitCode> {
    let (report, flights) =
        run_two_process(&Binaries::locate()?, scenario, scenario_path, out, options)?;
    if bench_too {
        bench(&flights, out)?;
    }
    Ok(print_outcome(&report))
}

/// Entry point of `sil run`.
pub fn main(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario).context("refused scenario")?;
    check_speed(args.speed)?;
    if let Some(cpu) = args.cpu {
        let n = rt::process::available_cpus();
        anyhow::ensure!(
            cpu < n,
            "--cpu {cpu}: this machine lets sil use CPUs 0..={} (or --no-pin)",
            n - 1
        );
    }
    anyhow::ensure!(
        !(args.realtime && args.speed > 0.0),
        "--speed paces lockstep; --realtime runs at 1x"
    );
    let timeout = match args.timeout {
        Some(s) => {
            anyhow::ensure!(s.is_finite() && s > 0.0, "--timeout must be > 0, got {s}");
            Duration::from_secs_f64(s)
        }
        None => default_timeout(&scenario, args.speed, args.realtime),
    };
    let options = FlightOptions {
        speed: args.speed,
        realtime: args.realtime,
        timeout,
        plant_args: Vec::new(),
        autopilot_args: Vec::new(),
        relay: None,
        rt_priority: args.rt_priority,
        nice: args.nice,
        cpu: match (args.cpu, args.no_pin || args.realtime) {
            (Some(cpu), _) => Some(cpu),
            (None, true) => None,
            (None, false) => default_lockstep_cpu(),
        },
        logs: args.logs,
    };
    run_and_report(
        &scenario,
        Some(&args.scenario),
        &args.out,
        &options,
        args.bench,
    )
}

/// Starts `plant-sim` (its command already set up with `--sim udpin:…:0` and stdout piped) and
/// waits up to 20 s for the line `plant-sim: listening on ADDR` that says which free port it
/// bound. The child is guarded: it is killed by PID if anything after this fails.
pub(crate) fn start_plant_sim(
    plant_cmd: &mut Command,
    program: &Path,
    plant_log: &Path,
) -> anyhow::Result<(ChildGuard, std::net::SocketAddr)> {
    let mut plant = ChildGuard::new(
        plant_cmd.spawn().with_context(|| {
            format!(
                "starting {} (set {BIN_DIR_ENV} or --bin-dir)",
                program.display()
            )
        })?,
        "plant-sim",
    );
    let addr = announced(
        &mut plant,
        "plant-sim",
        "plant-sim: listening on ",
        "listening",
        plant_log,
    )?;
    let addr = addr
        .parse()
        .with_context(|| format!("plant-sim reported `{addr}`"))?;
    Ok((plant, addr))
}

/// Waits up to 20 s for the line `PREFIX…` on the piped stdout of `child` (`name`, logging to
/// `log`) and returns the rest of it; a child that exits first or stays silent is an error
/// with the tail of its log (a busy port, a refused file), `doing` saying what it had not
/// yet done.
pub(crate) fn announced(
    child: &mut ChildGuard,
    name: &str,
    prefix: &'static str,
    doing: &str,
    log: &Path,
) -> anyhow::Result<String> {
    let stdout = child
        .child_mut()
        .and_then(|c| c.stdout.take())
        .with_context(|| format!("{name} stdout"))?;
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if let Some(rest) = line.strip_prefix(prefix) {
                let _ = tx.send(rest.trim().to_string());
            }
        }
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(rest) => Ok(rest),
        // Its stdout closed: it exited, and its last log line says why.
        Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
            let status = child.child_mut().and_then(|c| c.wait().ok());
            bail!(
                "{name} stopped before it was {doing} ({}); its log:\n{}",
                status.map_or_else(|| "status unknown".to_string(), |s| s.to_string()),
                tail(log, 20)
            )
        }
        Err(std::sync::mpsc::RecvTimeoutError::Timeout) => bail!(
            "{name} did not say it was {doing} within 20 s; its log:\n{}",
            tail(log, 20)
        ),
    }
}
