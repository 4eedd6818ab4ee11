//! plant-sim against a scripted autopilot: bad datagrams are dropped and counted, never crash
//! it or move its peer; a missing answer makes it resend the same sample, never advance; a
//! forwarded failure injection is applied and acknowledged; it stops after the last sample.

use link::mavlink::dialects::common::{HIL_ACTUATOR_CONTROLS_DATA, MavMessage};
use link::sim::{encode_actuator_controls, time_usec};
use link::{
    ActuatorCommand, AutopilotIn, AutopilotLink, CommandOutcome, Endpoint, FailureCommand, Motors,
    StateSample, Wait,
};
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Guard(Child);
impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn start_plant(dir: &std::path::Path, extra: &[&str]) -> (Guard, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_plant-sim"))
        .args(["--sim", "udpin:127.0.0.1:0", "--resend-timeout-ms", "20"])
        .arg("--truth-log")
        .arg(dir.join("truth.csv"))
        .arg("--summary")
        .arg(dir.join("summary.json"))
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port = line
        .trim()
        .rsplit(':')
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{line}"));
    (Guard(child), port)
}

fn next_sample(link: &mut AutopilotLink, within: Duration) -> Option<StateSample> {
    let t = Instant::now();
    while t.elapsed() < within {
        if let Some(AutopilotIn::State(s)) = link.recv(Wait::For(Duration::from_millis(5))).unwrap()
        {
            return Some(s);
        }
    }
    None
}

/// The next sample newer than the answered one at `answered_usec`: a resend of it may still be
/// in flight when the answer goes out (the resend timeout is 20 ms; a loaded machine can take
/// that long between receiving a sample and answering it), and is skipped.
fn next_sample_after(
    link: &mut AutopilotLink,
    answered_usec: u64,
    within: Duration,
) -> Option<StateSample> {
    let t = Instant::now();
    while t.elapsed() < within {
        match next_sample(link, within.saturating_sub(t.elapsed())) {
            Some(s) if s.time_usec == answered_usec => continue,
            other => return other,
        }
    }
    None
}

fn answer(time_usec: u64, c: f64) -> ActuatorCommand {
    ActuatorCommand {
        time_usec,
        controls: [c; 4],
        armed: true,
        lockstep: true,
    }
}

