//! The GCS transport: owns one UDP socket per link on a current-thread tokio runtime in its own
//! thread, frames and logs bytes, keeps the peer table of `udpin` links, and runs
//! [`GcsCore`] on what arrives. The control loop talks to it only through [`ControlPort`].
//!
//! - `udpout:HOST:PORT`: sends to HOST:PORT from an ephemeral port (bound on loopback when the
//!   target is loopback) and accepts what comes back.
//! - `udpin:HOST:PORT`: binds HOST:PORT; every peer that has sent a valid MAVLink frame gets
//!   telemetry (not only the latest, as the `mavlink` crate's `udpin` would do) until it has
//!   been silent for [`GcsConfig::peer_timeout`]; at most [`MAX_PEERS`] peers (the one heard
//!   least recently is replaced).
//! - `HEARTBEAT` at 1 Hz on the wall clock (a liveness signal: it keeps going when a lockstep
//!   clock stalls), and at once when the armed state or mode changes.

use super::core::{CoreConfig, Dest, Disposition, GcsCore, Output};
use super::encode::CommFigures;
use super::persist::{Tlog, unix_time_us, write_atomically};
use super::port::{ControlPort, Shared};
use super::types::{Event, Request, Snapshot};
use crate::endpoint::{Endpoint, Scheme};
use crate::error::LinkError;
use crate::frame::{DropReason, Encoder, Parsed, parse_frame};
use crate::sim::{AUTOPILOT_COMPONENT_ID, GeoOrigin, SYSTEM_ID};
use fcs::params::ParamStore;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A `udpin` peer silent this long stops getting telemetry (a script that only listens must
/// send something — any frame — at least this often; ground stations heartbeat at 1 Hz).
pub const DEFAULT_PEER_TIMEOUT: Duration = Duration::from_secs(60);
/// Peers kept per `udpin` link.
pub const MAX_PEERS: usize = 16;
/// Requests queued towards the control loop before new ones are refused.
pub const REQUEST_QUEUE: usize = 256;
/// Snapshots queued towards the GCS thread before new ones are dropped.
pub const SNAPSHOT_QUEUE: usize = 64;
/// Events (acks, texts) queued towards the GCS thread before new ones are dropped.
pub const EVENT_QUEUE: usize = 256;
/// Largest UDP datagram read.
const DATAGRAM_MAX: usize = 65_536;
/// Frames going out together (the messages due at one snapshot, a parameter list) share
/// datagrams up to this size, as PX4 does: ten times fewer datagrams for a ground station to
/// read, so a busy one drops fewer. Below the Ethernet MTU, so a datagram is never fragmented.
pub const DATAGRAM_OUT_MAX: usize = 1_400;

/// Where the GCS side puts its files and what it starts from.
#[derive(Debug, Clone)]
pub struct GcsConfig {
    /// The links, in `--gcs` order (`udpin:` / `udpout:`).
    pub links: Vec<Endpoint>,
    /// Home (the local NED origin), for `GLOBAL_POSITION_INT` and `HOME_POSITION`.
    pub home: GeoOrigin,
    /// Control-loop period [s] (parameter changes must keep the gains valid for it).
    pub control_dt_s: f64,
    /// The parameters in force at start (loaded from `params_path` by the caller).
    pub params: ParamStore,
    /// Where accepted parameter changes are persisted (atomically); `None`: not persisted.
    pub params_path: Option<PathBuf>,
    /// Directory for one `.tlog` per link; `None`: no tlogs.
    pub tlog_dir: Option<PathBuf>,
    /// A `udpin` peer silent this long (wall clock) stops getting telemetry.
    pub peer_timeout: Duration,
    /// MAVLink 2 signing on every link (`signing.rs`); `None`: unsigned links.
    pub signing: Option<super::signing::SigningKey>,
    /// A mission stored at start as if a ground station had uploaded it (`autopilot
    /// --mission FILE`): checked against `home` and `GF_MAX_HOR_DIST` by the mission
    /// protocol, downloadable with `MISSION_REQUEST_LIST`, counted by `MISSION_CURRENT`, and
    /// reported changed to the control loop as after an upload. `None`: no mission.
    pub mission: Option<super::mission::Mission>,
}

impl GcsConfig {
    /// PX4 SITL's default links: `udpout:127.0.0.1:14550` (QGroundControl, MAVProxy) and
    /// `udpout:127.0.0.1:14540` (MAVSDK and other API clients).
    pub fn default_links() -> Vec<Endpoint> {
        ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"]
            .iter()
            .filter_map(|u| Endpoint::parse(u).ok())
            .collect()
    }
}

/// Stores `items` in `core`'s mission protocol through the protocol itself: the upload a
/// ground station would make (`gcs::mission::upload_messages`), from a sender on no link
/// (the protocol's answers to it are dropped). The items are checked as an upload's are; a
/// refusal is an error naming the item and the reason.
fn preload_mission(
    core: &mut GcsCore,
    items: &[fcs::mission::Item],
) -> Result<Vec<Request>, LinkError> {
    use mavlink::MavHeader;
    use mavlink::dialects::common::{MavMessage, MavMissionResult};
    let refused = |reason: String| LinkError::MissionRefused { reason };
    let messages = super::mission::upload_messages(items).map_err(refused)?;
    // A ground station's ids (not ours, so not taken for an echo of our own frames).
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let nowhere = SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0));
    let mut out = Vec::new();
    let mut accepted = false;
    let mut texts = Vec::new();
    let mut requests = Vec::new();
    for m in &messages {
        out.clear();
        core.on_message(usize::MAX, nowhere, &header, m, &mut out);
        for o in &out {
            match o {
                // The accepted mission for the control loop (sent once the channel is open).
                Output::Request(r) => requests.push(r.clone()),
                Output::Send(_, MavMessage::MISSION_ACK(a)) => {
                    accepted = a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED;
                }
                Output::Send(_, MavMessage::STATUSTEXT(t)) => {
                    texts.push(
                        t.text
                            .to_str()
                            .unwrap_or("")
                            .trim_end_matches('\0')
                            .to_owned(),
                    );
                }
                _ => {}
            }
        }
    }
    if accepted && core.mission().mission().items.len() == items.len() {
        Ok(requests)
    } else {
        Err(refused(if texts.is_empty() {
            "not stored".into()
        } else {
            texts.concat()
        }))
    }
}

