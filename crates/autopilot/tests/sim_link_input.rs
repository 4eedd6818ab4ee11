//! The autopilot against a scripted plant: one step per new sample, a repeated sample answered
//! from the cache, bad datagrams (garbage, NaN in ODOMETRY, a truncated frame) dropped and
//! counted without a step or a crash, `HIL_STATE_QUATERNION` accepted as the state, a clean stop
//! on the plant's POWEROFF heartbeat and on SIGTERM with the flight log flushed.

use dobc::kinematics::RigidState;
use link::mavlink::dialects::common::MavMessage;
use link::sim::{encode_hil_state_quaternion, encode_odometry};
use link::{ActuatorCommand, Endpoint, GeoOrigin, PlantIn, PlantLink, Wait};
use nalgebra::Vector3;
use std::net::UdpSocket;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Guard(Child);
impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A fake plant on a free port and the autopilot flying it (the embedded paper scenario).
fn start(dir: &Path) -> (PlantLink, Guard) {
    let mut plant = PlantLink::open(
        &Endpoint::parse("udpin:127.0.0.1:0").unwrap(),
        Duration::ZERO,
    )
    .unwrap();
    let port = plant.transport().local_addr().unwrap().port();
    let child = Command::new(env!("CARGO_BIN_EXE_autopilot"))
        .arg("--sim")
        .arg(format!("udpout:127.0.0.1:{port}"))
        .arg("--flight-log")
        .arg(dir.join("flight.csv"))
        .arg("--summary")
        .arg(dir.join("summary.json"))
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let guard = Guard(child);
    // It announces itself with a HEARTBEAT, which gives the fake plant its address.
    let t = Instant::now();
    while plant.transport().peer().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "no heartbeat from the autopilot"
        );
        let _ = plant.recv(Wait::For(Duration::from_millis(20))).unwrap();
    }
    (plant, guard)
}

fn sensors(t_s: f64) -> plant::sensors::SensorSample {
    plant::sensors::SensorSample {
        time_s: t_s,
        gyro_frd_rad_s: Vector3::zeros(),
        accel_frd_m_s2: Vector3::new(0.0, 0.0, -9.81),
        mag_frd_gauss: Vector3::new(0.21, 0.0, 0.42),
        abs_pressure_hpa: 1013.25,
        pressure_alt_m: 0.0,
        temperature_degc: 15.0,
    }
}

/// Waits for the answer to `time_usec`; fails on any answer to another sample.
fn answer(plant: &mut PlantLink, time_usec: u64) -> ActuatorCommand {
    let t = Instant::now();
    loop {
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "no answer to {time_usec}"
        );
        if let Some(PlantIn::Actuators(c)) =
            plant.recv(Wait::For(Duration::from_millis(10))).unwrap()
        {
            assert_eq!(c.time_usec, time_usec, "answer to another sample");
            return c;
        }
    }
}

/// Nothing but heartbeats for `d`.
fn assert_no_answer(plant: &mut PlantLink, d: Duration) {
    let t = Instant::now();
    while t.elapsed() < d {
        if let Some(PlantIn::Actuators(c)) =
            plant.recv(Wait::For(Duration::from_millis(10))).unwrap()
        {
            panic!("unexpected answer {c:?}");
        }
    }
}

