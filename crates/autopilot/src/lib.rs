//! # ftquad-autopilot — the fixed-rate DOBC loop as a process
//!
//! The autopilot flies a plant over the MAVLink sim link (`docs/sim-link.md`): state in
//! (`ODOMETRY`, or `HIL_STATE_QUATERNION` from PX4-style simulators), the paper's coordinates,
//! the fault observer and the composite (or plain backstepping) law, the vehicle's output
//! mapping, `HIL_ACTUATOR_CONTROLS` out. It never reads the plant's faults: its estimate comes
//! from the observer alone.
//!
//! - [`runner`]: the lockstep and real-time loops, GCS telemetry, failure forwarding.
//! - [`flight_log`]: the per-step CSV.
//! - [`flight_ulog`]: the flight as a PX4 ULog (`flight.ulg`).
//! - [`flight_computer`]: the flight computer with ground stations (`fcs` modes, shaper, detector,
//!   parameters; GCS requests in, telemetry out).

pub mod flight_computer;
pub mod flight_log;
pub mod flight_ulog;
pub mod runner;

pub use flight_computer::ControlStep;
pub use flight_log::{FLIGHT_LOG_COLUMNS, FlightLog, ModeColumns};
pub use flight_ulog::FlightUlog;
pub use runner::{Ending, Options, Summary, run};
