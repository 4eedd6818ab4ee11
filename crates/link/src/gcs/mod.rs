//! GCS links (autopilot ⇄ ground tools): QGroundControl, MAVProxy, pymavlink, MAVSDK.
//!
//! The contract is the GCS-links section of `docs/interface.md`; the user's view is
//! `docs/ground-station.md`.
//!
//! ```text
//!  ground tools ⇄ UDP ⇄ [hub: sockets, peer tables, .tlog]  (GCS thread, tokio)
//!                               │ frames            ▲ messages
//!                               ▼                   │
//!                         [core: GcsCore — protocol, streams, parameters]
//!                               │ Request           ▲ Snapshot, Event
//!                      ─────────┼── bounded, non-blocking channels ──────
//!                               ▼                   │
//!                         [ControlPort]  (control thread, lockstep, never blocks)
//! ```
//!
//! - [`core`]: the protocol without sockets — commands (each answered by `COMMAND_ACK`),
//!   parameters (over `fcs::params::ParamStore`), setpoints, `TIMESYNC`, and per-link stream
//!   scheduling on the autopilot clock. Unit-tested message by message.
//! - [`mission`]: the mission protocol (upload, download, clear, current item) over
//!   `fcs::mission`'s item checks.
//! - [`hub`]: the transport ([`Gcs::start`]), `udpin` peer tables, `.tlog` files, counters.
//! - [`port`]: [`ControlPort`], the control loop's end.
//! - [`types`]: what crosses between them, in the project's own types.
//! - [`encode`]: snapshot → telemetry messages (unit conversion at the boundary).
//! - [`streams`]: the stream table and default rates; [`mode`]: PX4 custom modes;
//!   [`persist`]: atomic parameter file, `.tlog` writer.
//!
//! Identity: system 1, component 1 (`MAV_COMP_ID_AUTOPILOT1`), MAVLink 2. Frames addressed to
//! another system or component are ignored; target 0 (broadcast) is accepted.

pub mod core;
pub mod encode;
mod ftp;
pub mod hub;
pub mod mission;
pub mod mode;
pub mod persist;
pub mod port;
pub mod report; // reliability: dropped-input reports
pub mod signing; // reliability: MAVLink 2 signing
pub mod streams;
pub mod types;

#[cfg(test)]
mod tests;

pub use self::core::{CoreConfig, Dest, Disposition, GcsCore, Output};
pub use encode::{
    FAULT_ESTIMATE_NAMES, RECOVERY_NAME, command_name, heartbeat, inject_failure_command_id,
    named_value_float,
};
pub use hub::{Gcs, GcsConfig, GcsCounters, LinkCounters, PeerTable};
pub use mode::{
    PX4_AUTO_SUB_MODE_LAND, PX4_AUTO_SUB_MODE_LOITER, PX4_AUTO_SUB_MODE_MISSION,
    PX4_AUTO_SUB_MODE_TAKEOFF, PX4_MAIN_MODE_ALTCTL, PX4_MAIN_MODE_AUTO, PX4_MAIN_MODE_OFFBOARD,
    Px4Mode, px4_custom_mode,
};
pub use persist::{ParamFileError, load_params, write_atomically};
pub use port::{ControlPort, Loopback};
pub use report::{InputTotals, summary_line};
pub use signing::{SigningKey, SigningKeyError};
pub use streams::{STREAMS, Stream, StreamDef};
pub use types::{
    Event, LandedState, Origin, RecoveryState, Request, Setpoint, Severity, Snapshot, SystemState,
    Ticket, VehicleCommand,
};
