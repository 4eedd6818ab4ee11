//! Sim-link faults between `plant-sim` and `autopilot`, through the `netem` impairment proxy:
//! real time holds a hover through 10 % loss and 5 ms jitter; lockstep recovers from lost,
//! duplicated and reordered datagrams without deadlock or clock skew, bit for bit; a silent
//! plant is detected, reported and arming refused; either process can restart and the pair
//! resumes. Figures: `docs/reliability.md`.

use link::mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
use netem::{Config, Impairment, Proxy};
use reliability::gcs::{ARM, DISARM, GroundStation, is_text};
use reliability::logs::{Log, first_not_k_dt};
use reliability::procs::{Proc, num, start_autopilot, start_plant, summary, wait_until};
use reliability::scenarios;
use reliability::vehicle::{Pace, ground_autopilot, serving_plant, wait_up};
use std::net::SocketAddr;
use std::path::Path;
use std::time::{Duration, Instant};

fn s(v: &str) -> String {
    v.to_string()
}

fn path(p: &Path) -> String {
    p.display().to_string()
}

/// A netem proxy in front of `plant`, bounded to 10 minutes.
fn proxy(plant: SocketAddr, imp: Impairment, seed: u64) -> Proxy {
    Proxy::start(Config {
        seed,
        ..Config::transparent("127.0.0.1:0".parse().unwrap(), plant).both(imp)
    })
    .expect("netem")
}

/// Waits for `p` to exit (`timeout`), and says what it logged if it did not exit 0.
fn finished(p: &mut Proc, timeout: Duration) {
    let status = p.wait_exit(timeout);
    assert!(
        status.is_some_and(|s| s.success()),
        "{} did not finish cleanly ({status:?}); its log:\n{}",
        p.name,
        p.log_text()
    );
}

/// Worst altitude error [m] and tilt [deg] of a truth log after `settle_s`, for the hover at
/// 1 m.
fn hover_errors(truth: &Log, settle_s: f64) -> (f64, f64, usize) {
    let (t, h) = (truth.col("t_s"), truth.col("true_h_m"));
    let (phi, theta) = (truth.col("true_phi_rad"), truth.col("true_theta_rad"));
    let mut e_h: f64 = 0.0;
    let mut tilt: f64 = 0.0;
    let mut n = 0;
    for i in 0..t.len() {
        if t[i] < settle_s {
            continue;
        }
        n += 1;
        e_h = e_h.max((h[i] - 1.0).abs());
        tilt = tilt.max(phi[i].abs().max(theta[i].abs()).to_degrees());
    }
    (e_h, tilt, n)
}

/// The arguments of a real-time autopilot without GCS links flying `scenario` with the plant
/// at `plant`, giving up after `sim_timeout_s` without state.
fn realtime_autopilot_args(plant: SocketAddr, scenario: &Path, sim_timeout_s: &str) -> Vec<String> {
    vec![
        s("--sim"),
        format!("udpout:{plant}"),
        s("--realtime"),
        s("--scenario"),
        path(scenario),
        s("--gcs"),
        s("none"),
        s("--sim-timeout"),
        s(sim_timeout_s),
    ]
}

/// Flies the hover in real time for `duration_s`, through `imp` when given. Returns the truth
/// log, the proxy's counters and the autopilot's summary.
fn realtime_hover(
    dir: &Path,
    name: &str,
    duration_s: f64,
    imp: Option<Impairment>,
) -> (Log, Option<netem::Stats>, serde_json::Value) {
    let scenario = scenarios::hover(dir, duration_s);
    let truth = dir.join(format!("{name}-truth.csv"));
    let (mut plant, addr) = start_plant(
        dir,
        &format!("{name}-plant"),
        &[
            s("--sim"),
            s("udpin:127.0.0.1:0"),
            s("--realtime"),
            s("--scenario"),
            path(&scenario),
            s("--truth-log"),
            path(&truth),
            s("--peer-timeout"),
            s("5"),
        ],
    )
    .unwrap();
    let px = imp.map(|i| proxy(addr, i, 11));
    let to = px.as_ref().map_or(addr, Proxy::local_addr);
    let ap_summary = dir.join(format!("{name}-autopilot.json"));
    let mut ap_args = realtime_autopilot_args(to, &scenario, "2");
    ap_args.extend([s("--summary"), path(&ap_summary)]);
    let mut ap = start_autopilot(dir, &format!("{name}-autopilot"), &ap_args).unwrap();
    let wall = Duration::from_secs_f64(duration_s + 20.0);
    finished(&mut plant, wall);
    finished(&mut ap, Duration::from_secs(10));
    let stats = px.map(Proxy::stop);
    (Log::read(&truth), stats, summary(&ap_summary))
}

