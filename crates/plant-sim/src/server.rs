//! The physics server: lockstep (default) or real time, over the sim link.
//!
//! Lockstep, per sample t_k = k dt:
//! 1. send `HIL_SENSOR` + `ODOMETRY` stamped `time_usec = t_k` (one datagram);
//! 2. wait for the `HIL_ACTUATOR_CONTROLS` whose `time_usec` is t_k. Answers to other samples
//!    are stale and dropped (counted). If none comes within the resend timeout (wall clock),
//!    send the same sample again (same `time_usec`, same content): the clock never advances
//!    without an answer, and a lost datagram in either direction costs one timeout, never a
//!    deadlock (the autopilot answers a repeated sample with its cached answer);
//! 3. write the truth row of t_k, integrate the plant over [t_k, t_k + dt] with the answer's
//!    forces held (RK4, zero-order hold).
//!
//! The last sample (k = N) is answered too, so both logs end at t_N; then plant-sim sends a
//! `HEARTBEAT` with `MAV_STATE_POWEROFF` (so a lockstep autopilot stops) and exits.
//!
//! Real time: steps on the wall clock at the scenario rate with absolute deadlines, holding the
//! latest command received (the plant's initial command until the first arrives).

use crate::truth_log::{TruthLog, TruthRow, TruthUlog};
use anyhow::Context;
use dobc::Vec4;
use link::{ActuatorCommand, CommandOutcome, Endpoint, LinkError, PlantIn, PlantLink, Wait};
use plant::Plant;
use plant::sensors::Sensors;
use rt::{Histogram, Percentiles, Shutdown};
use scenario::{OutputMapping, Scenario};
use std::fs::File;
use std::io::Write;
use std::time::{Duration, Instant};

/// How plant-sim runs.
#[derive(Debug, Clone)]
pub struct Options {
    /// Sim-link connection string.
    pub sim: Endpoint,
    /// Step on the wall clock instead of lockstep.
    pub realtime: bool,
    /// Lockstep pacing: at most `speed` × real time (0 = as fast as possible).
    pub speed: f64,
    /// Number of steps; samples k = 0 … steps are sent. `None` = run until stopped.
    pub steps: Option<u64>,
    /// Lockstep: resend the sample when no answer came within this (wall clock).
    pub resend_timeout: Duration,
    /// Give up when the autopilot has been silent this long (wall clock); `None` = never.
    pub peer_timeout: Option<Duration>,
    /// `tcpout`: how long to retry connecting.
    pub connect_timeout: Duration,
    /// Busy-poll the socket this long before blocking when waiting for an answer.
    pub spin: Duration,
    /// Per-step truth log file.
    pub truth_log: Option<std::path::PathBuf>,
    /// The truth as a PX4 ULog file (`crate::truth_log::TruthUlog`).
    pub truth_ulog: Option<std::path::PathBuf>,
}

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// All samples served.
    Completed,
    /// SIGINT/SIGTERM.
    Signal,
    /// The autopilot stopped answering for longer than the peer timeout.
    PeerLost,
}

/// What a run did, for the summary line and `--summary` JSON.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// How it ended.
    pub ending: Ending,
    /// "lockstep" or "realtime".
    pub mode: &'static str,
    /// Samples served (k = 0 … last), i.e. truth rows written.
    pub samples: u64,
    /// Sim time of the last sample [s].
    pub sim_time_s: f64,
    /// Wall time from the first sample to the end [s].
    pub wall_s: f64,
    /// Sim seconds per wall second.
    pub speed: f64,
    /// Lockstep samples sent again after the resend timeout.
    pub resends: u64,
    /// Answers to a sample other than the one pending (dropped).
    pub stale_answers: u64,
    /// Messages refused by validation (non-finite, out of range).
    pub refused: u64,
    /// Byte runs / frames dropped at the framing level.
    pub link_dropped: u64,
    /// Failure injections applied.
    pub failures_injected: u64,
    /// Failure injections refused (bad parameters / unsupported).
    pub failures_refused: u64,
    /// CPU time of this process [s].
    pub cpu_s: Option<f64>,
    /// Real time: lateness of each step's start behind its deadline.
    pub step_lateness: Option<Percentiles>,
    /// Real time: steps that started a whole period late or more.
    pub overruns: u64,
}

