//! The GCS protocol, without sockets: a received message becomes answers, requests for the
//! control loop, or nothing; a snapshot becomes the telemetry that is due on each link. The
//! transport ([`super::hub`]) only moves bytes; everything that can be decided from the
//! message and the last snapshot is decided here, and unit-tested.

use super::encode::{self, CommFigures};
use super::mode::Px4Mode;
use super::streams::{IntervalRequest, STREAMS, Scheduler, stream_of_message};
use super::types::{Event, Origin, Request, Setpoint, Severity, Snapshot, Ticket, VehicleCommand};
use crate::error::CommandError;
use crate::sim::{AUTOPILOT_COMPONENT_ID, FailureCommand, GeoOrigin, SYSTEM_ID};
use fcs::params::{PARAMS, ParamStore};
use mavlink::dialects::common::{
    AttitudeTargetTypemask, COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA,
    MESSAGE_INTERVAL_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_REQUEST_INT_DATA, MavCmd,
    MavFrame, MavMessage, MavMissionResult, MavMissionType, MavModeFlag, MavParamType, MavResult,
    PARAM_VALUE_DATA, PositionTargetTypemask, SET_ATTITUDE_TARGET_DATA,
    SET_POSITION_TARGET_GLOBAL_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA, TIMESYNC_DATA,
};
use mavlink::{MavHeader, Message};
use nalgebra::{Quaternion, UnitQuaternion};
use num_traits::FromPrimitive;
use std::net::SocketAddr;

/// PX4's magic number in param2 of `MAV_CMD_COMPONENT_ARM_DISARM`: skip the checks.
pub const FORCE_ARM_MAGIC: f32 = 21196.0;
/// Largest deviation of a setpoint quaternion's norm from 1 that is renormalised (senders
/// compute them in f32; 1e-2 leaves room) rather than refused.
pub const SETPOINT_QUATERNION_TOLERANCE: f64 = 1e-2;
/// Refusal texts of one kind are sent at most this often, autopilot clock [µs] (a flood of bad
/// setpoints must not become a flood of `STATUSTEXT`).
pub const REFUSAL_TEXT_INTERVAL_US: u64 = 1_000_000;

/// Where a message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// One peer of one link (the sender of a request).
    Peer {
        /// Link index.
        link: usize,
        /// Peer address.
        peer: SocketAddr,
    },
    /// Every peer of one link.
    Link(usize),
    /// Every peer of every link.
    All,
}

/// What handling an input produced.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send a message.
    Send(Dest, MavMessage),
    /// Hand a request to the control loop.
    Request(Request),
    /// Parameters changed: persist this text (`fcs::params::ParamStore::to_text`).
    PersistParams(String),
    /// A `COMMAND_ACK` for a command id this dialect has no name for (the `mavlink` crate's
    /// `MavCmd` cannot hold it, so the transport writes the id into the frame itself).
    SendRawAck(Dest, RawAck),
}

/// A `COMMAND_ACK` by number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawAck {
    /// The command id as received.
    pub command: u16,
    /// The result.
    pub result: MavResult,
    /// The sender, addressed by the answer.
    pub target_system: u8,
    /// The sender's component.
    pub target_component: u8,
}

impl RawAck {
    /// The frame bytes (MAVLink 2) of this answer, from system 1 component 1 with `sequence`.
    pub fn encode(&self, sequence: u8) -> Vec<u8> {
        // Encode with a placeholder command, then write the real id into the payload
        // (`command` is the first field, little-endian) and recompute the checksum. The
        // result byte after it is never zero for a refusal, so MAVLink 2's trailing-zero
        // truncation keeps both bytes of the id.
        let placeholder = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            result: self.result,
            progress: 0,
            result_param2: 0,
            target_system: self.target_system,
            target_component: self.target_component,
        });
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        let header = MavHeader {
            system_id: u32::from(SYSTEM_ID),
            component_id: AUTOPILOT_COMPONENT_ID,
            sequence,
        };
        raw.serialize_message(header, &placeholder);
        let mut bytes = raw.raw_bytes().to_vec();
        const PAYLOAD: usize = 10;
        let len = usize::from(bytes[1]);
        if len >= 2 {
            bytes[PAYLOAD..PAYLOAD + 2].copy_from_slice(&self.command.to_le_bytes());
            let crc = mavlink::calculate_crc(&bytes[1..PAYLOAD + len], MavMessage::extra_crc(77));
            bytes[PAYLOAD + len..PAYLOAD + len + 2].copy_from_slice(&crc.to_le_bytes());
        }
        bytes
    }
}

/// How an incoming message was classified (for counters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Disposition {
    /// Handled (answered, forwarded or applied).
    Handled,
    /// Addressed to another system or component.
    NotForUs,
    /// A message the autopilot has no use for (including our own echoed frames).
    Ignored,
    /// A well-formed message with content that was refused (told with a `STATUSTEXT` or an
    /// answer).
    Refused,
}

/// Configuration of the protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Geodetic position of home (the local NED origin).
    pub home: GeoOrigin,
    /// Control-loop period [s]: parameter changes must keep the gains valid for it
    /// (`dobc::Gains::is_valid_for`).
    pub control_dt_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RefusalKind {
    Setpoint,
    Param,
    Mission,
}

/// The protocol state of the autopilot's GCS side.
#[derive(Debug, Clone)]
pub struct GcsCore {
    config: CoreConfig,
    params: ParamStore,
    links: Vec<LinkProto>,
    latest: Snapshot,
    have_snapshot: bool,
    last_refusal_text_us: [Option<u64>; 3],
    refusals_since_text: [u64; 3],
    mission: super::mission::MissionProtocol,
}

#[derive(Debug, Clone)]
struct LinkProto {
    scheduler: Scheduler,
    comm: CommFigures,
}

/// The `COMMAND_LONG` form of a command (`COMMAND_INT` is converted: x, y, z → param5..7).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CommandArgs {
    command: MavCmd,
    params: [f32; 7],
    /// `COMMAND_INT`: x, y exactly (degE7 for global frames) and the frame.
    int: Option<(i32, i32, MavFrame)>,
}

fn integer(name: &str, v: f32, range: std::ops::RangeInclusive<i64>) -> Result<i64, CommandError> {
    if !(v.is_finite() && v.fract() == 0.0) {
        return Err(CommandError::Denied(format!(
            "{name} = {v} is not a whole number"
        )));
    }
    let i = v as i64;
    if !range.contains(&i) {
        return Err(CommandError::Denied(format!(
            "{name} = {i} is outside {}..={}",
            range.start(),
            range.end()
        )));
    }
    Ok(i)
}

