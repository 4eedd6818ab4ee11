//! The autopilot's loops around [`FlightComputer`]: lockstep (one control step per new state sample,
//! clock = sim time) and real time (a fixed-rate loop with absolute deadlines on this thread,
//! latest state).
//!
//! Lockstep rules (`docs/sim-link.md`):
//! - a sample with a new, later `time_usec` is stepped once and answered with
//!   `HIL_ACTUATOR_CONTROLS` carrying that `time_usec`;
//! - a repeated sample (same `time_usec`: the plant resent it because our answer was lost or
//!   late) is answered with the cached answer, not stepped again, so a lost datagram changes
//!   nothing in the flight;
//! - an older sample is dropped (counted); a gap between consecutive samples other than one
//!   period is counted as a clock gap (it never happens with plant-sim: it does not advance
//!   without an answer);
//! - with `sim.rates = "gyro"` a sample is the state message *and* the `HIL_SENSOR` with the
//!   same `time_usec`, in either order (plant-sim sends the sensors first, PX4-style
//!   simulators the state first): the step runs once both are in, with the gyro's rates;
//! - **a plant that moved on**: when a newer sample is already waiting the moment before an
//!   answer is sent (read ahead, then handled in order), the plant did not wait for that answer (a PX4-style simulator with an answer
//!   timeout: RotorPy waits 10 ms, then flies zero rotor speed) and will fly the late answer as
//!   the answer to that newer sample, and every later answer one sample late, because it takes
//!   the oldest answer queued. The next new sample is then stepped but not answered
//!   (`answers_withheld`), which empties the plant's queue: from the sample after it, each
//!   answer is flown on the sample it was computed for. plant-sim never sends a newer sample
//!   before the answer, so it never sees this. An answer that missed the plant's wait but went
//!   out before its next sample came cannot be told from a punctual one from here (a slow plant
//!   step looks the same, and withholding on such a guess cost far more than it saved:
//!   docs/sim-link.md, "RotorPy");
//! - the control path never reads the wall clock; the wall clock only paces heartbeats before
//!   the first sample and the liveness timeouts.
//!
//! The run ends when the plant says it stops (`HEARTBEAT` `MAV_STATE_POWEROFF`), when the sim
//! link has been silent for `end_linger` after the scenario's last sample (or `sim_timeout`
//! before it), when a TCP plant closes, or on SIGINT/SIGTERM; the flight log is flushed in
//! every case.

use crate::flight_computer::{ControlStep, FlightComputer, Start};
use crate::flight_log::FlightLog;
use crate::flight_ulog::{BackgroundFile, FlightUlog};
use anyhow::Context;
use dobc::Law;
use link::gcs::{Gcs, GcsConfig};
use link::sim::{time_s, time_usec};
use link::{
    ActuatorCommand, AutopilotIn, AutopilotLink, Endpoint, GeoOrigin, LinkError, StateSample, Wait,
};
use rt::{Histogram, Percentiles, Shutdown};
use scenario::{OnboardEstimator, RateSource, Scenario};
use std::fs::File;
use std::time::{Duration, Instant};