#[test]
fn real_time_holds_a_hover_through_10_percent_loss_and_5_ms_jitter() {
    let dir = tempfile::tempdir().unwrap();
    let duration_s = if reliability::slow() { 60.0 } else { 8.0 };
    let (clean, _, _) = realtime_hover(dir.path(), "clean", duration_s, None);
    let lossy = Impairment {
        drop: 0.10,
        jitter: Duration::from_millis(5),
        ..Impairment::NONE
    };
    let (impaired, stats, ap) = realtime_hover(dir.path(), "lossy", duration_s, Some(lossy));
    let stats = stats.unwrap();
    eprint!("{stats}");
    // The impairment was felt: about a tenth of each direction's datagrams never arrived,
    // and the autopilot saw samples arrive out of order (older than its latest).
    for d in [stats.up, stats.down] {
        let frac = d.dropped as f64 / d.received as f64;
        assert!(d.received > 5_000 && (0.08..0.12).contains(&frac), "{d:?}");
        assert!(d.delayed > d.received / 2, "{d:?}");
    }
    let (e_clean, tilt_clean, n_clean) = hover_errors(&clean, 1.0);
    let (e_h, tilt, n) = hover_errors(&impaired, 1.0);
    eprintln!(
        "real-time hover at 1 m over {duration_s} s: clean max |e_h| {:.2} mm, max tilt {:.4} deg; \
         10 % loss + 5 ms jitter: max |e_h| {:.2} mm, max tilt {:.4} deg ({} and {} samples); autopilot: {}",
        e_clean * 1e3,
        tilt_clean,
        e_h * 1e3,
        tilt,
        n_clean,
        n,
        ap
    );
    assert!(n as f64 > 0.9 * (duration_s - 1.0) * 1000.0, "{n} samples");
    // The fault was felt (motor 2 lost force from 2 s) and moved the clean vehicle.
    let df2 = impaired.col("df_true2_n");
    assert!(df2.iter().any(|d| *d < -1.0), "motor-2 fault not applied");
    assert!(
        e_clean > 1e-4,
        "the fault did not disturb the clean hover: {e_clean} m"
    );
    // Measured (debug build, 2-core VM under load): the 30 % motor-2 loss at 2 s costs the
    // clean hover 18.6 mm and 0.34 deg at worst; through 10 % loss and 5 ms jitter each way
    // 18.7 mm and 0.34 deg: the loss and jitter add nothing measurable. The bound allows 50 %
    // + 2 mm / 0.05 deg more than the clean run, which still fails a loop that lost its hold
    // or its fault estimate (a biased estimate showed 140 mm and 2.6 deg).
    assert!(
        e_h < 1.5 * e_clean + 0.002,
        "altitude error {e_h} m (clean {e_clean} m)"
    );
    assert!(
        tilt < 1.5 * tilt_clean + 0.05,
        "tilt {tilt} deg (clean {tilt_clean} deg)"
    );
}

