//! The telemetry streams, their default rates, and the per-link scheduler that decides, on the
//! autopilot clock, which are due. `MAV_CMD_SET_MESSAGE_INTERVAL` changes a stream's interval
//! on the link it arrives on (as PX4 does per MAVLink instance).

use crate::error::CommandError;

/// One telemetry stream. `NamedValueFloat` is the fault estimate `DF1`…`DF4` (all four each
/// period).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// `ATTITUDE` (30).
    Attitude,
    /// `ATTITUDE_QUATERNION` (31).
    AttitudeQuaternion,
    /// `ATTITUDE_TARGET` (83).
    AttitudeTarget,
    /// `LOCAL_POSITION_NED` (32).
    LocalPositionNed,
    /// `GLOBAL_POSITION_INT` (33).
    GlobalPositionInt,
    /// `POSITION_TARGET_LOCAL_NED` (85).
    PositionTargetLocalNed,
    /// `SYS_STATUS` (1).
    SysStatus,
    /// `EXTENDED_SYS_STATE` (245).
    ExtendedSysState,
    /// `ACTUATOR_OUTPUT_STATUS` (375): commanded forces [N].
    ActuatorOutputStatus,
    /// `NAMED_VALUE_FLOAT` (251) `DF1`…`DF4`: ΔF̂ [N].
    FaultEstimate,
    /// `HOME_POSITION` (242).
    HomePosition,
}

/// A stream's declaration: MAVLink message id and name, and its default interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamDef {
    /// The stream.
    pub stream: Stream,
    /// MAVLink message id.
    pub message_id: u32,
    /// MAVLink message name.
    pub name: &'static str,
    /// Default interval [µs] on the autopilot clock; `None` = off by default (on request).
    pub default_interval_us: Option<u64>,
}

const fn hz(rate: u64) -> Option<u64> {
    Some(1_000_000 / rate)
}

/// Every stream with its default rate (documented in `docs/ground-station.md`; a test there
/// checks the table matches).
pub const STREAMS: [StreamDef; 11] = [
    StreamDef {
        stream: Stream::Attitude,
        message_id: 30,
        name: "ATTITUDE",
        default_interval_us: hz(20),
    },
    StreamDef {
        stream: Stream::AttitudeQuaternion,
        message_id: 31,
        name: "ATTITUDE_QUATERNION",
        default_interval_us: hz(20),
    },
    StreamDef {
        stream: Stream::AttitudeTarget,
        message_id: 83,
        name: "ATTITUDE_TARGET",
        default_interval_us: hz(10),
    },
    StreamDef {
        stream: Stream::LocalPositionNed,
        message_id: 32,
        name: "LOCAL_POSITION_NED",
        default_interval_us: hz(10),
    },
    StreamDef {
        stream: Stream::GlobalPositionInt,
        message_id: 33,
        name: "GLOBAL_POSITION_INT",
        default_interval_us: hz(10),
    },
    StreamDef {
        stream: Stream::PositionTargetLocalNed,
        message_id: 85,
        name: "POSITION_TARGET_LOCAL_NED",
        default_interval_us: hz(10),
    },
    StreamDef {
        stream: Stream::SysStatus,
        message_id: 1,
        name: "SYS_STATUS",
        default_interval_us: hz(2),
    },
    StreamDef {
        stream: Stream::ExtendedSysState,
        message_id: 245,
        name: "EXTENDED_SYS_STATE",
        default_interval_us: hz(2),
    },
    StreamDef {
        stream: Stream::ActuatorOutputStatus,
        message_id: 375,
        name: "ACTUATOR_OUTPUT_STATUS",
        default_interval_us: hz(10),
    },
    StreamDef {
        stream: Stream::FaultEstimate,
        message_id: 251,
        name: "NAMED_VALUE_FLOAT",
        default_interval_us: hz(50),
    },
    StreamDef {
        stream: Stream::HomePosition,
        message_id: 242,
        name: "HOME_POSITION",
        default_interval_us: Some(2_000_000),
    },
];

