//! A minimal ground station for the tests: listens where the autopilot's `udpout:` GCS link
//! sends, learns the vehicle's address from what arrives, records every message with its
//! arrival time, and sends commands and raw bytes back.

use link::frame::{Encoder, Parsed, parse_frame};
use link::gcs::signing::{LinkSigning, Verdict};
use link::mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavMessage, MavParamType, MavResult,
    PARAM_REQUEST_LIST_DATA, PARAM_SET_DATA,
};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// System id the test ground station sends as (QGroundControl's).
pub const GCS_SYSTEM_ID: u8 = 255;
/// Its component id (`MAV_COMP_ID_MISSIONPLANNER`).
pub const GCS_COMPONENT_ID: u8 = 190;

/// `MAV_CMD_COMPONENT_ARM_DISARM` parameters that arm.
pub const ARM: [f32; 7] = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
/// `MAV_CMD_COMPONENT_ARM_DISARM` parameters that disarm.
pub const DISARM: [f32; 7] = [0.0; 7];

/// One received message.
#[derive(Debug, Clone)]
pub struct Received {
    /// When it arrived.
    pub at: Instant,
    /// Sender system id.
    pub system_id: u32,
    /// The message.
    pub message: MavMessage,
}

/// The test ground station.
#[derive(Debug)]
pub struct GroundStation {
    socket: UdpSocket,
    encoder: Encoder,
    /// The vehicle's GCS-link address, once heard.
    pub vehicle: Option<SocketAddr>,
    /// Everything received, in order.
    pub received: Vec<Received>,
    buf: Vec<u8>,
    /// Signs what is sent (MAVLink 2 signing), when set.
    pub signing: Option<LinkSigning>,
    /// Checks the signature of every frame received, when set; verdicts counted in
    /// [`GroundStation::incoming`].
    pub verifier: Option<LinkSigning>,
    /// Verdicts on the frames received (with a verifier).
    pub incoming: std::collections::HashMap<Verdict, u64>,
    /// The last datagram sent (for replays).
    pub last_sent: Vec<u8>,
}

