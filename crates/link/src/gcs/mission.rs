//! The MAVLink mission protocol for `mission_type` MISSION, without sockets, as PX4's
//! `mavlink_mission.cpp` behaves:
//!
//! - upload: `MISSION_COUNT` → `MISSION_REQUEST_INT` for item 0, 1, … (each re-sent every
//!   [`RETRY_TIMEOUT`] while unanswered; the transfer is abandoned with a `STATUSTEXT` after
//!   [`PROTOCOL_TIMEOUT`] without progress) → `MISSION_ACK`. Every item is checked as it
//!   arrives (`fcs::mission::check_item`); the first refused one ends the transfer with its
//!   `MAV_MISSION_RESULT` and a `STATUSTEXT` naming the item and the reason. Only a complete,
//!   valid upload replaces the stored mission: a refused one leaves the previous intact.
//!   `MISSION_COUNT` 0 clears.
//! - download: `MISSION_REQUEST_LIST` → `MISSION_COUNT`; `MISSION_REQUEST_INT` (or the legacy
//!   `MISSION_REQUEST`, answered with `MISSION_ITEM_INT` as PX4 does) → the item as uploaded.
//! - `MISSION_CLEAR_ALL`, `MISSION_SET_CURRENT` (answered with `MISSION_CURRENT`),
//!   `MISSION_CURRENT` once a second.
//! - the legacy `MISSION_ITEM` (float coordinates) is accepted during an upload too; a
//!   non-finite latitude or longitude in it is refused (`MAV_MISSION_INVALID_PARAM5_X`/`6_Y`).
//!
//! Time is the caller's (wall clock, [`MissionProtocol::tick`]): the timeouts are a ground
//! station's, not the control loop's.

// MISSION_ITEM, MISSION_REQUEST and MISSION_SET_CURRENT are deprecated in the spec and still
// sent by ground tools; PX4 answers them, and so does this module.
#![allow(deprecated)]

use super::core::{Dest, Output};
use super::encode;
use super::types::{Origin, Severity};
use fcs::mission::{self, Home, Item, Plan};
use fcs::modes::{MissionProgress, MissionStatus};
use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_CURRENT_DATA, MISSION_ITEM_DATA,
    MISSION_ITEM_INT_DATA, MISSION_REQUEST_INT_DATA, MavCmd, MavFrame, MavMessage,
    MavMissionResult, MavMissionType, MissionState,
};
use num_traits::{FromPrimitive, ToPrimitive};
use std::sync::Arc;
use std::time::Duration;

/// An unanswered `MISSION_REQUEST_INT` is sent again after this long (PX4's
/// `MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT`).
pub const RETRY_TIMEOUT: Duration = Duration::from_millis(250);
/// An upload without progress for this long is abandoned (PX4's
/// `MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT`).
pub const PROTOCOL_TIMEOUT: Duration = Duration::from_secs(5);
/// Most items a mission may hold (larger uploads get `MAV_MISSION_NO_SPACE`).
pub const MAX_ITEMS: u16 = mission::MAX_ITEMS;

/// Who a transfer is with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Partner {
    origin: Origin,
}

impl Partner {
    fn dest(&self) -> Dest {
        Dest::Peer {
            link: self.origin.link,
            peer: self.origin.peer,
        }
    }

    fn same(&self, o: &Origin) -> bool {
        self.origin.link == o.link
            && self.origin.peer == o.peer
            && self.origin.system_id == o.system_id
            && self.origin.component_id == o.component_id
    }
}

#[derive(Debug, Clone)]
struct Upload {
    partner: Partner,
    count: u16,
    items: Vec<Item>,
    actions: Vec<mission::Action>,
    last_request: Duration,
    last_progress: Duration,
}

/// A mission accepted by the protocol: its items as uploaded (for download) and its plan (for
/// the flight).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mission {
    /// The items, index = sequence number.
    pub items: Vec<Item>,
    /// Their checked plan.
    pub plan: Plan,
}

