//! # ftquad-netem — a loopback UDP impairment proxy for link-fault tests
//!
//! [`Proxy`] listens on one UDP port, forwards every datagram it receives there to a target,
//! and forwards what the target sends back to the client. The client address is learnt like a
//! MAVLink `udpin` end does it: the latest sender on the listening port. Each direction has
//! its own [`Impairment`]: drop, duplicate, reorder, delay + jitter.
//!
//! Deterministic: the decision for the n-th datagram of a direction is a pure function of
//! `(seed, direction, n)` ([`Decider`]): every datagram draws the same four uniform numbers
//! from a ChaCha8 stream, whatever was decided before. Two runs with the same seed and the
//! same traffic drop, duplicate and reorder the same datagrams (only the wall-clock
//! delivery times differ).
//!
//! Semantics, per datagram, in this order:
//! - drop with probability `drop` (nothing else happens to it);
//! - otherwise it is delivered after `delay + U(0, jitter)`; the jitter draw is independent
//!   per datagram, so jitter alone can already reorder datagrams closer than `jitter`;
//! - with probability `duplicate` a second copy follows it at the same due time;
//! - with probability `reorder` it is held back until the next datagram of the same
//!   direction has been sent (then it follows that one), or at most [`REORDER_MAX_HOLD`];
//! - with probability `late` (a fifth draw, made only when `late` > 0) it is delivered
//!   `late_by` after that, so that what is sent meanwhile overtakes it.
//!
//! Safety bounds (it is a test tool): both addresses must be loopback; the proxy stops by
//! itself after `max_datagrams` received (both directions together) or `max_duration`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BinaryHeap;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A datagram held for reordering is released at the latest this long after it was due.
pub const REORDER_MAX_HOLD: Duration = Duration::from_millis(50);
/// Largest datagram forwarded (bigger ones are truncated by the OS read and counted).
pub const DATAGRAM_MAX: usize = 65_536;
/// How long a direction's thread sleeps in a receive when nothing is due (it checks the stop
/// flag and the bounds this often).
const IDLE_WAIT: Duration = Duration::from_millis(5);
/// While a datagram is due, the socket is polled at least this often.
const POLL_STEP: Duration = Duration::from_micros(200);

/// What happens to the datagrams of one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairment {
    /// Probability that a datagram is dropped, in [0, 1].
    pub drop: f64,
    /// Probability that a delivered datagram is delivered twice, in [0, 1].
    pub duplicate: f64,
    /// Probability that a delivered datagram is held until after the next one, in [0, 1].
    pub reorder: f64,
    /// Fixed delay added to every datagram.
    pub delay: Duration,
    /// Random extra delay, uniform in [0, jitter], drawn per datagram.
    pub jitter: Duration,
    /// Probability that a datagram is delivered late: `late_by` after the rest of its delay,
    /// so that the traffic sent after it overtakes it (a heavy tail of the delay, as a
    /// congested or retrying link gives), in [0, 1].
    pub late: f64,
    /// How late a `late` datagram is.
    pub late_by: Duration,
}

impl Impairment {
    /// Forwards everything at once.
    pub const NONE: Impairment = Impairment {
        drop: 0.0,
        duplicate: 0.0,
        reorder: 0.0,
        delay: Duration::ZERO,
        jitter: Duration::ZERO,
        late: 0.0,
        late_by: Duration::ZERO,
    };

    /// Checks the probabilities and delays.
    pub fn validate(&self, direction: Direction) -> Result<(), ConfigError> {
        for (name, p) in [
            ("drop", self.drop),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("late", self.late),
        ] {
            if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
                return Err(ConfigError::Probability {
                    direction,
                    name,
                    value: p,
                });
            }
        }
        let longest = Duration::from_secs(60);
        if self.delay > longest || self.jitter > longest || self.late_by > longest {
            return Err(ConfigError::Delay { direction });
        }
        Ok(())
    }
}

/// A direction of the proxy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Client → target (into the listening port, out to the target).
    Up,
    /// Target → client.
    Down,
}