/// How the autopilot runs.
#[derive(Debug, Clone)]
pub struct Options {
    /// Sim-link connection string.
    pub sim: Endpoint,
    /// Run the fixed-rate real-time loop instead of lockstep.
    pub realtime: bool,
    /// Control rate [Hz].
    pub rate_hz: f64,
    /// DOBC_EN: composite law or plain backstepping.
    pub law: Law,
    /// Per-step flight log file.
    pub flight_log: Option<std::path::PathBuf>,
    /// The flight as a PX4 ULog file (`crate::flight_ulog`).
    pub ulog: Option<std::path::PathBuf>,
    /// GCS links.
    pub gcs: Vec<Endpoint>,
    /// Stop when the sim link has been silent this long (wall clock).
    pub sim_timeout: Duration,
    /// Lockstep: after the scenario's last sample, stop after this long without traffic.
    pub end_linger: Duration,
    /// `tcpout`: how long to retry connecting.
    pub connect_timeout: Duration,
    /// Busy-poll the socket this long before blocking when waiting for a sample.
    pub spin: Duration,
    /// Geodetic origin for `HIL_STATE_QUATERNION`; `None` = the first sample's position.
    pub origin: Option<GeoOrigin>,
    /// Real time: sleep ends this long before each deadline, then spin.
    pub spin_margin: Duration,
    // -- ground stations (crate::flight_computer) --
    /// How the flight starts: armed on the scenario trajectory, or disarmed on the ground.
    pub start: Start,
    /// Parameter file: loaded at start, every accepted `PARAM_SET` written to it
    /// (atomically); `None`: parameters are not persisted.
    pub params_path: Option<std::path::PathBuf>,
    /// Directory for one `.tlog` per GCS link; `None`: no tlogs.
    pub tlog_dir: Option<std::path::PathBuf>,
    /// Home (local NED origin) for the ground stations; `None`: `origin`, else PX4 SITL's.
    pub home: Option<GeoOrigin>,
    /// MAVLink 2 signing of every GCS link (`--signing-key`); `None`: unsigned.
    pub signing_key: Option<link::gcs::SigningKey>,
    /// A mission file (`--mission`: QGroundControl `.plan` or `QGC WPL 110`), read at start,
    /// checked against home and `GF_MAX_HOR_DIST`, and stored as if a ground station had
    /// uploaded it; needs a GCS link. `None`: no mission until one is uploaded.
    pub mission: Option<std::path::PathBuf>,
}

/// Why the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// The plant announced it stops.
    PlantStopped,
    /// Lockstep: the scenario's last sample was answered and the link went quiet.
    Completed,
    /// SIGINT/SIGTERM.
    Signal,
    /// No traffic on the sim link for the sim timeout.
    SimSilent,
    /// The TCP plant closed the connection.
    LinkClosed,
}

/// What a run did, for the summary line and `--summary` JSON.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// How it ended.
    pub ending: Ending,
    /// "lockstep" or "realtime".
    pub mode: &'static str,
    /// The law that flew ("dobc" / "backstepping").
    pub law: &'static str,
    /// Control steps run (flight-log rows).
    pub steps: u64,
    /// Autopilot time of the last step [s].
    pub sim_time_s: f64,
    /// Wall time from the first sample to the end [s].
    pub wall_s: f64,
    /// Sim seconds per wall second.
    pub speed: f64,
    /// Repeated samples answered from the cache.
    pub duplicates: u64,
    /// Samples older than the last one (dropped).
    pub stale: u64,
    /// Consecutive lockstep samples more or less than one period apart.
    pub clock_gaps: u64,
    /// Messages refused by validation (non-finite, bad quaternion, unsupported frame).
    pub refused: u64,
    /// Byte runs / frames dropped at the framing level.
    pub link_dropped: u64,
    /// Failure injections forwarded to the plant.
    pub failures_forwarded: u64,
    /// Which state message the plant sent ("odometry" / "hil_state_quaternion").
    pub state_source: Option<&'static str>,
    /// GCS messages dropped because the GCS thread was behind.
    pub gcs_dropped: u64,
    /// Where the body rates came from ("state" / "gyro", `sim.rates`).
    pub rates: &'static str,
    /// `rates = "gyro"`: state samples not flown because no `HIL_SENSOR` of their
    /// `time_usec` came.
    pub unmatched_states: u64,
    /// Lockstep: samples stepped but not answered because the plant had moved on without the
    /// previous answer (module doc).
    pub answers_withheld: u64,
    /// CPU time of this process [s].
    pub cpu_s: Option<f64>,
    /// Real time: |actual period − nominal period| between consecutive step starts.
    pub period_error: Option<Percentiles>,
    /// Real time: how late each step started behind its deadline.
    pub wake_lateness: Option<Percentiles>,
    /// Real time: steps that had not finished by the next step's deadline.
    pub overruns: u64,
}