/// Flies `duration_s` of the paper scenario in lockstep, through `imp` when given; returns
/// (flight log, truth log, plant summary, autopilot summary).
fn lockstep_paper(
    dir: &Path,
    name: &str,
    duration_s: f64,
    imp: Option<(Impairment, u64)>,
) -> (Vec<u8>, Vec<u8>, serde_json::Value, serde_json::Value) {
    let (flight, truth) = (
        dir.join(format!("{name}-flight.csv")),
        dir.join(format!("{name}-truth.csv")),
    );
    let (ps, aps) = (
        dir.join(format!("{name}-plant.json")),
        dir.join(format!("{name}-autopilot.json")),
    );
    let (mut plant, addr) = start_plant(
        dir,
        &format!("{name}-plant"),
        &[
            s("--sim"),
            s("udpin:127.0.0.1:0"),
            s("--scenario"),
            path(&scenarios::paper()),
            s("--duration"),
            duration_s.to_string(),
            s("--resend-timeout-ms"),
            s("5"),
            s("--truth-log"),
            path(&truth),
            s("--summary"),
            path(&ps),
        ],
    )
    .unwrap();
    let px = imp.map(|(i, seed)| proxy(addr, i, seed));
    let to = px.as_ref().map_or(addr, Proxy::local_addr);
    let mut ap = start_autopilot(
        dir,
        &format!("{name}-autopilot"),
        &[
            s("--sim"),
            format!("udpout:{to}"),
            s("--scenario"),
            path(&scenarios::paper()),
            s("--gcs"),
            s("none"),
            s("--flight-log"),
            path(&flight),
            s("--summary"),
            path(&aps),
        ],
    )
    .unwrap();
    finished(&mut plant, Duration::from_secs(240));
    finished(&mut ap, Duration::from_secs(20));
    if let Some(p) = px {
        eprint!("{}", p.stop());
    }
    (
        std::fs::read(&flight).unwrap(),
        std::fs::read(&truth).unwrap(),
        summary(&ps),
        summary(&aps),
    )
}

#[test]
fn lockstep_through_loss_duplication_and_reordering_equals_the_clean_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let duration_s = if reliability::slow() { 25.0 } else { 4.0 };
    let (clean_flight, clean_truth, _, _) = lockstep_paper(dir.path(), "clean", duration_s, None);
    let imp = Impairment {
        drop: 0.05,
        duplicate: 0.02,
        reorder: 0.02,
        delay: Duration::ZERO,
        jitter: Duration::from_micros(500),
        ..Impairment::NONE
    };
    let (flight, truth, plant, ap) =
        lockstep_paper(dir.path(), "impaired", duration_s, Some((imp, 3)));
    // Felt: the plant resent samples whose answer was lost, the autopilot answered repeated
    // samples from its cache and dropped stale ones.
    let (resends, dups) = (num(&plant, "resends"), num(&ap, "duplicates"));
    eprintln!(
        "lockstep {duration_s} s through netem: {resends} resends, {dups} repeated samples answered from cache, \
         {} stale samples, {} stale answers, {} clock gaps; plant {:.1}x real time",
        num(&ap, "stale"),
        num(&plant, "stale_answers"),
        num(&ap, "clock_gaps"),
        num(&plant, "speed")
    );
    assert!(resends > 0.0 && dups > 0.0, "{plant}\n{ap}");
    assert_eq!(num(&ap, "clock_gaps"), 0.0, "{ap}");
    // Every sample is at k dt, each once, and the run reached its end.
    let t = Log::parse(std::str::from_utf8(&truth).unwrap()).times_usec();
    assert_eq!(first_not_k_dt(&t, 1000), None);
    assert_eq!(t.len() as f64, duration_s * 1000.0 + 1.0);
    // The real check: the flight is the clean flight, bit for bit.
    assert!(truth == clean_truth, "truth logs differ");
    assert!(flight == clean_flight, "flight logs differ");
}

/// plant-sim (lockstep, paced at real time, serving until stopped) and an autopilot on the
/// ground waiting for a ground station; `realtime` runs both in real-time mode instead.
struct Vehicle {
    plant: Proc,
    autopilot: Proc,
    gcs: GroundStation,
    plant_addr: SocketAddr,
}