impl GcsCore {
    /// A protocol for `links` GCS links with the current `params` (already loaded and
    /// validated).
    pub fn new(config: CoreConfig, params: ParamStore, links: usize) -> Self {
        Self {
            config,
            params,
            links: (0..links)
                .map(|_| LinkProto {
                    scheduler: Scheduler::new(),
                    comm: CommFigures::default(),
                })
                .collect(),
            latest: Snapshot::default(),
            have_snapshot: false,
            last_refusal_text_us: [None; 3],
            refusals_since_text: [0; 3],
            mission: super::mission::MissionProtocol::default(),
        }
    }

    /// The parameters as the GCS side holds them (authoritative for the protocol).
    pub fn params(&self) -> &ParamStore {
        &self.params
    }

    /// The last snapshot received.
    pub fn latest(&self) -> &Snapshot {
        &self.latest
    }

    /// The stream scheduler of `link`.
    pub fn scheduler(&self, link: usize) -> Option<&Scheduler> {
        self.links.get(link).map(|l| &l.scheduler)
    }

    /// Sets the link-quality figures `SYS_STATUS` reports for `link`.
    pub fn set_comm(&mut self, link: usize, comm: CommFigures) {
        if let Some(l) = self.links.get_mut(link) {
            l.comm = comm;
        }
    }

    /// How often the control loop must publish snapshots [µs]: the shortest interval of any
    /// enabled stream on any link (`u64::MAX` when every stream is off).
    pub fn snapshot_period_us(&self) -> u64 {
        self.links
            .iter()
            .filter_map(|l| l.scheduler.shortest_interval_us())
            .min()
            .unwrap_or(u64::MAX)
    }

    /// The mission protocol (the stored mission, the current item).
    pub fn mission(&self) -> &super::mission::MissionProtocol {
        &self.mission
    }

    /// Wall-clock time for the mission protocol's retries and timeouts (any fixed epoch);
    /// call it often (the hub does on every wake-up and every 50 ms).
    pub fn mission_tick(&mut self, now: std::time::Duration, out: &mut Vec<Output>) {
        let current = self.mission.current();
        self.mission.tick(now, out);
        self.forward_mission(current, out);
    }

    /// Hands the control loop what changed in the mission protocol: a mission accepted or
    /// cleared (it starts at item 0), else the current item if a ground station moved it from
    /// `current_before`.
    fn forward_mission(&mut self, current_before: u16, out: &mut Vec<Output>) {
        if let Some(m) = self.mission.take_changed() {
            self.mission.forwarded();
            out.push(Output::Request(Request::Mission(m)));
        } else if self.mission.current() != current_before {
            self.mission.forwarded();
            out.push(Output::Request(Request::MissionCurrent(
                self.mission.current(),
            )));
        }
    }

    /// Once a second: `MISSION_CURRENT` to every link.
    pub fn mission_second(&self, out: &mut Vec<Output>) {
        self.mission.second(out);
    }

    /// The `HEARTBEAT` for the current state.
    pub fn heartbeat(&self) -> MavMessage {
        encode::heartbeat_for(
            self.latest.armed,
            self.latest.mode,
            self.latest.system_state,
        )
    }