struct Sim<'a> {
    scenario: &'a Scenario,
    plant: Box<dyn Plant + Send>,
    sensors: Sensors,
    /// HIL_GPS at 8 Hz (PX4 SIH), its own seeded stream.
    gps: plant::sensors::Gps,
    link: PlantLink,
    log: Option<TruthLog<File>>,
    ulog: Option<TruthUlog<File>>,
    summary: Summary,
    output: OutputMapping,
    force_max_n: f64,
    refusals_logged: u32,
}

/// Prints at most this many refusal messages (the rest are only counted).
const MAX_REFUSALS_LOGGED: u32 = 10;

impl Sim<'_> {
    fn forces(&self, c: &ActuatorCommand) -> Vec4 {
        if !c.armed {
            return Vec4::zeros();
        }
        Vec4::from_fn(|i, _| self.output.to_force(c.controls[i], self.force_max_n))
    }

    /// Handles everything but actuator answers; `t_s` is the current sample time.
    fn handle_other(&mut self, msg: PlantIn, t_s: f64) -> anyhow::Result<()> {
        match msg {
            PlantIn::InjectFailure { command, from } => match command {
                Ok(cmd) => {
                    cmd.apply(self.plant.faults_mut(), t_s);
                    self.summary.failures_injected += 1;
                    eprintln!("plant-sim: t = {t_s} s: failure injected: {cmd}");
                    self.link.send_inject_ack(CommandOutcome::Accepted, from)?;
                }
                Err(e) => {
                    self.summary.failures_refused += 1;
                    eprintln!("plant-sim: t = {t_s} s: refused MAV_CMD_INJECT_FAILURE: {e}");
                    let outcome = match e {
                        link::CommandError::Denied(_) => CommandOutcome::Denied,
                        link::CommandError::Unsupported(_) => CommandOutcome::Unsupported,
                    };
                    self.link.send_inject_ack(outcome, from)?;
                }
            },
            PlantIn::Refused(e) => {
                if self.refusals_logged < MAX_REFUSALS_LOGGED {
                    self.refusals_logged += 1;
                    eprintln!("plant-sim: t = {t_s} s: dropped a sim-link message: {e}");
                }
            }
            PlantIn::Actuators(_) | PlantIn::Heartbeat | PlantIn::Ignored => {}
        }
        Ok(())
    }

    /// Writes the truth row of sample time `t_s` (k dt; faults are evaluated there). The
    /// row's `t_s` column is the sim time as on the wire (`time_usec` / 1e6), which is what the
    /// autopilot logs, so the two logs join exactly.
    fn write_row(&mut self, t_s: f64, force_cmd_n: &Vec4, armed: bool) -> anyhow::Result<()> {
        if self.log.is_some() || self.ulog.is_some() {
            let truth = self.plant.truth();
            let faults = self.plant.faults();
            let row = TruthRow {
                t_s: link::sim::time_s(link::sim::time_usec(t_s)),
                truth,
                force_cmd_n: *force_cmd_n,
                force_applied_n: faults.apply(t_s, force_cmd_n),
                delta_f_n: faults.delta_f(t_s, force_cmd_n),
                armed,
            };
            if let Some(log) = &mut self.log {
                log.write(&row).context("writing the truth log")?;
            }
            if let Some(u) = &mut self.ulog {
                u.write(&row).context("writing the truth ULog")?;
            }
        }
        self.summary.samples += 1;
        self.summary.sim_time_s = t_s;
        Ok(())
    }

    fn send_sample(
        &mut self,
        time_usec: u64,
        observed: &dobc::kinematics::RigidState,
        sensors: &plant::sensors::SensorSample,
        gps: Option<&plant::sensors::GpsFix>,
    ) -> anyhow::Result<bool> {
        Ok(self
            .link
            .send_sample_with_gps(time_usec, observed, sensors, gps)?)
    }
}

/// Waits until the autopilot has sent a valid frame (so the sim link has a peer).
fn wait_for_autopilot(sim: &mut Sim<'_>, shutdown: &Shutdown) -> anyhow::Result<bool> {
    while sim.link.transport().peer().is_none() {
        if shutdown.requested() {
            return Ok(false);
        }
        if let Some(msg) = sim.link.recv(Wait::For(Duration::from_millis(50)))? {
            sim.handle_other(msg, 0.0)?;
        }
    }
    Ok(true)
}