fn ground_vehicle(dir: &Path, realtime: bool, extra_plant: &[String]) -> Vehicle {
    let scenario = scenarios::interactive();
    let pace = if realtime {
        Pace::RealTime
    } else {
        Pace::Lockstep(1.0)
    };
    let (plant, plant_addr) = serving_plant(dir, &scenario, pace, extra_plant);
    let mut gcs = GroundStation::bind();
    let mut ap_args = vec![s("--sim-timeout"), s("30")];
    if realtime {
        ap_args.push(s("--realtime"));
    }
    let params = dir.join("params.txt");
    let autopilot = ground_autopilot(
        dir,
        "autopilot",
        plant_addr,
        &scenario,
        &gcs,
        &params,
        &ap_args,
    );
    wait_up(&mut gcs, &autopilot);
    Vehicle {
        plant,
        autopilot,
        gcs,
        plant_addr,
    }
}

/// Stops the plant (SIGSTOP: alive but silent, like a stalled simulator), measures when the
/// loss is reported, checks arming is refused, resumes it and checks arming works again.
fn silent_plant_is_detected(realtime: bool) -> Duration {
    let dir = tempfile::tempdir().unwrap();
    let mut v = ground_vehicle(dir.path(), realtime, &[]);
    std::thread::sleep(Duration::from_millis(300));
    v.gcs.pump();
    v.plant.signal("STOP");
    let stopped = Instant::now();
    let lost = v
        .gcs
        .wait_for(Duration::from_secs(5), |m| is_text(m, "sim link lost"))
        .unwrap_or_else(|| panic!("no loss report:\n{}", v.autopilot.log_text()));
    let detection = lost.at.saturating_duration_since(stopped);
    // The detector's own measure of the silence, from the text ("no state for 101 ms").
    let text = match &lost.message {
        MavMessage::STATUSTEXT(t) => reliability::gcs::status_text(t),
        _ => unreachable!(),
    };
    let silence_ms: f64 = text
        .trim_start_matches("sim link lost: no state for ")
        .trim_end_matches(" ms")
        .parse()
        .unwrap_or_else(|_| panic!("`{text}`"));
    // COM_SIM_LOSS_T = 80 ms; the deadline wait is late by at most a receive-timeout tick.
    assert!((80.0..=95.0).contains(&silence_ms), "`{text}`");
    if realtime {
        // Telemetry keeps flowing in real time: SYS_STATUS shows the sensors unhealthy.
        let unhealthy = v.gcs.wait_for(Duration::from_secs(3), |m| {
            matches!(m, MavMessage::SYS_STATUS(s) if s.onboard_control_sensors_health.bits() & 1 == 0)
        });
        assert!(unhealthy.is_some(), "SYS_STATUS still healthy");
    }
    // Prearm refuses, saying why.
    let r = v.gcs.command_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ARM,
        Duration::from_secs(3),
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));
    assert!(
        v.gcs
            .status_texts()
            .iter()
            .any(|(_, t)| t.contains("prearm: sim link lost")),
        "{:?}",
        v.gcs.status_texts()
    );
    // Back: reported, and arming works.
    v.plant.signal("CONT");
    assert!(
        v.gcs
            .wait_for(Duration::from_secs(5), |m| is_text(m, "sim link back"))
            .is_some(),
        "{}",
        v.autopilot.log_text()
    );
    v.gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    v.gcs.accept(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, DISARM);
    let log = v.autopilot.log_text();
    assert!(
        log.contains("sim link lost: no state from the plant for"),
        "{log}"
    );
    let _ = v.plant_addr;
    detection
}

// COM_SIM_LOSS_T = 0.08 s (default). Measured with 0.1 s: the report reached the ground 97-107
// ms after the test's `kill -STOP` returned (the plant stops a few ms before that, and its last
// sample is up to a period older), so 0.08 s reports within 100 ms on a quiet machine. 150 ms
// leaves room for a loaded machine without accepting a detector that polls slowly; 60 ms
// checks it does not fire before COM_SIM_LOSS_T.
const DETECTION_BOUND: Duration = Duration::from_millis(150);