impl Direction {
    fn index(self) -> u64 {
        match self {
            Direction::Up => 0,
            Direction::Down => 1,
        }
    }

    /// "up" / "down".
    pub fn name(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
        }
    }
}

impl std::fmt::Display for Direction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A configuration the proxy refuses.
#[derive(Debug, Clone, PartialEq)]
pub enum ConfigError {
    /// A probability outside [0, 1] or not finite.
    Probability {
        /// Which direction.
        direction: Direction,
        /// Which probability.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// A delay or jitter above 60 s.
    Delay {
        /// Which direction.
        direction: Direction,
    },
    /// An address that is not loopback (the proxy is a test tool).
    NotLoopback {
        /// "listen" or "target".
        which: &'static str,
        /// The address.
        addr: SocketAddr,
    },
    /// Neither a datagram count nor a duration bounds the run.
    Unbounded,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ConfigError::Probability {
                direction,
                name,
                value,
            } => write!(f, "{direction}: {name} = {value} must be in [0, 1]"),
            ConfigError::Delay { direction } => {
                write!(f, "{direction}: delay and jitter must be at most 60 s")
            }
            ConfigError::NotLoopback { which, addr } => write!(
                f,
                "{which} address {addr} is not loopback: netem only runs on 127.0.0.0/8 or ::1"
            ),
            ConfigError::Unbounded => {
                f.write_str("give a datagram bound or a duration bound (netem is a test tool)")
            }
        }
    }
}

impl std::error::Error for ConfigError {}

/// The proxy's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Where clients send (port 0: any free port, see [`Proxy::local_addr`]).
    pub listen: SocketAddr,
    /// Where datagrams go.
    pub target: SocketAddr,
    /// Client → target.
    pub up: Impairment,
    /// Target → client.
    pub down: Impairment,
    /// Seed of both directions' decision streams.
    pub seed: u64,
    /// Stop after this many datagrams received (both directions together).
    pub max_datagrams: Option<u64>,
    /// Stop after this long.
    pub max_duration: Option<Duration>,
}

impl Config {
    /// A transparent proxy from `listen` to `target`, bounded to 10 minutes.
    pub fn transparent(listen: SocketAddr, target: SocketAddr) -> Self {
        Self {
            listen,
            target,
            up: Impairment::NONE,
            down: Impairment::NONE,
            seed: 0,
            max_datagrams: None,
            max_duration: Some(Duration::from_secs(600)),
        }
    }

    /// The same impairment both ways.
    pub fn both(mut self, i: Impairment) -> Self {
        self.up = i;
        self.down = i;
        self
    }

    /// Checks everything [`Proxy::start`] refuses.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.up.validate(Direction::Up)?;
        self.down.validate(Direction::Down)?;
        for (which, addr) in [("listen", self.listen), ("target", self.target)] {
            if !addr.ip().is_loopback() {
                return Err(ConfigError::NotLoopback { which, addr });
            }
        }
        if self.max_datagrams.is_none() && self.max_duration.is_none() {
            return Err(ConfigError::Unbounded);
        }
        Ok(())
    }
}

/// What happens to one datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decision {
    /// Dropped.
    pub drop: bool,
    /// Delivered twice.
    pub duplicate: bool,
    /// Held until the next datagram has gone.
    pub reorder: bool,
    /// Delay before delivery.
    pub delay: Duration,
}

/// The decision stream of one direction: datagram n's decision depends only on the seed, the
/// direction and n.
#[derive(Debug, Clone)]
pub struct Decider {
    rng: ChaCha8Rng,
    imp: Impairment,
}

