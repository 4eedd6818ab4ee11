//! # ftquad-plant-sim — the physics server of the two-process SIL
//!
//! Serves the sim link (`docs/sim-link.md`): loads the scenario's vehicle, plant model,
//! initial state, faults and sensor noise, sends the state (`ODOMETRY`) and `HIL_SENSOR` each
//! step stamped with sim time, applies the `HIL_ACTUATOR_CONTROLS` it receives (through the
//! scenario's output mapping), applies forwarded `MAV_CMD_INJECT_FAILURE`s, and writes the
//! per-step truth log. [`server`] has the loops, [`truth_log`] the log.

pub mod server;
pub mod truth_log;

pub use server::{Ending, Options, Summary, run};
pub use truth_log::{TRUTH_LOG_COLUMNS, TruthLog, TruthRow, TruthUlog};