    /// A message arrived on `link` from `peer`.
    pub fn on_message(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: &MavHeader,
        message: &MavMessage,
        out: &mut Vec<Output>,
    ) -> Disposition {
        if header.system_id == u32::from(SYSTEM_ID) && header.component_id == AUTOPILOT_COMPONENT_ID
        {
            return Disposition::Ignored; // our own frame, echoed back by a router
        }
        if let Some(t) = message.target_system_id()
            && t != 0
            && t != SYSTEM_ID
        {
            return Disposition::NotForUs;
        }
        if let Some(c) = message.target_component_id()
            && c != 0
            && c != AUTOPILOT_COMPONENT_ID
        {
            return Disposition::NotForUs;
        }
        let origin = Origin {
            link,
            peer,
            system_id: u8::try_from(header.system_id).unwrap_or(u8::MAX),
            component_id: header.component_id,
        };
        match message {
            MavMessage::COMMAND_LONG(d) => {
                let args = CommandArgs {
                    command: d.command,
                    params: [
                        d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7,
                    ],
                    int: None,
                };
                self.command(origin, args, out)
            }
            MavMessage::COMMAND_INT(d) => self.command(origin, command_int_args(d), out),
            // The old SET_MODE message: as MAV_CMD_DO_SET_MODE (PX4 answers it with that
            // command's COMMAND_ACK too).
            // Deprecated in favour of the command, still sent by older tools.
            #[allow(deprecated)]
            MavMessage::SET_MODE(d) => {
                let mode = Px4Mode::from_custom_mode(d.custom_mode);
                let args = CommandArgs {
                    command: MavCmd::MAV_CMD_DO_SET_MODE,
                    params: [
                        f32::from(d.base_mode.bits()),
                        f32::from(mode.main),
                        f32::from(mode.sub),
                        0.0,
                        0.0,
                        0.0,
                        0.0,
                    ],
                    int: None,
                };
                self.command(origin, args, out)
            }
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.params.len() {
                    if let Some(m) = self.param_value(i) {
                        out.push(Output::Send(Dest::Peer { link, peer }, m));
                    }
                }
                Disposition::Handled
            }
            MavMessage::PARAM_REQUEST_READ(d) => {
                let index = if d.param_index >= 0 {
                    Some(d.param_index as usize)
                } else {
                    d.param_id
                        .to_str()
                        .ok()
                        .and_then(|n| self.params.index_of(n.trim_end_matches('\0')))
                };
                match index.and_then(|i| self.param_value(i)) {
                    Some(m) => {
                        out.push(Output::Send(Dest::Peer { link, peer }, m));
                        Disposition::Handled
                    }
                    // MAVLink: a parameter that does not exist is not answered.
                    None => Disposition::Refused,
                }
            }
            MavMessage::PARAM_SET(d) => self.param_set(
                origin,
                d.param_id.to_str().unwrap_or(""),
                d.param_value,
                out,
            ),
            MavMessage::SET_ATTITUDE_TARGET(d) => self.attitude_setpoint(origin, d, out),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(d) => self.position_setpoint(origin, d, out),
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => {
                match global_to_local_setpoint(&self.config.home, d) {
                    Ok(local) => self.position_setpoint(origin, &local, out),
                    Err(why) => {
                        self.refusal_text(
                            RefusalKind::Setpoint,
                            &format!("SET_POSITION_TARGET refused: {why}"),
                            out,
                        );
                        Disposition::Refused
                    }
                }
            }
            MavMessage::TIMESYNC(d) => {
                if d.tc1 == 0 {
                    let now_ns =
                        i64::try_from(self.latest.time_us.saturating_mul(1000)).unwrap_or(i64::MAX);
                    out.push(Output::Send(
                        Dest::Peer { link, peer },
                        MavMessage::TIMESYNC(TIMESYNC_DATA {
                            tc1: now_ns,
                            ts1: d.ts1,
                            target_system: origin.system_id,
                            target_component: origin.component_id,
                        }),
                    ));
                    Disposition::Handled
                } else {
                    Disposition::Ignored // an answer to someone else's request
                }
            }
            // The mission protocol for mission_type MISSION (gcs::mission); fence and rally
            // points have no storage and keep the answers below.
            m if mission_type_of(m) == Some(MavMissionType::MAV_MISSION_TYPE_MISSION) => {
                let home = super::mission::home_of(&self.config.home);
                let limit = self.params.f64(fcs::params::Param::GF_MAX_HOR_DIST);
                let current = self.mission.current();
                let handled = self.mission.on_message(&origin, m, &home, limit, out);
                self.forward_mission(current, out);
                match handled {
                    super::mission::Handled::Yes => Disposition::Handled,
                    super::mission::Handled::Refused => Disposition::Refused,
                    super::mission::Handled::Ignored => Disposition::Ignored,
                }
            }
            MavMessage::MISSION_REQUEST_LIST(d) => {
                // No mission storage: the vehicle flies setpoints and scenario trajectories.
                // "0 items" is the answer QGroundControl and MAVProxy need on connect (silence
                // makes them retry and then report a failed transfer); per mission type.
                out.push(Output::Send(
                    Dest::Peer { link, peer },
                    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                        count: 0,
                        target_system: origin.system_id,
                        target_component: origin.component_id,
                        mission_type: d.mission_type,
                        opaque_id: 0,
                    }),
                ));
                Disposition::Handled
            }
            MavMessage::MISSION_COUNT(d) => {
                // An upload. An empty one clears, which holds already; any item is refused at
                // once (no item is requested), with a text saying why.
                let result = if d.count == 0 {
                    MavMissionResult::MAV_MISSION_ACCEPTED
                } else {
                    self.refusal_text(
                        RefusalKind::Mission,
                        "mission upload refused: no mission storage",
                        out,
                    );
                    MavMissionResult::MAV_MISSION_UNSUPPORTED
                };
                out.push(mission_ack(link, peer, origin, result, d.mission_type));
                if d.count == 0 {
                    Disposition::Handled
                } else {
                    Disposition::Refused
                }
            }
            MavMessage::MISSION_CLEAR_ALL(d) => {
                out.push(mission_ack(
                    link,
                    peer,
                    origin,
                    MavMissionResult::MAV_MISSION_ACCEPTED,
                    d.mission_type,
                ));
                Disposition::Handled
            }
            // A request for an item of a list that is always empty (MISSION_REQUEST is the
            // deprecated form, still sent by older tools).
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { mission_type, .. })
            | MavMessage::MISSION_REQUEST(mavlink::dialects::common::MISSION_REQUEST_DATA {
                mission_type,
                ..
            }) => {
                out.push(mission_ack(
                    link,
                    peer,
                    origin,
                    MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
                    *mission_type,
                ));
                Disposition::Refused
            }
            // No file service: FTP requests are answered at once (a NAK, see `ftp`), so tools
            // that try FTP first fall back without waiting for a timeout. A NAK counts as
            // Refused (not served), like the mission requests above; another server's
            // ACK/NAK is not answered.
            MavMessage::FILE_TRANSFER_PROTOCOL(d) => {
                match super::ftp::answer(d, origin.system_id, origin.component_id) {
                    Some((reply, served)) => {
                        out.push(Output::Send(
                            Dest::Peer { link, peer },
                            MavMessage::FILE_TRANSFER_PROTOCOL(reply),
                        ));
                        if served {
                            Disposition::Handled
                        } else {
                            Disposition::Refused
                        }
                    }
                    None => Disposition::Ignored,
                }
            }
            _ => Disposition::Ignored,
        }
    }

    /// A frame with a good checksum whose payload does not decode (`frame` is the whole
    /// frame). A `COMMAND_LONG` or `COMMAND_INT` is still answered, as MAVLink expects: a
    /// command id this dialect does not know gets `MAV_RESULT_UNSUPPORTED`; a known command
    /// with an invalid field (an enum value out of range) gets `MAV_RESULT_DENIED`. Returns
    /// true when it was such a command and for us.
    pub fn on_undecodable(
        &mut self,
        link: usize,
        peer: SocketAddr,
        frame: &[u8],
        out: &mut Vec<Output>,
    ) -> bool {
        const COMMAND_INT: u32 = 75;
        const COMMAND_LONG: u32 = 76;
        let (sys, comp, msgid, payload) = match frame.first() {
            Some(0xFD) if frame.len() >= 12 => {
                let len = usize::from(frame[1]);
                let end = (10 + len).min(frame.len());
                (
                    frame[5],
                    frame[6],
                    u32::from_le_bytes([frame[7], frame[8], frame[9], 0]),
                    &frame[10..end],
                )
            }
            Some(0xFE) if frame.len() >= 8 => {
                let len = usize::from(frame[1]);
                let end = (6 + len).min(frame.len());
                (frame[3], frame[4], u32::from(frame[5]), &frame[6..end])
            }
            _ => return false,
        };
        if msgid != COMMAND_LONG && msgid != COMMAND_INT {
            return false;
        }
        // Both messages have command (u16) at 28, target system at 30, component at 31;
        // MAVLink 2 drops trailing zero bytes, which read as zeros.
        let byte = |i: usize| payload.get(i).copied().unwrap_or(0);
        let command = u16::from_le_bytes([byte(28), byte(29)]);
        let (target_system, target_component) = (byte(30), byte(31));
        if (target_system != 0 && target_system != SYSTEM_ID)
            || (target_component != 0 && target_component != AUTOPILOT_COMPONENT_ID)
            || (sys == SYSTEM_ID && comp == AUTOPILOT_COMPONENT_ID)
        {
            return false;
        }
        let known = MavCmd::from_u16(command).is_some();
        let result = if known {
            MavResult::MAV_RESULT_DENIED
        } else {
            MavResult::MAV_RESULT_UNSUPPORTED
        };
        out.push(Output::SendRawAck(
            Dest::Peer { link, peer },
            RawAck {
                command,
                result,
                target_system: sys,
                target_component: comp,
            },
        ));
        true
    }

    /// A snapshot from the control loop: remember it, send a `HEARTBEAT` at once when the armed
    /// state, mode or system state changed (so ground tools see it without waiting up to 1 s),
    /// and the telemetry due on each link.
    pub fn on_snapshot(&mut self, s: &Snapshot, out: &mut Vec<Output>) {
        let changed = !self.have_snapshot
            || s.armed != self.latest.armed
            || s.mode != self.latest.mode
            || s.system_state != self.latest.system_state;
        self.latest = *s;
        self.have_snapshot = true;
        if changed {
            out.push(Output::Send(Dest::All, self.heartbeat()));
        }
        // The item flown (or its progress) moved: MISSION_CURRENT at once, as PX4 does.
        if self
            .mission
            .follow_flight(&s.mission, s.mission_requests_applied)
        {
            self.mission.second(out);
        }
        let home = self.config.home;
        for (i, l) in self.links.iter_mut().enumerate() {
            let comm = l.comm;
            l.scheduler.due(s.time_us, |stream| {
                encode::telemetry(stream, s, &home, comm, |m| {
                    out.push(Output::Send(Dest::Link(i), m))
                });
            });
        }
    }

    /// An event from the control loop.
    pub fn on_event(&mut self, e: &Event, out: &mut Vec<Output>) {
        match *e {
            Event::CommandAck { ticket, outcome } => out.push(Self::ack(ticket, outcome.result())),
            Event::StatusText { severity, text } => {
                out.push(Output::Send(
                    Dest::All,
                    encode::statustext(severity, text.as_str()),
                ));
            }
            Event::MissionItemReached(seq) => {
                out.push(Output::Send(
                    Dest::All,
                    MavMessage::MISSION_ITEM_REACHED(
                        mavlink::dialects::common::MISSION_ITEM_REACHED_DATA { seq },
                    ),
                ));
            }
        }
    }

    /// The control loop's request channel was full: a command is answered
    /// `MAV_RESULT_TEMPORARILY_REJECTED` (the sender retries); other requests are dropped.
    pub fn request_dropped(&mut self, r: &Request, out: &mut Vec<Output>) {
        match r {
            Request::Command { ticket, .. } => out.push(Self::ack(
                *ticket,
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            )),
            Request::Mission(_) | Request::MissionCurrent(_) => self.mission.forward_lost(),
            _ => {}
        }
    }

    fn ack(ticket: Ticket, result: MavResult) -> Output {
        let command = MavCmd::from_u16(ticket.command).unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT);
        Output::Send(
            Dest::Peer {
                link: ticket.origin.link,
                peer: ticket.origin.peer,
            },
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: ticket.origin.system_id,
                target_component: ticket.origin.component_id,
            }),
        )
    }

    fn command(&mut self, origin: Origin, a: CommandArgs, out: &mut Vec<Output>) -> Disposition {
        let current = self.mission.current();
        let d = self.command_inner(origin, a, out);
        self.forward_mission(current, out);
        d
    }

    fn command_inner(
        &mut self,
        origin: Origin,
        a: CommandArgs,
        out: &mut Vec<Output>,
    ) -> Disposition {
        let ticket = Ticket {
            origin,
            command: a.command as u16,
        };
        let to = Dest::Peer {
            link: origin.link,
            peer: origin.peer,
        };
        match self.decode_command(origin.link, a) {
            Ok(Decoded::Vehicle(command)) => {
                out.push(Output::Request(Request::Command { ticket, command }));
                Disposition::Handled
            }
            Ok(Decoded::Answer(messages)) => {
                out.push(Self::ack(ticket, MavResult::MAV_RESULT_ACCEPTED));
                for m in messages {
                    out.push(Output::Send(to, m));
                }
                Disposition::Handled
            }
            Err(e) => {
                out.push(Self::ack(ticket, e.result()));
                if let CommandError::Denied(why) = &e {
                    // Say why a well-formed command was refused; unsupported ones need no text.
                    let text = format!("{}: {why}", command_short_name(a.command));
                    for m in encode::statustexts(Severity::Warning, &text) {
                        out.push(Output::Send(to, m));
                    }
                }
                Disposition::Refused
            }
        }
    }

    // GET_MESSAGE_INTERVAL and REQUEST_AUTOPILOT_CAPABILITIES are superseded by
    // REQUEST_MESSAGE but still sent by QGroundControl and older MAVSDKs.
    #[allow(deprecated)]
    fn decode_command(&mut self, link: usize, a: CommandArgs) -> Result<Decoded, CommandError> {
        let [p1, p2, p3, _p4, _p5, _p6, p7] = a.params;
        match a.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p2 == FORCE_ARM_MAGIC;
                match integer("param1 (arm)", p1, 0..=1)? {
                    1 => Ok(Decoded::Vehicle(VehicleCommand::Arm { force })),
                    _ => Ok(Decoded::Vehicle(VehicleCommand::Disarm { force })),
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                let altitude_m = if p7.is_nan() || p7 == 0.0 {
                    None
                } else if p7.is_finite() && p7 > 0.0 {
                    Some(f64::from(p7))
                } else {
                    return Err(CommandError::Denied(format!(
                        "param7 (altitude above home) = {p7} m"
                    )));
                };
                Ok(Decoded::Vehicle(VehicleCommand::Takeoff { altitude_m }))
            }
            MavCmd::MAV_CMD_NAV_LAND => Ok(Decoded::Vehicle(VehicleCommand::Land)),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                Ok(Decoded::Vehicle(VehicleCommand::ReturnToLaunch))
            }
            MavCmd::MAV_CMD_DO_REPOSITION => {
                Ok(Decoded::Vehicle(decode_reposition(&self.config.home, &a)?))
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let base = integer("param1 (base mode)", p1, 0..=255)?;
                if base & i64::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits()) == 0 {
                    return Err(CommandError::Denied(
                        "param1 needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: modes are PX4 custom modes".into(),
                    ));
                }
                let main = integer("param2 (main mode)", p2, 0..=255)? as u8;
                let sub = if p3.is_nan() {
                    0
                } else {
                    integer("param3 (sub mode)", p3, 0..=255)? as u8
                };
                Ok(Decoded::Vehicle(VehicleCommand::SetMode(Px4Mode::new(
                    main, sub,
                ))))
            }
            MavCmd::MAV_CMD_INJECT_FAILURE => {
                let d = COMMAND_LONG_DATA {
                    param1: a.params[0],
                    param2: a.params[1],
                    param3: a.params[2],
                    param4: a.params[3],
                    param5: a.params[4],
                    param6: a.params[5],
                    param7: a.params[6],
                    command: a.command,
                    target_system: SYSTEM_ID,
                    target_component: AUTOPILOT_COMPONENT_ID,
                    confirmation: 0,
                };
                Ok(Decoded::Vehicle(VehicleCommand::InjectFailure(
                    FailureCommand::from_command_long(&d)?,
                )))
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = integer("param1 (message id)", p1, 0..=i64::from(u32::MAX))? as u32;
                let def = stream_of_message(id).ok_or_else(|| {
                    CommandError::Denied(format!(
                        "message {id} is not a telemetry stream of this autopilot"
                    ))
                })?;
                let request = IntervalRequest::from_param(p2)?;
                if let Some(l) = self.links.get_mut(link) {
                    l.scheduler.set(def.stream, request);
                }
                Ok(Decoded::Answer(Vec::new()))
            }
            MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => {
                let id = integer("param1 (message id)", p1, 0..=i64::from(u16::MAX))? as u32;
                Ok(Decoded::Answer(vec![self.message_interval(link, id)]))
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let id = integer("param1 (message id)", p1, 0..=i64::from(u32::MAX))? as u32;
                Ok(Decoded::Answer(self.requested_message(link, id, p2)?))
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                Ok(Decoded::Answer(vec![encode::autopilot_version()]))
            }
            MavCmd::MAV_CMD_MISSION_START => {
                if self.mission.mission().items.is_empty() {
                    Err(CommandError::Denied("no mission uploaded".into()))
                } else {
                    // param1: the first item (−1: the current one), as PX4 reads it. Armed,
                    // position control: the control loop's to say (a snapshot here may be
                    // older than an arming just accepted).
                    let n = i64::try_from(self.mission.mission().items.len()).unwrap_or(0);
                    let first = integer("param1 (first item)", p1, -1..=n - 1)?;
                    Ok(Decoded::Vehicle(VehicleCommand::MissionStart {
                        first: u16::try_from(first).ok(),
                    }))
                }
            }
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
                let seq = integer("param1 (item)", p1, 0..=i64::from(u16::MAX))?;
                let mut sent = Vec::new();
                self.mission
                    .set_current(seq, &mut sent)
                    .map_err(CommandError::Denied)?;
                Ok(Decoded::Answer(
                    sent.into_iter()
                        .filter_map(|o| match o {
                            Output::Send(_, m) => Some(m),
                            _ => None,
                        })
                        .collect(),
                ))
            }
            other => Err(CommandError::Unsupported(format!("{other:?}"))),
        }
    }

    fn message_interval(&self, link: usize, id: u32) -> MavMessage {
        let interval_us = match (id, stream_of_message(id)) {
            (0, _) => 1_000_000, // HEARTBEAT, fixed at 1 Hz (wall clock)
            (_, Some(def)) => match self
                .links
                .get(link)
                .and_then(|l| l.scheduler.interval_us(def.stream))
            {
                Some(us) => i32::try_from(us).unwrap_or(i32::MAX),
                None => -1,
            },
            (_, None) => 0, // "not available"
        };
        MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
            interval_us,
            message_id: u16::try_from(id).unwrap_or(0),
        })
    }

    fn requested_message(
        &self,
        link: usize,
        id: u32,
        p2: f32,
    ) -> Result<Vec<MavMessage>, CommandError> {
        const HEARTBEAT: u32 = 0;
        const AUTOPILOT_VERSION: u32 = 148;
        const MESSAGE_INTERVAL: u32 = 244;
        let mut v = Vec::new();
        match id {
            HEARTBEAT => v.push(self.heartbeat()),
            AUTOPILOT_VERSION => v.push(encode::autopilot_version()),
            MESSAGE_INTERVAL => {
                let of = integer("param2 (message id)", p2, 0..=i64::from(u16::MAX))? as u32;
                v.push(self.message_interval(link, of));
            }
            _ => {
                let def = stream_of_message(id).ok_or_else(|| {
                    CommandError::Denied(format!(
                        "message {id} is not one this autopilot sends on request"
                    ))
                })?;
                let comm = self.links.get(link).map(|l| l.comm).unwrap_or_default();
                encode::telemetry(def.stream, &self.latest, &self.config.home, comm, |m| {
                    v.push(m)
                });
            }
        }
        Ok(v)
    }

    fn param_value(&self, index: usize) -> Option<MavMessage> {
        let (def, value) = self.params.get_index(index)?;
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: u16::try_from(self.params.len()).unwrap_or(u16::MAX),
            param_index: u16::try_from(index).unwrap_or(u16::MAX),
            param_id: def.name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    fn param_set(
        &mut self,
        origin: Origin,
        name: &str,
        value: f32,
        out: &mut Vec<Output>,
    ) -> Disposition {
        let name = name.trim_end_matches('\0');
        let Some(index) = self.params.index_of(name) else {
            // MAVLink: an unknown parameter is not answered. Say so once in a while.
            let text = format!("PARAM_SET {name}: no such parameter");
            self.refusal_text(RefusalKind::Param, &text, out);
            return Disposition::Refused;
        };
        let old = self
            .params
            .get_index(index)
            .map(|(_, v)| v)
            .unwrap_or(f32::NAN);
        match self.check_param(index, value) {
            Ok(candidate) => {
                let changed = old.to_bits() != value.to_bits();
                if changed {
                    self.params = candidate;
                    out.push(Output::Request(Request::Param { index, value }));
                    out.push(Output::PersistParams(self.params.to_text()));
                }
                // PX4 tells every link about a change (other ground tools keep their copy right).
                if let Some(m) = self.param_value(index) {
                    out.push(Output::Send(
                        if changed {
                            Dest::All
                        } else {
                            Dest::Link(origin.link)
                        },
                        m,
                    ));
                }
                Disposition::Handled
            }
            Err(why) => {
                // Refused: the old value goes back, and a text says why.
                if let Some(m) = self.param_value(index) {
                    out.push(Output::Send(Dest::Link(origin.link), m));
                }
                let to = Dest::Peer {
                    link: origin.link,
                    peer: origin.peer,
                };
                let text = format!("{name}={value} refused: {why}");
                for m in encode::statustexts(Severity::Warning, &text) {
                    out.push(Output::Send(to, m));
                }
                Disposition::Refused
            }
        }
    }

    /// The store with `index` set to `value`, if every check passes: the declaration (finite,
    /// range, kind), the cross-parameter consistency, and gains valid for the loop period.
    fn check_param(&self, index: usize, value: f32) -> Result<ParamStore, String> {
        let mut candidate = self.params.clone();
        candidate
            .set_index(index, value)
            .map_err(|e| e.reason.to_string())?;
        candidate.check().map_err(|e| e.to_string())?;
        if !candidate.gains().is_valid_for(self.config.control_dt_s) {
            return Err(format!(
                "every gain × loop period must be ≤ {} (dt = {} s)",
                dobc::MAX_GAIN_DT,
                self.config.control_dt_s
            ));
        }
        Ok(candidate)
    }

    fn refusal_text(&mut self, kind: RefusalKind, text: &str, out: &mut Vec<Output>) {
        let k = kind as usize;
        let now = self.latest.time_us;
        self.refusals_since_text[k] += 1;
        let due = match self.last_refusal_text_us[k] {
            None => true,
            Some(last) => now < last || now - last >= REFUSAL_TEXT_INTERVAL_US,
        };
        if due {
            let n = self.refusals_since_text[k];
            let text = if n > 1 {
                format!("{text} (+{} more)", n - 1)
            } else {
                text.to_owned()
            };
            for m in encode::statustexts(Severity::Warning, &text) {
                out.push(Output::Send(Dest::All, m));
            }
            self.last_refusal_text_us[k] = Some(now);
            self.refusals_since_text[k] = 0;
        }
    }

    fn attitude_setpoint(
        &mut self,
        origin: Origin,
        d: &SET_ATTITUDE_TARGET_DATA,
        out: &mut Vec<Output>,
    ) -> Disposition {
        match decode_attitude_setpoint(d) {
            Ok(setpoint) => {
                out.push(Output::Request(Request::Setpoint { origin, setpoint }));
                Disposition::Handled
            }
            Err(why) => {
                self.refusal_text(
                    RefusalKind::Setpoint,
                    &format!("SET_ATTITUDE_TARGET refused: {why}"),
                    out,
                );
                Disposition::Refused
            }
        }
    }

    fn position_setpoint(
        &mut self,
        origin: Origin,
        d: &SET_POSITION_TARGET_LOCAL_NED_DATA,
        out: &mut Vec<Output>,
    ) -> Disposition {
        // Both parts are checked before either is passed on: a refused message changes nothing.
        match decode_position_setpoint(d).and_then(|a| Ok((a, decode_horizontal_setpoint(d)?))) {
            Ok((setpoint, horizontal)) => {
                out.push(Output::Request(Request::Setpoint { origin, setpoint }));
                if let Some(setpoint) = horizontal {
                    out.push(Output::Request(Request::Setpoint { origin, setpoint }));
                }
                Disposition::Handled
            }
            Err(why) => {
                self.refusal_text(
                    RefusalKind::Setpoint,
                    &format!("SET_POSITION_TARGET refused: {why}"),
                    out,
                );
                Disposition::Refused
            }
        }
    }
}

