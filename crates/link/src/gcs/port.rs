//! The control loop's end of the GCS side: never blocks, never allocates per step. Requests
//! come in through a bounded std channel (`try_recv`), snapshots and events go out through
//! bounded channels (`try_send`; when the GCS thread is behind they are dropped and counted,
//! the control loop never waits).

use super::types::{Event, Request, Severity, Snapshot, Ticket};
use crate::sim::CommandOutcome;
use fcs::text::Text;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Counters and liveness shared between the GCS thread and the control loop.
#[derive(Debug)]
pub(crate) struct Shared {
    /// Snapshot period the streams need [µs] (`u64::MAX`: none).
    pub period_us: AtomicU64,
    /// Snapshots the control loop could not hand over (GCS thread behind).
    pub snapshots_dropped: AtomicU64,
    /// Events the control loop could not hand over.
    pub events_dropped: AtomicU64,
    /// Wall-clock epoch of the liveness times.
    pub epoch: Instant,
    /// When a ground tool was last heard (any valid frame) [µs since `epoch`], 0 = never.
    pub last_heard_us: AtomicU64,
}

impl Shared {
    pub(crate) fn new(period_us: u64) -> Self {
        Self {
            period_us: AtomicU64::new(period_us),
            snapshots_dropped: AtomicU64::new(0),
            events_dropped: AtomicU64::new(0),
            epoch: Instant::now(),
            last_heard_us: AtomicU64::new(0),
        }
    }

    pub(crate) fn heard_now(&self) {
        let us = self.epoch.elapsed().as_micros().max(1) as u64;
        self.last_heard_us.store(us, Ordering::Relaxed);
    }
}

/// The control loop's handle on the GCS links.
#[derive(Debug)]
pub struct ControlPort {
    pub(crate) requests: std::sync::mpsc::Receiver<Request>,
    pub(crate) snapshots: tokio::sync::mpsc::Sender<Snapshot>,
    pub(crate) events: tokio::sync::mpsc::Sender<Event>,
    pub(crate) shared: Arc<Shared>,
    pub(crate) next_snapshot_us: Option<u64>,
}

impl ControlPort {
    /// The next request from a ground tool, if any (never blocks). Drain it every step.
    pub fn try_recv(&mut self) -> Option<Request> {
        self.requests.try_recv().ok()
    }

    /// True when a snapshot should be published at autopilot time `time_us` (the telemetry
    /// streams need one; their schedule is kept by the GCS side).
    pub fn snapshot_due(&self, time_us: u64) -> bool {
        let period = self.shared.period_us.load(Ordering::Relaxed);
        if period == u64::MAX {
            return false;
        }
        match self.next_snapshot_us {
            None => true,
            // A clock that went back (restarted plant) starts over.
            Some(next) => time_us >= next || next > time_us.saturating_add(period),
        }
    }

