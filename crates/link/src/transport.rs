//! The blocking transport for the lockstep path: one owned socket per link, used from one
//! dedicated thread, no runtime in between.
//!
//! Why not the `mavlink` crate's connections: a lockstep round trip must stay under 40 µs, and
//! thread wake-ups dominate (measured when choosing: 30–45 µs per round trip between two
//! processes with blocking sockets, 75 µs with tokio on both ends). Owning the socket also gives what the crate's connections do not: the port actually
//! bound for `udpin:…:0`, receive deadlines, a count of every dropped byte run (their readers
//! skip bad frames silently), several frames in one datagram (one `sendto` per step), and a
//! `udpin` peer that only a valid MAVLink frame can move (the crate's follows any datagram,
//! even garbage). Framing is MAVLink 2 through the crate's encoder and message parser.

use crate::endpoint::{Endpoint, Scheme};
use crate::error::LinkError;
use crate::frame::{DropReason, Encoder, Frame, Parsed, parse_frame};
use mavlink::dialects::common::MavMessage;
use std::io::{self, ErrorKind, Read, Write};
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

/// Largest UDP datagram we read; MAVLink frames are at most 280 bytes, a datagram may hold
/// several.
const RX_BUFFER_BYTES: usize = 65_536;

/// Counters of one link, for logs and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Valid frames received.
    pub frames_rx: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// UDP datagrams (or TCP reads) received.
    pub reads: u64,
    /// Runs of bytes before any start-of-frame marker (each run counted once).
    pub garbage_runs: u64,
    /// Start markers whose frame failed the checksum (or has an id outside the dialect).
    pub bad_crc: u64,
    /// Frames with a valid checksum whose payload does not decode.
    pub decode_errors: u64,
    /// Frames with MAVLink 2 incompatibility flags this link does not implement.
    pub unsupported: u64,
    /// Datagrams that ended inside a frame.
    pub truncated: u64,
}

impl LinkStats {
    /// Everything dropped at the framing level.
    pub fn dropped(&self) -> u64 {
        self.garbage_runs + self.bad_crc + self.decode_errors + self.unsupported + self.truncated
    }
}

/// How long [`BlockingLink::recv`] may wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Return at once if nothing is buffered or pending on the socket.
    Poll,
    /// Wait up to this long.
    For(Duration),
}

enum Io {
    Udp {
        socket: UdpSocket,
        /// Where sends go: fixed for `udpout`, learnt from valid frames for `udpin`.
        peer: Option<SocketAddr>,
        learn_peer: bool,
        /// Source of the datagram being parsed.
        source: Option<SocketAddr>,
    },
    Tcp {
        listener: Option<TcpListener>,
        stream: Option<TcpStream>,
        peer: Option<SocketAddr>,
    },
}

/// A blocking MAVLink 2 link over UDP or TCP, owned by one thread.
pub struct BlockingLink {
    endpoint: Endpoint,
    local: Option<SocketAddr>,
    io: Io,
    encoder: Encoder,
    tx: Vec<u8>,
    rx: Vec<u8>,
    rx_start: usize,
    rx_end: usize,
    in_garbage: bool,
    stats: LinkStats,
    /// The socket's read timeout (it stays blocking: polls read with `MSG_DONTWAIT`).
    read_timeout: Option<Duration>,
    spin: Duration,
}

impl std::fmt::Debug for BlockingLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BlockingLink")
            .field("endpoint", &self.endpoint.url)
            .field("local", &self.local)
            .field("peer", &self.peer())
            .field("stats", &self.stats)
            .finish()
    }
}

fn io_err<'a>(
    endpoint: &'a Endpoint,
    op: &'static str,
) -> impl FnOnce(io::Error) -> LinkError + 'a {
    move |source| LinkError::Io {
        endpoint: endpoint.url.clone(),
        op,
        source,
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
    )
}