/// The `mission_type` of a mission-protocol message (`None` for other messages).
#[allow(deprecated)] // MISSION_ITEM, MISSION_REQUEST, MISSION_SET_CURRENT: still sent by tools
fn mission_type_of(m: &MavMessage) -> Option<MavMissionType> {
    Some(match m {
        MavMessage::MISSION_COUNT(d) => d.mission_type,
        MavMessage::MISSION_ITEM_INT(d) => d.mission_type,
        MavMessage::MISSION_ITEM(d) => d.mission_type,
        MavMessage::MISSION_REQUEST_LIST(d) => d.mission_type,
        MavMessage::MISSION_REQUEST_INT(d) => d.mission_type,
        MavMessage::MISSION_REQUEST(d) => d.mission_type,
        MavMessage::MISSION_CLEAR_ALL(d) => d.mission_type,
        MavMessage::MISSION_ACK(d) => d.mission_type,
        MavMessage::MISSION_SET_CURRENT(_) => MavMissionType::MAV_MISSION_TYPE_MISSION,
        _ => return None,
    })
}

/// A `MISSION_ACK` to the sender of a mission-protocol message.
fn mission_ack(
    link: usize,
    peer: SocketAddr,
    origin: Origin,
    result: MavMissionResult,
    mission_type: MavMissionType,
) -> Output {
    Output::Send(
        Dest::Peer { link, peer },
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: origin.system_id,
            target_component: origin.component_id,
            mavtype: result,
            mission_type,
            opaque_id: 0,
        }),
    )
}