fn wait_exit(plant: &mut Guard) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = plant.0.try_wait().unwrap() {
            return s;
        }
        assert!(
            t.elapsed() < Duration::from_secs(5),
            "plant-sim did not exit"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn bad_datagrams_are_dropped_and_counted_a_late_answer_is_waited_for_and_failures_are_applied() {
    let dir = tempfile::tempdir().unwrap();
    // 6 samples: t = 0 … 5 ms.
    let (mut plant, port) = start_plant(dir.path(), &["--duration", "0.005"]);
    let url = format!("udpout:127.0.0.1:{port}");
    let mut ap =
        AutopilotLink::open(&Endpoint::parse(&url).unwrap(), Duration::ZERO, None).unwrap();
    ap.send_heartbeat(true, 0).unwrap();
    let s0 = next_sample(&mut ap, Duration::from_secs(5)).expect("sample 0");
    assert_eq!(s0.time_usec, 0);

    // Garbage from a stranger, then a NaN and an out-of-range answer from us: all dropped.
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    stranger
        .send_to(
            b"\xfd\x20\x00\x00garbage that looks like a frame start",
            ("127.0.0.1", port),
        )
        .unwrap();
    stranger.send_to(&[0xfe; 40], ("127.0.0.1", port)).unwrap();
    let MavMessage::HIL_ACTUATOR_CONTROLS(good) = encode_actuator_controls(&answer(0, 0.5)) else {
        unreachable!()
    };
    let mut nan = good.controls;
    nan[2] = f32::NAN;
    ap.transport()
        .send(&MavMessage::HIL_ACTUATOR_CONTROLS(
            HIL_ACTUATOR_CONTROLS_DATA {
                controls: nan,
                ..good
            },
        ))
        .unwrap();
    let mut big = good.controls;
    big[0] = 2.0;
    ap.transport()
        .send(&MavMessage::HIL_ACTUATOR_CONTROLS(
            HIL_ACTUATOR_CONTROLS_DATA {
                controls: big,
                ..good
            },
        ))
        .unwrap();
    // None of that is an answer: sample 0 comes again after the resend timeout, unchanged.
    let again = next_sample(&mut ap, Duration::from_secs(2)).expect("sample 0 resent");
    assert_eq!(again, s0, "the resent sample is the same sample");
    ap.send_actuators(&answer(0, 0.5)).unwrap();

    // The plant's peer is still us (the stranger's garbage did not move it).
    let s1 = next_sample_after(&mut ap, 0, Duration::from_secs(2)).expect("sample 1 comes to us");
    assert_eq!(s1.time_usec, 1000);
    ap.send_actuators(&answer(1000, 0.5)).unwrap();

    // No answer to sample 2 for 100 ms: it is resent (same time), never skipped.
    let s2 = next_sample(&mut ap, Duration::from_secs(2)).unwrap();
    assert_eq!(s2.time_usec, 2000);
    let t = Instant::now();
    let mut resent = 0;
    while t.elapsed() < Duration::from_millis(100) {
        if let Some(s) = next_sample(&mut ap, Duration::from_millis(10)) {
            assert_eq!(s, s2, "only sample 2 may come while it is unanswered");
            resent += 1;
        }
    }
    // 20 ms asked; the kernel rounds socket timeouts up to its tick (~24 ms measured).
    assert!(
        resent >= 2,
        "resent {resent} times in 100 ms with a 20 ms timeout"
    );
    ap.send_actuators(&answer(2000, 0.5)).unwrap();

    // A failure injection before answering sample 3: motor 2 off, applied at t = 3 ms.
    let s3 = next_sample_after(&mut ap, 2000, Duration::from_secs(2)).unwrap();
    assert_eq!(s3.time_usec, 3000);
    let off = FailureCommand::Inject {
        motors: Motors::One(1),
        kind: plant::FaultKind::Total,
        ramp_s: 0.0,
    };
    ap.send_inject_failure(&off).unwrap();
    let t = Instant::now();
    let ack = loop {
        assert!(t.elapsed() < Duration::from_secs(2), "no COMMAND_ACK");
        if let Some(AutopilotIn::CommandAck { outcome, .. }) =
            ap.recv(Wait::For(Duration::from_millis(5))).unwrap()
        {
            break outcome;
        }
    };
    assert_eq!(ack, CommandOutcome::Accepted);
    for k in 3..=5u64 {
        if k > 3 {
            let s = next_sample_after(&mut ap, (k - 1) * 1000, Duration::from_secs(2)).unwrap();
            assert_eq!(s.time_usec, time_usec(k as f64 * 0.001));
        }
        ap.send_actuators(&answer(k * 1000, 0.5)).unwrap();
    }
    // After the last sample it says it stops, and exits 0.
    let t = Instant::now();
    loop {
        assert!(
            t.elapsed() < Duration::from_secs(2),
            "no POWEROFF heartbeat"
        );
        if let Some(AutopilotIn::PlantStopping) =
            ap.recv(Wait::For(Duration::from_millis(5))).unwrap()
        {
            break;
        }
    }
    let status = wait_exit(&mut plant);
    assert!(status.success(), "{status}");

    let text = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["samples"], 6, "{summary}");
    assert_eq!(
        summary["refused"], 2,
        "the NaN and the out-of-range answer: {summary}"
    );
    assert!(
        summary["link_dropped"].as_u64().unwrap() >= 2,
        "the stranger's two garbage datagrams: {summary}"
    );
    assert!(summary["resends"].as_u64().unwrap() >= 3, "{summary}");
    assert_eq!(summary["failures_injected"], 1, "{summary}");

    // The truth log: 6 rows at t = k ms; from t = 3 ms motor 2 produces nothing.
    let table = sil::steps_csv::CsvTable::read(&dir.path().join("truth.csv")).unwrap();
    assert_eq!(table.rows.len(), 6);
    let col = |n: &str| table.column(n).unwrap();
    let (t, cmd2, app2, df2) = (
        col("t_s"),
        col("f_cmd2_n"),
        col("f_applied2_n"),
        col("df_true2_n"),
    );
    for (k, row) in table.rows.iter().enumerate() {
        assert_eq!(row[t], k as f64 / 1000.0);
        assert!(
            (row[cmd2] - 0.5 * 9.81).abs() < 1e-6,
            "control 0.5 → 0.5 F_max: {}",
            row[cmd2]
        );
        if k >= 3 {
            assert_eq!(row[app2], 0.0, "row {k}");
            assert_eq!(row[df2], -row[cmd2], "row {k}");
        } else {
            assert_eq!(row[app2], row[cmd2], "row {k}");
        }
    }
    // Its first columns are the truth columns of sil's per-step logs.
    assert_eq!(
        &table.names[..sil::steps_csv::TRUTH_COLUMNS.len()],
        sil::steps_csv::TRUTH_COLUMNS
    );
}

#[test]
fn a_silent_autopilot_makes_plant_sim_give_up_with_exit_3_without_advancing() {
    let dir = tempfile::tempdir().unwrap();
    let (mut plant, port) = start_plant(dir.path(), &["--peer-timeout", "0.3"]);
    let url = format!("udpout:127.0.0.1:{port}");
    let mut ap =
        AutopilotLink::open(&Endpoint::parse(&url).unwrap(), Duration::ZERO, None).unwrap();
    ap.send_heartbeat(true, 0).unwrap();
    let s0 = next_sample(&mut ap, Duration::from_secs(5)).unwrap();
    // Never answer: it must keep sending sample 0 until it gives up.
    let t = Instant::now();
    let status = loop {
        if let Some(s) = plant.0.try_wait().unwrap() {
            break s;
        }
        if let Ok(Some(AutopilotIn::State(s))) = ap.recv(Wait::For(Duration::from_millis(5))) {
            assert_eq!(s.time_usec, s0.time_usec, "advanced without an answer");
        }
        assert!(t.elapsed() < Duration::from_secs(5), "did not give up");
    };
    assert_eq!(status.code(), Some(3));
    let text = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["ending"], "peer_lost", "{summary}");
    assert_eq!(summary["samples"], 0, "{summary}");
}