/// Prints at most this many refusal messages (the rest are only counted).
const MAX_REFUSALS_LOGGED: u32 = 10;
/// Heartbeats to the plant before the first sample, this often (wall clock).
const ANNOUNCE_PERIOD: Duration = Duration::from_millis(100);
/// Lockstep receive timeout while waiting, to notice signals and timeouts.
const POLL_PERIOD: Duration = Duration::from_millis(50);
struct FlightLoop<'a> {
    options: &'a Options,
    computer: FlightComputer,
    link: AutopilotLink,
    log: Option<FlightLog<File>>,
    ulog: Option<FlightUlog<BackgroundFile>>,
    gcs: Option<Gcs>,
    plant_stopping: bool,
    refusals_logged: u32,
    summary: Summary,
    /// Where the body rates come from (`sim.rates`).
    rates: RateSource,
    /// `rates = "gyro"`: the latest sensor sample and its `time_usec`.
    gyro: Option<(u64, plant::sensors::SensorSample)>,
    /// `rates = "gyro"`: a state waiting for the gyro sample with its `time_usec`.
    pending: Option<StateSample>,
    /// `rates = "gyro"`: states that found no gyro sample of their time (the first is logged).
    unmatched: u64,
    /// A message read ahead just before an answer went out (lockstep), handled next.
    peeked: Option<AutopilotIn>,
    /// That message belonged to a newer sample: the plant did not wait for the answer.
    moved_on: bool,
    /// `sim.state = "estimator"`: the filter fed `HIL_SENSOR` and `HIL_GPS`; its estimate
    /// replaces the state message's content (the message still paces the loop).
    onboard: Option<OnboardEstimator>,
}

/// True when `msg` belongs to a sample newer than `after_usec`.
fn newer_sample(msg: &AutopilotIn, after_usec: u64) -> bool {
    match msg {
        AutopilotIn::State(s) => s.time_usec > after_usec,
        AutopilotIn::Sensors(s) => time_usec(s.time_s) > after_usec,
        _ => false,
    }
}