enum Decoded {
    Vehicle(VehicleCommand),
    Answer(Vec<MavMessage>),
}

fn command_int_args(d: &COMMAND_INT_DATA) -> CommandArgs {
    CommandArgs {
        command: d.command,
        params: [
            d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z,
        ],
        int: Some((d.x, d.y, d.frame)),
    }
}

fn command_short_name(c: MavCmd) -> String {
    let s = format!("{c:?}");
    s.strip_prefix("MAV_CMD_").map(str::to_owned).unwrap_or(s)
}

/// Decodes and validates a `SET_ATTITUDE_TARGET`: the quaternion must be given, finite and of
/// unit norm (within [`SETPOINT_QUATERNION_TOLERANCE`]); body rates are not used (the shaper
/// derives the reference rates); thrust is passed on when not masked out and finite.
pub fn decode_attitude_setpoint(d: &SET_ATTITUDE_TARGET_DATA) -> Result<Setpoint, String> {
    if d.type_mask
        .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE)
    {
        return Err("attitude masked out (rate-only setpoints are not supported)".into());
    }
    if let Some((i, v)) = d.q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("q[{i}] = {v} is not finite"));
    }
    let q = Quaternion::new(
        f64::from(d.q[0]),
        f64::from(d.q[1]),
        f64::from(d.q[2]),
        f64::from(d.q[3]),
    );
    let norm = q.norm();
    if (norm - 1.0).abs() > SETPOINT_QUATERNION_TOLERANCE {
        return Err(format!("quaternion norm {norm:.4}, expected 1"));
    }
    let uq = UnitQuaternion::new_normalize(q);
    let (roll_rad, pitch_rad, yaw_rad) = uq.euler_angles();
    let thrust = if d
        .type_mask
        .contains(AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
    {
        None
    } else if d.thrust.is_finite() {
        Some(f64::from(d.thrust))
    } else {
        return Err(format!("thrust = {} is not finite", d.thrust));
    };
    Ok(Setpoint::Attitude {
        roll_rad,
        pitch_rad,
        yaw_rad,
        q_wxyz: [uq.w, uq.i, uq.j, uq.k],
        thrust,
    })
}