impl Decider {
    /// The stream of `direction` under `seed`.
    pub fn new(seed: u64, direction: Direction, imp: Impairment) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(direction.index());
        Self { rng, imp }
    }

    /// The next datagram's fate.
    pub fn decide(&mut self) -> Decision {
        // Always four draws, so later decisions do not depend on earlier outcomes.
        let u_drop: f64 = self.rng.random();
        let u_dup: f64 = self.rng.random();
        let u_reorder: f64 = self.rng.random();
        let u_jitter: f64 = self.rng.random();
        // A fifth draw only when `late` is asked for, so the streams of impairments without
        // it stay what they were.
        let late = self.imp.late > 0.0 && self.rng.random::<f64>() < self.imp.late;
        let drop = u_drop < self.imp.drop;
        Decision {
            drop,
            duplicate: !drop && u_dup < self.imp.duplicate,
            reorder: !drop && u_reorder < self.imp.reorder,
            delay: if drop {
                Duration::ZERO
            } else {
                let late_by = if late {
                    self.imp.late_by
                } else {
                    Duration::ZERO
                };
                self.imp.delay + self.imp.jitter.mul_f64(u_jitter) + late_by
            },
        }
    }
}

/// Counters of one direction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DirectionStats {
    /// Datagrams received.
    pub received: u64,
    /// Datagrams sent on (copies included).
    pub forwarded: u64,
    /// Datagrams dropped on purpose.
    pub dropped: u64,
    /// Extra copies sent.
    pub duplicated: u64,
    /// Datagrams held back behind the next one.
    pub reordered: u64,
    /// Datagrams delivered later than they were received (delay or jitter > 0).
    pub delayed: u64,
    /// Downstream datagrams that arrived before any client had spoken (dropped).
    pub no_client: u64,
    /// Sends that failed (e.g. nobody listening at the target).
    pub send_errors: u64,
    /// Bytes received.
    pub bytes: u64,
}

/// Counters of both directions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Client → target.
    pub up: DirectionStats,
    /// Target → client.
    pub down: DirectionStats,
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (name, s) in [("up", &self.up), ("down", &self.down)] {
            writeln!(
                f,
                "netem: {name:>4}: received {} forwarded {} dropped {} duplicated {} reordered {} \
                 delayed {} no-client {} send-errors {} bytes {}",
                s.received,
                s.forwarded,
                s.dropped,
                s.duplicated,
                s.reordered,
                s.delayed,
                s.no_client,
                s.send_errors,
                s.bytes
            )?;
        }
        Ok(())
    }
}

/// A socket or thread error at start.
#[derive(Debug)]
pub enum StartError {
    /// Refused configuration.
    Config(ConfigError),
    /// The OS refused.
    Io {
        /// What was being done.
        op: &'static str,
        /// The error.
        source: std::io::Error,
    },
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartError::Config(e) => write!(f, "netem: {e}"),
            StartError::Io { op, source } => write!(f, "netem: {op}: {source}"),
        }
    }
}

impl std::error::Error for StartError {}

fn io(op: &'static str) -> impl FnOnce(std::io::Error) -> StartError {
    move |source| StartError::Io { op, source }
}

#[derive(Debug, Default)]
struct AtomicDirection {
    received: AtomicU64,
    forwarded: AtomicU64,
    dropped: AtomicU64,
    duplicated: AtomicU64,
    reordered: AtomicU64,
    delayed: AtomicU64,
    no_client: AtomicU64,
    send_errors: AtomicU64,
    bytes: AtomicU64,
}

impl AtomicDirection {
    fn load(&self) -> DirectionStats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        DirectionStats {
            received: l(&self.received),
            forwarded: l(&self.forwarded),
            dropped: l(&self.dropped),
            duplicated: l(&self.duplicated),
            reordered: l(&self.reordered),
            delayed: l(&self.delayed),
            no_client: l(&self.no_client),
            send_errors: l(&self.send_errors),
            bytes: l(&self.bytes),
        }
    }
}

#[derive(Debug)]
struct Shared {
    stop: AtomicBool,
    finished: AtomicBool,
    total_received: AtomicU64,
    client: Mutex<Option<SocketAddr>>,
    up: AtomicDirection,
    down: AtomicDirection,
}

