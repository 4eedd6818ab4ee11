//! Typed errors of the link layer: one enum per concern, each saying what and where.

use mavlink::dialects::common::MavResult;
use std::io;

/// A connection string that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    /// The string is not `udpin:`/`udpout:`/`tcpin:`/`tcpout:` followed by `HOST:PORT`.
    #[error("connection string `{url}`: {reason}")]
    Invalid {
        /// The string as given.
        url: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The host part does not resolve.
    #[error("connection string `{url}`: cannot resolve `{address}`: {source}")]
    Resolve {
        /// The string as given.
        url: String,
        /// The `HOST:PORT` part.
        address: String,
        /// The resolver's error.
        #[source]
        source: io::Error,
    },
}

/// A transport failure on an open link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A socket operation failed.
    #[error("{endpoint}: {op} failed: {source}")]
    Io {
        /// The link's connection string.
        endpoint: String,
        /// What was being done (`bind`, `send`, `recv`, …).
        op: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// A TCP peer closed the connection.
    #[error("{endpoint}: the peer closed the connection")]
    Closed {
        /// The link's connection string.
        endpoint: String,
    },
    /// The mission given at start (`GcsConfig::mission`) was refused by the mission protocol.
    #[error("mission refused: {reason}")]
    MissionRefused {
        /// The item and why (the protocol's STATUSTEXT).
        reason: String,
    },
}

/// A sim-link message whose content is refused (it is dropped and counted, the last good value
/// is kept).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// A field that must be finite is NaN or infinite.
    #[error("{message}: field `{field}` is not finite ({value})")]
    NonFinite {
        /// MAVLink message name.
        message: &'static str,
        /// Field name as in the MAVLink definition.
        field: &'static str,
        /// The value received.
        value: f64,
    },
    /// A field is outside the range the protocol allows.
    #[error("{message}: field `{field}` = {value} is outside {range}")]
    OutOfRange {
        /// MAVLink message name.
        message: &'static str,
        /// Field name.
        field: &'static str,
        /// The value received.
        value: f64,
        /// The allowed range, for the message.
        range: &'static str,
    },
    /// The attitude quaternion is not a rotation (norm far from 1).
    #[error("{message}: attitude quaternion has norm {norm}, expected 1")]
    BadQuaternion {
        /// MAVLink message name.
        message: &'static str,
        /// Its norm.
        norm: f64,
    },
    /// A frame of reference this link does not interpret.
    #[error("{message}: `{field}` = {frame} is not supported (expected {expected})")]
    UnsupportedFrame {
        /// MAVLink message name.
        message: &'static str,
        /// `frame_id` or `child_frame_id`.
        field: &'static str,
        /// The frame received.
        frame: String,
        /// What is accepted.
        expected: &'static str,
    },
}

/// Why a `COMMAND_LONG` is not carried out; maps to the `COMMAND_ACK` result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The command or this variant of it is not supported (`MAV_RESULT_UNSUPPORTED`).
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// Supported, but a parameter is invalid (`MAV_RESULT_DENIED`).
    #[error("denied: {0}")]
    Denied(String),
}

impl CommandError {
    /// The `COMMAND_ACK` result this error answers with.
    pub fn result(&self) -> MavResult {
        match self {
            CommandError::Unsupported(_) => MavResult::MAV_RESULT_UNSUPPORTED,
            CommandError::Denied(_) => MavResult::MAV_RESULT_DENIED,
        }
    }
}
