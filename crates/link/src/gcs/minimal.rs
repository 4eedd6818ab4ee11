//! The first, minimal GCS hub (kept while the autopilot moves to [`super::Gcs`]).
//!
//! The hub runs the `mavlink` crate's async connections (any `udpin:`/`udpout:`/`tcpin:`/
//! `tcpout:` string) on a current-thread tokio runtime in its own thread, so the control
//! thread never blocks on a ground tool: it hands messages over through a bounded channel
//! (`try_send`; a full channel drops and counts) and polls commands from a std channel.
//!
//! What it does today: `HEARTBEAT` (`MAV_TYPE_QUADROTOR`, `MAV_AUTOPILOT_GENERIC`,
//! `CUSTOM_MODE_ENABLED` + `SAFETY_ARMED` when armed, PX4 custom mode), `NAMED_VALUE_FLOAT`
//! `DF1`…`DF4`, `MAV_CMD_INJECT_FAILURE` handed to the autopilot (to forward on the sim link)
//! with the plant's `COMMAND_ACK` relayed back to the link that asked, and every other
//! command answered `MAV_RESULT_UNSUPPORTED`.

use super::encode::{FAULT_ESTIMATE_NAMES, heartbeat, named_value_float};
use crate::endpoint::Endpoint;
use crate::error::{CommandError, LinkError};
use crate::sim::{AUTOPILOT_COMPONENT_ID, CommandOutcome, FailureCommand, SYSTEM_ID, command_ack};
use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{AsyncMavConnection, MavHeader, MavlinkVersion};
use num_traits::FromPrimitive;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

/// What the hub hands to the autopilot.
#[derive(Debug, Clone, PartialEq)]
pub enum GcsIn {
    /// A valid `MAV_CMD_INJECT_FAILURE` to forward to the plant.
    InjectFailure {
        /// Index of the GCS link it came from (for the `COMMAND_ACK`).
        link: usize,
        /// Sender system/component.
        from: (u8, u8),
        /// The command.
        command: FailureCommand,
    },
}

enum GcsOut {
    All(MavMessage),
    To(usize, MavMessage),
}

/// The GCS links of one autopilot.
pub struct GcsHub {
    out: Option<tokio::sync::mpsc::Sender<GcsOut>>,
    inbox: std::sync::mpsc::Receiver<GcsIn>,
    thread: Option<JoinHandle<()>>,
    dropped: Arc<AtomicU64>,
    links: usize,
}

impl std::fmt::Debug for GcsHub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GcsHub")
            .field("links", &self.links)
            .field("dropped", &self.dropped())
            .finish()
    }
}

/// Messages queued towards the ground tools before the hub drops new ones.
const OUT_QUEUE: usize = 4096;