#[test]
fn a_silent_plant_is_reported_within_com_sim_loss_t_and_arming_is_refused_lockstep() {
    silent_plant_is_reported_within_the_bound(false, "lockstep");
}

#[test]
fn a_silent_plant_is_reported_within_com_sim_loss_t_and_arming_is_refused_real_time() {
    silent_plant_is_reported_within_the_bound(true, "real time");
}

fn silent_plant_is_reported_within_the_bound(realtime: bool, label: &str) {
    let d = silent_plant_is_detected(realtime);
    eprintln!(
        "{label}: silent plant reported at the ground {:.1} ms after it stopped",
        d.as_secs_f64() * 1e3
    );
    assert!(
        d >= Duration::from_millis(60) && d <= DETECTION_BOUND,
        "{d:?}"
    );
}

/// The autopilot arguments of a lockstep paper-scenario flight to `plant`.
fn paper_autopilot_args(plant: SocketAddr, flight: &Path) -> Vec<String> {
    vec![
        s("--sim"),
        format!("udpout:{plant}"),
        s("--scenario"),
        path(&scenarios::paper()),
        s("--gcs"),
        s("none"),
        s("--flight-log"),
        path(flight),
        s("--sim-timeout"),
        s("30"),
    ]
}

#[test]
fn a_killed_autopilot_restarted_mid_flight_resumes_the_lockstep_run_at_the_plant_time() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let duration_s = 12.0;
    let (_, clean_truth, _, _) = lockstep_paper(d, "clean", duration_s, None);
    let clean = Log::parse(std::str::from_utf8(&clean_truth).unwrap());
    let truth = d.join("truth.csv");
    // Paced at 4x so the kill lands mid-flight: at about 9 s of sim time, after motor 1's
    // fault (from 8 s) is in and estimated.
    let (mut plant, addr) = start_plant(
        d,
        "plant",
        &[
            s("--sim"),
            s("udpin:127.0.0.1:0"),
            s("--scenario"),
            path(&scenarios::paper()),
            s("--duration"),
            duration_s.to_string(),
            s("--speed"),
            s("4"),
            s("--truth-log"),
            path(&truth),
        ],
    )
    .unwrap();
    let mut first = start_autopilot(
        d,
        "autopilot-1",
        &paper_autopilot_args(addr, &d.join("flight-1.csv")),
    )
    .unwrap();
    std::thread::sleep(Duration::from_secs_f64(9.0 / 4.0));
    first.signal("KILL");
    assert!(first.wait_exit(Duration::from_secs(5)).is_some());
    std::thread::sleep(Duration::from_millis(300));
    let mut second = start_autopilot(
        d,
        "autopilot-2",
        &paper_autopilot_args(addr, &d.join("flight-2.csv")),
    )
    .unwrap();
    finished(&mut plant, Duration::from_secs(120));
    finished(&mut second, Duration::from_secs(20));
    // The plant waited (lockstep): every sample at k dt, once, to the end.
    let t = Log::read(&truth);
    let times = t.times_usec();
    assert_eq!(first_not_k_dt(&times, 1000), None);
    assert_eq!(times.len(), 12_001);
    // The second autopilot took over at the sample the plant was waiting on and flew to the
    // end, one step per sample.
    let f2 = Log::read(&d.join("flight-2.csv"));
    let t2 = f2.times_usec();
    assert_eq!(first_not_k_dt(&t2, 1000), None);
    assert_eq!(*t2.last().unwrap(), 12_000_000);
    let restart_s = t2[0] as f64 / 1e6;
    assert!(
        (7.0..9.8).contains(&restart_s),
        "took over at {restart_s} s"
    );
    // It resumed the scenario trajectory at the plant's time (mission on sim time), with the
    // observer starting again from zero: the altitude stays near the clean run's.
    let (h, h_clean) = (t.col("true_h_m"), clean.col("true_h_m"));
    let dev = h
        .iter()
        .zip(&h_clean)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let df1 = f2.col("df_hat1_n");
    eprintln!(
        "autopilot killed at sim {restart_s:.3} s, restarted 0.3 s (wall) later; \
         max |h - h_clean| {:.2} mm; motor-1 estimate {:.3} N at take-over, {:.3} N 1 s later",
        dev * 1e3,
        df1[0],
        df1[1000]
    );
    // Felt: the new observer starts at 0 with motor 1's 0.5-1.5 N loss present and
    // re-converges within about a second.
    assert!(
        df1[0].abs() < 0.05 && df1[1000] < -0.3,
        "{} {}",
        df1[0],
        df1[1000]
    );
    // Measured 12 mm (the new estimate's convergence while motor 1 is losing ~1 N); 3 cm
    // still catches a resume that restarted the trajectory (5 m away) or lost the hold.
    assert!(dev < 0.03, "altitude deviated {dev} m from the clean run");
}