/// Decodes and validates a `SET_POSITION_TARGET_LOCAL_NED`, by `type_mask` as PX4 reads it:
/// z (as altitude h = −z), or vz (as a climb rate −vz) when z is masked out; yaw, or yaw rate
/// when yaw is masked out. Every field used must be finite. x, y, vx, vy and accelerations
/// are not controlled and are ignored.
///
/// Frames: `MAV_FRAME_LOCAL_NED` for everything; `MAV_FRAME_BODY_NED` and
/// `MAV_FRAME_BODY_OFFSET_NED` (MAVSDK's `set_velocity_body`) for velocities and yaw rate
/// only, a z position in them is refused. PX4 rotates body-frame velocities by the heading
/// alone, so vz is the NED vz; read as the tilted body frame it would differ by the tilt
/// (vz·(1 − cos tilt) and the horizontal components' share), which is taken as zero: exact
/// for a level vehicle. Yaw is an absolute heading in every frame, as PX4 takes it.
pub fn decode_position_setpoint(
    d: &SET_POSITION_TARGET_LOCAL_NED_DATA,
) -> Result<Setpoint, String> {
    // The texts fit the 50 bytes of a STATUSTEXT after "SET_POSITION_TARGET refused: ".
    // BODY_NED (8) and BODY_OFFSET_NED (9) are superseded in the spec by BODY_FRD, but they are
    // what MAVSDK sends (and PX4 reads).
    #[allow(deprecated)]
    let body = match d.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => false,
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED => true,
        other => return Err(format!("frame {} unsupported", other as u8)),
    };
    if body
        && !d
            .type_mask
            .contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE)
    {
        return Err("z in a body frame".into());
    }
    let m = d.type_mask;
    let used =
        |ignore: PositionTargetTypemask, name: &str, v: f32| -> Result<Option<f64>, String> {
            if m.contains(ignore) {
                Ok(None)
            } else if v.is_finite() {
                Ok(Some(f64::from(v)))
            } else {
                Err(format!("{name} is {v}"))
            }
        };
    let z = used(
        PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE,
        "z",
        d.z,
    )?;
    let vz = if z.is_none() {
        used(
            PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
            "vz",
            d.vz,
        )?
    } else {
        None
    };
    let yaw = used(
        PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE,
        "yaw",
        d.yaw,
    )?;
    let yaw_rate = if yaw.is_none() {
        used(
            PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            "yaw_rate",
            d.yaw_rate,
        )?
    } else {
        None
    };
    Ok(Setpoint::Position {
        altitude_m: z.map(|z| -z),
        climb_rate_m_s: vz.map(|v| -v),
        yaw_rad: yaw,
        yaw_rate_rad_s: yaw_rate,
    })
}