/// Counters of one link.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Datagrams received.
    pub datagrams_in: AtomicU64,
    /// Valid frames received.
    pub frames_in: AtomicU64,
    /// Frames addressed to another system or component.
    pub not_for_us: AtomicU64,
    /// Bytes skipped before any frame marker.
    pub garbage: AtomicU64,
    /// Frame candidates with a bad checksum or an unknown message id.
    pub bad_crc: AtomicU64,
    /// Frames with a good checksum whose payload does not decode.
    pub decode_errors: AtomicU64,
    /// Frames with unsupported incompatibility flags.
    pub unsupported_flags: AtomicU64,
    /// Datagrams ending in an incomplete frame.
    pub truncated: AtomicU64,
    /// Well-formed messages whose content was refused.
    pub refused: AtomicU64,
    /// Frames sent (counted once per peer).
    pub frames_out: AtomicU64,
    /// Frames that could not be sent (socket buffer full or error).
    pub send_errors: AtomicU64,
    /// Peers currently in the table (`udpin`), or 1 for `udpout`.
    pub peers: AtomicU64,
    // reliability: signing.rs
    /// Signed link: frames without a signature (refused).
    pub unsigned: AtomicU64,
    /// Signed link: frames whose signature is not ours (refused).
    pub bad_signature: AtomicU64,
    /// Signed link: frames with an old or repeated timestamp (refused).
    pub replayed: AtomicU64,
}

impl LinkCounters {
    /// Frames dropped on receipt, whatever the reason.
    pub fn dropped_in(&self) -> u64 {
        self.bad_crc.load(Ordering::Relaxed)
            + self.decode_errors.load(Ordering::Relaxed)
            + self.unsupported_flags.load(Ordering::Relaxed)
            + self.truncated.load(Ordering::Relaxed)
            + self.unsigned.load(Ordering::Relaxed) // reliability: signing.rs
            + self.bad_signature.load(Ordering::Relaxed)
            + self.replayed.load(Ordering::Relaxed)
    }
}

/// Counters of the GCS side.
#[derive(Debug, Default)]
pub struct GcsCounters {
    /// Per link, in `--gcs` order.
    pub links: Vec<LinkCounters>,
    /// Requests refused because the control loop's queue was full.
    pub requests_dropped: AtomicU64,
    /// Parameter-file writes that failed.
    pub persist_errors: AtomicU64,
}

/// The running GCS side. Dropping it (or [`Gcs::stop`]) flushes the tlogs and ends the thread.
#[derive(Debug)]
pub struct Gcs {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<JoinHandle<()>>,
    local_addrs: Vec<SocketAddr>,
    tlogs: Vec<PathBuf>,
    counters: Arc<GcsCounters>,
}

