//! Sim-link health of the flight computer (`docs/reliability.md`): a silent plant, a
//! restarted plant, and the sim link's drop counters, reported to the log and the ground.
//!
//! - **Silent plant.** Every state sample from the plant (new, repeated or older) is
//!   [`FlightComputer::sim_state_heard`]. When none has come for `COM_SIM_LOSS_T` (wall clock:
//!   a stalled plant is a wall-clock event, in lockstep too), [`FlightComputer::sim_watch`]
//!   reports it once, with the measured silence: `STATUSTEXT` (critical) "sim link lost: no
//!   state for 101 ms" and a log line; `SYS_STATUS` then shows the sensors unhealthy and the
//!   prearm check refuses to arm ("prearm: sim link lost") until samples flow again ("sim link
//!   back after 2.3 s"). The callers block at most until the loss deadline, so detection is
//!   late by one receive-timeout rounding at most (scheduler ticks, 4 ms).
//! - **Slow lockstep plants.** In lockstep the silence is measured on the plant's clock: the wall
//!   time without state, times the plant's measured pace (sim seconds per wall second over the
//!   last [`PACE_WINDOW`], at most 1; [`FlightComputer::lockstep_sample`]). A plant at 0.3×
//!   real time is lost after `COM_SIM_LOSS_T / 0.3` of wall time, one at or above real time
//!   after `COM_SIM_LOSS_T` as in real time.
//! - **Announcing while silent.** A restarted `udpin` plant only learns where to send from a
//!   frame of ours: while the link is silent the autopilot sends a `HEARTBEAT` every
//!   [`SILENT_ANNOUNCE_PERIOD`].
//! - **Restarted plant.** A plant that sends only samples older than the last one answered,
//!   for [`RESTART_AFTER`], has restarted (its clock went back): the flight starts over from
//!   that sample — modes, shaper, observer and detector as at start-up, parameters kept — and
//!   the ground is told ("plant restarted: new flight"). Reordered or duplicated datagrams
//!   never look like this: in lockstep a newer sample follows within one round trip, and in
//!   real time within a period.
//! - **Restarted autopilot (lockstep).** AUTO.MISSION started at sim time 0 flies the
//!   scenario trajectory at the sim time ([`FlightComputer::fly_mission_on_sim_time`]), so an
//!   autopilot that joins a plant mid-run picks the trajectory up where the plant is, instead
//!   of starting it over.
//! - **Drop counters.** What the sim link dropped (framing) or refused (validation) is
//!   reported in the log and as a `STATUSTEXT` at most every [`DROP_REPORT_PERIOD`] when it
//!   grew ("sim rx: 12 dropped, 3 refused"), and as `NAMED_VALUE_INT` `SIM_DROP` /
//!   `SIM_INVAL` (through the telemetry snapshot) whenever they move.

use super::{FlightComputer, Start};
use dobc::StepStatus;
use fcs::detector::FaultDetector;
use fcs::modes::FlightMode;
use fcs::params::Param;
use fcs::text::Text;
use link::gcs::Severity;
use link::{AutopilotLink, LinkError};
use std::time::{Duration, Instant};

/// A plant sending only samples older than the last one answered for this long has restarted.
pub const RESTART_AFTER: Duration = Duration::from_millis(100);
/// While no state arrives, the autopilot announces itself on the sim link this often.
pub const SILENT_ANNOUNCE_PERIOD: Duration = Duration::from_millis(100);
/// Sim-link drop reports (log and `STATUSTEXT`) come at most this often.
pub const DROP_REPORT_PERIOD: Duration = Duration::from_secs(10);
/// Lockstep: the plant's pace is measured over windows this long (wall clock).
pub const PACE_WINDOW: Duration = Duration::from_secs(1);
/// Lockstep: the slowest pace the loss limit is stretched for (a limit of 1000 × COM_SIM_LOSS_T).
const PACE_MIN: f64 = 1e-3;
/// The shortest wait [`FlightComputer::sim_watch`] hands out (the socket's timeout floor).
const MIN_WAIT: Duration = Duration::from_millis(1);