/// Shortest interval a stream may be set to [µs] (1 kHz; a stream cannot go faster than the
/// control loop publishes snapshots anyway).
pub const MIN_INTERVAL_US: u64 = 1_000;
/// Longest interval accepted [µs] (one hour).
pub const MAX_INTERVAL_US: u64 = 3_600_000_000;

/// The declaration of the stream carrying MAVLink message `message_id`.
pub fn stream_of_message(message_id: u32) -> Option<&'static StreamDef> {
    STREAMS.iter().find(|d| d.message_id == message_id)
}

/// What a `MAV_CMD_SET_MESSAGE_INTERVAL` param2 asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalRequest {
    /// −1: stop the stream.
    Disable,
    /// 0: back to the default.
    Default,
    /// An interval [µs].
    Every(u64),
}

impl IntervalRequest {
    /// Decodes param2 (µs; −1 disables, 0 restores the default). Non-finite, fractional,
    /// other negative values, and intervals outside [`MIN_INTERVAL_US`]..[`MAX_INTERVAL_US`]
    /// are refused.
    pub fn from_param(interval_us: f32) -> Result<Self, CommandError> {
        if !interval_us.is_finite() {
            return Err(CommandError::Denied(format!(
                "interval {interval_us} µs is not finite"
            )));
        }
        if interval_us == -1.0 {
            return Ok(Self::Disable);
        }
        if interval_us == 0.0 {
            return Ok(Self::Default);
        }
        let us = f64::from(interval_us).round();
        if us < MIN_INTERVAL_US as f64 || us > MAX_INTERVAL_US as f64 {
            return Err(CommandError::Denied(format!(
                "interval {interval_us} µs: expected -1 (off), 0 (default) or {MIN_INTERVAL_US}..{MAX_INTERVAL_US} µs"
            )));
        }
        Ok(Self::Every(us as u64))
    }
}

/// Per-link stream scheduler on the autopilot clock. A stream with interval T is sent at the
/// first snapshot at or after each multiple of T after it was (re)started; missed periods are
/// not sent twice (a stalled clock does not cause a burst).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Scheduler {
    interval_us: [Option<u64>; STREAMS.len()],
    next_due_us: [Option<u64>; STREAMS.len()],
}

impl Default for Scheduler {
    fn default() -> Self {
        Self::new()
    }
}

impl Scheduler {
    /// Every stream at its default rate.
    pub fn new() -> Self {
        Self {
            interval_us: std::array::from_fn(|i| STREAMS[i].default_interval_us),
            next_due_us: [None; STREAMS.len()],
        }
    }

    fn index(stream: Stream) -> usize {
        STREAMS.iter().position(|d| d.stream == stream).unwrap_or(0)
    }

    /// The interval of `stream` [µs], `None` when off.
    pub fn interval_us(&self, stream: Stream) -> Option<u64> {
        self.interval_us[Self::index(stream)]
    }

    /// Applies a `SET_MESSAGE_INTERVAL` to `stream`. The stream restarts: its next message
    /// goes out with the next snapshot.
    pub fn set(&mut self, stream: Stream, request: IntervalRequest) {
        let i = Self::index(stream);
        self.interval_us[i] = match request {
            IntervalRequest::Disable => None,
            IntervalRequest::Default => STREAMS[i].default_interval_us,
            IntervalRequest::Every(us) => Some(us),
        };
        self.next_due_us[i] = None;
    }

    /// The shortest interval of any enabled stream [µs]: how often the control loop needs to
    /// publish snapshots for this link.
    pub fn shortest_interval_us(&self) -> Option<u64> {
        self.interval_us.iter().flatten().copied().min()
    }