struct LinkIo {
    socket: Arc<tokio::net::UdpSocket>,
    encoder: Encoder,
    peers: PeerTable,
    tlog: Option<Tlog>,
    buf: Vec<u8>,
    /// Frames for every peer of the link, sent as one datagram per [`DATAGRAM_OUT_MAX`].
    batch_all: Vec<u8>,
    /// Frames for one peer (answers), likewise.
    batch_peer: Vec<(SocketAddr, Vec<u8>)>,
    last_dropped: u64,
    last_frames: u64,
    signing: Option<super::signing::LinkSigning>, // reliability: signing.rs
}

/// The peers of a link and when each was last heard (wall clock).
#[derive(Debug, Clone)]
pub struct PeerTable {
    fixed: Option<SocketAddr>,
    peers: Vec<(SocketAddr, Instant)>,
    timeout: Duration,
}

impl PeerTable {
    /// A `udpout` link's table: always exactly `target`.
    pub fn fixed(target: SocketAddr) -> Self {
        Self {
            fixed: Some(target),
            peers: Vec::new(),
            timeout: Duration::MAX,
        }
    }

    /// A `udpin` link's table: peers as they are heard, forgotten after `timeout` of silence.
    pub fn learned(timeout: Duration) -> Self {
        Self {
            fixed: None,
            peers: Vec::new(),
            timeout,
        }
    }

    /// `addr` sent a valid frame at `now`.
    pub fn heard(&mut self, addr: SocketAddr, now: Instant) {
        if self.fixed.is_some() {
            return;
        }
        if let Some(p) = self.peers.iter_mut().find(|(a, _)| *a == addr) {
            p.1 = now;
            return;
        }
        if self.peers.len() >= MAX_PEERS
            && let Some(oldest) = self
                .peers
                .iter()
                .enumerate()
                .min_by_key(|(_, (_, t))| *t)
                .map(|(i, _)| i)
        {
            self.peers.swap_remove(oldest);
        }
        self.peers.push((addr, now));
    }

    /// Forgets peers silent for longer than the timeout.
    pub fn expire(&mut self, now: Instant) {
        let timeout = self.timeout;
        self.peers
            .retain(|(_, t)| now.saturating_duration_since(*t) <= timeout);
    }

    /// Where telemetry goes.
    pub fn targets(&self) -> impl Iterator<Item = SocketAddr> + '_ {
        self.fixed
            .iter()
            .copied()
            .chain(self.peers.iter().map(|(a, _)| *a))
    }

    /// Number of targets.
    pub fn len(&self) -> usize {
        usize::from(self.fixed.is_some()) + self.peers.len()
    }

    /// True when there is nowhere to send.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn io_err<'a>(
    endpoint: &'a Endpoint,
    op: &'static str,
) -> impl FnOnce(std::io::Error) -> LinkError + 'a {
    move |source| LinkError::Io {
        endpoint: endpoint.url.clone(),
        op,
        source,
    }
}

fn bind_for(endpoint: &Endpoint) -> Result<UdpSocket, LinkError> {
    let local = match endpoint.scheme {
        Scheme::UdpIn => endpoint.addr,
        Scheme::UdpOut => {
            let ip = endpoint.addr.ip();
            let any: IpAddr = match (ip.is_loopback(), ip) {
                (true, IpAddr::V4(_)) => Ipv4Addr::LOCALHOST.into(),
                (true, IpAddr::V6(_)) => Ipv6Addr::LOCALHOST.into(),
                (false, IpAddr::V4(_)) => Ipv4Addr::UNSPECIFIED.into(),
                (false, IpAddr::V6(_)) => Ipv6Addr::UNSPECIFIED.into(),
            };
            SocketAddr::new(any, 0)
        }
        Scheme::TcpIn | Scheme::TcpOut => {
            return Err(LinkError::Io {
                endpoint: endpoint.url.clone(),
                op: "open",
                source: std::io::Error::other("GCS links are UDP: use udpin: or udpout:"),
            });
        }
    };
    let s = UdpSocket::bind(local).map_err(io_err(endpoint, "bind"))?;
    s.set_nonblocking(true)
        .map_err(io_err(endpoint, "set_nonblocking"))?;
    Ok(s)
}

fn tlog_name(i: usize, e: &Endpoint) -> String {
    format!("gcs{}-{}-{}.tlog", i, e.scheme.prefix(), e.addr.port())
}