/// Decodes the x, y / vx, vy part of a `SET_POSITION_TARGET_LOCAL_NED` by `type_mask` as PX4
/// reads it: x and y (`MAV_FRAME_LOCAL_NED` only) as a horizontal position, else vx and vy as a
/// horizontal velocity (NED, or the heading frame for `MAV_FRAME_BODY_NED` /
/// `BODY_OFFSET_NED`). The pair is used together: one of it masked and the other not is
/// refused (PX4 would control the two axes apart; the position loop works on the NE disc).
/// `None` when both pairs are masked out.
pub fn decode_horizontal_setpoint(
    d: &SET_POSITION_TARGET_LOCAL_NED_DATA,
) -> Result<Option<Setpoint>, String> {
    use PositionTargetTypemask as M;
    #[allow(deprecated)]
    let body = matches!(
        d.coordinate_frame,
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED
    );
    let pair =
        |ix: M, iy: M, names: (&str, &str), v: (f32, f32)| -> Result<Option<[f64; 2]>, String> {
            match (d.type_mask.contains(ix), d.type_mask.contains(iy)) {
                (true, true) => Ok(None),
                (false, false) => {
                    for (name, x) in [(names.0, v.0), (names.1, v.1)] {
                        if !x.is_finite() {
                            return Err(format!("{name} is {x}"));
                        }
                    }
                    Ok(Some([f64::from(v.0), f64::from(v.1)]))
                }
                _ => Err(format!(
                    "{} and {} must be given together",
                    names.0, names.1
                )),
            }
        };
    let pos = pair(
        M::POSITION_TARGET_TYPEMASK_X_IGNORE,
        M::POSITION_TARGET_TYPEMASK_Y_IGNORE,
        ("x", "y"),
        (d.x, d.y),
    )?;
    if pos.is_some() && body {
        return Err("x, y in a body frame".into());
    }
    let vel = if pos.is_none() {
        pair(
            M::POSITION_TARGET_TYPEMASK_VX_IGNORE,
            M::POSITION_TARGET_TYPEMASK_VY_IGNORE,
            ("vx", "vy"),
            (d.vx, d.vy),
        )?
    } else {
        None
    };
    Ok(
        (pos.is_some() || vel.is_some()).then_some(Setpoint::Horizontal {
            pos_ne_m: pos,
            vel_m_s: vel,
            body_frame: body,
        }),
    )
}

/// Largest |latitude| [degE7].
const LAT_MAX_E7: i64 = 900_000_000;
/// Largest |longitude| [degE7].
const LON_MAX_E7: i64 = 1_800_000_000;

/// Checks a geodetic position [degE7], naming the fields.
fn check_lat_lon(lat_e7: i64, lon_e7: i64, names: (&str, &str)) -> Result<(), String> {
    if lat_e7.unsigned_abs() > LAT_MAX_E7.unsigned_abs() {
        return Err(format!(
            "{} (latitude) = {} deg outside -90..90",
            names.0,
            lat_e7 as f64 / 1e7
        ));
    }
    if lon_e7.unsigned_abs() > LON_MAX_E7.unsigned_abs() {
        return Err(format!(
            "{} (longitude) = {} deg outside -180..180",
            names.1,
            lon_e7 as f64 / 1e7
        ));
    }
    Ok(())
}

/// The altitude h above the NED origin of a global-frame altitude [m]: AMSL for
/// `MAV_FRAME_GLOBAL(_INT)`, above home for `MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)`.
fn global_alt_m(home: &GeoOrigin, frame: MavFrame, alt_m: f64) -> Result<f64, String> {
    #[allow(deprecated)]
    match frame {
        MavFrame::MAV_FRAME_GLOBAL | MavFrame::MAV_FRAME_GLOBAL_INT => {
            Ok(alt_m - f64::from(home.alt_mm) / 1000.0)
        }
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
            Ok(alt_m)
        }
        other => Err(format!(
            "frame {} unsupported (GLOBAL or GLOBAL_RELATIVE_ALT)",
            other as u8
        )),
    }
}