impl FlightLoop<'_> {
    /// Handles one message; returns the state sample if it was one.
    fn handle(&mut self, msg: AutopilotIn) -> Option<StateSample> {
        match msg {
            AutopilotIn::State(mut s) => {
                self.computer.sim_state_heard(); // reliability: flight_computer/sim_watch.rs
                if let Some(o) = &self.onboard {
                    s.state = o.state();
                }
                if self.rates == RateSource::State {
                    return Some(s);
                }
                if let Some(merged) = self.with_gyro(s) {
                    return Some(merged);
                }
                if self.pending.replace(s).is_some() {
                    self.unmatched_state();
                }
            }
            AutopilotIn::Gps(g) => {
                if let Some(o) = &mut self.onboard {
                    o.gps(&g);
                }
            }
            AutopilotIn::CommandAck { command, outcome } => {
                if command == link::gcs::inject_failure_command_id() {
                    self.computer.plant_ack(outcome);
                    eprintln!("autopilot: plant answered MAV_CMD_INJECT_FAILURE: {outcome:?}");
                } else {
                    eprintln!(
                        "autopilot: plant sent an ack for {}: {outcome:?}",
                        link::gcs::command_name(command)
                    );
                }
            }
            AutopilotIn::PlantStopping => self.plant_stopping = true,
            AutopilotIn::Refused(e) => {
                if self.refusals_logged < MAX_REFUSALS_LOGGED {
                    self.refusals_logged += 1;
                    eprintln!("autopilot: dropped a sim-link message: {e}");
                }
            }
            AutopilotIn::Sensors(s) => {
                if let Some(o) = &mut self.onboard {
                    o.sensors(&s);
                }
                let t_usec = time_usec(s.time_s);
                self.gyro = Some((t_usec, s));
                let merged = match self.pending.take() {
                    Some(p) if p.time_usec == t_usec => self.with_gyro(p),
                    Some(p) if p.time_usec > t_usec => {
                        self.pending = Some(p); // its gyro may still come
                        None
                    }
                    Some(_) => {
                        self.unmatched_state();
                        None
                    }
                    None => None,
                };
                if let Some(u) = &mut self.ulog
                    && u.px4_topics_due()
                    && let Err(e) = u.sensors(&s)
                {
                    eprintln!("autopilot: writing the flight ULog: {e}");
                    self.ulog = None;
                }
                if self.rates == RateSource::Gyro {
                    return merged;
                }
            }
            AutopilotIn::Heartbeat | AutopilotIn::Ignored => {}
        }
        None
    }

    /// `rates = "gyro"`: `s` with the rates of the gyro sample of the same `time_usec`, if it
    /// has come.
    fn with_gyro(&mut self, mut s: StateSample) -> Option<StateSample> {
        match self.gyro {
            Some((t, sensors)) if t == s.time_usec => {
                s.state.rates_frd_rad_s = sensors.gyro_frd_rad_s;
                Some(s)
            }
            _ => None,
        }
    }

    /// A state sample was dropped because no gyro sample of its `time_usec` came.
    fn unmatched_state(&mut self) {
        self.unmatched += 1;
        if self.unmatched == 1 {
            eprintln!(
                "autopilot: sim.rates = \"gyro\": a state sample came without a HIL_SENSOR of the same time_usec and was not flown (does the plant send HIL_SENSOR?)"
            );
        }
    }

    /// Ground-station requests (commands, setpoints, parameters, failure injections to
    /// forward): `crate::flight_computer`.
    fn forward_gcs_commands(&mut self) -> Result<(), LinkError> {
        self.summary.failures_forwarded += self.computer.poll(&mut self.link)?;
        Ok(())
    }

    /// Steps the flight computer at autopilot time `t_usec` with `sample`, answers it, logs it.
    fn control(
        &mut self,
        t_usec: u64,
        sample: &StateSample,
        lockstep: bool,
        send: bool,
    ) -> anyhow::Result<ActuatorCommand> {
        let step: ControlStep = self.computer.step(time_s(t_usec), &sample.state);
        let command = ActuatorCommand {
            time_usec: sample.time_usec,
            controls: step.controls,
            armed: step.armed,
            lockstep,
        };
        if lockstep && self.peeked.is_none() {
            // Read ahead before answering: a newer sample already here was sent without
            // waiting for this answer (module doc, "a plant that moved on"). After the answer
            // has gone out, a fast plant's next sample can no longer be told from that.
            if let Some(msg) = self.link.recv(Wait::Poll)? {
                self.moved_on = newer_sample(&msg, sample.time_usec);
                self.peeked = Some(msg);
            }
        }
        if send {
            self.link.send_actuators(&command)?;
        }
        if let Some(log) = &mut self.log {
            log.write(
                &step,
                time_s(sample.time_usec),
                self.computer.mode_columns(),
            )
            .context("writing the flight log")?;
        }
        if let Some(u) = &mut self.ulog {
            let mode = self.computer.mode_columns();
            let flagged = self.computer.motor_flagged();
            let t_us = time_usec(step.t_s);
            let mut result = u.step(&step, &sample.state, sample.time_usec, mode, flagged);
            for (severity, text) in self.computer.take_statustexts() {
                result = result.and_then(|()| u.statustext(t_us, severity, text.as_str()));
            }
            result.context("writing the flight ULog")?;
        } else {
            self.computer.take_statustexts();
        }
        self.summary.steps += 1;
        self.summary.sim_time_s = step.t_s;
        Ok(command)
    }

    /// Waits for the first state sample, announcing the autopilot on the sim link.
    fn first_sample(&mut self, shutdown: &Shutdown) -> anyhow::Result<Result<StateSample, Ending>> {
        let mut announced: Option<Instant> = None;
        loop {
            if shutdown.requested() {
                return Ok(Err(Ending::Signal));
            }
            if announced.is_none_or(|t| t.elapsed() >= ANNOUNCE_PERIOD) {
                self.link
                    .send_heartbeat(true, self.computer.custom_mode())?;
                announced = Some(Instant::now());
            }
            self.forward_gcs_commands()?;
            match self.link.recv(Wait::For(POLL_PERIOD)) {
                Err(LinkError::Closed { .. }) => return Ok(Err(Ending::LinkClosed)),
                Err(e) => return Err(e.into()),
                Ok(None) => {}
                Ok(Some(msg)) => {
                    if let Some(s) = self.handle(msg) {
                        return Ok(Ok(s));
                    }
                    if self.plant_stopping {
                        return Ok(Err(Ending::PlantStopped));
                    }
                }
            }
        }
    }

    fn lockstep(&mut self, shutdown: &Shutdown, end_usec: u64) -> anyhow::Result<Ending> {
        let dt_usec = 1e6 / self.options.rate_hz;
        let mut sample = match self.first_sample(shutdown)? {
            Ok(s) => s,
            Err(ending) => return Ok(ending),
        };
        let start = Instant::now();
        let mut last_rx = Instant::now();
        let mut last: Option<ActuatorCommand> = None;
        let mut reached_end = false;
        // A newer sample was waiting as the last answer went out (module doc).
        let mut plant_moved_on = false;
        self.computer.fly_mission_on_sim_time(); // reliability: sim_watch.rs
        let ending = loop {
            // reliability (sim_watch.rs): a restarted plant (clock back) starts a new flight.
            if last.is_some_and(|c| self.computer.plant_restarted(sample.time_usec, c.time_usec)) {
                (last, reached_end) = (None, false);
            }
            // The sample just received.
            match last {
                Some(c) if sample.time_usec == c.time_usec => {
                    self.link.send_actuators(&c)?;
                    self.summary.duplicates += 1;
                }
                Some(c) if sample.time_usec < c.time_usec => self.summary.stale += 1,
                _ => {
                    if let Some(c) = last
                        && ((sample.time_usec - c.time_usec) as f64 - dt_usec).abs() > 1.0
                    {
                        self.summary.clock_gaps += 1;
                        eprintln!(
                            "autopilot: clock gap: sample at {} s follows {} s (period {} µs)",
                            time_s(sample.time_usec),
                            time_s(c.time_usec),
                            dt_usec
                        );
                    }
                    self.computer.lockstep_sample(sample.time_usec); // loss limit on sim time
                    let send = !std::mem::take(&mut plant_moved_on);
                    if !send {
                        self.summary.answers_withheld += 1;
                        if self.summary.answers_withheld <= MAX_REFUSALS_LOGGED.into() {
                            eprintln!(
                                "autopilot: the plant sent the sample after t = {} s before our answer to it: the answer to {} s is withheld so the plant flies each later answer on its own sample",
                                time_s(last.map_or(0, |c| c.time_usec)),
                                time_s(sample.time_usec)
                            );
                        }
                    }
                    last = Some(self.control(sample.time_usec, &sample, true, send)?);
                    plant_moved_on = std::mem::take(&mut self.moved_on);
                    // Within half a period: a plant whose clock sums dt in floating point
                    // and truncates to µs (RotorPy) stamps t_N a microsecond early.
                    reached_end |= sample.time_usec as f64 + 0.5 * dt_usec >= end_usec as f64;
                }
            }
            // Wait for the next one.
            let next = loop {
                if shutdown.requested() {
                    break Err(Ending::Signal);
                }
                self.forward_gcs_commands()?;
                let wait = self.computer.sim_watch(&mut self.link, POLL_PERIOD)?; // reliability
                let received = match self.peeked.take() {
                    Some(msg) => Ok(Some(msg)),
                    None => self.link.recv(Wait::For(wait)),
                };
                match received {
                    Err(LinkError::Closed { .. }) => {
                        break Err(if reached_end {
                            Ending::Completed
                        } else {
                            Ending::LinkClosed
                        });
                    }
                    Err(e) => return Err(e.into()),
                    Ok(None) => {
                        if reached_end && last_rx.elapsed() >= self.options.end_linger {
                            break Err(Ending::Completed);
                        }
                        if last_rx.elapsed() >= self.options.sim_timeout {
                            break Err(Ending::SimSilent);
                        }
                    }
                    Ok(Some(msg)) => {
                        last_rx = Instant::now();
                        if let Some(s) = self.handle(msg) {
                            break Ok(s);
                        }
                        if self.plant_stopping {
                            break Err(Ending::PlantStopped);
                        }
                    }
                }
            };
            match next {
                Ok(s) => sample = s,
                Err(ending) => break ending,
            }
        };
        self.summary.wall_s = start.elapsed().as_secs_f64();
        Ok(ending)
    }

    fn realtime(&mut self, shutdown: &Shutdown) -> anyhow::Result<Ending> {
        let mut latest = match self.first_sample(shutdown)? {
            Ok(s) => s,
            Err(ending) => return Ok(ending),
        };
        let dt_s = 1.0 / self.options.rate_hz;
        let period = Duration::from_secs_f64(dt_s);
        let mut period_error = Histogram::new();
        let mut lateness = Histogram::new();
        let start = Instant::now();
        let mut last_rx = start;
        let mut previous_wake: Option<Instant> = None;
        let mut k: u64 = 0;
        let ending = loop {
            let deadline = start + Duration::from_secs_f64(k as f64 * dt_s);
            rt::sleep_until(deadline, self.options.spin_margin);
            let woke = Instant::now();
            lateness.record(woke.saturating_duration_since(deadline));
            if let Some(prev) = previous_wake {
                let actual = woke.saturating_duration_since(prev).as_secs_f64();
                period_error.record_us((actual - dt_s).abs() * 1e6);
            }
            previous_wake = Some(woke);
            if shutdown.requested() {
                break Ending::Signal;
            }
            loop {
                match self.link.recv(Wait::Poll) {
                    Err(LinkError::Closed { .. }) => {
                        self.plant_stopping = true;
                        break;
                    }
                    Err(e) => return Err(e.into()),
                    Ok(None) => break,
                    Ok(Some(msg)) => {
                        last_rx = Instant::now();
                        if let Some(s) = self.handle(msg)
                            // reliability (sim_watch.rs): newer, or from a restarted plant.
                            && self.computer.newer_or_restarted(s.time_usec, latest.time_usec)
                        {
                            latest = s;
                        }
                    }
                }
            }
            if self.plant_stopping {
                break Ending::PlantStopped;
            }
            if last_rx.elapsed() >= self.options.sim_timeout {
                break Ending::SimSilent;
            }
            self.computer.sim_watch(&mut self.link, Duration::ZERO)?; // reliability
            self.forward_gcs_commands()?;
            let t_usec = time_usec(k as f64 * dt_s);
            self.control(t_usec, &latest, false, true)?;
            if Instant::now() > deadline + period {
                self.summary.overruns += 1;
            }
            k += 1;
        };
        self.summary.wall_s = start.elapsed().as_secs_f64();
        self.summary.period_error = Some(period_error.percentiles());
        self.summary.wake_lateness = Some(lateness.percentiles());
        Ok(ending)
    }
}