/// The protocol state.
#[derive(Debug, Clone, Default)]
pub struct MissionProtocol {
    mission: Arc<Mission>,
    current: u16,
    /// Changes with every accepted upload or clear (`MISSION_CURRENT.mission_id`, `opaque_id`).
    id: u32,
    upload: Option<Upload>,
    now: Duration,
    /// The mission changed since the last [`MissionProtocol::take_changed`].
    changed: bool,
    /// Where the flight of the mission is (from the control loop's snapshots).
    progress: Option<MissionProgress>,
    /// Mission and current-item requests handed to the control loop (wrapping).
    forwarded: u32,
}

/// The legacy-frame → int-frame equivalent for the stored item (download sends INT frames).
fn frame_id(f: MavFrame) -> u8 {
    f.to_u8().unwrap_or(u8::MAX)
}

fn item_of_int(d: &MISSION_ITEM_INT_DATA) -> Item {
    Item {
        seq: d.seq,
        frame: frame_id(d.frame),
        command: d.command as u16,
        current: d.current,
        autocontinue: d.autocontinue,
        params: [d.param1, d.param2, d.param3, d.param4],
        x: d.x,
        y: d.y,
        z: d.z,
    }
}

/// A legacy `MISSION_ITEM`: degrees as f32 → degE7 (non-finite refused by the caller).
fn item_of_float(d: &MISSION_ITEM_DATA) -> Result<Item, (u8, &'static str)> {
    let e7 = |v: f32, index: u8, what: &'static str| -> Result<i32, (u8, &'static str)> {
        let e = f64::from(v) * 1e7;
        if e.is_finite() && e.abs() <= f64::from(i32::MAX) {
            Ok(e.round() as i32)
        } else {
            Err((index, what))
        }
    };
    // A position item's coordinates matter; a DO item's x/y are free parameters.
    let positional = d.command as u16 != mission::DO_CHANGE_SPEED
        && d.command as u16 != mission::NAV_RETURN_TO_LAUNCH;
    let (x, y) = if positional {
        (
            e7(d.x, 5, "latitude not finite")?,
            e7(d.y, 6, "longitude not finite")?,
        )
    } else {
        (0, 0)
    };
    Ok(Item {
        seq: d.seq,
        frame: frame_id(d.frame),
        command: d.command as u16,
        current: d.current,
        autocontinue: d.autocontinue,
        params: [d.param1, d.param2, d.param3, d.param4],
        x,
        y,
        z: d.z,
    })
}

fn result_of(id: u8) -> MavMissionResult {
    MavMissionResult::from_u8(id).unwrap_or(MavMissionResult::MAV_MISSION_ERROR)
}

/// What [`MissionProtocol::on_message`] made of a mission message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// Answered or applied.
    Yes,
    /// Refused (with an answer saying why).
    Refused,
    /// Not for this protocol (another mission type is the caller's), or ignored.
    Ignored,
}

impl MissionProtocol {
    /// The stored mission.
    pub fn mission(&self) -> &Arc<Mission> {
        &self.mission
    }

    /// The current item.
    pub fn current(&self) -> u16 {
        self.current
    }

    /// An upload is in progress.
    pub fn uploading(&self) -> bool {
        self.upload.is_some()
    }

    /// The stored mission if it changed (accepted upload, clear) since the last call.
    pub fn take_changed(&mut self) -> Option<Arc<Mission>> {
        std::mem::take(&mut self.changed).then(|| self.mission.clone())
    }

    /// A mission or current-item request was handed to the control loop.
    pub fn forwarded(&mut self) {
        self.forwarded = self.forwarded.wrapping_add(1);
    }

    /// A request counted by [`MissionProtocol::forwarded`] was dropped (queue full).
    pub fn forward_lost(&mut self) {
        self.forwarded = self.forwarded.wrapping_sub(1);
    }

    /// The control loop reports the item it flies now (`MISSION_CURRENT` follows it).
    pub fn set_current_from_flight(&mut self, seq: u16) {
        self.current = seq;
    }

    /// Follows the control loop's mission status (a snapshot's): true when the current item
    /// or the progress changed (send `MISSION_CURRENT` now). A status for another mission
    /// (the loop has not taken a new upload yet: other item count) is ignored.
    /// `applied`: the mission and current-item requests the loop had applied when it made the
    /// status; a status older than the last request is ignored (it would undo a set-current).
    pub fn follow_flight(&mut self, status: &MissionStatus, applied: u32) -> bool {
        if usize::from(status.total) != self.mission.items.len()
            || self.changed
            || applied != self.forwarded
        {
            return false;
        }
        let progress = (status.total > 0).then_some(status.progress);
        let moved = status.current != self.current || progress != self.progress;
        self.current = status.current;
        self.progress = progress;
        moved
    }