impl Gcs {
    /// Binds every link, opens the tlogs, and starts the GCS thread. Errors name the link.
    pub fn start(config: GcsConfig) -> Result<(Gcs, ControlPort), LinkError> {
        let mut std_sockets = Vec::new();
        let mut local_addrs = Vec::new();
        for e in &config.links {
            let s = bind_for(e)?;
            local_addrs.push(s.local_addr().map_err(io_err(e, "local_addr"))?);
            std_sockets.push(s);
        }
        let mut tlogs = Vec::new();
        let mut tlog_files = Vec::new();
        for (i, e) in config.links.iter().enumerate() {
            match &config.tlog_dir {
                Some(dir) => {
                    let path = dir.join(tlog_name(i, e));
                    let t = Tlog::create(&path).map_err(io_err(e, "create tlog"))?;
                    tlogs.push(path);
                    tlog_files.push(Some(t));
                }
                None => tlog_files.push(None),
            }
        }
        let mut core = GcsCore::new(
            CoreConfig {
                home: config.home,
                control_dt_s: config.control_dt_s,
            },
            config.params.clone(),
            config.links.len(),
        );
        let preloaded = match &config.mission {
            Some(mission) => preload_mission(&mut core, &mission.items)?,
            None => Vec::new(),
        };
        let shared = Arc::new(Shared::new(core.snapshot_period_us()));
        let counters = Arc::new(GcsCounters {
            links: config
                .links
                .iter()
                .map(|_| LinkCounters::default())
                .collect(),
            ..Default::default()
        });
        let (req_tx, req_rx) = std::sync::mpsc::sync_channel::<Request>(REQUEST_QUEUE);
        for r in preloaded {
            // An empty queue of REQUEST_QUEUE places: the one mission request fits.
            let _ = req_tx.try_send(r);
        }
        let (snap_tx, snap_rx) = tokio::sync::mpsc::channel::<Snapshot>(SNAPSHOT_QUEUE);
        let (ev_tx, ev_rx) = tokio::sync::mpsc::channel::<Event>(EVENT_QUEUE);
        let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|source| LinkError::Io {
                endpoint: "gcs".into(),
                op: "start runtime",
                source,
            })?;
        let peer_timeout = config.peer_timeout;
        let links_cfg = config.links.clone();
        let params_path = config.params_path.clone();
        let signing_key = config.signing.clone(); // reliability: signing.rs
        let thread_shared = shared.clone();
        let thread_counters = counters.clone();
        let thread = std::thread::Builder::new()
            .name("gcs".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let mut links = Vec::new();
                    for (link_id, ((endpoint, s), tlog)) in links_cfg
                        .into_iter()
                        .zip(std_sockets)
                        .zip(tlog_files)
                        .enumerate()
                    {
                        let socket = match tokio::net::UdpSocket::from_std(s) {
                            Ok(s) => Arc::new(s),
                            Err(_) => continue,
                        };
                        let peers = match endpoint.scheme {
                            Scheme::UdpOut => PeerTable::fixed(endpoint.addr),
                            _ => PeerTable::learned(peer_timeout),
                        };
                        links.push(LinkIo {
                            socket,
                            encoder: Encoder::new(SYSTEM_ID, AUTOPILOT_COMPONENT_ID),
                            peers,
                            tlog,
                            buf: Vec::with_capacity(512),
                            batch_all: Vec::with_capacity(DATAGRAM_OUT_MAX),
                            batch_peer: Vec::new(),
                            last_dropped: 0,
                            last_frames: 0,
                            // reliability: signing.rs (link id = the link's index)
                            signing: signing_key
                                .clone()
                                .map(|k| super::signing::LinkSigning::new(k, link_id as u8)),
                        });
                    }
                    let hub = HubTask {
                        core,
                        links,
                        requests: req_tx,
                        shared: thread_shared,
                        counters: thread_counters,
                        params_path,
                        report: super::report::DropReport::default(),
                    };
                    hub.run(snap_rx, ev_rx, stop_rx).await;
                });
            })
            .map_err(|source| LinkError::Io {
                endpoint: "gcs".into(),
                op: "spawn thread",
                source,
            })?;
        let port = ControlPort {
            requests: req_rx,
            snapshots: snap_tx,
            events: ev_tx,
            shared,
            next_snapshot_us: None,
        };
        Ok((
            Gcs {
                stop: Some(stop_tx),
                thread: Some(thread),
                local_addrs,
                tlogs,
                counters,
            },
            port,
        ))
    }

    /// The local address of each link's socket (a `udpin:…:0` link's chosen port).
    pub fn local_addrs(&self) -> &[SocketAddr] {
        &self.local_addrs
    }

    /// The `.tlog` files being written.
    pub fn tlogs(&self) -> &[PathBuf] {
        &self.tlogs
    }

    /// Counters of every link.
    pub fn counters(&self) -> &GcsCounters {
        &self.counters
    }

    /// Flushes the tlogs and stops the GCS thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Gcs {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct HubTask {
    core: GcsCore,
    links: Vec<LinkIo>,
    requests: std::sync::mpsc::SyncSender<Request>,
    shared: Arc<Shared>,
    counters: Arc<GcsCounters>,
    params_path: Option<PathBuf>,
    report: super::report::DropReport, // reliability: report.rs
}