/// `MAV_CMD_DO_REPOSITION` as PX4 reads it: param1 ground speed (≤ 0 or NaN: default),
/// param2 bit 0 `MAV_DO_REPOSITION_FLAGS_CHANGE_MODE`, param4 yaw [rad] (NaN: keep),
/// param5/x latitude, param6/y longitude (NaN, or `INT32_MAX` in `COMMAND_INT`: keep),
/// param7/z altitude (NaN: keep; AMSL for `COMMAND_LONG` and `MAV_FRAME_GLOBAL(_INT)`, above
/// home for `GLOBAL_RELATIVE_ALT(_INT)`). Converted to NED around home.
fn decode_reposition(home: &GeoOrigin, a: &CommandArgs) -> Result<VehicleCommand, CommandError> {
    let [p1, p2, _p3, p4, p5, p6, p7] = a.params;
    let denied = |s: String| CommandError::Denied(s);
    let speed_m_s = if p1.is_nan() || (p1.is_finite() && p1 <= 0.0) {
        None
    } else if p1.is_finite() {
        Some(f64::from(p1))
    } else {
        return Err(denied(format!("param1 (ground speed) = {p1}")));
    };
    let flags = if p2.is_nan() {
        0
    } else {
        integer("param2 (flags)", p2, 0..=255)?
    };
    let yaw_rad = if p4.is_nan() {
        None
    } else if p4.is_finite() {
        Some(f64::from(p4))
    } else {
        return Err(denied(format!("param4 (yaw) = {p4}")));
    };
    let frame = a.int.map(|(_, _, f)| f);
    let latlon_e7 = match a.int {
        Some((x, y, _)) if x == i32::MAX || y == i32::MAX => None,
        Some((x, y, _)) => {
            check_lat_lon(i64::from(x), i64::from(y), ("x", "y")).map_err(denied)?;
            Some((x, y))
        }
        None => match (p5.is_nan(), p6.is_nan()) {
            (true, true) => None,
            (false, false) => {
                if !(p5.is_finite() && p6.is_finite()) {
                    return Err(denied(format!("param5, param6 = {p5}, {p6}")));
                }
                let (lat, lon) = (
                    (f64::from(p5) * 1e7).round() as i64,
                    (f64::from(p6) * 1e7).round() as i64,
                );
                check_lat_lon(lat, lon, ("param5", "param6")).map_err(denied)?;
                Some((lat as i32, lon as i32))
            }
            _ => {
                return Err(denied(
                    "param5 and param6 (latitude, longitude): both or neither NaN".into(),
                ));
            }
        },
    };
    let alt_m = if p7.is_nan() {
        None
    } else if p7.is_finite() && p7.abs() <= 100_000.0 {
        let frame = frame.unwrap_or(MavFrame::MAV_FRAME_GLOBAL);
        Some(global_alt_m(home, frame, f64::from(p7)).map_err(denied)?)
    } else {
        return Err(denied(format!("param7 (altitude) = {p7} m")));
    };
    if let Some(f) = frame {
        // The frame matters for the altitude; check it even when the altitude is kept.
        global_alt_m(home, f, 0.0).map_err(denied)?;
    }
    let pos_ne_m = latlon_e7.map(|(lat, lon)| {
        let n = home.to_ned_m(lat, lon, home.alt_mm);
        [n.x, n.y]
    });
    Ok(VehicleCommand::Reposition {
        pos_ne_m,
        alt_m,
        yaw_rad,
        speed_m_s,
        change_mode: flags & 1 == 1,
    })
}

/// A `SET_POSITION_TARGET_GLOBAL_INT` as the `SET_POSITION_TARGET_LOCAL_NED` it means around
/// home (frames `MAV_FRAME_GLOBAL_INT`, AMSL, and `MAV_FRAME_GLOBAL_RELATIVE_ALT_INT`):
/// latitude, longitude and altitude become x, y, z, the rest is kept, the mask too.
pub fn global_to_local_setpoint(
    home: &GeoOrigin,
    d: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
) -> Result<SET_POSITION_TARGET_LOCAL_NED_DATA, String> {
    use PositionTargetTypemask as M;
    let m = d.type_mask;
    let (mut x, mut y, mut z) = (0.0f32, 0.0f32, 0.0f32);
    let h = if m.contains(M::POSITION_TARGET_TYPEMASK_Z_IGNORE) {
        // The frame must still be one we read.
        global_alt_m(home, d.coordinate_frame, 0.0)?;
        None
    } else if d.alt.is_finite() {
        Some(global_alt_m(home, d.coordinate_frame, f64::from(d.alt))?)
    } else {
        return Err(format!("alt is {}", d.alt));
    };
    if let Some(h) = h {
        z = -h as f32;
    }
    let xy_given = !m.contains(M::POSITION_TARGET_TYPEMASK_X_IGNORE)
        || !m.contains(M::POSITION_TARGET_TYPEMASK_Y_IGNORE);
    if xy_given {
        check_lat_lon(
            i64::from(d.lat_int),
            i64::from(d.lon_int),
            ("lat_int", "lon_int"),
        )?;
        let n = home.to_ned_m(d.lat_int, d.lon_int, home.alt_mm);
        (x, y) = (n.x as f32, n.y as f32);
    }
    Ok(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: d.time_boot_ms,
        x,
        y,
        z,
        vx: d.vx,
        vy: d.vy,
        vz: d.vz,
        afx: d.afx,
        afy: d.afy,
        afz: d.afz,
        yaw: d.yaw,
        yaw_rate: d.yaw_rate,
        type_mask: d.type_mask,
        target_system: d.target_system,
        target_component: d.target_component,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// Every stream's default interval, for documentation tests: `(name, Hz or 0 = on request)`.
pub fn default_rates_hz() -> Vec<(&'static str, f64)> {
    STREAMS
        .iter()
        .map(|d| {
            (
                d.name,
                d.default_interval_us.map_or(0.0, |us| 1e6 / us as f64),
            )
        })
        .collect()
}

/// The declared parameter count (MAVLink `param_count`).
pub fn param_count() -> usize {
    PARAMS.len()
}

#[cfg(test)]
mod lat_lon_tests {
    use super::check_lat_lon;

    #[test]
    fn a_coordinate_too_large_for_any_integer_is_refused_not_a_panic() {
        // DO_REPOSITION param5 = -f32::MAX: × 1e7 saturates to i64::MIN (found by the hostile
        // datagram generator, crates/reliability).
        assert!(check_lat_lon(i64::MIN, 0, ("param5", "param6")).is_err());
        assert!(check_lat_lon(0, i64::MIN, ("param5", "param6")).is_err());
        assert!(check_lat_lon(900_000_000, -1_800_000_000, ("x", "y")).is_ok());
        assert!(check_lat_lon(900_000_001, 0, ("x", "y")).is_err());
    }
}