impl BlockingLink {
    /// Opens `endpoint`, sending as `system_id`/`component_id`. `udpin`/`tcpin` bind at once
    /// (see [`BlockingLink::local_addr`] for the port bound); `udpout` binds an ephemeral
    /// port (on loopback when the peer is on loopback); `tcpout` connects, retrying for up to
    /// `connect_timeout` while the server is not up yet.
    pub fn open(
        endpoint: &Endpoint,
        system_id: u8,
        component_id: u8,
        connect_timeout: Duration,
    ) -> Result<Self, LinkError> {
        let io = match endpoint.scheme {
            Scheme::UdpIn => {
                let socket = UdpSocket::bind(endpoint.addr).map_err(io_err(endpoint, "bind"))?;
                Io::Udp {
                    socket,
                    peer: None,
                    learn_peer: true,
                    source: None,
                }
            }
            Scheme::UdpOut => {
                let any: SocketAddr = match endpoint.addr {
                    SocketAddr::V4(a) if a.ip().is_loopback() => (Ipv4Addr::LOCALHOST, 0).into(),
                    SocketAddr::V4(_) => (Ipv4Addr::UNSPECIFIED, 0).into(),
                    SocketAddr::V6(a) if a.ip().is_loopback() => (Ipv6Addr::LOCALHOST, 0).into(),
                    SocketAddr::V6(_) => (Ipv6Addr::UNSPECIFIED, 0).into(),
                };
                let socket = UdpSocket::bind(any).map_err(io_err(endpoint, "bind"))?;
                Io::Udp {
                    socket,
                    peer: Some(endpoint.addr),
                    learn_peer: false,
                    source: None,
                }
            }
            Scheme::TcpIn => {
                let listener =
                    TcpListener::bind(endpoint.addr).map_err(io_err(endpoint, "listen"))?;
                Io::Tcp {
                    listener: Some(listener),
                    stream: None,
                    peer: None,
                }
            }
            Scheme::TcpOut => {
                let stream = connect_with_retry(endpoint, connect_timeout)?;
                let peer = stream.peer_addr().ok();
                Io::Tcp {
                    listener: None,
                    stream: Some(stream),
                    peer,
                }
            }
        };
        let local = match &io {
            Io::Udp { socket, .. } => socket.local_addr().ok(),
            Io::Tcp {
                listener: Some(l), ..
            } => l.local_addr().ok(),
            Io::Tcp {
                stream: Some(s), ..
            } => s.local_addr().ok(),
            Io::Tcp { .. } => None,
        };
        Ok(Self {
            endpoint: endpoint.clone(),
            local,
            io,
            encoder: Encoder::new(system_id, component_id),
            tx: Vec::with_capacity(2048),
            rx: vec![0; RX_BUFFER_BYTES],
            rx_start: 0,
            rx_end: 0,
            in_garbage: false,
            stats: LinkStats::default(),
            read_timeout: None,
            spin: Duration::ZERO,
        })
    }