/// A running proxy. Dropping it stops it.
#[derive(Debug)]
pub struct Proxy {
    local: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

/// A datagram waiting for its time.
#[derive(Debug)]
struct Pending {
    due: Instant,
    /// Arrival order (ties keep it).
    order: u64,
    bytes: Vec<u8>,
}

impl PartialEq for Pending {
    fn eq(&self, other: &Self) -> bool {
        (self.due, self.order) == (other.due, other.order)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Pending {
    // BinaryHeap is a max-heap: the earliest due (then the first arrived) is the greatest.
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (other.due, other.order).cmp(&(self.due, self.order))
    }
}

struct Lane {
    direction: Direction,
    rx: Arc<UdpSocket>,
    tx: Arc<UdpSocket>,
    target: Option<SocketAddr>,
    decider: Decider,
    shared: Arc<Shared>,
    max_datagrams: Option<u64>,
    deadline: Option<Instant>,
}

impl Lane {
    fn stats(&self) -> &AtomicDirection {
        match self.direction {
            Direction::Up => &self.shared.up,
            Direction::Down => &self.shared.down,
        }
    }

    fn destination(&self) -> Option<SocketAddr> {
        match self.target {
            Some(t) => Some(t),
            None => *self.shared.client.lock().unwrap_or_else(|e| e.into_inner()),
        }
    }

    fn send(&self, bytes: &[u8]) {
        let s = self.stats();
        match self.destination() {
            None => {
                s.no_client.fetch_add(1, Ordering::Relaxed);
            }
            Some(to) => match self.tx.send_to(bytes, to) {
                Ok(_) => {
                    s.forwarded.fetch_add(1, Ordering::Relaxed);
                }
                Err(_) => {
                    s.send_errors.fetch_add(1, Ordering::Relaxed);
                }
            },
        }
    }