/// The mission file at `path` (`--mission`), read and checked against `home` and the
/// parameters' `GF_MAX_HOR_DIST`, as the GCS side will store it. Refused: the file, the line
/// or item, and the reason.
pub fn load_mission(
    path: &std::path::Path,
    home: &GeoOrigin,
    params: &fcs::params::ParamStore,
    have_gcs: bool,
) -> anyhow::Result<link::gcs::mission::Mission> {
    anyhow::ensure!(
        have_gcs,
        "--mission {}: needs a GCS link (the mission is stored as a ground station's upload)",
        path.display()
    );
    let limit = params.f64(fcs::params::Param::GF_MAX_HOR_DIST);
    let m = scenario::mission_file::load(path, &link::gcs::mission::home_of(home), limit)
        .context("refused mission file")?;
    eprintln!(
        "autopilot: mission {}: {} items, stored as uploaded",
        path.display(),
        m.items.len()
    );
    Ok(link::gcs::mission::Mission {
        items: m.items,
        plan: m.plan,
    })
}

/// Flies `scenario` as `options` say until the plant stops, the link goes quiet, or a signal.
pub fn run(scenario: &Scenario, options: &Options, shutdown: &Shutdown) -> anyhow::Result<Summary> {
    let (params, problems) =
        crate::flight_computer::load_params(scenario, options.law, options.params_path.as_deref())?;
    for p in &problems {
        eprintln!("autopilot: {p}");
    }
    let home = options
        .home
        .or(options.origin)
        .unwrap_or(GeoOrigin::PX4_SITL_HOME);
    // Before any link opens: a broken mission file stops the start.
    let mission = options
        .mission
        .as_deref()
        .map(|path| load_mission(path, &home, &params, !options.gcs.is_empty()))
        .transpose()?;
    let mut link = AutopilotLink::open(&options.sim, options.connect_timeout, options.origin)
        .context("opening the sim link")?;
    link.transport().set_spin(options.spin);
    let (gcs, port) = if options.gcs.is_empty() {
        (None, None)
    } else {
        let (gcs, port) = Gcs::start(GcsConfig {
            links: options.gcs.clone(),
            home,
            control_dt_s: 1.0 / options.rate_hz,
            params: params.clone(),
            params_path: options.params_path.clone(),
            tlog_dir: options.tlog_dir.clone(),
            peer_timeout: link::gcs::hub::DEFAULT_PEER_TIMEOUT,
            signing: options.signing_key.clone(), // reliability: --signing-key
            mission,
        })
        .context("opening the GCS links")?;
        (Some(gcs), Some(port))
    };
    let log = match &options.flight_log {
        Some(path) => {
            let file =
                File::create(path).with_context(|| format!("creating {}", path.display()))?;
            Some(FlightLog::new(file).with_context(|| format!("writing {}", path.display()))?)
        }
        None => None,
    };
    let ulog = match &options.ulog {
        Some(path) => {
            let file =
                File::create(path).with_context(|| format!("creating {}", path.display()))?;
            let file = BackgroundFile::new(file)
                .with_context(|| format!("starting the writer of {}", path.display()))?;
            Some(
                FlightUlog::new(
                    file,
                    &scenario.name,
                    options.rate_hz,
                    scenario.model.vehicle().force_max_n,
                    &params,
                )
                .with_context(|| format!("writing {}", path.display()))?,
            )
        }
        None => None,
    };
    let mut computer = FlightComputer::new(scenario, options.rate_hz, params, options.start, port);
    if options.mission.is_some() {
        computer.select_mission_on_arm();
    }
    // Links open, logs started: what `sil up` waits for before it says "ready".
    println!("{}", rt::process::AUTOPILOT_READY_LINE);
    std::io::Write::flush(&mut std::io::stdout()).ok();
    let mut flight = FlightLoop {
        options,
        computer,
        link,
        log,
        ulog,
        gcs,
        plant_stopping: false,
        refusals_logged: 0,
        rates: scenario.rates,
        gyro: None,
        pending: None,
        unmatched: 0,
        peeked: None,
        moved_on: false,
        onboard: OnboardEstimator::for_scenario(scenario),
        summary: Summary {
            ending: Ending::Completed,
            mode: if options.realtime {
                "realtime"
            } else {
                "lockstep"
            },
            law: options.law.name(),
            steps: 0,
            sim_time_s: 0.0,
            wall_s: 0.0,
            speed: 0.0,
            duplicates: 0,
            stale: 0,
            clock_gaps: 0,
            refused: 0,
            link_dropped: 0,
            failures_forwarded: 0,
            state_source: None,
            gcs_dropped: 0,
            rates: scenario.rates.name(),
            unmatched_states: 0,
            answers_withheld: 0,
            cpu_s: None,
            period_error: None,
            wake_lateness: None,
            overruns: 0,
        },
    };
    let ending = if options.realtime {
        flight.realtime(shutdown)?
    } else {
        flight.lockstep(shutdown, time_usec(scenario.duration_s))?
    };
    if let Some(log) = &mut flight.log {
        log.flush().context("flushing the flight log")?;
    }
    if let Some(u) = flight.ulog.take() {
        u.into_inner()
            .map_err(anyhow::Error::from)
            .and_then(|f| Ok(f.finish()?))
            .context("flushing the flight ULog")?;
    }
    let s = &mut flight.summary;
    s.ending = ending;
    s.speed = if s.wall_s > 0.0 {
        s.sim_time_s / s.wall_s
    } else {
        0.0
    };
    s.refused = flight.link.stats().refused;
    s.link_dropped = flight.link.link_stats().dropped();
    s.state_source = flight.link.last_state_source().map(|src| match src {
        link::StateSource::Odometry => "odometry",
        link::StateSource::HilStateQuaternion => "hil_state_quaternion",
    });
    s.gcs_dropped = flight.computer.gcs_dropped();
    s.unmatched_states = flight.unmatched;
    if let Some(gcs) = flight.gcs.take() {
        eprintln!("autopilot: {}", link::gcs::summary_line(gcs.counters())); // reliability
        gcs.stop();
    }
    flight.summary.cpu_s = Some(rt::cpu_time_s());
    Ok(flight.summary)
}