    /// The connection string.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// The local address bound (the listening address for `udpin`/`tcpin`).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local
    }

    /// Where sends go, once known.
    pub fn peer(&self) -> Option<SocketAddr> {
        match &self.io {
            Io::Udp { peer, .. } | Io::Tcp { peer, .. } => *peer,
        }
    }

    /// The counters.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Before blocking in a receive, poll the socket without sleeping for up to `spin`
    /// (0 = block at once). Trades CPU for wake-up latency.
    pub fn set_spin(&mut self, spin: Duration) {
        self.spin = spin;
    }

    /// Appends `message` to the outgoing buffer (sent by [`BlockingLink::flush`]).
    pub fn queue(&mut self, message: &MavMessage) {
        self.encoder.encode(message, &mut self.tx);
        self.stats.frames_tx += 1;
    }

    /// Sends the outgoing buffer: one datagram on UDP. Returns `false` (and discards the
    /// buffer) when there is no peer yet (`udpin` before a valid frame arrived, `tcpin`
    /// before a client connected).
    pub fn flush(&mut self) -> Result<bool, LinkError> {
        if self.tx.is_empty() {
            return Ok(true);
        }
        let result = match &mut self.io {
            Io::Udp { socket, peer, .. } => match peer {
                None => Ok(false),
                Some(peer) => socket
                    .send_to(&self.tx, *peer)
                    .map(|_| true)
                    .map_err(io_err(&self.endpoint, "send")),
            },
            Io::Tcp { stream: None, .. } => Ok(false),
            Io::Tcp {
                stream: Some(stream),
                ..
            } => {
                let r = stream.write_all(&self.tx);
                match r {
                    Ok(()) => Ok(true),
                    Err(e)
                        if matches!(
                            e.kind(),
                            ErrorKind::BrokenPipe | ErrorKind::ConnectionReset
                        ) =>
                    {
                        Err(LinkError::Closed {
                            endpoint: self.endpoint.url.clone(),
                        })
                    }
                    Err(e) => Err(io_err(&self.endpoint, "send")(e)),
                }
            }
        };
        self.tx.clear();
        result
    }

    /// Queues and sends one message.
    pub fn send(&mut self, message: &MavMessage) -> Result<bool, LinkError> {
        self.queue(message);
        self.flush()
    }

    /// The next valid frame, waiting as `wait` allows; `None` when none arrived in time.
    /// Invalid bytes are dropped and counted in [`BlockingLink::stats`].
    pub fn recv(&mut self, wait: Wait) -> Result<Option<Frame>, LinkError> {
        let deadline = match wait {
            Wait::Poll => None,
            Wait::For(d) => Some(Instant::now() + d),
        };
        loop {
            if let Some(frame) = self.parse_buffered() {
                return Ok(Some(frame));
            }
            if !self.read_more(deadline)? {
                return Ok(None);
            }
        }
    }

    fn parse_buffered(&mut self) -> Option<Frame> {
        while self.rx_start < self.rx_end {
            let (used, parsed) = parse_frame(&self.rx[self.rx_start..self.rx_end]);
            self.rx_start += used;
            match parsed {
                Parsed::Frame(frame) => {
                    self.in_garbage = false;
                    self.stats.frames_rx += 1;
                    if let Io::Udp {
                        peer,
                        learn_peer: true,
                        source,
                        ..
                    } = &mut self.io
                    {
                        *peer = *source;
                    }
                    return Some(frame);
                }
                Parsed::Dropped(reason) => match reason {
                    DropReason::Garbage => {
                        if !self.in_garbage {
                            self.stats.garbage_runs += 1;
                        }
                        self.in_garbage = true;
                    }
                    DropReason::BadCrc => {
                        // A marker byte inside garbage (or a corrupt frame): one event per run.
                        if !self.in_garbage {
                            self.stats.bad_crc += 1;
                        }
                        self.in_garbage = true;
                    }
                    DropReason::Decode => {
                        self.in_garbage = false;
                        self.stats.decode_errors += 1;
                    }
                    DropReason::UnsupportedFlags => {
                        if !self.in_garbage {
                            self.stats.unsupported += 1;
                        }
                        self.in_garbage = true;
                    }
                },
                Parsed::Incomplete => break,
            }
        }
        None
    }

    /// Reads more bytes; `false` on timeout.
    fn read_more(&mut self, deadline: Option<Instant>) -> Result<bool, LinkError> {
        let is_udp = matches!(self.io, Io::Udp { .. });
        if is_udp {
            // A datagram is self-contained: what is left of the last one is a truncated frame.
            if self.rx_start < self.rx_end {
                self.stats.truncated += 1;
            }
            self.rx_start = 0;
            self.rx_end = 0;
            self.in_garbage = false;
        } else if self.rx_start > 0 {
            self.rx.copy_within(self.rx_start..self.rx_end, 0);
            self.rx_end -= self.rx_start;
            self.rx_start = 0;
        }
        if let Io::Tcp {
            listener: Some(_),
            stream: None,
            ..
        } = &self.io
            && !self.accept(deadline)?
        {
            return Ok(false);
        }
        // Spin phase.
        if let Some(deadline) = deadline
            && !self.spin.is_zero()
        {
            let spin_end = (Instant::now() + self.spin).min(deadline);
            loop {
                if self.read_now()? {
                    return Ok(true);
                }
                if Instant::now() >= spin_end {
                    break;
                }
                std::hint::spin_loop();
            }
        }
        let Some(deadline) = deadline else {
            return self.read_now();
        };
        // The socket stays blocking with a read timeout; the timeout is set again only when
        // the one in place is longer than the time left or less than half of it (a lockstep
        // loop waits with the same timeout every step: one `setsockopt` per step was a fifth
        // of the step's system calls). A wait cut short by a shorter timeout goes on.
        loop {
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            // A zero read timeout means "forever" to the OS: keep at least 1 µs.
            let remaining = (deadline - now).max(Duration::from_micros(1));
            let timeout = match self.read_timeout {
                Some(t) if t <= remaining && t * 2 >= remaining => t,
                _ => remaining,
            };
            self.set_read_timeout(Some(timeout))?;
            if self.read_once()? {
                return Ok(true);
            }
        }
    }

    /// One read that does not wait (`MSG_DONTWAIT`: the socket's own mode is left as it is, so
    /// a poll between two blocking reads costs no mode switch); `false` if nothing was there.
    fn read_now(&mut self) -> Result<bool, LinkError> {
        use rustix::net::RecvFlags;
        let buf = &mut self.rx[self.rx_end..];
        let refused = |e: rustix::io::Errno| {
            e == rustix::io::Errno::CONNREFUSED || e == rustix::io::Errno::CONNRESET
        };
        match &mut self.io {
            Io::Udp { socket, source, .. } => {
                match rustix::net::recvfrom(&*socket, buf, RecvFlags::DONTWAIT) {
                    Ok((n, _, from)) => {
                        *source = from.and_then(|a| SocketAddr::try_from(a).ok());
                        self.rx_end += n;
                        self.stats.reads += 1;
                        Ok(true)
                    }
                    Err(e) if e == rustix::io::Errno::AGAIN || e == rustix::io::Errno::INTR => {
                        Ok(false)
                    }
                    // ICMP "port unreachable" from an earlier send: not data, not fatal.
                    Err(e) if refused(e) => Ok(false),
                    Err(e) => Err(io_err(&self.endpoint, "recv")(e.into())),
                }
            }
            Io::Tcp {
                stream: Some(stream),
                ..
            } => match rustix::net::recv(&*stream, buf, RecvFlags::DONTWAIT) {
                Ok((0, _)) => Err(LinkError::Closed {
                    endpoint: self.endpoint.url.clone(),
                }),
                Ok((n, _)) => {
                    self.rx_end += n;
                    self.stats.reads += 1;
                    Ok(true)
                }
                Err(e) if e == rustix::io::Errno::AGAIN || e == rustix::io::Errno::INTR => {
                    Ok(false)
                }
                Err(e) if e == rustix::io::Errno::CONNRESET => Err(LinkError::Closed {
                    endpoint: self.endpoint.url.clone(),
                }),
                Err(e) => Err(io_err(&self.endpoint, "recv")(e.into())),
            },
            Io::Tcp { stream: None, .. } => Ok(false),
        }
    }

    /// One read into the buffer; `false` if nothing was there (timeout / would block).
    fn read_once(&mut self) -> Result<bool, LinkError> {
        let buf = &mut self.rx[self.rx_end..];
        match &mut self.io {
            Io::Udp { socket, source, .. } => match socket.recv_from(buf) {
                Ok((n, from)) => {
                    *source = Some(from);
                    self.rx_end += n;
                    self.stats.reads += 1;
                    Ok(true)
                }
                Err(e) if is_timeout(&e) => Ok(false),
                // ICMP "port unreachable" from an earlier send: not data, not fatal.
                Err(e)
                    if e.kind() == ErrorKind::ConnectionRefused
                        || e.kind() == ErrorKind::ConnectionReset =>
                {
                    Ok(false)
                }
                Err(e) => Err(io_err(&self.endpoint, "recv")(e)),
            },
            Io::Tcp {
                stream: Some(stream),
                ..
            } => match stream.read(buf) {
                Ok(0) => Err(LinkError::Closed {
                    endpoint: self.endpoint.url.clone(),
                }),
                Ok(n) => {
                    self.rx_end += n;
                    self.stats.reads += 1;
                    Ok(true)
                }
                Err(e) if is_timeout(&e) => Ok(false),
                Err(e) if e.kind() == ErrorKind::ConnectionReset => Err(LinkError::Closed {
                    endpoint: self.endpoint.url.clone(),
                }),
                Err(e) => Err(io_err(&self.endpoint, "recv")(e)),
            },
            Io::Tcp { stream: None, .. } => Ok(false),
        }
    }

    fn set_read_timeout(&mut self, timeout: Option<Duration>) -> Result<(), LinkError> {
        if self.read_timeout != timeout {
            let r = match &self.io {
                Io::Udp { socket, .. } => socket.set_read_timeout(timeout),
                Io::Tcp {
                    stream: Some(s), ..
                } => s.set_read_timeout(timeout),
                Io::Tcp { .. } => Ok(()),
            };
            r.map_err(io_err(&self.endpoint, "set_read_timeout"))?;
            self.read_timeout = timeout;
        }
        Ok(())
    }

    /// `tcpin`: accepts the client, waiting until `deadline`. `false` if none came.
    fn accept(&mut self, deadline: Option<Instant>) -> Result<bool, LinkError> {
        let Io::Tcp {
            listener: Some(listener),
            stream,
            peer,
        } = &mut self.io
        else {
            return Ok(true);
        };
        listener
            .set_nonblocking(true)
            .map_err(io_err(&self.endpoint, "listen"))?;
        loop {
            match listener.accept() {
                Ok((s, from)) => {
                    s.set_nodelay(true)
                        .map_err(io_err(&self.endpoint, "set_nodelay"))?;
                    s.set_nonblocking(false)
                        .map_err(io_err(&self.endpoint, "set_nonblocking"))?;
                    *stream = Some(s);
                    *peer = Some(from);
                    self.read_timeout = None;
                    return Ok(true);
                }
                Err(e) if is_timeout(&e) => {
                    if deadline.is_none_or(|d| Instant::now() >= d) {
                        return Ok(false);
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(io_err(&self.endpoint, "accept")(e)),
            }
        }
    }

    /// `tcpin`: waits up to `timeout` for the client to connect. `true` once connected
    /// (always `true` on other schemes).
    pub fn wait_for_client(&mut self, timeout: Duration) -> Result<bool, LinkError> {
        self.accept(Some(Instant::now() + timeout))
    }
}

fn connect_with_retry(endpoint: &Endpoint, timeout: Duration) -> Result<TcpStream, LinkError> {
    let start = Instant::now();
    loop {
        match TcpStream::connect_timeout(&endpoint.addr, Duration::from_millis(500)) {
            Ok(stream) => {
                stream
                    .set_nodelay(true)
                    .map_err(io_err(endpoint, "set_nodelay"))?;
                return Ok(stream);
            }
            Err(e)
                if start.elapsed() < timeout
                    && matches!(
                        e.kind(),
                        ErrorKind::ConnectionRefused | ErrorKind::TimedOut | ErrorKind::WouldBlock
                    ) =>
            {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(io_err(endpoint, "connect")(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    #[test]
    fn udpin_learns_its_peer_from_a_valid_frame_only_and_counts_garbage() {
        let ep = Endpoint::parse("udpin:127.0.0.1:0").unwrap();
        let mut server = BlockingLink::open(&ep, 1, 51, Duration::ZERO).unwrap();
        let port = server.local_addr().unwrap().port();
        assert_ne!(port, 0);
        assert!(
            !server.send(&heartbeat()).unwrap(),
            "no peer yet: nothing can be sent"
        );

        let garbage = UdpSocket::bind("127.0.0.1:0").unwrap();
        garbage
            .send_to(b"\xfd\x09garbage garbage", ("127.0.0.1", port))
            .unwrap();
        let out = Endpoint::parse(&format!("udpout:127.0.0.1:{port}")).unwrap();
        let mut client = BlockingLink::open(&out, 1, 1, Duration::ZERO).unwrap();
        client.send(&heartbeat()).unwrap();

        let f = server
            .recv(Wait::For(Duration::from_secs(2)))
            .unwrap()
            .expect("heartbeat");
        assert!(matches!(f.message, MavMessage::HEARTBEAT(_)));
        assert_eq!(
            server.peer(),
            client.local_addr(),
            "the peer is the sender of the valid frame"
        );
        assert!(server.stats().dropped() >= 1, "{:?}", server.stats());

        assert!(server.send(&heartbeat()).unwrap());
        assert!(
            client
                .recv(Wait::For(Duration::from_secs(2)))
                .unwrap()
                .is_some()
        );
        assert!(client.recv(Wait::Poll).unwrap().is_none());
        let t = Instant::now();
        assert!(
            client
                .recv(Wait::For(Duration::from_millis(20)))
                .unwrap()
                .is_none()
        );
        assert!(
            t.elapsed() >= Duration::from_millis(19),
            "timeout honoured: {:?}",
            t.elapsed()
        );
    }

    #[test]
    fn several_frames_in_one_datagram_are_all_read() {
        let ep = Endpoint::parse("udpin:127.0.0.1:0").unwrap();
        let mut server = BlockingLink::open(&ep, 1, 51, Duration::ZERO).unwrap();
        let out = Endpoint::parse(&format!(
            "udpout:127.0.0.1:{}",
            server.local_addr().unwrap().port()
        ))
        .unwrap();
        let mut client = BlockingLink::open(&out, 1, 1, Duration::ZERO).unwrap();
        client.queue(&heartbeat());
        client.queue(&heartbeat());
        client.flush().unwrap();
        assert!(
            server
                .recv(Wait::For(Duration::from_secs(2)))
                .unwrap()
                .is_some()
        );
        assert!(server.recv(Wait::Poll).unwrap().is_some());
        assert_eq!(server.stats().reads, 1);
        assert_eq!(server.stats().frames_rx, 2);
    }

    #[test]
    fn tcp_client_and_server_exchange_frames_and_see_the_close() {
        let ep = Endpoint::parse("tcpin:127.0.0.1:0").unwrap();
        let mut server = BlockingLink::open(&ep, 1, 51, Duration::ZERO).unwrap();
        let out = Endpoint::parse(&format!(
            "tcpout:127.0.0.1:{}",
            server.local_addr().unwrap().port()
        ))
        .unwrap();
        let mut client = BlockingLink::open(&out, 1, 1, Duration::from_secs(2)).unwrap();
        assert!(server.wait_for_client(Duration::from_secs(2)).unwrap());
        client.send(&heartbeat()).unwrap();
        assert!(
            server
                .recv(Wait::For(Duration::from_secs(2)))
                .unwrap()
                .is_some()
        );
        server.send(&heartbeat()).unwrap();
        assert!(
            client
                .recv(Wait::For(Duration::from_secs(2)))
                .unwrap()
                .is_some()
        );
        drop(server);
        let err = client.recv(Wait::For(Duration::from_secs(2))).unwrap_err();
        assert!(matches!(err, LinkError::Closed { .. }), "{err}");
    }
}