    fn run(mut self) {
        let mut queue: BinaryHeap<Pending> = BinaryHeap::new();
        // Held for reordering: (due, passed by a later datagram, datagram).
        let mut held: Vec<(Instant, bool, Vec<u8>)> = Vec::new();
        let mut order = 0u64;
        let mut buf = vec![0u8; DATAGRAM_MAX];
        let mut current_nonblocking = false;
        let mut timeout_set = false;
        loop {
            let now = Instant::now();
            if self.shared.stop.load(Ordering::Relaxed) {
                break;
            }
            if self.deadline.is_some_and(|d| now >= d)
                || self
                    .max_datagrams
                    .is_some_and(|m| self.shared.total_received.load(Ordering::Relaxed) >= m)
            {
                self.shared.finished.store(true, Ordering::SeqCst);
                break;
            }
            // Send what is due; a datagram sent lets the ones held before it go (once they
            // are due themselves: the hold never shortens a delay).
            while queue.peek().is_some_and(|p| p.due <= now) {
                if let Some(p) = queue.pop() {
                    self.send(&p.bytes);
                    for h in &mut held {
                        h.1 = true;
                    }
                }
            }
            let mut i = 0;
            while i < held.len() {
                let (due, passed, _) = held[i];
                if due <= now && (passed || due + REORDER_MAX_HOLD <= now) {
                    let (_, _, bytes) = held.remove(i);
                    self.send(&bytes);
                } else {
                    i += 1;
                }
            }
            let next_due = queue
                .peek()
                .map(|p| p.due)
                .into_iter()
                .chain(
                    held.iter()
                        .map(|h| if h.1 { h.0 } else { h.0 + REORDER_MAX_HOLD }),
                )
                .min();
            // Socket receive timeouts are rounded up to scheduler ticks (4 ms at HZ = 250): wait
            // in a blocking receive only when nothing is due; otherwise poll the socket and
            // sleep in short precise steps (nanosleep) until the next due time.
            let nonblocking = next_due.is_some();
            if nonblocking != current_nonblocking {
                if self.rx.set_nonblocking(nonblocking).is_err() {
                    break;
                }
                current_nonblocking = nonblocking;
            }
            if !nonblocking && !timeout_set {
                if self.rx.set_read_timeout(Some(IDLE_WAIT)).is_err() {
                    break;
                }
                timeout_set = true;
            }
            let (n, from) = match self.rx.recv_from(&mut buf) {
                Ok(x) => x,
                Err(e) if e.kind() == ErrorKind::WouldBlock && nonblocking => {
                    if let Some(due) = next_due {
                        let left = due.saturating_duration_since(Instant::now());
                        std::thread::sleep(left.min(POLL_STEP));
                    }
                    continue;
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock
                            | ErrorKind::TimedOut
                            | ErrorKind::Interrupted
                            | ErrorKind::ConnectionRefused
                            | ErrorKind::ConnectionReset
                    ) =>
                {
                    continue;
                }
                Err(_) => break,
            };
            let arrived = Instant::now();
            let decision = self.decider.decide();
            self.shared.total_received.fetch_add(1, Ordering::Relaxed);
            let s = self.stats();
            s.received.fetch_add(1, Ordering::Relaxed);
            s.bytes.fetch_add(n as u64, Ordering::Relaxed);
            if self.direction == Direction::Up {
                *self.shared.client.lock().unwrap_or_else(|e| e.into_inner()) = Some(from);
            }
            if decision.drop {
                s.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            if !decision.delay.is_zero() {
                s.delayed.fetch_add(1, Ordering::Relaxed);
            }
            let due = arrived + decision.delay;
            let copies = if decision.duplicate { 2 } else { 1 };
            if decision.duplicate {
                s.duplicated.fetch_add(1, Ordering::Relaxed);
            }
            for _ in 0..copies {
                if decision.reorder {
                    held.push((due, false, buf[..n].to_vec()));
                } else {
                    order += 1;
                    queue.push(Pending {
                        due,
                        order,
                        bytes: buf[..n].to_vec(),
                    });
                }
            }
            if decision.reorder {
                s.reordered.fetch_add(1, Ordering::Relaxed);
            }
        }
        // Stopping: what is queued is not delivered (a stopped link loses what it carried).
    }
}

impl Proxy {
    /// Binds the listening socket and a socket towards the target, and starts one thread per
    /// direction.
    pub fn start(config: Config) -> Result<Proxy, StartError> {
        config.validate().map_err(StartError::Config)?;
        let front = UdpSocket::bind(config.listen).map_err(io("bind the listening port"))?;
        let local = front.local_addr().map_err(io("local address"))?;
        let back_addr: SocketAddr = if config.target.is_ipv4() {
            (std::net::Ipv4Addr::LOCALHOST, 0).into()
        } else {
            (std::net::Ipv6Addr::LOCALHOST, 0).into()
        };
        let back = UdpSocket::bind(back_addr).map_err(io("bind the target side"))?;
        let front = Arc::new(front);
        let back = Arc::new(back);
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            total_received: AtomicU64::new(0),
            client: Mutex::new(None),
            up: AtomicDirection::default(),
            down: AtomicDirection::default(),
        });
        let deadline = config.max_duration.map(|d| Instant::now() + d);
        let mut threads = Vec::new();
        for (direction, rx, tx, target, imp) in [
            (
                Direction::Up,
                front.clone(),
                back.clone(),
                Some(config.target),
                config.up,
            ),
            (Direction::Down, back, front, None, config.down),
        ] {
            let lane = Lane {
                direction,
                rx,
                tx,
                target,
                decider: Decider::new(config.seed, direction, imp),
                shared: shared.clone(),
                max_datagrams: config.max_datagrams,
                deadline,
            };
            let t = std::thread::Builder::new()
                .name(format!("netem-{direction}"))
                .spawn(move || lane.run())
                .map_err(io("spawn a thread"))?;
            threads.push(t);
        }
        Ok(Proxy {
            local,
            shared,
            threads,
        })
    }

    /// The listening address (clients send here).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The counters so far.
    pub fn stats(&self) -> Stats {
        Stats {
            up: self.shared.up.load(),
            down: self.shared.down.load(),
        }
    }

    /// True once a bound (datagrams or duration) was reached and the proxy stopped itself.
    pub fn is_finished(&self) -> bool {
        self.shared.finished.load(Ordering::SeqCst)
    }

    /// The client learnt so far.
    pub fn client(&self) -> Option<SocketAddr> {
        *self.shared.client.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stops both directions and returns the counters.
    pub fn stop(mut self) -> Stats {
        self.shutdown();
        self.stats()
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Proxy {
    fn drop(&mut self) {
        self.shutdown();
    }
}