impl HubTask {
    async fn run(
        mut self,
        mut snapshots: tokio::sync::mpsc::Receiver<Snapshot>,
        mut events: tokio::sync::mpsc::Receiver<Event>,
        mut stop: tokio::sync::oneshot::Receiver<()>,
    ) {
        let (dgram_tx, mut dgrams) =
            tokio::sync::mpsc::channel::<(usize, SocketAddr, Vec<u8>)>(1024);
        for (i, l) in self.links.iter().enumerate() {
            let socket = l.socket.clone();
            let tx = dgram_tx.clone();
            tokio::spawn(async move {
                let mut buf = vec![0u8; DATAGRAM_MAX];
                loop {
                    match socket.recv_from(&mut buf).await {
                        Ok((n, from)) => {
                            if tx.send((i, from, buf[..n].to_vec())).await.is_err() {
                                break;
                            }
                        }
                        // ICMP errors surface here on some systems; keep listening.
                        Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
                    }
                }
            });
        }
        drop(dgram_tx);
        let mut tick = tokio::time::interval(Duration::from_secs(1));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut out = Vec::new();
        // Mission-protocol retries and timeouts (wall clock, gcs::mission).
        let mut mission_tick = tokio::time::interval(Duration::from_millis(50));
        mission_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let epoch = Instant::now();
        loop {
            tokio::select! {
                biased;
                _ = &mut stop => break,
                Some(e) = events.recv() => self.core.on_event(&e, &mut out),
                Some((i, from, bytes)) = dgrams.recv() => self.datagram(i, from, &bytes, &mut out),
                Some(s) = snapshots.recv() => self.core.on_snapshot(&s, &mut out),
                _ = tick.tick() => self.second(&mut out),
                _ = mission_tick.tick() => {}
            }
            self.core.mission_tick(epoch.elapsed(), &mut out);
            self.dispatch(&mut out);
        }
        // Send what is still queued (a last STATUSTEXT or ACK), then flush the logs.
        while let Ok(e) = events.try_recv() {
            self.core.on_event(&e, &mut out);
        }
        self.dispatch(&mut out);
        for l in &mut self.links {
            if let Some(t) = &mut l.tlog {
                let _ = t.flush();
            }
        }
    }

    fn second(&mut self, out: &mut Vec<Output>) {
        out.push(Output::Send(Dest::All, self.core.heartbeat()));
        self.core.mission_second(out);
        let boot_ms = (self.core.latest().time_us / 1000).min(u64::from(u32::MAX)) as u32;
        let latest = self.core.latest();
        let sim = (latest.sim_rx_dropped, latest.sim_rx_refused);
        self.report.second(&self.counters, sim, boot_ms, out); // reliability: report.rs
        let now = Instant::now();
        for (i, l) in self.links.iter_mut().enumerate() {
            l.peers.expire(now);
            let c = &self.counters.links[i];
            c.peers.store(l.peers.len() as u64, Ordering::Relaxed);
            // SYS_STATUS link quality over the last second.
            let dropped = c.dropped_in();
            let frames = c.frames_in.load(Ordering::Relaxed);
            let d = dropped - l.last_dropped;
            let total = d + (frames - l.last_frames);
            let rate = (d * 10_000).checked_div(total).unwrap_or(0) as u16;
            l.last_dropped = dropped;
            l.last_frames = frames;
            self.core.set_comm(
                i,
                CommFigures {
                    drop_rate_c_percent: rate,
                    errors: dropped.min(u64::from(u16::MAX)) as u16,
                },
            );
            if let Some(t) = &mut l.tlog {
                let _ = t.flush();
            }
        }
    }