    fn mission_current(&self) -> MavMessage {
        let total = u16::try_from(self.mission.items.len()).unwrap_or(u16::MAX);
        MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
            seq: self.current,
            total,
            mission_state: match (total, self.progress) {
                (0, _) => MissionState::MISSION_STATE_NO_MISSION,
                (_, Some(MissionProgress::Active)) => MissionState::MISSION_STATE_ACTIVE,
                (_, Some(MissionProgress::Paused)) => MissionState::MISSION_STATE_PAUSED,
                (_, Some(MissionProgress::Complete)) => MissionState::MISSION_STATE_COMPLETE,
                _ => MissionState::MISSION_STATE_NOT_STARTED,
            },
            mission_mode: 0,
            mission_id: self.id,
            fence_id: 0,
            rally_points_id: 0,
        })
    }

    /// The once-a-second `MISSION_CURRENT` to every link.
    pub fn second(&self, out: &mut Vec<Output>) {
        out.push(Output::Send(Dest::All, self.mission_current()));
    }

    fn ack(&self, to: &Origin, result: MavMissionResult, out: &mut Vec<Output>) {
        out.push(Output::Send(
            Dest::Peer {
                link: to.link,
                peer: to.peer,
            },
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to.system_id,
                target_component: to.component_id,
                mavtype: result,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                opaque_id: self.id,
            }),
        ));
    }

    fn text(to: Dest, text: &str, out: &mut Vec<Output>) {
        for m in encode::statustexts(Severity::Warning, text) {
            out.push(Output::Send(to, m));
        }
    }

    fn request(u: &Upload, out: &mut Vec<Output>) {
        let seq = u16::try_from(u.items.len()).unwrap_or(u16::MAX);
        out.push(Output::Send(
            u.partner.dest(),
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: u.partner.origin.system_id,
                target_component: u.partner.origin.component_id,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        ));
    }

    fn store(&mut self, mission: Mission) {
        self.mission = Arc::new(mission);
        self.current = 0;
        self.progress = None;
        self.id = self.id.wrapping_add(1);
        self.changed = true;
    }

    /// Wall-clock time `now` (any fixed epoch): re-sends an unanswered request, abandons a
    /// stalled upload.
    pub fn tick(&mut self, now: Duration, out: &mut Vec<Output>) {
        self.now = now;
        let Some(u) = &mut self.upload else { return };
        if now.saturating_sub(u.last_progress) >= PROTOCOL_TIMEOUT {
            let seq = u.items.len();
            let to = u.partner.dest();
            self.upload = None;
            Self::text(
                to,
                &format!("mission upload timed out at item {seq}: previous mission kept"),
                out,
            );
        } else if now.saturating_sub(u.last_request) >= RETRY_TIMEOUT {
            u.last_request = now;
            Self::request(u, out);
        }
    }

    /// A mission-protocol message of `mission_type` MISSION from `from`. `home` and
    /// `max_hor_dist_m` (`GF_MAX_HOR_DIST`) are what items are checked against; `armed`
    /// is for the texts.
    pub fn on_message(
        &mut self,
        from: &Origin,
        message: &MavMessage,
        home: &Home,
        max_hor_dist_m: f64,
        out: &mut Vec<Output>,
    ) -> Handled {
        let to = Dest::Peer {
            link: from.link,
            peer: from.peer,
        };
        match message {
            MavMessage::MISSION_COUNT(d) => {
                if let Some(u) = &self.upload {
                    if u.partner.same(from) && u.items.is_empty() {
                        // Our first request was lost and the sender starts over: PX4 asks again.
                        let u = Upload {
                            partner: u.partner,
                            count: d.count,
                            items: Vec::with_capacity(usize::from(d.count)),
                            actions: Vec::with_capacity(usize::from(d.count)),
                            last_request: self.now,
                            last_progress: self.now,
                        };
                        Self::request(&u, out);
                        self.upload = Some(u);
                        return Handled::Yes;
                    }
                    Self::text(
                        to,
                        "mission upload refused: another one is in progress",
                        out,
                    );
                    self.ack(from, MavMissionResult::MAV_MISSION_DENIED, out);
                    return Handled::Refused;
                }
                if d.count == 0 {
                    self.store(Mission::default());
                    self.ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, out);
                    return Handled::Yes;
                }
                if d.count > MAX_ITEMS {
                    Self::text(
                        to,
                        &format!("mission of {} items refused: at most {MAX_ITEMS}", d.count),
                        out,
                    );
                    self.ack(from, MavMissionResult::MAV_MISSION_NO_SPACE, out);
                    return Handled::Refused;
                }
                let u = Upload {
                    partner: Partner { origin: *from },
                    count: d.count,
                    items: Vec::with_capacity(usize::from(d.count)),
                    actions: Vec::with_capacity(usize::from(d.count)),
                    last_request: self.now,
                    last_progress: self.now,
                };
                Self::request(&u, out);
                self.upload = Some(u);
                Handled::Yes
            }
            MavMessage::MISSION_ITEM_INT(d) => {
                self.item(from, Ok(item_of_int(d)), home, max_hor_dist_m, out)
            }
            MavMessage::MISSION_ITEM(d) => {
                let seq = d.seq;
                let item = item_of_float(d).map_err(|e| (seq, e));
                self.item(from, item, home, max_hor_dist_m, out)
            }
            MavMessage::MISSION_REQUEST_LIST(_) => {
                let count = u16::try_from(self.mission.items.len()).unwrap_or(u16::MAX);
                out.push(Output::Send(
                    to,
                    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                        count,
                        target_system: from.system_id,
                        target_component: from.component_id,
                        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                        opaque_id: self.id,
                    }),
                ));
                Handled::Yes
            }
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA { seq, .. }) => {
                self.send_item(from, *seq, out)
            }
            #[allow(deprecated)]
            MavMessage::MISSION_REQUEST(d) => self.send_item(from, d.seq, out),
            MavMessage::MISSION_CLEAR_ALL(_) => {
                if self.upload.is_some() {
                    self.upload = None;
                }
                self.store(Mission::default());
                self.ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, out);
                Handled::Yes
            }
            #[allow(deprecated)]
            MavMessage::MISSION_SET_CURRENT(d) => {
                if usize::from(d.seq) < self.mission.items.len() {
                    self.current = d.seq;
                    out.push(Output::Send(Dest::All, self.mission_current()));
                    Handled::Yes
                } else {
                    Self::text(
                        to,
                        &format!(
                            "MISSION_SET_CURRENT {}: not in the mission of {} items",
                            d.seq,
                            self.mission.items.len()
                        ),
                        out,
                    );
                    Handled::Refused
                }
            }
            // The end of a download (the sender confirms), or an answer to someone else.
            MavMessage::MISSION_ACK(_) => Handled::Yes,
            _ => Handled::Ignored,
        }
    }

    /// `MAV_CMD_DO_SET_MISSION_CURRENT`: Ok, or why not.
    pub fn set_current(&mut self, seq: i64, out: &mut Vec<Output>) -> Result<(), String> {
        let n = self.mission.items.len();
        match u16::try_from(seq) {
            Ok(s) if usize::from(s) < n => {
                self.current = s;
                out.push(Output::Send(Dest::All, self.mission_current()));
                Ok(())
            }
            _ => Err(format!("item {seq} not in the mission of {n} items")),
        }
    }

    fn send_item(&self, from: &Origin, seq: u16, out: &mut Vec<Output>) -> Handled {
        let Some(it) = self.mission.items.get(usize::from(seq)) else {
            self.ack(from, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, out);
            return Handled::Refused;
        };
        out.push(Output::Send(
            Dest::Peer {
                link: from.link,
                peer: from.peer,
            },
            MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1: it.params[0],
                param2: it.params[1],
                param3: it.params[2],
                param4: it.params[3],
                x: it.x,
                y: it.y,
                z: it.z,
                seq,
                // Stored items were decoded from these enums, so they convert back.
                command: MavCmd::from_u16(it.command).unwrap_or(MavCmd::MAV_CMD_NAV_WAYPOINT),
                target_system: from.system_id,
                target_component: from.component_id,
                frame: MavFrame::from_u8(it.frame).unwrap_or(MavFrame::MAV_FRAME_GLOBAL),
                current: u8::from(seq == self.current),
                autocontinue: it.autocontinue,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        ));
        Handled::Yes
    }

    fn item(
        &mut self,
        from: &Origin,
        item: Result<Item, (u16, (u8, &'static str))>,
        home: &Home,
        max_hor_dist_m: f64,
        out: &mut Vec<Output>,
    ) -> Handled {
        let to = Dest::Peer {
            link: from.link,
            peer: from.peer,
        };
        let Some(u) = &mut self.upload else {
            // PX4 ignores items outside an upload (a late duplicate).
            return Handled::Ignored;
        };
        if !u.partner.same(from) {
            return Handled::Ignored;
        }
        let expected = u16::try_from(u.items.len()).unwrap_or(u16::MAX);
        let seq = match &item {
            Ok(i) => i.seq,
            Err((seq, _)) => *seq,
        };
        if seq != expected {
            // A duplicate of an item already stored, or one ahead: ask for the one expected.
            Self::request(u, out);
            return Handled::Yes;
        }
        let checked = item.map_err(|(_, (index, what))| mission::Problem::Param { index, what });
        let checked =
            checked.and_then(|it| mission::check_item(&it, home, max_hor_dist_m).map(|a| (it, a)));
        match checked {
            Err(problem) => {
                self.upload = None;
                let text = format!("mission item {seq}: {problem}");
                Self::text(to, &text, out);
                self.ack(from, result_of(problem.result()), out);
                Handled::Refused
            }
            Ok((it, action)) => {
                u.items.push(it);
                u.actions.push(action);
                u.last_progress = self.now;
                u.last_request = self.now;
                if u.items.len() < usize::from(u.count) {
                    Self::request(u, out);
                    return Handled::Yes;
                }
                let (items, actions) =
                    (std::mem::take(&mut u.items), std::mem::take(&mut u.actions));
                self.upload = None;
                self.store(Mission {
                    items,
                    plan: Plan { actions },
                });
                self.ack(from, MavMissionResult::MAV_MISSION_ACCEPTED, out);
                Handled::Yes
            }
        }
    }
}

/// Home as `fcs::mission` takes it.
pub fn home_of(origin: &crate::sim::GeoOrigin) -> Home {
    Home {
        lat_e7: origin.lat_e7,
        lon_e7: origin.lon_e7,
        alt_msl_m: f64::from(origin.alt_mm) / 1000.0,
    }
}

/// The messages a ground station sends to upload `items` (`seq` = index): `MISSION_COUNT`,
/// then every item as `MISSION_ITEM_INT`, in order. Given to [`MissionProtocol::on_message`]
/// one after the other from one sender, each item answers the request the message before it
/// caused, so the mission is checked and stored exactly as an upload is (`mission_id`
/// advanced, [`MissionProtocol::take_changed`] reporting it): how a mission given at start
/// (`autopilot --mission FILE`, `GcsConfig::mission`) is stored. `Err`: an item whose command
/// or frame MAVLink cannot name, or more than [`MAX_ITEMS`] items.
pub fn upload_messages(items: &[Item]) -> Result<Vec<MavMessage>, String> {
    use crate::sim::{AUTOPILOT_COMPONENT_ID, SYSTEM_ID};
    let count = u16::try_from(items.len())
        .ok()
        .filter(|&n| n <= MAX_ITEMS)
        .ok_or_else(|| format!("{} items: at most {MAX_ITEMS}", items.len()))?;
    let mut out = Vec::with_capacity(items.len() + 1);
    out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: SYSTEM_ID,
        target_component: AUTOPILOT_COMPONENT_ID,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    for (seq, it) in (0..count).zip(items) {
        let command = MavCmd::from_u16(it.command)
            .ok_or_else(|| format!("item {seq}: command {} unknown to MAVLink", it.command))?;
        let frame = MavFrame::from_u8(it.frame)
            .ok_or_else(|| format!("item {seq}: frame {} unknown to MAVLink", it.frame))?;
        out.push(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: it.params[0],
            param2: it.params[1],
            param3: it.params[2],
            param4: it.params[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq,
            command,
            target_system: SYSTEM_ID,
            target_component: AUTOPILOT_COMPONENT_ID,
            frame,
            current: it.current,
            autocontinue: it.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        MISSION_CLEAR_ALL_DATA, MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA,
    };

    const HOME: Home = Home {
        lat_e7: 473_977_420,
        lon_e7: 85_455_940,
        alt_msl_m: 488.0,
    };

    fn gcs() -> Origin {
        Origin {
            link: 0,
            peer: "127.0.0.1:14550".parse().unwrap(),
            system_id: 255,
            component_id: 190,
        }
    }

    fn count(n: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    }

    fn wp(seq: u16, north_e7: i32, z: f32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            param1: 1.5,
            param2: 0.75,
            param3: 0.0,
            param4: f32::NAN,
            x: HOME.lat_e7 + north_e7,
            y: HOME.lon_e7 + 7,
            z,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            current: 0,
            autocontinue: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }
    }

    fn run(p: &mut MissionProtocol, m: MavMessage) -> (Handled, Vec<Output>) {
        let mut out = Vec::new();
        let h = p.on_message(&gcs(), &m, &HOME, 0.0, &mut out);
        (h, out)
    }

    fn requested(out: &[Output]) -> Vec<u16> {
        out.iter()
            .filter_map(|o| match o {
                Output::Send(_, MavMessage::MISSION_REQUEST_INT(r)) => Some(r.seq),
                _ => None,
            })
            .collect()
    }

    fn acks(out: &[Output]) -> Vec<MavMissionResult> {
        out.iter()
            .filter_map(|o| match o {
                Output::Send(_, MavMessage::MISSION_ACK(a)) => Some(a.mavtype),
                _ => None,
            })
            .collect()
    }

    /// The STATUSTEXTs, chunks (same non-zero id) joined.
    fn texts(out: &[Output]) -> Vec<String> {
        let mut v: Vec<(u16, String)> = Vec::new();
        for o in out {
            if let Output::Send(_, MavMessage::STATUSTEXT(t)) = o {
                let s = t
                    .text
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_owned();
                match v.last_mut() {
                    Some((id, text)) if t.id != 0 && *id == t.id => text.push_str(&s),
                    _ => v.push((t.id, s)),
                }
            }
        }
        v.into_iter().map(|(_, s)| s).collect()
    }

    fn upload(p: &mut MissionProtocol, items: &[MISSION_ITEM_INT_DATA]) -> Vec<Output> {
        let (_, mut all) = run(p, count(items.len() as u16));
        for it in items {
            let (_, out) = run(p, MavMessage::MISSION_ITEM_INT(it.clone()));
            all.extend(out);
        }
        all
    }

    #[test]
    fn an_upload_requests_each_item_acks_and_downloads_every_field_back() {
        let mut p = MissionProtocol::default();
        let items = [wp(0, 1000, 5.0), wp(1, 2000, 6.0), wp(2, 3000, 7.0)];
        let (_, out) = run(&mut p, count(3));
        assert_eq!(requested(&out), [0]);
        let (_, out) = run(&mut p, MavMessage::MISSION_ITEM_INT(items[0].clone()));
        assert_eq!(requested(&out), [1]);
        let (_, out) = run(&mut p, MavMessage::MISSION_ITEM_INT(items[1].clone()));
        assert_eq!(requested(&out), [2]);
        let (_, out) = run(&mut p, MavMessage::MISSION_ITEM_INT(items[2].clone()));
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_ACCEPTED]);
        assert!(p.take_changed().is_some_and(|m| m.plan.len() == 3));
        assert!(p.take_changed().is_none());

        let (_, out) = run(
            &mut p,
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        );
        let [Output::Send(_, MavMessage::MISSION_COUNT(c))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(c.count, 3);
        for (i, want) in items.iter().enumerate() {
            let (_, out) = run(
                &mut p,
                MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                    seq: i as u16,
                    target_system: 1,
                    target_component: 1,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                }),
            );
            let [Output::Send(_, MavMessage::MISSION_ITEM_INT(got))] = out.as_slice() else {
                panic!("{out:?}")
            };
            let mut want = want.clone();
            want.target_system = 255;
            want.target_component = 190;
            want.current = u8::from(i == 0);
            // NaN != NaN: compare param4 by bits, the rest as a whole.
            assert_eq!(got.param4.to_bits(), want.param4.to_bits());
            want.param4 = 0.0;
            let mut got = got.clone();
            got.param4 = 0.0;
            assert_eq!(got, want);
        }
    }

    #[test]
    fn a_refused_item_ends_the_upload_with_its_reason_and_keeps_the_previous_mission() {
        let mut p = MissionProtocol::default();
        upload(&mut p, &[wp(0, 1000, 5.0)]);
        let before = p.mission().clone();
        let mut bad = wp(1, 2000, f32::NAN);
        let out = upload(&mut p, &[wp(0, 1000, 5.0), bad.clone()]);
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_INVALID_PARAM7]);
        assert_eq!(texts(&out), ["mission item 1: param7 altitude not finite"]);
        assert!(Arc::ptr_eq(p.mission(), &before));
        assert!(!p.uploading());

        bad = wp(0, 1000, 5.0);
        bad.command = MavCmd::MAV_CMD_NAV_LOITER_UNLIM;
        let out = upload(&mut p, &[bad.clone()]);
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_UNSUPPORTED]);
        assert_eq!(texts(&out), ["mission item 0: command 17 unsupported"]);

        bad = wp(0, 1000, 5.0);
        bad.frame = MavFrame::MAV_FRAME_LOCAL_NED;
        let out = upload(&mut p, &[bad.clone()]);
        assert_eq!(
            acks(&out),
            [MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME]
        );
        assert!(Arc::ptr_eq(p.mission(), &before));

        // Beyond GF_MAX_HOR_DIST = 100 m: 2000e-7° north is 22 m, 20000e-7° is 222 m.
        let mut out = Vec::new();
        p.on_message(&gcs(), &count(1), &HOME, 100.0, &mut out);
        p.on_message(
            &gcs(),
            &MavMessage::MISSION_ITEM_INT(wp(0, 20_000, 5.0)),
            &HOME,
            100.0,
            &mut out,
        );
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_INVALID_PARAM5_X]);
        assert_eq!(texts(&out), ["mission item 0: 223 m from home > 100 m"]);
        assert!(Arc::ptr_eq(p.mission(), &before));
    }

    #[test]
    fn unanswered_requests_are_resent_and_a_stalled_upload_is_abandoned() {
        let mut p = MissionProtocol::default();
        let mut out = Vec::new();
        p.tick(Duration::from_secs(10), &mut out);
        let (_, out) = run(&mut p, count(2));
        assert_eq!(requested(&out), [0]);
        let mut out = Vec::new();
        p.tick(Duration::from_millis(10_100), &mut out);
        assert!(requested(&out).is_empty(), "not yet: {out:?}");
        p.tick(Duration::from_millis(10_250), &mut out);
        assert_eq!(requested(&out), [0]);
        // An item out of order: the expected one is asked for again.
        let (_, out) = run(&mut p, MavMessage::MISSION_ITEM_INT(wp(1, 1000, 5.0)));
        assert_eq!(requested(&out), [0]);
        let (_, out) = run(&mut p, MavMessage::MISSION_ITEM_INT(wp(0, 1000, 5.0)));
        assert_eq!(requested(&out), [1]);
        // Progress was at 10.25 s (the last tick before the item): 5 s later it is abandoned.
        let mut out = Vec::new();
        p.tick(Duration::from_millis(15_200), &mut out);
        assert!(p.uploading());
        p.tick(Duration::from_millis(15_300), &mut out);
        assert!(!p.uploading());
        assert!(
            texts(&out)
                .iter()
                .any(|t| t == "mission upload timed out at item 1: previous mission kept"),
            "{out:?}"
        );
        assert!(p.mission().items.is_empty());
    }

    #[test]
    #[allow(deprecated)]
    fn clear_set_current_and_the_legacy_messages() {
        let mut p = MissionProtocol::default();
        upload(&mut p, &[wp(0, 1000, 5.0), wp(1, 2000, 5.0)]);
        let (h, out) = run(
            &mut p,
            MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq: 1,
                target_system: 1,
                target_component: 1,
            }),
        );
        assert_eq!(h, Handled::Yes);
        assert!(matches!(
            out.as_slice(),
            [Output::Send(Dest::All, MavMessage::MISSION_CURRENT(c))] if c.seq == 1 && c.total == 2
        ));
        let (h, out) = run(
            &mut p,
            MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq: 5,
                target_system: 1,
                target_component: 1,
            }),
        );
        assert_eq!(h, Handled::Refused);
        assert_eq!(
            texts(&out),
            ["MISSION_SET_CURRENT 5: not in the mission of 2 items"]
        );
        assert_eq!(p.current(), 1);
        // The legacy MISSION_REQUEST gets a MISSION_ITEM_INT, as from PX4.
        let (_, out) = run(
            &mut p,
            MavMessage::MISSION_REQUEST(mavlink::dialects::common::MISSION_REQUEST_DATA {
                seq: 1,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        );
        assert!(matches!(
            out.as_slice(),
            [Output::Send(_, MavMessage::MISSION_ITEM_INT(i))] if i.seq == 1 && i.current == 1
        ));
        // A legacy MISSION_ITEM with a NaN latitude is refused by parameter.
        let (_, _) = run(&mut p, count(1));
        let (_, out) = run(
            &mut p,
            MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                x: f32::NAN,
                y: 8.5,
                z: 5.0,
                seq: 0,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                ..MISSION_ITEM_DATA::default()
            }),
        );
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_INVALID_PARAM5_X]);
        assert_eq!(texts(&out), ["mission item 0: param5 latitude not finite"]);
        assert_eq!(p.mission().items.len(), 2);
        let (_, out) = run(
            &mut p,
            MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
        );
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_ACCEPTED]);
        assert!(p.mission().items.is_empty());
    }

    #[test]
    fn home_agrees_with_the_global_position_conversion() {
        let o = crate::sim::GeoOrigin::PX4_SITL_HOME;
        let h = home_of(&o);
        let (lat, lon) = (o.lat_e7 + 123_456, o.lon_e7 - 654_321);
        let want = o.to_ned_m(lat, lon, o.alt_mm);
        let got = h.to_ne_m(lat, lon);
        assert!((got[0] - want.x).abs() < 1e-9 && (got[1] - want.y).abs() < 1e-9);
    }

    #[test]
    fn upload_messages_store_a_mission_as_a_ground_station_upload_does() {
        let items: Vec<Item> = [wp(0, 1000, 5.0), wp(1, 2000, 6.0)]
            .iter()
            .map(item_of_int)
            .collect();
        let mut p = MissionProtocol::default();
        let mut acked = Vec::new();
        for m in upload_messages(&items).unwrap() {
            let (h, out) = run(&mut p, m);
            assert_eq!(h, Handled::Yes);
            acked.extend(acks(&out));
        }
        assert_eq!(acked, [MavMissionResult::MAV_MISSION_ACCEPTED]);
        assert!(!p.uploading());
        let m = p.take_changed().expect("marked changed");
        // (Debug: param4 is NaN, "unset", in both.)
        assert_eq!(format!("{:?}", m.items), format!("{items:?}"));
        assert_eq!(m.plan.len(), 2);
        let mut out = Vec::new();
        p.second(&mut out);
        let [Output::Send(_, MavMessage::MISSION_CURRENT(c))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(c.total, 2);
        // A refused item is refused as in an upload: the stored mission stays.
        let mut bad = items.clone();
        bad[1].z = f32::NAN;
        let mut out = Vec::new();
        for m in upload_messages(&bad).unwrap() {
            out.extend(run(&mut p, m).1);
        }
        assert_eq!(acks(&out), [MavMissionResult::MAV_MISSION_INVALID_PARAM7]);
        assert!(p.take_changed().is_none());
        assert_eq!(format!("{:?}", p.mission().items), format!("{items:?}"));
        // What MAVLink cannot carry is refused before.
        let unknown = Item {
            command: 1,
            ..items[0]
        };
        assert_eq!(
            upload_messages(&[unknown]),
            Err("item 0: command 1 unknown to MAVLink".into())
        );
    }
}