#[test]
fn a_killed_plant_restarted_on_its_port_gets_a_new_flight_identical_to_a_clean_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let duration_s = 4.0;
    let (clean_flight, clean_truth, _, _) = lockstep_paper(d, "clean", duration_s, None);
    let plant_args = |sim: String, truth: &Path, speed: &str| {
        vec![
            s("--sim"),
            sim,
            s("--scenario"),
            path(&scenarios::paper()),
            s("--duration"),
            duration_s.to_string(),
            s("--speed"),
            s(speed),
            s("--truth-log"),
            path(truth),
        ]
    };
    let (mut first, addr) = start_plant(
        d,
        "plant-1",
        &plant_args(s("udpin:127.0.0.1:0"), &d.join("truth-1.csv"), "4"),
    )
    .unwrap();
    let flight = d.join("flight.csv");
    let mut ap = start_autopilot(d, "autopilot", &paper_autopilot_args(addr, &flight)).unwrap();
    std::thread::sleep(Duration::from_millis(500)); // about 2 s of sim time
    first.signal("KILL");
    assert!(first.wait_exit(Duration::from_secs(5)).is_some());
    assert!(
        wait_until(Duration::from_secs(3), || ap
            .log_text()
            .contains("sim link lost")),
        "{}",
        ap.log_text()
    );
    let (mut second, addr2) = start_plant(
        d,
        "plant-2",
        &plant_args(format!("udpin:{addr}"), &d.join("truth-2.csv"), "0"),
    )
    .unwrap();
    assert_eq!(addr2, addr);
    finished(&mut second, Duration::from_secs(120));
    finished(&mut ap, Duration::from_secs(20));
    let log = ap.log_text();
    assert!(log.contains("the plant restarted"), "{log}");
    // The new plant's flight is the clean flight, bit for bit ...
    assert!(
        std::fs::read(d.join("truth-2.csv")).unwrap() == clean_truth,
        "truth differs"
    );
    // ... and so is what the autopilot flew from the restart on (its log holds the first,
    // interrupted flight, then the new one from t = 0).
    let text = std::fs::read_to_string(&flight).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let restart = lines
        .iter()
        .rposition(|l| l.starts_with("0,"))
        .expect("a row at t = 0");
    assert!(restart > 100, "the first flight left {restart} rows");
    let clean: Vec<&str> = std::str::from_utf8(&clean_flight)
        .unwrap()
        .lines()
        .skip(1)
        .collect();
    assert_eq!(lines.len() - restart, clean.len());
    assert!(
        lines[restart..] == clean[..],
        "the new flight differs from a clean one"
    );
    eprintln!(
        "plant killed after {} autopilot steps; the restarted plant's flight equals a clean one bit for bit",
        restart - 1
    );
}