impl GcsHub {
    /// Opens every endpoint (a `tcpout` that cannot connect is an error) and starts the hub.
    /// With no endpoints the hub is inert.
    pub fn start(endpoints: &[Endpoint]) -> Result<Self, LinkError> {
        let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<GcsOut>(OUT_QUEUE);
        let (in_tx, inbox) = std::sync::mpsc::channel::<GcsIn>();
        let dropped = Arc::new(AtomicU64::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), LinkError>>();
        let endpoints = endpoints.to_vec();
        let links = endpoints.len();
        let thread = std::thread::Builder::new()
            .name("gcs".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(r) => r,
                    Err(source) => {
                        let _ = ready_tx.send(Err(LinkError::Io {
                            endpoint: "gcs".into(),
                            op: "start runtime",
                            source,
                        }));
                        return;
                    }
                };
                runtime.block_on(async move {
                    let mut conns = Vec::new();
                    for ep in &endpoints {
                        match mavlink::connect_async::<MavMessage>(&ep.url).await {
                            Ok(mut c) => {
                                c.set_protocol_version(MavlinkVersion::V2);
                                conns.push(Arc::new(c));
                            }
                            Err(source) => {
                                let _ = ready_tx.send(Err(LinkError::Io {
                                    endpoint: ep.url.clone(),
                                    op: "connect",
                                    source,
                                }));
                                return;
                            }
                        }
                    }
                    let _ = ready_tx.send(Ok(()));
                    let header = MavHeader {
                        system_id: u32::from(SYSTEM_ID),
                        component_id: AUTOPILOT_COMPONENT_ID,
                        sequence: 0,
                    };
                    for (i, conn) in conns.iter().enumerate() {
                        let conn = conn.clone();
                        let in_tx = in_tx.clone();
                        tokio::spawn(async move {
                            loop {
                                match conn.recv().await {
                                    Ok((h, msg)) => {
                                        if let Some(reply) = handle_incoming(i, &h, msg, &in_tx) {
                                            let _ = conn.send(&header, &reply).await;
                                        }
                                    }
                                    Err(mavlink::error::MessageReadError::Io(e))
                                        if e.kind() != std::io::ErrorKind::WouldBlock =>
                                    {
                                        break;
                                    }
                                    Err(_) => {}
                                }
                            }
                        });
                    }
                    while let Some(item) = out_rx.recv().await {
                        match item {
                            GcsOut::All(msg) => {
                                for conn in &conns {
                                    let _ = conn.send(&header, &msg).await;
                                }
                            }
                            GcsOut::To(i, msg) => {
                                if let Some(conn) = conns.get(i) {
                                    let _ = conn.send(&header, &msg).await;
                                }
                            }
                        }
                    }
                });
            })
            .map_err(|source| LinkError::Io {
                endpoint: "gcs".into(),
                op: "spawn thread",
                source,
            })?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = thread.join();
                return Err(e);
            }
            Err(_) => {
                let _ = thread.join();
                return Err(LinkError::Io {
                    endpoint: "gcs".into(),
                    op: "start",
                    source: std::io::Error::other("GCS thread ended during start-up"),
                });
            }
        }
        Ok(Self {
            out: Some(out_tx),
            inbox,
            thread: Some(thread),
            dropped,
            links,
        })
    }

    /// Number of GCS links.
    pub fn links(&self) -> usize {
        self.links
    }

    /// Messages dropped because the hub was behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    fn push(&self, item: GcsOut) {
        if self.links == 0 {
            return;
        }
        if let Some(out) = &self.out
            && out.try_send(item).is_err()
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Sends the autopilot's `HEARTBEAT` to every link.
    pub fn send_heartbeat(&self, armed: bool, custom_mode: u32) {
        self.push(GcsOut::All(heartbeat(armed, custom_mode)));
    }

    /// Sends `DF1`…`DF4` (ΔF̂ per motor [N]) to every link.
    pub fn send_fault_estimate(&self, time_boot_ms: u32, df_hat_n: [f64; 4]) {
        for (name, v) in FAULT_ESTIMATE_NAMES.iter().zip(df_hat_n) {
            self.push(GcsOut::All(named_value_float(name, v, time_boot_ms)));
        }
    }

    /// Relays the plant's answer to a forwarded `MAV_CMD_INJECT_FAILURE` to the link that sent
    /// it.
    pub fn send_inject_ack(&self, link: usize, to: (u8, u8), outcome: CommandOutcome) {
        self.push(GcsOut::To(
            link,
            command_ack(MavCmd::MAV_CMD_INJECT_FAILURE, outcome.result(), to.0, to.1),
        ));
    }

    /// The next command from a ground tool, if any (never blocks).
    pub fn try_recv(&self) -> Option<GcsIn> {
        self.inbox.try_recv().ok()
    }

    /// Stops the hub after it has sent what is queued.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.out.take();
        if let Some(t) = self.thread.take() {
            // The writer loop ends when the channel closes; reader tasks end with the runtime.
            let _ = t.join();
        }
    }
}

impl Drop for GcsHub {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Decides what an incoming GCS message needs: a command for the autopilot, an immediate
/// reply, or nothing.
fn handle_incoming(
    link: usize,
    h: &MavHeader,
    msg: MavMessage,
    in_tx: &std::sync::mpsc::Sender<GcsIn>,
) -> Option<MavMessage> {
    let MavMessage::COMMAND_LONG(d) = msg else {
        return None;
    };
    let for_us = (d.target_system == 0 || d.target_system == SYSTEM_ID)
        && (d.target_component == 0 || d.target_component == AUTOPILOT_COMPONENT_ID);
    if !for_us {
        return None;
    }
    let from = (u8::try_from(h.system_id).unwrap_or(u8::MAX), h.component_id);
    if d.command != MavCmd::MAV_CMD_INJECT_FAILURE {
        return Some(command_ack(
            d.command,
            CommandOutcome::Unsupported.result(),
            from.0,
            from.1,
        ));
    }
    match FailureCommand::from_command_long(&d) {
        Ok(command) => {
            let _ = in_tx.send(GcsIn::InjectFailure {
                link,
                from,
                command,
            });
            None
        }
        Err(e @ (CommandError::Denied(_) | CommandError::Unsupported(_))) => {
            Some(command_ack(d.command, e.result(), from.0, from.1))
        }
    }
}

/// The MAVLink command id of `MAV_CMD_INJECT_FAILURE`, for matching relayed acks.
pub fn inject_failure_command_id() -> u16 {
    MavCmd::MAV_CMD_INJECT_FAILURE as u16
}

/// The name of a MAVLink command id, for logs.
pub fn command_name(command: u16) -> String {
    MavCmd::from_u16(command).map_or_else(|| format!("command {command}"), |c| format!("{c:?}"))
}