/// Runs `scenario` as `options` say until done, stopped, or the autopilot is lost. Prints the
/// listening address on stdout first (`plant-sim: listening on ADDR`).
pub fn run(scenario: &Scenario, options: &Options, shutdown: &Shutdown) -> anyhow::Result<Summary> {
    let mut link =
        PlantLink::open(&options.sim, options.connect_timeout).map_err(|e| match &e {
            LinkError::Io {
                op: "bind", source, ..
            } if source.kind() == std::io::ErrorKind::AddrInUse => {
                anyhow::anyhow!(
                    "port {} in use: another `sil up` or plant-sim? give this one another port \
                     (`--sim udpin:127.0.0.1:0` picks a free one)",
                    options.sim.addr.port()
                )
            }
            _ => anyhow::Error::new(e).context("opening the sim link"),
        })?;
    link.transport().set_spin(options.spin);
    if let Some(addr) = link.transport().local_addr() {
        println!("plant-sim: listening on {addr}");
    }
    std::io::stdout().flush().ok();
    let log = match &options.truth_log {
        Some(path) => {
            let file =
                File::create(path).with_context(|| format!("creating {}", path.display()))?;
            Some(TruthLog::new(file).with_context(|| format!("writing {}", path.display()))?)
        }
        None => None,
    };
    let ulog = match &options.truth_ulog {
        Some(path) => {
            let file =
                File::create(path).with_context(|| format!("creating {}", path.display()))?;
            Some(
                TruthUlog::new(file, &scenario.name, scenario.rate_hz)
                    .with_context(|| format!("writing {}", path.display()))?,
            )
        }
        None => None,
    };
    let mut sim = Sim {
        ulog,
        scenario,
        plant: scenario.build_plant(),
        sensors: Sensors::new(scenario.noise, scenario.seed),
        gps: plant::sensors::Gps::new(scenario.gps_noise, scenario.seed),
        link,
        log,
        summary: Summary {
            ending: Ending::Completed,
            mode: if options.realtime {
                "realtime"
            } else {
                "lockstep"
            },
            samples: 0,
            sim_time_s: 0.0,
            wall_s: 0.0,
            speed: 0.0,
            resends: 0,
            stale_answers: 0,
            refused: 0,
            link_dropped: 0,
            failures_injected: 0,
            failures_refused: 0,
            cpu_s: None,
            step_lateness: None,
            overruns: 0,
        },
        output: scenario.output,
        force_max_n: scenario.vehicle.force_max_n,
        refusals_logged: 0,
    };
    if !wait_for_autopilot(&mut sim, shutdown)? {
        sim.summary.ending = Ending::Signal;
        return finish(sim, Instant::now());
    }
    let start = Instant::now();
    let ending = if options.realtime {
        realtime(&mut sim, options, shutdown, start)?
    } else {
        lockstep(&mut sim, options, shutdown, start)?
    };
    sim.summary.ending = ending;
    finish(sim, start)
}

fn finish(mut sim: Sim<'_>, start: Instant) -> anyhow::Result<Summary> {
    // Last words: a lockstep autopilot stops when it hears them. Three copies against loss.
    for _ in 0..3 {
        let _ = sim.link.send_heartbeat(true);
    }
    if let Some(log) = &mut sim.log {
        log.flush().context("flushing the truth log")?;
    }
    if let Some(u) = &mut sim.ulog {
        u.flush().context("flushing the truth ULog")?;
    }
    let s = &mut sim.summary;
    s.wall_s = start.elapsed().as_secs_f64();
    s.speed = if s.wall_s > 0.0 {
        s.sim_time_s / s.wall_s
    } else {
        0.0
    };
    s.refused = sim.link.stats().refused;
    s.link_dropped = sim.link.link_stats().dropped();
    s.cpu_s = Some(rt::cpu_time_s());
    let _ = sim.scenario;
    Ok(sim.summary)
}

