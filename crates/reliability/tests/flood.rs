//! A flood of hostile datagrams at the autopilot's GCS port while the vehicle hovers
//! (`sil up`'s rigid body, lockstep paced at real time): the hover holds, heartbeats never
//! stop, parameters do not change, the control loop keeps its pace, and the drops are
//! counted and reported (log and telemetry). 100 000 datagrams in CI; 1 000 000 with
//! `FTQUAD_SLOW=1`.

use link::mavlink::dialects::common::{MavCmd, MavMessage};
use reliability::gcs::{ARM, GroundStation, is_text};
use reliability::hostile::{Generator, Kind};
use reliability::procs::Proc;
use reliability::scenarios;
use reliability::vehicle::{Pace, ground_autopilot, serving_plant, wait_up};
use std::collections::HashMap;
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The vehicle of `sil up` (paced at real time), flown by `gcs`.
fn start_vehicle(dir: &Path, gcs: &GroundStation) -> (Proc, Proc) {
    let scenario = scenarios::interactive();
    let (plant, addr) = serving_plant(dir, &scenario, Pace::Lockstep(1.0), &[]);
    let extra = [
        "--log-dir",
        &dir.join("logs").display().to_string(),
        "--sim-timeout",
        "60",
    ]
    .map(String::from);
    let params = dir.join("params.txt");
    let ap = ground_autopilot(dir, "autopilot", addr, &scenario, gcs, &params, &extra);
    (plant, ap)
}

/// Arms and takes off to `alt_m`; waits until it holds there (ALTCTL after "takeoff complete").
fn take_off(gcs: &mut GroundStation, ap: &Proc, alt_m: f32) {
    wait_up(gcs, ap);
    gcs.send_heartbeat();
    gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    gcs.accept(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, alt_m],
    );
    let done = gcs.wait_for(Duration::from_secs(40), |m| is_text(m, "takeoff complete"));
    assert!(
        done.is_some(),
        "{:?}\n{}",
        gcs.status_texts(),
        ap.log_text()
    );
}

/// Altitude [m], roll and pitch [deg] in the telemetry received between indices `from` and
/// `to`, with the autopilot clock [ms] of the first and last `ATTITUDE`.
fn flight_figures(gcs: &GroundStation, from: usize, to: usize) -> (Vec<f64>, Vec<f64>, (u32, u32)) {
    let mut alt = Vec::new();
    let mut tilt = Vec::new();
    let mut clock = (u32::MAX, 0);
    for r in &gcs.received[from..to] {
        match &r.message {
            MavMessage::LOCAL_POSITION_NED(p) => alt.push(-f64::from(p.z)),
            MavMessage::ATTITUDE(a) => {
                tilt.push(f64::from(a.roll.abs().max(a.pitch.abs())).to_degrees());
                clock = (clock.0.min(a.time_boot_ms), clock.1.max(a.time_boot_ms));
            }
            _ => {}
        }
    }
    (alt, tilt, clock)
}