    /// Which streams are due at autopilot time `time_us`; marks them sent. Calls `f` for each,
    /// in table order. A clock that went backwards (a restarted plant) restarts every stream.
    pub fn due(&mut self, time_us: u64, mut f: impl FnMut(Stream)) {
        for (i, def) in STREAMS.iter().enumerate() {
            let Some(interval) = self.interval_us[i] else {
                continue;
            };
            let due = match self.next_due_us[i] {
                None => true,
                Some(next) => time_us >= next || next > time_us.saturating_add(interval),
            };
            if !due {
                continue;
            }
            // Keep the phase when on time; resynchronise after a stall or a jump.
            let next = match self.next_due_us[i] {
                Some(next) if time_us >= next && time_us - next < interval => next + interval,
                _ => time_us + interval,
            };
            self.next_due_us[i] = Some(next);
            f(def.stream);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(s: &mut Scheduler, stream: Stream, from_us: u64, to_us: u64, step_us: u64) -> usize {
        let mut n = 0;
        let mut t = from_us;
        while t < to_us {
            s.due(t, |x| n += usize::from(x == stream));
            t += step_us;
        }
        n
    }

    #[test]
    fn default_rates_are_kept_on_average_whatever_the_snapshot_period() {
        for step_us in [1_000, 7_000, 20_000] {
            let mut s = Scheduler::new();
            // 10 s of autopilot time: ATTITUDE at 20 Hz gives 200 (±1 for the phase of the
            // quantisation), DF at 50 Hz 500 when snapshots come at least that often.
            let n = count(&mut s, Stream::Attitude, 0, 10_000_000, step_us);
            assert!((199..=201).contains(&n), "step {step_us} µs: {n}");
            let mut s = Scheduler::new();
            let n = count(&mut s, Stream::FaultEstimate, 0, 10_000_000, step_us);
            let expect = if step_us <= 20_000 {
                500
            } else {
                10_000_000 / step_us as usize
            };
            assert!(n.abs_diff(expect) <= 1, "step {step_us} µs: {n}");
        }
    }

    #[test]
    fn set_interval_changes_rate_disable_stops_default_restores() {
        let mut s = Scheduler::new();
        s.set(Stream::Attitude, IntervalRequest::Every(10_000));
        assert_eq!(count(&mut s, Stream::Attitude, 0, 1_000_000, 1_000), 100);
        s.set(Stream::Attitude, IntervalRequest::Disable);
        assert_eq!(
            count(&mut s, Stream::Attitude, 1_000_000, 2_000_000, 1_000),
            0
        );
        s.set(Stream::Attitude, IntervalRequest::Default);
        assert_eq!(
            count(&mut s, Stream::Attitude, 2_000_000, 3_000_000, 1_000),
            20
        );
        assert_eq!(s.shortest_interval_us(), Some(20_000));
    }

    #[test]
    fn a_stalled_clock_sends_once_not_a_burst_and_a_clock_reset_restarts() {
        let mut s = Scheduler::new();
        assert_eq!(count(&mut s, Stream::Attitude, 0, 100_000, 1_000), 2);
        // 5 s with no snapshots, then one: one message, not 100.
        assert_eq!(
            count(&mut s, Stream::Attitude, 5_100_000, 5_101_000, 1_000),
            1
        );
        // Plant restarted: time back to 0; the stream goes on.
        assert_eq!(count(&mut s, Stream::Attitude, 0, 100_000, 1_000), 2);
    }

    #[test]
    fn interval_requests_are_validated() {
        assert_eq!(
            IntervalRequest::from_param(-1.0).unwrap(),
            IntervalRequest::Disable
        );
        assert_eq!(
            IntervalRequest::from_param(0.0).unwrap(),
            IntervalRequest::Default
        );
        assert_eq!(
            IntervalRequest::from_param(100_000.0).unwrap(),
            IntervalRequest::Every(100_000)
        );
        for bad in [f32::NAN, f32::INFINITY, -2.0, 10.0, 1e12] {
            assert!(IntervalRequest::from_param(bad).is_err(), "{bad}");
        }
    }
}
