//! The flight as a PX4 ULog (`flight.ulg`): the topics of `ulog::schema::FLIGHT_TOPICS`,
//! the parameter table in the header, STATUSTEXT as logged strings.
//!
//! Rates: the `dobc_*` topics at every control step; PX4's topics at about
//! `schema::PX4_TOPIC_RATE_HZ`; `vehicle_status` and `failure_detector_status` at about
//! `schema::STATUS_RATE_HZ` and at every change. Records are handed to the file every 0.1 s of
//! autopilot time (and a sync record written every second), whole: a log cut by SIGKILL reads
//! up to the last hand-over. Nothing allocates per step. The autopilot writes through
//! [`BackgroundFile`], so the file system is off the control path.

use crate::flight_computer::ControlStep;
use crate::flight_log::ModeColumns;
use dobc::kinematics::RigidState;
use fcs::params::ParamStore;
use link::gcs::Severity;
use link::sim::time_usec;
use plant::sensors::SensorSample;
use std::io::Write;
use ulog::schema::{self, decimation};
use ulog::{Level, MsgId, WriteError, Writer};

/// Subscription ids, in `FLIGHT_TOPICS` order.
#[derive(Debug, Clone, Copy)]
struct Ids {
    state: MsgId,
    reference: MsgId,
    observer: MsgId,
    control: MsgId,
    attitude: MsgId,
    local_position: MsgId,
    attitude_setpoint: MsgId,
    local_position_setpoint: MsgId,
    motors: MsgId,
    sensors: MsgId,
    status: MsgId,
    failure_detector: MsgId,
    position: MsgId,
}

/// What the flight computer's status looked like when last logged.
type StatusKey = (bool, u8, u8, bool, [bool; 4]);

/// A `flight.ulg` writer.
#[derive(Debug)]
pub struct FlightUlog<W: Write> {
    w: Writer<W>,
    ids: Ids,
    force_max_n: f64,
    steps: u64,
    px4_every: u64,
    status_every: u64,
    flush_every: u64,
    sync_every: u64,
    last_status: Option<StatusKey>,
    sensor_dt_us: u32,
    last_sensor_us: Option<u64>,
}

/// PX4's `nav_state` for a PX4 (main, sub) custom mode.
pub fn nav_state(main: u8, sub: u8) -> u8 {
    match (main, sub) {
        (1, _) => 0,  // MANUAL
        (2, _) => 1,  // ALTCTL
        (3, _) => 2,  // POSCTL
        (4, 2) => 17, // AUTO.TAKEOFF
        (4, 3) => 4,  // AUTO.LOITER
        (4, 4) => 3,  // AUTO.MISSION
        (4, 5) => 5,  // AUTO.RTL
        (4, 6) => 18, // AUTO.LAND
        (6, _) => 14, // OFFBOARD
        (7, _) => 15, // STABILIZED
        _ => 0,
    }
}

fn level(s: Severity) -> Level {
    match s {
        Severity::Emergency => Level::Emergency,
        Severity::Alert => Level::Alert,
        Severity::Critical => Level::Critical,
        Severity::Error => Level::Error,
        Severity::Warning => Level::Warning,
        Severity::Notice => Level::Notice,
        Severity::Info => Level::Info,
        Severity::Debug => Level::Debug,
    }
}