#[test]
fn in_real_time_the_autopilot_and_then_the_plant_restart_and_the_pair_keeps_flying() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let scenario = scenarios::hover(d, 8.0);
    let plant_args = |sim: String, name: &str, duration: &str| {
        vec![
            s("--sim"),
            sim,
            s("--realtime"),
            s("--scenario"),
            path(&scenario),
            s("--duration"),
            s(duration),
            s("--truth-log"),
            path(&d.join(format!("{name}-truth.csv"))),
            s("--peer-timeout"),
            s("5"),
        ]
    };
    let ap_args = |plant: SocketAddr| realtime_autopilot_args(plant, &scenario, "5");
    let (mut plant1, addr) = start_plant(
        d,
        "plant-1",
        &plant_args(s("udpin:127.0.0.1:0"), "plant-1", "8"),
    )
    .unwrap();
    let mut ap1 = start_autopilot(d, "autopilot-1", &ap_args(addr)).unwrap();
    // The autopilot dies at 3 s (the motor-2 loss came at 2 s); the plant holds its last
    // command for the 0.3 s until a new one takes over.
    std::thread::sleep(Duration::from_secs(3));
    ap1.signal("KILL");
    assert!(ap1.wait_exit(Duration::from_secs(5)).is_some());
    std::thread::sleep(Duration::from_millis(300));
    let mut ap2 = start_autopilot(d, "autopilot-2", &ap_args(addr)).unwrap();
    // Then the plant dies at about 6.5 s and a new one starts on its port.
    std::thread::sleep(Duration::from_millis(3200));
    plant1.signal("KILL");
    assert!(plant1.wait_exit(Duration::from_secs(5)).is_some());
    std::thread::sleep(Duration::from_millis(300));
    let (mut plant2, addr2) = start_plant(
        d,
        "plant-2",
        &plant_args(format!("udpin:{addr}"), "plant-2", "4"),
    )
    .unwrap();
    assert_eq!(addr2, addr);
    finished(&mut plant2, Duration::from_secs(30));
    finished(&mut ap2, Duration::from_secs(10));
    let log = ap2.log_text();
    assert!(
        log.contains("sim link lost") && log.contains("the plant restarted"),
        "{log}"
    );
    // Through the autopilot's restart (plant 1's log, as far as it was written before the
    // kill) and in the new plant's flight.
    let t1 = Log::read(&d.join("plant-1-truth.csv"));
    let window = |log: &Log, a: f64, b: f64| {
        let (t, h) = (log.col("t_s"), log.col("true_h_m"));
        let tilt: Vec<f64> = log
            .col("true_phi_rad")
            .iter()
            .zip(log.col("true_theta_rad"))
            .map(|(p, q)| p.abs().max(q.abs()).to_degrees())
            .collect();
        let mut e: f64 = 0.0;
        let mut tl: f64 = 0.0;
        for i in 0..t.len() {
            if t[i] >= a && t[i] < b {
                e = e.max((h[i] - 1.0).abs());
                tl = tl.max(tilt[i]);
            }
        }
        (e, tl)
    };
    let last1 = *t1.col("t_s").last().unwrap();
    let (e_restart, tilt_restart) = window(&t1, 2.9, last1);
    let t2 = Log::read(&d.join("plant-2-truth.csv"));
    let (e_new, tilt_new) = window(&t2, 0.0, 4.0);
    eprintln!(
        "real time: autopilot killed at 3 s and replaced 0.3 s later: max |e_h| {:.1} mm, tilt {:.2} deg \
         from 2.9 s to {last1:.1} s; plant replaced at ~6.5 s: the new flight holds within {:.1} mm, {:.2} deg",
        e_restart * 1e3,
        tilt_restart,
        e_new * 1e3,
        tilt_new
    );
    assert!(last1 > 4.5, "plant 1's log ends at {last1} s");
    // Measured: 20 mm from 2.9 s (the tail of the 2 s fault transient dominates; the 0.3 s with
    // the last command held and the new observer's convergence add little) and 22 mm in the
    // new flight (its own motor-2 loss at 2 s, 18.6 mm when clean, plus the 100 ms before the
    // restart is recognised, flown on the old plant's state). 0.1 m / 3 deg and 5 cm / 1 deg
    // leave 2-5x margin and still fail a pair that did not resume.
    assert!(
        e_restart < 0.1 && tilt_restart < 3.0,
        "{e_restart} m, {tilt_restart} deg"
    );
    assert!(e_new < 0.05 && tilt_new < 1.0, "{e_new} m, {tilt_new} deg");
}