/// The sim-link health state of a [`FlightComputer`].
#[derive(Debug, Default)]
pub(crate) struct SimWatch {
    /// `sim_state_heard` is being called: liveness comes from it, not from `step`.
    heard_externally: bool,
    /// When the loss was reported (the link is lost since the last sample before it).
    lost_reported: Option<Instant>,
    /// Since when only older samples have come.
    older_since: Option<Instant>,
    /// Last announcement while silent.
    last_announce: Option<Instant>,
    /// AUTO.MISSION runs on sim time (lockstep).
    mission_on_sim_time: bool,
    /// Losses detected.
    losses: u64,
    /// Restarts detected.
    restarts: u64,
    /// Last drop report, and the counts it reported.
    last_drop_report: Option<Instant>,
    reported: (u64, u64),
    /// The latest (dropped, refused) counts, for the telemetry snapshot.
    pub(crate) counts: (u64, u64),
    /// Lockstep: the start of the current pace window (sim time [µs], wall clock).
    pace_window: Option<(u64, Instant)>,
    /// Lockstep: the plant's measured pace, sim s per wall s, in [PACE_MIN, 1]; 1 until measured.
    pace: Option<f64>,
}

impl SimWatch {
    /// True once the runner reports samples itself ([`FlightComputer::sim_state_heard`]).
    pub(crate) fn heard_externally(&self) -> bool {
        self.heard_externally
    }
}

impl FlightComputer {
    /// A state sample arrived from the plant (new, repeated or older: the plant is alive).
    pub fn sim_state_heard(&mut self) {
        let now = Instant::now();
        self.sim_watch.heard_externally = true;
        if let (Some(reported), Some(last)) =
            (self.sim_watch.lost_reported.take(), self.last_sample_at)
        {
            let silence = now.saturating_duration_since(last);
            eprintln!(
                "autopilot: sim link back after {:.3} s without state (lost reported {:.3} s ago)",
                silence.as_secs_f64(),
                now.saturating_duration_since(reported).as_secs_f64()
            );
            self.status(
                Severity::Info,
                &Text::format(format_args!(
                    "sim link back after {:.1} s",
                    silence.as_secs_f64()
                )),
            );
        }
        self.last_sample_at = Some(now);
    }

    /// The silence limit on the wall clock: `COM_SIM_LOSS_T`, divided in lockstep by the
    /// plant's pace when it runs slower than real time.
    fn sim_loss_limit(&self) -> Duration {
        let pace = self.sim_watch.pace.unwrap_or(1.0);
        Duration::from_secs_f64(self.params.f64(Param::COM_SIM_LOSS_T).max(0.0) / pace)
    }

    /// Lockstep: a new sample at sim time `time_usec` arrived; measures the plant's pace.
    pub fn lockstep_sample(&mut self, time_usec: u64) {
        let now = Instant::now();
        match self.sim_watch.pace_window {
            Some((t0, w0)) if time_usec >= t0 => {
                let wall = now.saturating_duration_since(w0);
                if wall >= PACE_WINDOW {
                    let sim_s = (time_usec - t0) as f64 * 1e-6;
                    let pace = (sim_s / wall.as_secs_f64()).clamp(PACE_MIN, 1.0);
                    self.sim_watch.pace = Some(pace);
                    self.sim_watch.pace_window = Some((time_usec, now));
                }
            }
            // First sample, or the plant's clock went back (a restart): a new window.
            _ => self.sim_watch.pace_window = Some((time_usec, now)),
        }
    }

    /// Watches the sim link (call it whenever waiting for or between samples): reports a loss
    /// once `COM_SIM_LOSS_T` passed without state, announces the autopilot on `link` while it
    /// is silent, reports drop counters. Returns how long the caller may block for the next
    /// sample: at most `max_wait`, and not past the loss deadline.
    pub fn sim_watch(
        &mut self,
        link: &mut AutopilotLink,
        max_wait: Duration,
    ) -> Result<Duration, LinkError> {
        let now = Instant::now();
        self.report_sim_drops(link, now);
        let Some(last) = self.last_sample_at else {
            return Ok(max_wait); // no state yet: not a loss (prearm says "no state yet")
        };
        let silence = now.saturating_duration_since(last);
        if silence >= SILENT_ANNOUNCE_PERIOD
            && self
                .sim_watch
                .last_announce
                .is_none_or(|t| now.saturating_duration_since(t) >= SILENT_ANNOUNCE_PERIOD)
        {
            link.send_heartbeat(self.armed(), self.custom_mode())?;
            self.sim_watch.last_announce = Some(now);
        }
        let limit = self.sim_loss_limit();
        if self.sim_watch.lost_reported.is_none() {
            if silence > limit {
                self.sim_watch.lost_reported = Some(now);
                self.sim_watch.losses += 1;
                let ms = silence.as_secs_f64() * 1e3;
                eprintln!(
                    "autopilot: sim link lost: no state from the plant for {ms:.1} ms (COM_SIM_LOSS_T = {} s); arming refused until it is back",
                    limit.as_secs_f64()
                );
                self.status(
                    Severity::Critical,
                    &Text::format(format_args!("sim link lost: no state for {ms:.0} ms")),
                );
                return Ok(max_wait);
            }
            // Wake up just after the deadline.
            let until = (limit - silence) + MIN_WAIT;
            return Ok(until.min(max_wait).max(MIN_WAIT));
        }
        Ok(max_wait.min(SILENT_ANNOUNCE_PERIOD).max(MIN_WAIT))
    }