    fn datagram(&mut self, i: usize, from: SocketAddr, bytes: &[u8], out: &mut Vec<Output>) {
        let c = &self.counters.links[i];
        c.datagrams_in.fetch_add(1, Ordering::Relaxed);
        let mut at = 0;
        let now_us = unix_time_us();
        while at < bytes.len() {
            let (used, parsed) = parse_frame(&bytes[at..]);
            match parsed {
                // reliability (signing.rs): on a signed link, refused before the protocol.
                Parsed::Frame(_) | Parsed::Dropped(DropReason::Decode)
                    if !signature_ok(&mut self.links[i].signing, c, &bytes[at..at + used]) => {}
                Parsed::Frame(frame) => {
                    c.frames_in.fetch_add(1, Ordering::Relaxed);
                    let l = &mut self.links[i];
                    if let Some(t) = &mut l.tlog {
                        let _ = t.record(now_us, &bytes[at..at + used]);
                    }
                    l.peers.heard(from, Instant::now());
                    self.shared.heard_now();
                    match self
                        .core
                        .on_message(i, from, &frame.header, &frame.message, out)
                    {
                        Disposition::NotForUs => {
                            c.not_for_us.fetch_add(1, Ordering::Relaxed);
                        }
                        Disposition::Refused => {
                            c.refused.fetch_add(1, Ordering::Relaxed);
                        }
                        Disposition::Handled | Disposition::Ignored => {}
                    }
                }
                Parsed::Dropped(DropReason::Decode)
                    if self
                        .core
                        .on_undecodable(i, from, &bytes[at..at + used], out) =>
                {
                    // A command we cannot decode is still answered (counted as refused).
                    c.decode_errors.fetch_add(1, Ordering::Relaxed);
                    c.refused.fetch_add(1, Ordering::Relaxed);
                    if let Some(t) = &mut self.links[i].tlog {
                        let _ = t.record(now_us, &bytes[at..at + used]);
                    }
                }
                Parsed::Dropped(reason) => {
                    let counter = match reason {
                        DropReason::Garbage => &c.garbage,
                        DropReason::BadCrc => &c.bad_crc,
                        DropReason::UnsupportedFlags => &c.unsupported_flags,
                        DropReason::Decode => &c.decode_errors,
                    };
                    counter.fetch_add(1, Ordering::Relaxed);
                }
                Parsed::Incomplete => {
                    // A datagram carries whole frames: what is left is a truncated frame.
                    c.truncated.fetch_add(1, Ordering::Relaxed);
                    break;
                }
            }
            at += used.max(1);
        }
        self.shared
            .period_us
            .store(self.core.snapshot_period_us(), Ordering::Relaxed);
    }

    fn dispatch(&mut self, out: &mut Vec<Output>) {
        // Handling an output can produce more (a refused request is answered).
        while !out.is_empty() {
            let batch = std::mem::take(out);
            for o in batch {
                match o {
                    Output::Send(dest, message) => self.send(dest, &message),
                    Output::SendRawAck(dest, ack) => self.send_raw_ack(dest, &ack),
                    Output::Request(r) => {
                        if let Err(e) = self.requests.try_send(r) {
                            let r = match e {
                                std::sync::mpsc::TrySendError::Full(r)
                                | std::sync::mpsc::TrySendError::Disconnected(r) => r,
                            };
                            self.counters
                                .requests_dropped
                                .fetch_add(1, Ordering::Relaxed);
                            self.core.request_dropped(&r, out);
                        }
                    }
                    Output::PersistParams(text) => {
                        if let Some(path) = &self.params_path
                            && let Err(e) = write_atomically(path, text.as_bytes())
                        {
                            self.counters.persist_errors.fetch_add(1, Ordering::Relaxed);
                            let msg = format!("params not saved: {e}");
                            let severity = super::types::Severity::Error;
                            for m in super::encode::statustexts(severity, &msg) {
                                self.send(Dest::All, &m);
                            }
                        }
                    }
                }
            }
        }
        self.flush();
    }

    fn send_raw_ack(&mut self, dest: Dest, ack: &super::core::RawAck) {
        let Dest::Peer { link, peer } = dest else {
            return;
        };
        let Some(l) = self.links.get_mut(link) else {
            return;
        };
        // Take a sequence number from the link's encoder so the numbering stays gap-free.
        let mut bytes = ack.encode(l.encoder.next_sequence());
        if let Some(s) = &mut l.signing {
            s.sign(&mut bytes); // reliability: signing.rs
        }
        if let Some(t) = &mut l.tlog {
            let _ = t.record(unix_time_us(), &bytes);
        }
        Self::queue(l, &self.counters.links[link], Some(peer), &bytes);
    }

    fn send(&mut self, dest: Dest, message: &mavlink::dialects::common::MavMessage) {
        let now_us = unix_time_us();
        for (i, l) in self.links.iter_mut().enumerate() {
            let single = match dest {
                Dest::All => None,
                Dest::Link(k) if k == i => None,
                Dest::Peer { link, peer } if link == i => Some(peer),
                _ => continue,
            };
            if single.is_none() && l.peers.is_empty() {
                continue;
            }
            l.buf.clear();
            l.encoder.encode(message, &mut l.buf);
            if let Some(s) = &mut l.signing {
                s.sign(&mut l.buf); // reliability: signing.rs
            }
            if let Some(t) = &mut l.tlog {
                let _ = t.record(now_us, &l.buf);
            }
            let frame = std::mem::take(&mut l.buf);
            Self::queue(l, &self.counters.links[i], single, &frame);
            l.buf = frame;
        }
    }

