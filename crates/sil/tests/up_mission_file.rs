//! `sil up --mission FILE` against the real processes: the shipped `scenarios/square.plan` is
//! stored by the autopilot as an upload (a MAVLink download over a loopback GCS link gives
//! it back item by item, `MISSION_CURRENT` counts it), and a broken file stops `sil up` —
//! and `autopilot --mission` — before anything starts, naming the file, the place and the
//! reason. Loopback only, free ports, and `sil` is stopped by its PID (it stops its children).

use link::frame::{Encoder, Parsed, parse_frame};
use link::mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, MavMessage,
    MavMissionResult, MavMissionType,
};
use scenario::mission_file;
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Wall-clock limit for one answer (a loaded 2-core machine starves the GCS thread at times).
const ANSWER: Duration = Duration::from_secs(10);

fn square_plan() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/square.plan")
}

/// A UDP port on loopback free a moment ago.
fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `sil up`, stopped by PID when dropped: SIGINT (it stops plant-sim and the autopilot), then
/// SIGKILL if it has not exited within 10 s.
struct SilUp {
    child: Child,
}

impl SilUp {
    fn stop(&mut self) -> Option<std::process::ExitStatus> {
        if let Ok(Some(s)) = self.child.try_wait() {
            return Some(s);
        }
        let _ = Command::new("kill")
            .args(["-INT", &self.child.id().to_string()])
            .status();
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }
}

impl Drop for SilUp {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A ground station on `port`: MAVLink 2 frames from 255/190 over a connected UDP socket.
struct Gcs {
    socket: UdpSocket,
    encoder: Encoder,
    buf: Vec<u8>,
    pending: Vec<u8>,
}

impl Gcs {
    fn new(port: u16) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket.connect(("127.0.0.1", port)).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        Self {
            socket,
            encoder: Encoder::new(255, 190),
            buf: vec![0; 65_536],
            pending: Vec::new(),
        }
    }

    fn send(&mut self, m: &MavMessage) {
        let mut out = Vec::new();
        self.encoder.encode(m, &mut out);
        // Refused (ICMP) while the autopilot has not bound its link yet: the caller retries.
        let _ = self.socket.send(&out);
    }

    /// Sends `m` (again every second) until a received message gives `Some`; also hands
    /// every message to `seen`.
    fn ask<T>(
        &mut self,
        m: &MavMessage,
        within: Duration,
        seen: &mut impl FnMut(&MavMessage),
        mut answer: impl FnMut(&MavMessage) -> Option<T>,
    ) -> T {
        let end = Instant::now() + within;
        let mut next_send = Instant::now();
        while Instant::now() < end {
            if Instant::now() >= next_send {
                self.send(m);
                next_send = Instant::now() + Duration::from_secs(1);
            }
            let Ok(n) = self.socket.recv(&mut self.buf) else {
                continue;
            };
            self.pending.extend_from_slice(&self.buf[..n]);
            loop {
                let (used, parsed) = parse_frame(&self.pending);
                match parsed {
                    Parsed::Frame(f) => {
                        self.pending.drain(..used);
                        seen(&f.message);
                        if let Some(t) = answer(&f.message) {
                            self.pending.clear();
                            return t;
                        }
                    }
                    Parsed::Dropped(_) => {
                        self.pending.drain(..used.max(1));
                    }
                    Parsed::Incomplete => {
                        // A datagram holds whole frames: what is left is not one.
                        self.pending.clear();
                        break;
                    }
                }
                if self.pending.is_empty() {
                    break;
                }
            }
        }
        panic!("no answer to {m:?} within {within:?}");
    }
}

fn same_f32(a: f32, b: f32) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

