//! # ftquad-link — the only crate that knows MAVLink
//!
//! - [`endpoint`]: connection strings (`udpin:`, `udpout:`, `tcpin:`, `tcpout:`).
//! - [`transport`]: [`BlockingLink`], the blocking socket the lockstep path runs on (one
//!   owned socket, one thread, receive deadlines, dropped bytes counted).
//! - [`sim`]: the sim link (PX4's simulator protocol): `ODOMETRY`, `HIL_STATE_QUATERNION`,
//!   `HIL_SENSOR`, `HIL_ACTUATOR_CONTROLS`, `MAV_CMD_INJECT_FAILURE`, and the two typed ends
//!   [`PlantLink`] and [`AutopilotLink`].
//! - [`gcs`]: the GCS links, on tokio in their own thread ([`gcs::Gcs`], [`gcs::ControlPort`]).
//!
//! Architecture invariant: no other crate names a MAVLink message; binaries talk to links in
//! the project's own types (`RigidState`, `SensorSample`, [`ActuatorCommand`],
//! [`FailureCommand`]).

pub mod endpoint;
pub mod error;
pub mod frame;
pub mod gcs;
pub mod sim;
pub mod transport;

pub use endpoint::{Endpoint, Scheme};
pub use error::{CodecError, CommandError, EndpointError, LinkError};
pub use sim::{
    ActuatorCommand, AutopilotIn, AutopilotLink, CommandOutcome, FailureCommand, GeoOrigin, Motors,
    PlantIn, PlantLink, SimStats, StateSample, StateSource,
};
pub use transport::{BlockingLink, LinkStats, Wait};

/// The `mavlink` crate, for tests and tools that must build raw frames.
pub use mavlink;