/// ZYX Euler angles → quaternion (w, x, y, z), body FRD → NED.
fn euler_to_q(phi: f64, theta: f64, psi: f64) -> [f64; 4] {
    let (sr, cr) = (phi / 2.0).sin_cos();
    let (sp, cp) = (theta / 2.0).sin_cos();
    let (sy, cy) = (psi / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

impl<W: Write> FlightUlog<W> {
    /// Writes the header: info (`sys_name`, `ver_sw`, the scenario), every parameter of
    /// `params`, the formats and subscriptions. `rate_hz` is the control rate,
    /// `force_max_n` the rotors' limit (for the normalised thrust setpoint).
    pub fn new(
        out: W,
        scenario: &str,
        rate_hz: f64,
        force_max_n: f64,
        params: &ParamStore,
    ) -> Result<Self, WriteError> {
        let mut w = Writer::new(out, 0)?;
        w.info("sys_name", "ftquad")?;
        w.info("ver_sw", env!("CARGO_PKG_VERSION"))?;
        w.info("sys_toolchain", "rust")?;
        w.info("ftquad_scenario", scenario)?;
        w.info_u32("ftquad_rate_hz", rate_hz.round() as u32)?;
        for (_, def, value) in params.iter() {
            if def.is_integer() {
                w.param_i32(def.name, value as i32)?;
            } else {
                w.param_f32(def.name, value)?;
            }
        }
        for f in schema::FLIGHT_TOPICS {
            w.format(f)?;
        }
        let mut sub = |f: &ulog::Format| w.subscribe(f.name, 0);
        let ids = Ids {
            state: sub(&schema::DOBC_STATE)?,
            reference: sub(&schema::DOBC_REFERENCE)?,
            observer: sub(&schema::DOBC_OBSERVER)?,
            control: sub(&schema::DOBC_CONTROL)?,
            attitude: sub(&schema::VEHICLE_ATTITUDE)?,
            local_position: sub(&schema::VEHICLE_LOCAL_POSITION)?,
            attitude_setpoint: sub(&schema::VEHICLE_ATTITUDE_SETPOINT)?,
            local_position_setpoint: sub(&schema::VEHICLE_LOCAL_POSITION_SETPOINT)?,
            motors: sub(&schema::ACTUATOR_MOTORS)?,
            sensors: sub(&schema::SENSOR_COMBINED)?,
            status: sub(&schema::VEHICLE_STATUS)?,
            failure_detector: sub(&schema::FAILURE_DETECTOR_STATUS)?,
            position: sub(&schema::DOBC_POSITION)?,
        };
        w.flush()?;
        Ok(Self {
            w,
            ids,
            force_max_n,
            steps: 0,
            px4_every: decimation(rate_hz, schema::PX4_TOPIC_RATE_HZ),
            status_every: decimation(rate_hz, schema::STATUS_RATE_HZ),
            flush_every: decimation(rate_hz, 10.0),
            sync_every: decimation(rate_hz, 1.0),
            last_status: None,
            sensor_dt_us: (1e6 / rate_hz).round() as u32,
            last_sensor_us: None,
        })
    }

    /// Logs one control step: `step` computed from `state` (received with sim time
    /// `state_t_us`), in `mode`, with the detector's per-motor flags `flagged`.
    pub fn step(
        &mut self,
        step: &ControlStep,
        state: &RigidState,
        state_t_us: u64,
        mode: ModeColumns,
        flagged: [bool; 4],
    ) -> Result<(), WriteError> {
        let t = time_usec(step.t_s);
        let (ids, k) = (self.ids, self.steps);
        let st = &step.status;
        let r = &step.reference;
        let w = &mut self.w;
        // Disarmed (on the ground, waiting for a ground station) only the status topics are
        // logged, as PX4 logs from arming: an idle `sil up` does not grow its log at 1 kHz.
        if step.armed {
            w.data(ids.state, |e| {
                e.u64(t)
                    .u64(state_t_us)
                    .f64s(step.state.xi1.as_slice())
                    .f64s(step.state.xi2.as_slice());
            })?;
            w.data(ids.reference, |e| {
                e.u64(t)
                    .f64s(r.pos.as_slice())
                    .f64s(r.vel.as_slice())
                    .f64s(r.acc.as_slice());
            })?;
            w.data(ids.observer, |e| {
                e.u64(t)
                    .f64s(st.df_hat.as_slice())
                    .f64s(st.s1.as_slice())
                    .f64s(st.s2.as_slice())
                    .bools(&st.saturated)
                    .bool(st.input_rejected)
                    .bools(&flagged);
            })?;
            w.data(ids.control, |e| {
                e.u64(t)
                    .f64s(st.force_n.as_slice())
                    .f64s(st.force_demand_n.as_slice())
                    .f32s(&step.controls)
                    .bool(step.armed);
            })?;
            if let Some(p) = &step.position {
                let hr = &p.reference;
                let index = |i: Option<usize>| i.map_or(-1, |i| i32::try_from(i).unwrap_or(-1));
                w.data(ids.position, |e| {
                    e.u64(t)
                        .f64s(&p.pos_ne_m)
                        .f64s(&p.vel_ne_m_s)
                        .f64s(&hr.pos_ne_m)
                        .f64s(&hr.vel_ne_m_s)
                        .f64s(&hr.acc_ne_m_s2)
                        .i32(index(p.target))
                        .i32(index(p.reached))
                        .bool(p.complete)
                        .f64(p.cross_track_m.unwrap_or(f64::NAN))
                        .bool(p.tilt_limited);
                })?;
            }
            if k % self.px4_every == 0 {
                let q = state.attitude;
                let (p, v) = (state.position_ned_m, state.velocity_ned_m_s);
                w.data(ids.attitude, |e| {
                    e.u64(t).u64(state_t_us).f32s(&[q.w, q.i, q.j, q.k]);
                })?;
                w.data(ids.local_position, |e| {
                    e.u64(t).u64(state_t_us).bools(&[true; 4]).f32s(&[
                        p.x,
                        p.y,
                        p.z,
                        v.x,
                        v.y,
                        v.z,
                        step.state.xi1[2],
                    ]);
                })?;
                let qd = euler_to_q(r.pos[0], r.pos[1], r.pos[2]);
                let thrust = -st.force_n.sum() / (4.0 * self.force_max_n);
                w.data(ids.attitude_setpoint, |e| {
                    e.u64(t)
                        .f32s(&[r.pos[0], r.pos[1], r.pos[2]])
                        .f32s(&qd)
                        .f32s(&[0.0, 0.0, thrust]);
                })?;
                let nan = f64::NAN;
                // The horizontal reference when the position loop flew, else not controlled.
                let (xy, vxy, axy) = step.position.map_or(([nan; 2], [nan; 2], [nan; 2]), |p| {
                    let hr = p.reference;
                    (hr.pos_ne_m, hr.vel_ne_m_s, hr.acc_ne_m_s2)
                });
                w.data(ids.local_position_setpoint, |e| {
                    e.u64(t).f32s(&[
                        xy[0], xy[1], -r.pos[3], vxy[0], vxy[1], -r.vel[3], axy[0], axy[1],
                        -r.acc[3], r.pos[2], r.vel[2],
                    ]);
                })?;
                w.data(ids.motors, |e| {
                    e.u64(t).u64(state_t_us).u16(0).f32s(&step.controls);
                    for _ in 4..12 {
                        e.f32(f32::NAN);
                    }
                })?;
            }
        }
        let key: StatusKey = (
            step.armed,
            mode.px4_main_mode,
            mode.px4_sub_mode,
            mode.dobc_en,
            flagged,
        );
        if k % self.status_every == 0 || self.last_status != Some(key) {
            self.last_status = Some(key);
            w.data(ids.status, |e| {
                e.u64(t)
                    .u8(if step.armed { 2 } else { 1 })
                    .u8(nav_state(mode.px4_main_mode, mode.px4_sub_mode))
                    .u8(mode.px4_main_mode)
                    .u8(mode.px4_sub_mode)
                    .bool(mode.dobc_en);
            })?;
            let mask = flagged
                .iter()
                .enumerate()
                .fold(0u16, |m, (i, f)| m | (u16::from(*f) << i));
            w.data(ids.failure_detector, |e| {
                e.u64(t)
                    .bools(&[false, false, false])
                    .bool(mask != 0)
                    .u16(mask);
            })?;
        }
        self.steps += 1;
        if self.steps % self.sync_every == 0 {
            self.w.sync()?;
        }
        if self.steps % self.flush_every == 0 {
            self.w.flush()?;
        }
        Ok(())
    }

    /// Logs a `HIL_SENSOR` sample (callers pass those that arrive when
    /// [`FlightUlog::px4_topics_due`]); a resent sample (same time or older) is skipped.
    pub fn sensors(&mut self, s: &SensorSample) -> Result<(), WriteError> {
        let t_us = time_usec(s.time_s);
        if self.last_sensor_us.is_some_and(|last| t_us <= last) {
            return Ok(());
        }
        self.last_sensor_us = Some(t_us);
        let (g, a) = (s.gyro_frd_rad_s, s.accel_frd_m_s2);
        let dt = self.sensor_dt_us;
        self.w.data(self.ids.sensors, |e| {
            e.u64(t_us)
                .f32s(&[g.x, g.y, g.z])
                .u32(dt)
                .i32(0)
                .f32s(&[a.x, a.y, a.z])
                .u32(dt);
        })
    }

    /// True when the next control step logs PX4's topics (callers log sensors then).
    pub fn px4_topics_due(&self) -> bool {
        self.steps % self.px4_every == 0
    }

    /// A STATUSTEXT as a logged string.
    pub fn statustext(
        &mut self,
        t_us: u64,
        severity: Severity,
        text: &str,
    ) -> Result<(), WriteError> {
        self.w.log(level(severity), t_us, text)
    }

    /// A parameter changed in flight.
    pub fn param_changed(
        &mut self,
        name: &str,
        value: f32,
        integer: bool,
    ) -> Result<(), WriteError> {
        if integer {
            self.w.param_i32(name, value as i32)
        } else {
            self.w.param_f32(name, value)
        }
    }

    /// Hands every record to the file and flushes it.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.w.flush()
    }

    /// Flushes and returns the output.
    pub fn into_inner(self) -> Result<W, WriteError> {
        self.w.into_inner()
    }
}

/// A file written by a thread of its own: [`Write::write`] copies the bytes into a recycled
/// buffer and hands it over, so the control loop never waits on the file system. The ULog
/// writer hands over whole records only, and the thread writes each buffer with one
/// `write_all`, in order, so the file still ends on a record boundary if the process dies.
#[derive(Debug)]
pub struct BackgroundFile {
    tx: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    free: std::sync::mpsc::Receiver<Vec<u8>>,
    thread: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

/// Buffers in flight between the loop and the writer thread (each the size of one hand-over,
/// 64 KiB): with four, the loop waits only if the disk is 0.4 s of flight behind.
const BACKGROUND_BUFFERS: usize = 4;

impl BackgroundFile {
    /// Starts the writer thread on `file`.
    pub fn new(mut file: std::fs::File) -> std::io::Result<Self> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<u8>>(BACKGROUND_BUFFERS);
        let (free_tx, free) = std::sync::mpsc::sync_channel::<Vec<u8>>(BACKGROUND_BUFFERS);
        for _ in 0..BACKGROUND_BUFFERS {
            let _ = free_tx.try_send(Vec::with_capacity(ulog::DEFAULT_BUFFER));
        }
        let thread = std::thread::Builder::new()
            .name("flight-ulog".into())
            .spawn(move || {
                for buf in rx {
                    file.write_all(&buf)?;
                    let _ = free_tx.try_send(buf);
                }
                file.flush()
            })?;
        Ok(Self {
            tx: Some(tx),
            free,
            thread: Some(thread),
        })
    }

    /// Waits until everything handed over is written; the first write error, if any.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.stop()
    }

    fn stop(&mut self) -> std::io::Result<()> {
        self.tx.take();
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(std::io::Error::other("the flight ULog thread panicked")),
            None => Ok(()),
        }
    }
}

impl Write for BackgroundFile {
    fn write(&mut self, data: &[u8]) -> std::io::Result<usize> {
        let tx = self
            .tx
            .as_ref()
            .ok_or_else(|| std::io::Error::other("flight ULog already finished"))?;
        // A recycled buffer when the thread has returned one (always, unless the disk lags).
        let mut buf = self
            .free
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(data.len()));
        buf.clear();
        buf.extend_from_slice(data);
        if tx.send(buf).is_err() {
            // The thread stopped on a write error: report it.
            return Err(self
                .stop()
                .err()
                .unwrap_or_else(|| std::io::Error::other("the flight ULog thread stopped")));
        }
        Ok(data.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(()) // handed over; the thread writes it next
    }
}

impl Drop for BackgroundFile {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}