#[test]
fn sil_up_stores_the_mission_file_and_a_ground_station_downloads_it_item_by_item() {
    let want = mission_file::load(
        &square_plan(),
        &link::gcs::mission::home_of(&link::GeoOrigin::PX4_SITL_HOME),
        0.0,
    )
    .expect("the shipped square");
    let dir = tempfile::tempdir().unwrap();
    let port = free_udp_port();
    let gcs_url = format!("udpin:127.0.0.1:{port}");
    let child = Command::new(env!("CARGO_BIN_EXE_sil"))
        .args([
            "up",
            "--sim",
            "udpin:127.0.0.1:0",
            "--gcs",
            &gcs_url,
            "--log-dir",
        ])
        .arg(dir.path())
        .arg("--mission")
        .arg(square_plan())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("sil starts");
    let mut sil = SilUp { child };
    let stdout = sil.child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let ready = rx
        .recv_timeout(Duration::from_secs(60))
        .is_ok_and(|l| l == sil::up::READY_LINE);
    let log = |name: &str| std::fs::read_to_string(dir.path().join(name)).unwrap_or_default();
    assert!(
        ready,
        "no ready line; autopilot log:\n{}",
        log("autopilot.log")
    );

    let mut gcs = Gcs::new(port);
    let mut totals = Vec::new();
    let mut seen = |m: &MavMessage| {
        if let MavMessage::MISSION_CURRENT(c) = m {
            totals.push(c.total);
        }
    };
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    });
    // The autopilot may still be starting: 30 s for the first answer.
    let count = gcs.ask(&list, Duration::from_secs(30), &mut seen, |m| match m {
        MavMessage::MISSION_COUNT(c) => Some(c.count),
        _ => None,
    });
    assert_eq!(usize::from(count), want.items.len());
    for (k, w) in want.items.iter().enumerate() {
        let seq = u16::try_from(k).unwrap();
        let req = MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        let got = gcs.ask(&req, ANSWER, &mut seen, |m| match m {
            MavMessage::MISSION_ITEM_INT(d) if d.seq == seq => Some(d.clone()),
            _ => None,
        });
        let params = [got.param1, got.param2, got.param3, got.param4];
        assert!(
            got.command as u16 == w.command
                && got.frame as u8 == w.frame
                && (got.x, got.y) == (w.x, w.y)
                && same_f32(got.z, w.z)
                && params.iter().zip(&w.params).all(|(a, b)| same_f32(*a, *b))
                && got.autocontinue == w.autocontinue
                && got.current == u8::from(k == 0),
            "item {k}: downloaded {got:?}, file {w:?}"
        );
    }
    gcs.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    // MISSION_CURRENT (once a second) counts the stored mission.
    let total = gcs.ask(&list, ANSWER, &mut |_| {}, |m| match m {
        MavMessage::MISSION_CURRENT(c) => Some(c.total),
        _ => None,
    });
    assert_eq!(usize::from(total), want.items.len());
    assert!(
        totals.iter().all(|&t| usize::from(t) == want.items.len()),
        "{totals:?}"
    );
    assert!(
        log("autopilot.log").contains("7 items, stored as uploaded"),
        "{}",
        log("autopilot.log")
    );
    let status = sil.stop().expect("sil up stops on SIGINT");
    assert!(status.success(), "sil up: {status}");
}

/// Runs `program ARGS` to its end (at most 60 s): exit status and standard error.
fn run_to_end(program: &str, args: &[&std::ffi::OsStr]) -> (std::process::ExitStatus, String) {
    let mut child = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{program} starts (cargo build --bins): {e}"));
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
            return (status, err);
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{program} {args:?} still running after 60 s: the file was not refused");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_broken_mission_file_stops_sil_up_and_the_autopilot_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.plan");
    std::fs::write(
        &broken,
        r#"{"fileType": "Plan", "mission": {"items": [
            {"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, null, 47.397742, 8.545594, 5]},
            {"type": "SimpleItem", "command": 17, "frame": 3, "params": [0, 0, 0, null, 47.397742, 8.545594, 5]}]}}"#,
    )
    .unwrap();
    let logs = dir.path().join("logs");
    let gcs = format!("udpin:127.0.0.1:{}", free_udp_port());
    let (status, err) = run_to_end(
        env!("CARGO_BIN_EXE_sil"),
        &[
            "up".as_ref(),
            "--sim".as_ref(),
            "udpin:127.0.0.1:0".as_ref(),
            "--gcs".as_ref(),
            gcs.as_ref(),
            "--log-dir".as_ref(),
            logs.as_os_str(),
            "--mission".as_ref(),
            broken.as_os_str(),
        ],
    );
    assert!(!status.success(), "{status}: {err}");
    let want = format!(
        "refused mission file: {}: mission.items[1]: command 17 unsupported",
        broken.display()
    );
    assert!(err.contains(&want), "{err}");
    // Nothing started: the children's logs are created just before they are.
    assert!(!logs.join("plant-sim.log").exists(), "{err}");
    assert!(!logs.join("autopilot.log").exists(), "{err}");

    // The autopilot itself, on a WPL file with a bad number.
    let wpl = dir.path().join("broken.waypoints");
    std::fs::write(
        &wpl,
        "QGC WPL 110\n\
         0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488\t1\n\
         1\t0\t3\t22\t0\t0\t0\tnan\t47.397742\t8.545594\t5\t1\n\
         2\t0\t3\t16\t1\t0.5\t0\tnan\t47.39792l7\t8.545594\t5\t1\n",
    )
    .unwrap();
    let autopilot = Path::new(env!("CARGO_BIN_EXE_sil")).with_file_name("autopilot");
    let (status, err) = run_to_end(
        autopilot.to_str().unwrap(),
        &[
            "--ground".as_ref(),
            "--sim".as_ref(),
            "udpin:127.0.0.1:0".as_ref(),
            "--gcs".as_ref(),
            gcs.as_ref(),
            "--log-dir".as_ref(),
            logs.as_os_str(),
            "--mission".as_ref(),
            wpl.as_os_str(),
        ],
    );
    assert!(!status.success(), "{status}: {err}");
    let want = format!(
        "refused mission file: {}: line 4: latitude \"47.39792l7\" is not a number",
        wpl.display()
    );
    assert!(err.contains(&want), "{err}");
}