#[test]
fn a_hovering_vehicle_shrugs_off_a_flood_of_hostile_datagrams() {
    let n: u64 = if reliability::slow() {
        1_000_000
    } else {
        100_000
    };
    // Paced at about 25 000 datagrams/s: a rate the GCS thread absorbs on this 2-core VM with
    // the control loop running (the socket buffer is not what is being tested).
    let batch = 250u64;
    let batch_period = Duration::from_millis(10);
    let dir = tempfile::tempdir().unwrap();
    let mut gcs = GroundStation::bind();
    let (mut plant, mut ap) = start_vehicle(dir.path(), &gcs);
    take_off(&mut gcs, &ap, 2.5);
    let params = gcs
        .param_list(Duration::from_secs(5))
        .expect("parameter list");

    // A 30 % loss on motor 2 as the flood starts: the controller has to work (estimate and
    // cancel it) while the datagrams pour in.
    gcs.accept(
        MavCmd::MAV_CMD_INJECT_FAILURE,
        [101.0, 5.0, 2.0, 0.3, 0.0, 0.0, 0.0],
    );
    let vehicle: SocketAddr = gcs.vehicle.unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let (st, sn) = (stop.clone(), sent.clone());
    let flooder = std::thread::spawn(move || {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_nonblocking(true).unwrap();
        let mut g = Generator::new(42);
        let mut kinds: HashMap<&'static str, u64> = HashMap::new();
        let start = Instant::now();
        let mut k = 0u64;
        let mut buf = [0u8; 2048];
        while k < n && !st.load(Ordering::Relaxed) {
            for _ in 0..batch.min(n - k) {
                let (kind, d) = g.flood_datagram();
                *kinds
                    .entry(match kind {
                        Kind::Random => "random",
                        Kind::Truncated => "truncated",
                        Kind::BadCrc => "bad crc",
                        Kind::UnknownId => "unknown id",
                        Kind::OtherSystem => "other system",
                        Kind::BadValues => "bad values",
                        Kind::Harmless => "harmless",
                    })
                    .or_default() += 1;
                let _ = sock.send_to(&d, vehicle);
                k += 1;
            }
            sn.store(k, Ordering::Relaxed);
            // Answers to the flooder are read and thrown away.
            while sock.recv(&mut buf).is_ok() {}
            let due = start + batch_period * (k / batch) as u32;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        (kinds, start.elapsed())
    });
    let from = gcs.received.len();
    let flood_start = Instant::now();
    let mut last_beat = Instant::now();
    while !flooder.is_finished() {
        gcs.pump();
        if last_beat.elapsed() > Duration::from_millis(500) {
            gcs.send_heartbeat();
            last_beat = Instant::now();
        }
        assert!(
            ap.running() && plant.running(),
            "a process died:\n{}",
            ap.log_text()
        );
    }
    let (kinds, flood_wall) = flooder.join().unwrap();
    let to = gcs.received.len();
    // Two more seconds of telemetry after the flood, for the reports.
    let end = Instant::now() + Duration::from_millis(2500);
    while Instant::now() < end {
        gcs.pump();
    }
    let flood_s = flood_wall.as_secs_f64();
    let (alt, tilt, clock) = flight_figures(&gcs, from, to);

    // Heartbeats never stopped: the largest gap over the flood and after it.
    let beats: Vec<Instant> = gcs
        .heartbeats()
        .into_iter()
        .filter(|t| *t >= flood_start)
        .collect();
    let gap = beats
        .windows(2)
        .map(|w| w[1] - w[0])
        .max()
        .unwrap_or(Duration::MAX);
    // The control loop kept its pace: sim time advanced with the wall clock (speed 1).
    let sim_s = f64::from(clock.1.saturating_sub(clock.0)) / 1e3;
    let alt_err = alt.iter().map(|h| (h - 2.5).abs()).fold(0.0, f64::max);
    let tilt_max = tilt.iter().copied().fold(0.0, f64::max);
    // Reported: the counters in telemetry and a STATUSTEXT.
    let named = |name: &str| gcs.named_int_max(from, name).unwrap_or(0);
    let (drop, refused, notus) = (named("RX_DROP"), named("RX_REFUSED"), named("RX_NOTUS"));
    let texts: Vec<String> = gcs.status_texts().into_iter().map(|t| t.1).collect();
    let after = gcs
        .param_list(Duration::from_secs(5))
        .expect("parameter list after");
    // Still armed in ALTCTL.
    let hb = gcs.next_heartbeat();
    ap.interrupt();
    plant.kill();
    let summary = ap.last_log_line("GCS links rx:");
    let received: u64 = summary
        .split("rx: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);

    eprintln!(
        "flood: {} datagrams in {flood_s:.1} s ({:.0}/s) by kind {kinds:?}; autopilot received {received} datagrams in all; \
         during the flood: max |h - 2.5 m| {:.1} mm, max tilt {:.3} deg, sim time {sim_s:.1} s in {flood_s:.1} s wall, \
         largest heartbeat gap {:.0} ms; telemetry RX_DROP {drop} RX_REFUSED {refused} RX_NOTUS {notus}\n{summary}",
        sent.load(Ordering::Relaxed),
        n as f64 / flood_s,
        alt_err * 1e3,
        tilt_max,
        gap.as_secs_f64() * 1e3,
    );
    assert_eq!(sent.load(Ordering::Relaxed), n);
    assert!(
        received as f64 >= 0.95 * n as f64,
        "the autopilot read {received} of {n}: {summary}"
    );
    assert!(gap <= Duration::from_millis(1500), "heartbeat gap {gap:?}");
    assert!(
        alt.len() > 10 && tilt.len() > 10,
        "telemetry stopped: {} {}",
        alt.len(),
        tilt.len()
    );
    // The fault was felt: the motor-2 estimate DF2 went negative during the flood.
    let df2 = gcs.received[from..to]
        .iter()
        .filter_map(|r| match &r.message {
            MavMessage::NAMED_VALUE_FLOAT(v)
                if v.name
                    .to_str()
                    .is_ok_and(|s| s.trim_end_matches('\0') == "DF2") =>
            {
                Some(v.value)
            }
            _ => None,
        })
        .fold(0.0f32, f32::min);
    assert!(df2 < -1.0, "DF2 {df2}: the injected loss was not felt");
    // Measured: through the 30 % motor-2 loss the hover stays within about 2 cm and
    // 0.4 deg, the same as without the flood (the flood changes nothing the controller sees).
    // 5 cm and 1 deg catch a vehicle that was moved, disarmed or lost its loop.
    assert!(alt_err < 0.05, "altitude error {alt_err} m");
    assert!(tilt_max < 1.0, "tilt {tilt_max} deg");
    assert!(
        sim_s >= 0.8 * flood_s,
        "sim time {sim_s} s in {flood_s} s: the control loop stalled"
    );
    assert_eq!(after, params, "parameters changed");
    assert!(hb.base_mode.bits() & 0x80 != 0, "disarmed");
    assert!(
        drop > 0 && refused > 0 && notus > 0,
        "{drop} {refused} {notus}"
    );
    assert!(texts.iter().any(|t| t.starts_with("gcs rx:")), "{texts:?}");
}