    /// Adds one frame to the link's outgoing datagram for `to` (`None`: every peer), sending
    /// the datagram first when the frame would not fit.
    ///
    /// A peer gets frames from two datagrams, the link-wide one and its own; so that it
    /// receives them in the order of their sequence numbers, the datagram a frame does not go
    /// into is sent first when it holds anything for that peer. (Without this, an answer
    /// waiting in a peer datagram while the link-wide one filled up and went out arrived after
    /// later frames: MAVProxy counted 256 frames lost at each such swap.)
    fn queue(l: &mut LinkIo, c: &LinkCounters, to: Option<SocketAddr>, frame: &[u8]) {
        match to {
            None => {
                for at in 0..l.batch_peer.len() {
                    Self::send_datagram(l, c, Some(at));
                }
                if !l.batch_all.is_empty() && l.batch_all.len() + frame.len() > DATAGRAM_OUT_MAX {
                    Self::send_datagram(l, c, None);
                }
                l.batch_all.extend_from_slice(frame);
            }
            Some(peer) => {
                Self::send_datagram(l, c, None);
                let at = match l.batch_peer.iter().position(|(p, _)| *p == peer) {
                    Some(at) => at,
                    None => {
                        l.batch_peer
                            .push((peer, Vec::with_capacity(DATAGRAM_OUT_MAX)));
                        l.batch_peer.len() - 1
                    }
                };
                if !l.batch_peer[at].1.is_empty()
                    && l.batch_peer[at].1.len() + frame.len() > DATAGRAM_OUT_MAX
                {
                    Self::send_datagram(l, c, Some(at));
                }
                l.batch_peer[at].1.extend_from_slice(frame);
            }
        }
    }

    /// Sends the link-wide datagram to every peer (`None`) or peer datagram `at`, and empties
    /// it. Frames are counted per frame and peer.
    fn send_datagram(l: &mut LinkIo, c: &LinkCounters, at: Option<usize>) {
        let frames = |bytes: &[u8]| {
            let mut n = 0u64;
            let mut k = 0;
            while k < bytes.len() {
                let (used, _) = parse_frame(&bytes[k..]);
                if used == 0 {
                    break;
                }
                k += used;
                n += 1;
            }
            n
        };
        let count = |r: std::io::Result<usize>, n: u64| match r {
            Ok(_) => {
                c.frames_out.fetch_add(n, Ordering::Relaxed);
            }
            Err(_) => {
                c.send_errors.fetch_add(n, Ordering::Relaxed);
            }
        };
        match at {
            None => {
                if l.batch_all.is_empty() {
                    return;
                }
                let n = frames(&l.batch_all);
                for to in l.peers.targets() {
                    count(l.socket.try_send_to(&l.batch_all, to), n);
                }
                l.batch_all.clear();
            }
            Some(at) => {
                let Some((peer, bytes)) = l.batch_peer.get_mut(at) else {
                    return;
                };
                if bytes.is_empty() {
                    return;
                }
                let n = frames(bytes);
                count(l.socket.try_send_to(bytes, *peer), n);
                bytes.clear();
            }
        }
    }

    /// Sends every queued datagram (answers first, then the link-wide telemetry).
    fn flush(&mut self) {
        for (i, l) in self.links.iter_mut().enumerate() {
            let c = &self.counters.links[i];
            for at in 0..l.batch_peer.len() {
                Self::send_datagram(l, c, Some(at));
            }
            l.batch_peer.clear();
            Self::send_datagram(l, c, None);
        }
    }
}

