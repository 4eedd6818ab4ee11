//! Garbage on the sim link, at the process level: between `plant-sim` and the `autopilot` sits
//! a relay that forwards both ways and also sends the autopilot, from the plant's address,
//! random bytes (dropped at framing) and `HIL_SENSOR` frames carrying NaN (refused by
//! validation). The ground then sees the counters as `NAMED_VALUE_INT` `SIM_DROP` /
//! `SIM_INVAL` and a "sim rx:" `STATUSTEXT`, and the vehicle stays up (sensors healthy).

use link::frame::Encoder;
use link::mavlink::dialects::common::{HIL_SENSOR_DATA, MavMessage};
use reliability::gcs::GroundStation;
use reliability::scenarios;
use reliability::vehicle::{Pace, ground_autopilot, serving_plant, wait_up};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// How many of each kind the relay injects.
const N: u64 = 200;

/// Forwards between the autopilot (whoever is not the plant) and `plant`; once the autopilot
/// has been heard and `inject` is set, sends it `N` garbage datagrams and `N` NaN sensor frames
/// between forwarded ones. Returns the relay's address.
fn relay(
    plant: SocketAddr,
    inject: Arc<AtomicBool>,
    injected: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
) -> SocketAddr {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_read_timeout(Some(Duration::from_millis(5))).unwrap();
    let addr = s.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut buf = [0u8; 2048];
        let mut autopilot: Option<SocketAddr> = None;
        let mut enc = Encoder::new(1, 200); // plant-sim's ids do not matter to the framing
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        while !stop.load(Ordering::Relaxed) {
            if let Ok((n, from)) = s.recv_from(&mut buf) {
                if from == plant {
                    if let Some(a) = autopilot {
                        let _ = s.send_to(&buf[..n], a);
                    }
                } else {
                    autopilot = Some(from);
                    let _ = s.send_to(&buf[..n], plant);
                }
            }
            let Some(a) = autopilot else { continue };
            if inject.load(Ordering::Relaxed) && injected.load(Ordering::Relaxed) < N {
                // Random bytes that never start a frame (no MAVLink 1/2 start byte).
                let junk: Vec<u8> = (0..16 + rnd() % 48)
                    .map(|_| match (rnd() & 0xFF) as u8 {
                        0xFD | 0xFE => 0x00,
                        b => b,
                    })
                    .collect();
                let _ = s.send_to(&junk, a);
                let mut frame = Vec::new();
                enc.encode(
                    &MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
                        time_usec: 1,
                        xacc: f32::NAN,
                        zacc: -9.81,
                        ..Default::default()
                    }),
                    &mut frame,
                );
                let _ = s.send_to(&frame, a);
                injected.fetch_add(1, Ordering::Relaxed);
            }
        }
    });
    addr
}

#[test]
fn sim_link_garbage_is_counted_and_reported_to_the_ground_and_the_vehicle_stays_up() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = scenarios::interactive();
    let (mut plant, plant_addr) = serving_plant(dir.path(), &scenario, Pace::Lockstep(1.0), &[]);
    let (inject, injected, stop) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicBool::new(false)),
    );
    let relay_addr = relay(plant_addr, inject.clone(), injected.clone(), stop.clone());
    let mut gcs = GroundStation::bind();
    let params = dir.path().join("params.txt");
    let extra = ["--sim-timeout", "60"].map(String::from);
    let mut ap = ground_autopilot(
        dir.path(),
        "autopilot",
        relay_addr,
        &scenario,
        &gcs,
        &params,
        &extra,
    );
    wait_up(&mut gcs, &ap);
    let clean_from = gcs.received.len();
    inject.store(true, Ordering::Relaxed);

    // The counters reach the ground once a second while they move: wait for both to reach N
    // (the relay injects one pair per forwarded datagram: about a second in lockstep at 1x).
    let (mut dropped_seen, mut refused_seen) = (0, 0);
    gcs.wait_for(Duration::from_secs(30), |m| {
        if let MavMessage::NAMED_VALUE_INT(v) = m {
            match v.name.to_str().unwrap_or("").trim_end_matches('\0') {
                "SIM_DROP" => dropped_seen = v.value,
                "SIM_INVAL" => refused_seen = v.value,
                _ => {}
            }
        }
        dropped_seen >= N as i32 && refused_seen >= N as i32
    });
    // A little more flight after the garbage, to see that nothing else moves.
    gcs.wait_for(Duration::from_secs(2), |_| false);
    stop.store(true, Ordering::Relaxed);
    assert_eq!(
        injected.load(Ordering::Relaxed),
        N,
        "the relay did not inject everything"
    );
    let dropped = gcs.named_int_max(clean_from, "SIM_DROP").unwrap_or(0);
    let refused = gcs.named_int_max(clean_from, "SIM_INVAL").unwrap_or(0);
    let log = ap.log_text();
    // Every junk datagram is one framing drop (a garbage run); every NaN sensor frame one
    // refusal. Nothing else on this link is bad, so the counts are exact.
    assert_eq!(
        (dropped, refused),
        (N as i32, N as i32),
        "SIM_DROP / SIM_INVAL on the ground\n{log}"
    );
    let texts = gcs.status_texts();
    assert!(
        texts.iter().any(|(_, t)| t.starts_with("sim rx: ")),
        "{texts:?}"
    );
    // The vehicle stayed up: healthy sensors in the last SYS_STATUS, and it still answers.
    let last_sys = gcs.received.iter().rev().find_map(|r| match &r.message {
        MavMessage::SYS_STATUS(s) => Some(s.onboard_control_sensors_health.bits() & 1),
        _ => None,
    });
    assert_eq!(
        last_sys,
        Some(1),
        "sensors unhealthy after the garbage\n{log}"
    );
    assert!(!texts.iter().any(|(_, t)| is_text_lost(t)), "{texts:?}");
    ap.kill();
    plant.kill();
}

fn is_text_lost(t: &str) -> bool {
    t.contains("sim link lost") || t.contains("plant restarted")
}