    /// Hands a snapshot to the GCS side (dropped and counted if it is behind).
    pub fn publish(&mut self, snapshot: Snapshot) {
        let period = self.shared.period_us.load(Ordering::Relaxed);
        let t = snapshot.time_us;
        self.next_snapshot_us = Some(match self.next_snapshot_us {
            // Keep the phase while on time, so the period is kept on average.
            Some(next) if period != u64::MAX && t >= next && t - next < period => next + period,
            _ => t.saturating_add(period),
        });
        if self.snapshots.try_send(snapshot).is_err() {
            self.shared
                .snapshots_dropped
                .fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Answers a command (every [`Request::Command`] must be answered).
    pub fn ack(&self, ticket: Ticket, outcome: CommandOutcome) {
        self.event(Event::CommandAck { ticket, outcome });
    }

    /// Sends `MISSION_ITEM_REACHED` for item `seq` to every ground tool.
    pub fn mission_item_reached(&self, seq: u16) {
        self.event(Event::MissionItemReached(seq));
    }

    /// Sends a `STATUSTEXT` to every ground tool.
    pub fn status_text(&self, severity: Severity, text: &Text) {
        self.event(Event::StatusText {
            severity,
            text: *text,
        });
    }

    /// [`ControlPort::status_text`] from a `&str` (truncated to 50 bytes, no allocation).
    pub fn status_str(&self, severity: Severity, text: &str) {
        self.status_text(severity, &Text::from_str_truncated(text));
    }

    fn event(&self, e: Event) {
        if self.events.try_send(e).is_err() {
            self.shared.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Wall-clock time since any ground tool was last heard on any link; `None` if none has
    /// been heard yet. (GCS liveness is measured on the wall clock, so a fast lockstep run
    /// does not trip it.)
    pub fn gcs_silence(&self) -> Option<Duration> {
        let last = self.shared.last_heard_us.load(Ordering::Relaxed);
        if last == 0 {
            return None;
        }
        let now = self.shared.epoch.elapsed().as_micros() as u64;
        Some(Duration::from_micros(now.saturating_sub(last)))
    }

    /// Snapshots dropped because the GCS thread was behind.
    pub fn snapshots_dropped(&self) -> u64 {
        self.shared.snapshots_dropped.load(Ordering::Relaxed)
    }

    /// Events dropped because the GCS thread was behind.
    pub fn events_dropped(&self) -> u64 {
        self.shared.events_dropped.load(Ordering::Relaxed)
    }
}

/// The GCS side of a [`ControlPort`] without sockets: for tests and tools that embed the
/// control loop. Requests go in as a ground station's would (already decoded and validated);
/// snapshots and events come out.
#[derive(Debug)]
pub struct Loopback {
    requests: std::sync::mpsc::SyncSender<Request>,
    snapshots: tokio::sync::mpsc::Receiver<Snapshot>,
    events: tokio::sync::mpsc::Receiver<Event>,
    shared: Arc<Shared>,
}

impl Loopback {
    /// A port whose snapshots are due every `snapshot_period_us` of autopilot time, and its
    /// other end.
    pub fn new(snapshot_period_us: u64) -> (ControlPort, Loopback) {
        let (req_tx, req_rx) = std::sync::mpsc::sync_channel(super::hub::REQUEST_QUEUE);
        let (snap_tx, snap_rx) = tokio::sync::mpsc::channel(super::hub::SNAPSHOT_QUEUE);
        let (ev_tx, ev_rx) = tokio::sync::mpsc::channel(super::hub::EVENT_QUEUE);
        let shared = Arc::new(Shared::new(snapshot_period_us));
        let port = ControlPort {
            requests: req_rx,
            snapshots: snap_tx,
            events: ev_tx,
            shared: shared.clone(),
            next_snapshot_us: None,
        };
        (
            port,
            Loopback {
                requests: req_tx,
                snapshots: snap_rx,
                events: ev_rx,
                shared,
            },
        )
    }

    /// Queues a request; false when the queue is full.
    pub fn request(&self, r: Request) -> bool {
        self.requests.try_send(r).is_ok()
    }

    /// Queues a command from a ground station at 127.0.0.1:14550 (system 255, component
    /// 190) and returns its ticket (the [`Event::CommandAck`] carries it back).
    pub fn command(&self, command: super::types::VehicleCommand) -> Ticket {
        use super::types::VehicleCommand as V;
        let id = match command {
            V::Arm { .. } | V::Disarm { .. } => 400,
            V::Takeoff { .. } => 22,
            V::Land => 21,
            V::SetMode(_) => 176,
            V::InjectFailure(_) => 420,
            V::ReturnToLaunch => 20,
            V::Reposition { .. } => 192,
            V::MissionStart { .. } => 300,
        };
        let origin = super::types::Origin {
            link: 0,
            peer: std::net::SocketAddr::from(([127, 0, 0, 1], 14550)),
            system_id: 255,
            component_id: 190,
        };
        let ticket = Ticket {
            origin,
            command: id,
        };
        self.request(Request::Command { ticket, command });
        ticket
    }

    /// Snapshots published since the last call.
    pub fn snapshots(&mut self) -> Vec<Snapshot> {
        std::iter::from_fn(|| self.snapshots.try_recv().ok()).collect()
    }

    /// Events (acks, texts) since the last call.
    pub fn events(&mut self) -> Vec<Event> {
        std::iter::from_fn(|| self.events.try_recv().ok()).collect()
    }

    /// Pretends a ground station was just heard (for the GCS-loss failsafe).
    pub fn heard(&self) {
        self.shared.heard_now();
    }
}