/// reliability (signing.rs): true when `frame` may go on to the protocol — the link is not
/// signed, or the frame carries a valid, fresh signature; otherwise counted by reason.
fn signature_ok(
    signing: &mut Option<super::signing::LinkSigning>,
    c: &LinkCounters,
    frame: &[u8],
) -> bool {
    use super::signing::Verdict;
    let Some(s) = signing else { return true };
    let counter = match s.verify(frame) {
        Verdict::Accept => return true,
        Verdict::Unsigned => &c.unsigned,
        Verdict::BadSignature => &c.bad_signature,
        Verdict::Replay => &c.replayed,
    };
    counter.fetch_add(1, Ordering::Relaxed);
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preloaded_mission_is_stored_and_a_refused_one_names_the_item() {
        use fcs::mission::{FRAME_GLOBAL_RELATIVE_ALT_INT, Item, NAV_WAYPOINT};
        let home = GeoOrigin::PX4_SITL_HOME;
        let wp = |seq: u16, north_e7: i32| Item {
            seq,
            frame: FRAME_GLOBAL_RELATIVE_ALT_INT,
            command: NAV_WAYPOINT,
            current: u8::from(seq == 0),
            autocontinue: 1,
            params: [0.0, 0.5, 0.0, 0.0],
            x: home.lat_e7 + north_e7,
            y: home.lon_e7,
            z: 5.0,
        };
        let mut c = GcsCore::new(
            CoreConfig {
                home,
                control_dt_s: 0.001,
            },
            ParamStore::new(),
            1,
        );
        let items = [wp(0, 100), wp(1, 200)];
        preload_mission(&mut c, &items).unwrap();
        assert_eq!(c.mission().mission().items, items);
        assert_eq!(c.mission().mission().plan.len(), 2);
        // 111 m north: beyond a GF_MAX_HOR_DIST of 100 m.
        let mut params = ParamStore::new();
        params
            .set_param(fcs::params::Param::GF_MAX_HOR_DIST, 100.0)
            .unwrap();
        let mut c = GcsCore::new(
            CoreConfig {
                home,
                control_dt_s: 0.001,
            },
            params,
            1,
        );
        let far = [wp(0, 100), wp(1, 10_000)];
        let e = preload_mission(&mut c, &far).unwrap_err();
        assert_eq!(
            e.to_string(),
            "mission refused: mission item 1: 111 m from home > 100 m"
        );
        assert!(c.mission().mission().items.is_empty());
    }

    #[test]
    fn a_peer_receives_frames_in_the_order_of_their_sequence_numbers() {
        // Answers to one peer interleaved with link-wide telemetry that overflows datagrams:
        // what a refused PARAM_SET (answer + STATUSTEXT) amid the streams produces.
        use crate::frame::{Parsed, parse_frame};
        use mavlink::dialects::common::{MavMessage, PARAM_VALUE_DATA, STATUSTEXT_DATA};
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let _in_runtime = rt.enter();
        let rx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        tx.set_nonblocking(true).unwrap();
        let peer = rx.local_addr().unwrap();
        let mut l = LinkIo {
            socket: Arc::new(tokio::net::UdpSocket::from_std(tx).unwrap()),
            encoder: Encoder::new(1, 1),
            peers: PeerTable::fixed(peer),
            tlog: None,
            buf: Vec::new(),
            batch_all: Vec::with_capacity(DATAGRAM_OUT_MAX),
            batch_peer: Vec::new(),
            last_dropped: 0,
            last_frames: 0,
            signing: None,
        };
        // tokio's try_send_to needs the socket's write readiness known to the reactor.
        rt.block_on(l.socket.writable()).unwrap();
        let c = LinkCounters::default();
        let answer = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA::default());
        let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA::default());
        let mut sent = 0u32;
        for round in 0..20 {
            let (message, to) = if round % 4 == 0 {
                (&answer, Some(peer))
            } else {
                (&text, None)
            };
            for _ in 0..1 + round % 3 {
                let mut frame = Vec::new();
                l.encoder.encode(message, &mut frame);
                HubTask::queue(&mut l, &c, to, &frame);
                sent += 1;
            }
        }
        for at in 0..l.batch_peer.len() {
            HubTask::send_datagram(&mut l, &c, Some(at));
        }
        HubTask::send_datagram(&mut l, &c, None);

        let mut seqs = Vec::new();
        let mut buf = [0u8; 2048];
        while let Ok(n) = rx.recv(&mut buf) {
            let mut k = 0;
            while k < n {
                let (used, parsed) = parse_frame(&buf[k..n]);
                if let Parsed::Frame(f) = parsed {
                    seqs.push(u32::from(f.header.sequence));
                }
                k += used.max(1);
            }
        }
        assert_eq!(c.send_errors.load(Ordering::Relaxed), 0);
        assert_eq!(seqs, (0..sent).collect::<Vec<_>>());
    }

    #[test]
    fn peer_table_keeps_every_speaker_expires_silent_ones_and_is_bounded() {
        let t0 = Instant::now();
        let mut p = PeerTable::learned(Duration::from_secs(10));
        let a: SocketAddr = "127.0.0.1:1000".parse().unwrap();
        let b: SocketAddr = "127.0.0.1:1001".parse().unwrap();
        p.heard(a, t0);
        p.heard(b, t0 + Duration::from_secs(5));
        p.heard(a, t0 + Duration::from_secs(1));
        assert_eq!(p.targets().collect::<Vec<_>>(), vec![a, b]);
        p.expire(t0 + Duration::from_secs(12));
        assert_eq!(p.targets().collect::<Vec<_>>(), vec![b]);
        for k in 0..100u16 {
            p.heard(
                SocketAddr::from(([127, 0, 0, 1], 2000 + k)),
                t0 + Duration::from_secs(6),
            );
        }
        assert_eq!(p.len(), MAX_PEERS);
        let mut f = PeerTable::fixed(a);
        f.heard(b, t0);
        assert_eq!(f.targets().collect::<Vec<_>>(), vec![a]);
    }
}