impl GroundStation {
    /// Binds a free port on 127.0.0.1.
    pub fn bind() -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("bind the ground station");
        socket
            .set_read_timeout(Some(Duration::from_millis(5)))
            .expect("read timeout");
        Self {
            socket,
            encoder: Encoder::new(GCS_SYSTEM_ID, GCS_COMPONENT_ID),
            vehicle: None,
            received: Vec::new(),
            buf: vec![0; 65_536],
            signing: None,
            verifier: None,
            incoming: std::collections::HashMap::new(),
            last_sent: Vec::new(),
        }
    }

    /// The `--gcs` URL that makes the autopilot send here.
    pub fn url(&self) -> String {
        format!("udpout:{}", self.socket.local_addr().expect("local addr"))
    }

    /// Reads what is pending (waiting up to one socket timeout); returns how many messages.
    pub fn pump(&mut self) -> usize {
        let mut n = 0;
        while let Ok((len, from)) = self.socket.recv_from(&mut self.buf) {
            let at = Instant::now();
            self.vehicle = Some(from);
            let mut i = 0;
            while i < len {
                let (used, parsed) = parse_frame(&self.buf[i..len]);
                match parsed {
                    Parsed::Frame(f) => {
                        if let Some(v) = &mut self.verifier {
                            *self
                                .incoming
                                .entry(v.verify(&self.buf[i..i + used]))
                                .or_default() += 1;
                        }
                        self.received.push(Received {
                            at,
                            system_id: f.header.system_id,
                            message: f.message,
                        });
                        n += 1;
                    }
                    Parsed::Dropped(_) => {}
                    Parsed::Incomplete => break,
                }
                i += used.max(1);
            }
        }
        n
    }

    /// Pumps until a message received from now on satisfies `f` (returns it) or `timeout`.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        mut f: impl FnMut(&MavMessage) -> bool,
    ) -> Option<Received> {
        let start = self.received.len();
        let end = Instant::now() + timeout;
        let mut checked = start;
        loop {
            self.pump();
            while checked < self.received.len() {
                if f(&self.received[checked].message) {
                    return Some(self.received[checked].clone());
                }
                checked += 1;
            }
            if Instant::now() >= end {
                return None;
            }
        }
    }

    /// Waits for the first message from the vehicle (its address is then known).
    pub fn wait_vehicle(&mut self, timeout: Duration) -> bool {
        self.wait_for(timeout, |_| true).is_some()
    }

    /// The next `HEARTBEAT` from the vehicle; panics if none comes within 3 s (it sends one a
    /// second).
    pub fn next_heartbeat(&mut self) -> HEARTBEAT_DATA {
        let r = self.wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::HEARTBEAT(_))
        });
        match r.map(|r| r.message) {
            Some(MavMessage::HEARTBEAT(hb)) => hb,
            _ => panic!("no HEARTBEAT within 3 s"),
        }
    }

    /// Sends one message to the vehicle.
    pub fn send(&mut self, message: &MavMessage) {
        let mut out = Vec::new();
        self.encoder.encode(message, &mut out);
        if let Some(s) = &mut self.signing {
            s.sign(&mut out);
        }
        self.send_raw(&out);
    }

    /// Sends raw bytes (one datagram) to the vehicle.
    pub fn send_raw(&mut self, bytes: &[u8]) {
        let to = self.vehicle.expect("vehicle address not known yet");
        let _ = self.socket.send_to(bytes, to);
        self.last_sent = bytes.to_vec();
    }

    /// A ground station's `HEARTBEAT` (keeps the GCS link alive for the autopilot).
    pub fn send_heartbeat(&mut self) {
        use link::mavlink::dialects::common::{MavAutopilot, MavModeFlag, MavState, MavType};
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }));
    }

    /// A `COMMAND_LONG` to system 1, component 1.
    pub fn command(&mut self, command: MavCmd, params: [f32; 7]) {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        }));
    }

    /// Sends `command` and waits for its `COMMAND_ACK` result.
    pub fn command_ack(
        &mut self,
        command: MavCmd,
        params: [f32; 7],
        timeout: Duration,
    ) -> Option<MavResult> {
        self.command(command, params);
        self.wait_for(
            timeout,
            |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command),
        )
        .and_then(|r| match r.message {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
    }

    /// Sends `command` and asserts it is accepted within 3 s (the panic shows the status
    /// texts received).
    pub fn accept(&mut self, command: MavCmd, params: [f32; 7]) {
        let r = self.command_ack(command, params, Duration::from_secs(3));
        assert_eq!(
            r,
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{command:?}: {:?}",
            self.status_texts()
        );
    }

    /// A `PARAM_SET` of `name` to `value`.
    pub fn param_set(&mut self, name: &str, value: f32) {
        self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
    }

    /// Every parameter (`PARAM_REQUEST_LIST`), as name → value; `None` if the list did not
    /// complete within `timeout`.
    pub fn param_list(
        &mut self,
        timeout: Duration,
    ) -> Option<std::collections::BTreeMap<String, f32>> {
        self.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        }));
        let mut got = std::collections::BTreeMap::new();
        let mut count = None;
        let end = Instant::now() + timeout;
        let mut seen = self.received.len();
        while Instant::now() < end {
            self.pump();
            for r in &self.received[seen..] {
                if let MavMessage::PARAM_VALUE(p) = &r.message {
                    count = Some(usize::from(p.param_count));
                    let name = p
                        .param_id
                        .to_str()
                        .unwrap_or("")
                        .trim_end_matches('\0')
                        .to_string();
                    got.insert(name, p.param_value);
                }
            }
            seen = self.received.len();
            if count.is_some_and(|n| got.len() >= n) {
                return Some(got);
            }
        }
        None
    }

    /// The texts of every `STATUSTEXT` received so far, with arrival times; a long text sent as
    /// MAVLink 2 chunks (same non-zero `id`, the last shorter than 50 bytes) is one entry, at
    /// the time of its last chunk.
    pub fn status_texts(&self) -> Vec<(Instant, String)> {
        let mut whole = Vec::new();
        let mut parts: std::collections::HashMap<u16, String> = std::collections::HashMap::new();
        for r in &self.received {
            let MavMessage::STATUSTEXT(s) = &r.message else {
                continue;
            };
            let chunk = status_text(s);
            if s.id == 0 {
                whole.push((r.at, chunk));
                continue;
            }
            let text = parts.entry(s.id).or_default();
            text.push_str(&chunk);
            if chunk.len() < 50 {
                whole.push((r.at, parts.remove(&s.id).unwrap_or_default()));
            }
        }
        whole
    }

    /// Arrival times of every `HEARTBEAT` received so far.
    pub fn heartbeats(&self) -> Vec<Instant> {
        self.received
            .iter()
            .filter(|r| matches!(r.message, MavMessage::HEARTBEAT(_)))
            .map(|r| r.at)
            .collect()
    }

    /// The largest value of the `NAMED_VALUE_INT` called `name` among the messages received
    /// from index `from` on.
    pub fn named_int_max(&self, from: usize, name: &str) -> Option<i32> {
        self.received[from..]
            .iter()
            .filter_map(|r| match &r.message {
                MavMessage::NAMED_VALUE_INT(v)
                    if v.name
                        .to_str()
                        .is_ok_and(|s| s.trim_end_matches('\0') == name) =>
                {
                    Some(v.value)
                }
                _ => None,
            })
            .max()
    }

    /// Drops the record (keeps the vehicle address).
    pub fn clear(&mut self) {
        self.received.clear();
    }
}

/// The text of a `STATUSTEXT`.
pub fn status_text(s: &link::mavlink::dialects::common::STATUSTEXT_DATA) -> String {
    let bytes: Vec<u8> = s.text.iter().copied().take_while(|&b| b != 0).collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// True for a `STATUSTEXT` containing `needle`.
pub fn is_text(m: &MavMessage, needle: &str) -> bool {
    matches!(m, MavMessage::STATUSTEXT(s) if status_text(s).contains(needle))
}