fn lockstep(
    sim: &mut Sim<'_>,
    options: &Options,
    shutdown: &Shutdown,
    start: Instant,
) -> anyhow::Result<Ending> {
    let dt_s = sim.scenario.dt_s;
    let mut last_answer_at = Instant::now();
    let mut k: u64 = 0;
    loop {
        let t_s = k as f64 * dt_s;
        let time_usec = link::sim::time_usec(t_s);
        let truth = sim.plant.truth();
        let observed = sim.sensors.observe_state(&truth.state);
        let sensor_sample = sim.sensors.sample(&truth);
        let gps_fix = sim.gps.sample_if_due(&truth);
        if options.speed > 0.0 {
            // Pacing a lockstep needs the average rate, not each step's instant: the deadlines
            // are absolute, so a late wake-up (timer slack, ~50 µs) does not accumulate, and the
            // flight is the same whenever a step runs. So sleep without the final spin, which
            // cost an idle `sil up` 20 % of a core at 1 kHz (docs/performance.md).
            rt::sleep_until(
                start + Duration::from_secs_f64(t_s / options.speed),
                Duration::ZERO,
            );
        }
        sim.send_sample(time_usec, &observed, &sensor_sample, gps_fix.as_ref())?;
        let mut sent_at = Instant::now();
        let answer = loop {
            if shutdown.requested() {
                return Ok(Ending::Signal);
            }
            let wait = (sent_at + options.resend_timeout).saturating_duration_since(Instant::now());
            match sim.link.recv(Wait::For(wait))? {
                Some(PlantIn::Actuators(c)) if c.time_usec == time_usec => break c,
                Some(PlantIn::Actuators(_)) => sim.summary.stale_answers += 1,
                Some(other) => sim.handle_other(other, t_s)?,
                None => {
                    if options
                        .peer_timeout
                        .is_some_and(|p| last_answer_at.elapsed() > p)
                    {
                        eprintln!(
                            "plant-sim: t = {t_s} s: no answer from the autopilot for {:?}: giving up",
                            options.peer_timeout.unwrap_or_default()
                        );
                        return Ok(Ending::PeerLost);
                    }
                    sim.send_sample(time_usec, &observed, &sensor_sample, gps_fix.as_ref())?;
                    sim.summary.resends += 1;
                    sent_at = Instant::now();
                }
            }
        };
        last_answer_at = Instant::now();
        let force = sim.forces(&answer);
        sim.write_row(t_s, &force, answer.armed)?;
        if options.steps.is_some_and(|n| k >= n) {
            return Ok(Ending::Completed);
        }
        sim.plant.step(dt_s, &force);
        k += 1;
    }
}

fn realtime(
    sim: &mut Sim<'_>,
    options: &Options,
    shutdown: &Shutdown,
    start: Instant,
) -> anyhow::Result<Ending> {
    let dt_s = sim.scenario.dt_s;
    let period = Duration::from_secs_f64(dt_s);
    let mut held = sim.plant.truth().force_cmd_n;
    let mut armed = false;
    let mut last_answer_at = Instant::now();
    let mut lateness = Histogram::new();
    let mut k: u64 = 0;
    loop {
        if shutdown.requested() {
            sim.summary.step_lateness = Some(lateness.percentiles());
            return Ok(Ending::Signal);
        }
        let deadline = start + Duration::from_secs_f64(k as f64 * dt_s);
        rt::sleep_until(deadline, rt::DEFAULT_SPIN_MARGIN);
        let late = Instant::now().saturating_duration_since(deadline);
        lateness.record(late);
        if late >= period {
            sim.summary.overruns += 1;
        }
        let t_s = k as f64 * dt_s;
        while let Some(msg) = sim.link.recv(Wait::Poll)? {
            match msg {
                PlantIn::Actuators(c) => {
                    held = sim.forces(&c);
                    armed = c.armed;
                    last_answer_at = Instant::now();
                }
                other => sim.handle_other(other, t_s)?,
            }
        }
        if options
            .peer_timeout
            .is_some_and(|p| last_answer_at.elapsed() > p)
        {
            eprintln!(
                "plant-sim: t = {t_s} s: no command from the autopilot for {:?}: giving up",
                options.peer_timeout.unwrap_or_default()
            );
            sim.summary.step_lateness = Some(lateness.percentiles());
            return Ok(Ending::PeerLost);
        }
        let truth = sim.plant.truth();
        let observed = sim.sensors.observe_state(&truth.state);
        let sensor_sample = sim.sensors.sample(&truth);
        let gps_fix = sim.gps.sample_if_due(&truth);
        sim.send_sample(
            link::sim::time_usec(t_s),
            &observed,
            &sensor_sample,
            gps_fix.as_ref(),
        )?;
        sim.write_row(t_s, &held, armed)?;
        if options.steps.is_some_and(|n| k >= n) {
            sim.summary.step_lateness = Some(lateness.percentiles());
            return Ok(Ending::Completed);
        }
        sim.plant.step(dt_s, &held);
        k += 1;
    }
}