fn wait_exit(child: &mut Guard) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.0.try_wait().unwrap() {
            return s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "the autopilot did not exit"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn bad_datagrams_are_dropped_and_counted_and_a_repeated_sample_gets_the_cached_answer() {
    let dir = tempfile::tempdir().unwrap();
    let (mut plant, mut autopilot) = start(dir.path());
    let ap_addr = plant.transport().peer().unwrap();
    let rest = RigidState::default();

    // Garbage (from a stranger and from the plant's own address), a truncated frame, and an
    // ODOMETRY with NaN: no step, no answer, no crash.
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    stranger
        .send_to(
            b"\xfd\x30\x00\x00\x00\x01\x01garbage garbage garbage",
            ap_addr,
        )
        .unwrap();
    let MavMessage::ODOMETRY(good) = encode_odometry(0, &rest) else {
        unreachable!()
    };
    let mut nan = good.clone();
    nan.vz = f32::NAN;
    plant.transport().send(&MavMessage::ODOMETRY(nan)).unwrap();
    let mut bytes = Vec::new();
    link::frame::Encoder::new(1, 51).encode(&MavMessage::ODOMETRY(good), &mut bytes);
    stranger
        .send_to(&bytes[..bytes.len() / 2], ap_addr)
        .unwrap();
    assert_no_answer(&mut plant, Duration::from_millis(200));

    // Ten good samples, t = 0 … 9 ms: one answer each, for that sample.
    let mut last = None;
    for k in 0..10u64 {
        plant
            .send_sample(k * 1000, &rest, &sensors(k as f64 / 1000.0))
            .unwrap();
        let c = answer(&mut plant, k * 1000);
        assert!(c.armed && c.lockstep, "{c:?}");
        assert!(c.controls.iter().all(|u| (0.0..=1.0).contains(u)), "{c:?}");
        last = Some(c);
        if k == 4 {
            // A NaN sample at the next time is refused: 5 ms is then stepped normally.
            let MavMessage::ODOMETRY(mut d) = encode_odometry(5000, &rest) else {
                unreachable!()
            };
            d.q[0] = f32::NAN;
            plant.transport().send(&MavMessage::ODOMETRY(d)).unwrap();
            assert_no_answer(&mut plant, Duration::from_millis(50));
        }
    }
    // The last sample again (as after a lost answer): the same answer, no new step.
    plant.send_sample(9000, &rest, &sensors(0.009)).unwrap();
    assert_eq!(answer(&mut plant, 9000), last.unwrap());

    plant.send_heartbeat(true).unwrap();
    assert!(wait_exit(&mut autopilot).success());
    let s = summary(dir.path());
    assert_eq!(s["ending"], "plant_stopped", "{s}");
    assert_eq!(s["steps"], 10, "{s}");
    assert_eq!(s["duplicates"], 1, "{s}");
    assert_eq!(s["refused"], 2, "two NaN ODOMETRY: {s}");
    assert!(
        s["link_dropped"].as_u64().unwrap() >= 2,
        "garbage and the truncated frame: {s}"
    );
    assert_eq!(s["clock_gaps"], 0, "{s}");

    let log = sil::steps_csv::CsvTable::read(&dir.path().join("flight.csv")).unwrap();
    assert_eq!(log.rows.len(), 10);
    let t = log.column("t_s").unwrap();
    for (k, row) in log.rows.iter().enumerate() {
        assert_eq!(row[t], k as f64 / 1000.0);
    }
    assert_eq!(
        &log.names[..sil::steps_csv::FLIGHT_COLUMNS.len()],
        sil::steps_csv::FLIGHT_COLUMNS
    );
}

#[test]
fn hil_state_quaternion_is_accepted_as_the_state_with_altitude_from_the_first_sample() {
    let dir = tempfile::tempdir().unwrap();
    let (mut plant, mut autopilot) = start(dir.path());
    let home = GeoOrigin::PX4_SITL_HOME;
    for k in 0..5u64 {
        let mut s = RigidState::default();
        s.position_ned_m.z = -0.25 * k as f64; // climbing 0.25 m per sample
        s.velocity_ned_m_s.z = -0.5;
        let msg = encode_hil_state_quaternion(k * 1000, &s, &Vector3::new(0.0, 0.0, -9.81), &home);
        plant.transport().send(&msg).unwrap();
        answer(&mut plant, k * 1000);
    }
    plant.send_heartbeat(true).unwrap();
    assert!(wait_exit(&mut autopilot).success());
    let s = summary(dir.path());
    assert_eq!(s["state_source"], "hil_state_quaternion", "{s}");
    let log = sil::steps_csv::CsvTable::read(&dir.path().join("flight.csv")).unwrap();
    let (h, hdot) = (
        log.column("h_m").unwrap(),
        log.column("h_rate_m_s").unwrap(),
    );
    for (k, row) in log.rows.iter().enumerate() {
        // Altitude in mm and climb rate in cm/s on the wire: exact for these values.
        assert_eq!(row[h], 0.25 * k as f64, "h at sample {k}");
        assert_eq!(row[hdot], 0.5, "ḣ at sample {k}");
    }
}

#[test]
fn sigterm_stops_the_autopilot_cleanly_with_the_flight_log_flushed() {
    let dir = tempfile::tempdir().unwrap();
    let (mut plant, mut autopilot) = start(dir.path());
    let rest = RigidState::default();
    for k in 0..300u64 {
        plant
            .send_sample(k * 1000, &rest, &sensors(k as f64 / 1000.0))
            .unwrap();
        answer(&mut plant, k * 1000);
    }
    let kill = Command::new("kill")
        .args(["-TERM", &autopilot.0.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let status = wait_exit(&mut autopilot);
    assert!(status.success(), "{status}");
    assert_eq!(summary(dir.path())["ending"], "signal");
    let text = std::fs::read_to_string(dir.path().join("flight.csv")).unwrap();
    assert!(text.ends_with('\n'), "the last row is complete");
    assert_eq!(text.lines().count(), 301, "header + 300 rows, all flushed");
}