    fn report_sim_drops(&mut self, link: &AutopilotLink, now: Instant) {
        let counts = (link.link_stats().dropped(), link.stats().refused);
        self.sim_watch.counts = counts;
        if counts == self.sim_watch.reported
            || self
                .sim_watch
                .last_drop_report
                .is_some_and(|t| now.saturating_duration_since(t) < DROP_REPORT_PERIOD)
        {
            return;
        }
        let (dropped, refused) = counts;
        let s = link.link_stats();
        eprintln!(
            "autopilot: sim link rx: {dropped} dropped at framing (garbage runs {}, bad crc {}, decode {}, unsupported {}, truncated {}), {refused} refused by validation",
            s.garbage_runs, s.bad_crc, s.decode_errors, s.unsupported, s.truncated
        );
        self.status(
            Severity::Warning,
            &Text::format(format_args!("sim rx: {dropped} dropped, {refused} refused")),
        );
        self.sim_watch.reported = counts;
        self.sim_watch.last_drop_report = Some(now);
    }

    /// A sample at `new_usec` arrived after one at `last_usec` was answered (call it for every
    /// sample: a newer one ends a run of older ones). True when the plant restarted (only
    /// older samples for [`RESTART_AFTER`]): the flight has been reset and the sample must be
    /// flown as the first of a new flight.
    pub fn plant_restarted(&mut self, new_usec: u64, last_usec: u64) -> bool {
        if new_usec >= last_usec {
            self.sim_watch.older_since = None;
            return false;
        }
        let now = Instant::now();
        let since = *self.sim_watch.older_since.get_or_insert(now);
        if now.saturating_duration_since(since) < RESTART_AFTER {
            return false;
        }
        self.sim_watch.older_since = None;
        self.sim_watch.restarts += 1;
        eprintln!(
            "autopilot: the plant restarted (samples at {} s after {} s for {} ms): new flight, parameters kept",
            link::sim::time_s(new_usec),
            link::sim::time_s(last_usec),
            RESTART_AFTER.as_millis()
        );
        self.reset_flight();
        self.status(
            Severity::Warning,
            &Text::from_str_truncated("plant restarted: new flight"),
        );
        true
    }

    /// Real time: true when a sample at `new_usec` replaces the latest one at `last_usec`:
    /// it is newer (or as new), or the plant restarted ([`FlightComputer::plant_restarted`]).
    /// Call it for every sample, so a newer one ends a run of older ones.
    pub fn newer_or_restarted(&mut self, new_usec: u64, last_usec: u64) -> bool {
        self.plant_restarted(new_usec, last_usec) || new_usec >= last_usec
    }

    /// Everything a flight builds up, back to start-up (parameters and links kept).
    fn reset_flight(&mut self) {
        self.fc = None;
        self.dobc = None;
        self.detector = FaultDetector::new();
        self.last_status = StepStatus::default();
        self.last_state = None;
        self.last_t_s = 0.0;
        self.last_mode = match self.start {
            Start::Mission => FlightMode::Mission,
            Start::Ground => FlightMode::AltCtl,
        };
        self.last_armed = self.start == Start::Mission;
    }

    /// Lockstep: AUTO.MISSION (a scenario run) flies the trajectory at the sim time, so an
    /// autopilot that starts while the plant is mid-run resumes the scenario where it is.
    pub fn fly_mission_on_sim_time(&mut self) {
        self.sim_watch.mission_on_sim_time = true;
    }

    /// The time AUTO.MISSION's trajectory starts from when the first step is at `t_s`.
    pub(crate) fn mission_epoch_s(&self, t_s: f64) -> f64 {
        if self.sim_watch.mission_on_sim_time {
            0.0
        } else {
            t_s
        }
    }

    /// Sim-link losses detected so far.
    pub fn sim_losses(&self) -> u64 {
        self.sim_watch.losses
    }

    /// Plant restarts detected so far.
    pub fn plant_restarts(&self) -> u64 {
        self.sim_watch.restarts
    }
}
