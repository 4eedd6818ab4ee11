//! Durable state: the parameter file survives SIGKILL at any moment (every restart reads a
//! complete, valid set, holding a value that was written), and the flight log and `.tlog`s
//! are whole after SIGINT and SIGTERM, and readable up to their last complete record after
//! SIGKILL.

use fcs::params::ParamStore;
use link::frame::{Parsed, parse_frame};
use link::mavlink::dialects::common::MavMessage;
use rand::{Rng, SeedableRng};
use reliability::gcs::GroundStation;
use reliability::logs::{Log, first_not_k_dt, torn_tail};
use reliability::procs::{Proc, start_autopilot, start_plant};
use reliability::scenarios;
use reliability::vehicle::ground_autopilot;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn s(v: &str) -> String {
    v.to_string()
}

/// The autopilot on the ground with a parameter file, GCS link to `gcs`, and no plant (the
/// GCS side and the parameter file work without one).
fn autopilot_without_plant(dir: &Path, name: &str, gcs: &GroundStation, params: &Path) -> Proc {
    // A sim-link port nobody listens on.
    let nobody = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let nobody_addr = nobody.local_addr().unwrap();
    drop(nobody);
    let scenario = scenarios::interactive();
    let extra = [s("--sim-timeout"), s("600")];
    ground_autopilot(dir, name, nobody_addr, &scenario, gcs, params, &extra)
}

/// The value written by the k-th `PARAM_SET` of the test.
fn written(k: u32) -> f32 {
    // COM_DL_LOSS_T accepts [0.5, 300] s.
    20.0 + (k % 20_000) as f32 * 0.01
}

#[test]
fn sigkill_while_parameters_are_being_written_never_leaves_a_torn_or_invalid_file() {
    let rounds = if reliability::slow() { 200 } else { 25 };
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.txt");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut k: u32 = 0; // PARAM_SETs sent so far
    let mut acked: Option<u32> = None; // the last one answered (persisted before the answer)
    let mut kills_mid_write = 0; // rounds whose kill left the autopilot's temporary
    for round in 0..rounds {
        let mut gcs = GroundStation::bind();
        let mut ap =
            autopilot_without_plant(dir.path(), &format!("autopilot-{round}"), &gcs, &params);
        assert!(
            gcs.wait_vehicle(Duration::from_secs(20)),
            "round {round}: the autopilot did not come up (a torn parameter file is refused at start):\n{}",
            ap.log_text()
        );
        // What it loaded: a complete set, holding a value that was written, no older than
        // the last acknowledged write.
        let list = gcs
            .param_list(Duration::from_secs(5))
            .expect("parameter list");
        assert_eq!(
            list.len(),
            fcs::params::count(),
            "round {round}: incomplete list"
        );
        let v = list["COM_DL_LOSS_T"];
        if let Some(a) = acked {
            let j = (0..k).rev().find(|&j| written(j) == v);
            assert!(
                j.is_some_and(|j| j >= a),
                "round {round}: COM_DL_LOSS_T = {v}, written values {}..{} (acked up to {a})",
                written(a),
                written(k.saturating_sub(1))
            );
        }
        let text = std::fs::read_to_string(&params).unwrap_or_default();
        if !text.is_empty() {
            let (_, report) = ParamStore::from_text(&text).expect("the file on disk is whole");
            // Whole as the autopilot wrote it: its checksum matches (a torn file would read
            // as one edited by hand).
            assert!(
                report.problems.is_empty(),
                "round {round}: {:?}",
                report.problems
            );
        }
        // Write as fast as the link takes them, and kill it at a random moment.
        let kill_after = Duration::from_micros(rng.random_range(0..40_000));
        let start = Instant::now();
        while start.elapsed() < kill_after {
            gcs.param_set("COM_DL_LOSS_T", written(k));
            k += 1;
            std::thread::sleep(Duration::from_micros(300));
        }
        let ap_pid = ap.pid();
        ap.signal("KILL");
        assert!(ap.wait_exit(Duration::from_secs(5)).is_some());
        // Answers that made it out are persisted (the file is written before PARAM_VALUE).
        gcs.pump();
        for r in &gcs.received {
            if let MavMessage::PARAM_VALUE(p) = &r.message
                && p.param_id
                    .to_str()
                    .is_ok_and(|n| n.trim_end_matches('\0') == "COM_DL_LOSS_T")
                && let Some(j) = (0..k).rev().find(|&j| written(j) == p.param_value)
            {
                acked = Some(acked.map_or(j, |a| a.max(j)));
            }
        }
        // A kill between write and rename leaves this autopilot's temporary; the next one
        // removes it (a dead PID's) before its first write, so they never pile up.
        let leftovers = temporaries(dir.path());
        assert!(
            leftovers.len() <= 1,
            "round {round}: temporaries accumulate: {leftovers:?}"
        );
        kills_mid_write += leftovers
            .iter()
            .filter(|t| t.ends_with(&format!("tmp{}", ap_pid)))
            .count();
    }
    // One more autopilot, one acknowledged write: the last kill's temporary is gone too.
    let mut gcs = GroundStation::bind();
    let mut ap = autopilot_without_plant(dir.path(), "autopilot-last", &gcs, &params);
    assert!(
        gcs.wait_vehicle(Duration::from_secs(20)),
        "{}",
        ap.log_text()
    );
    gcs.param_set("COM_DL_LOSS_T", 12.5);
    assert!(
        gcs.wait_for(
            Duration::from_secs(5),
            |m| matches!(m, MavMessage::PARAM_VALUE(p) if p.param_value == 12.5)
        )
        .is_some(),
        "the last write was not answered:\n{}",
        ap.log_text()
    );
    let left = temporaries(dir.path());
    ap.kill();
    eprintln!(
        "{rounds} SIGKILLs during {k} parameter writes: every restart loaded a whole file; \
         {kills_mid_write} kills left a temporary file, at most 1 at a time, {} after a last write",
        left.len()
    );
    assert!(k > u32::try_from(rounds).unwrap() * 5, "only {k} writes");
    assert!(acked.is_some(), "no write was ever answered");
    // Felt: kills did land between write and rename (measured: 16 of 25 before the clean-up).
    assert!(
        kills_mid_write > 0,
        "no kill landed mid-write: the clean-up was not exercised"
    );
    assert_eq!(
        left,
        Vec::<String>::new(),
        "temporaries left after a clean write"
    );
    let text = std::fs::read_to_string(&params).unwrap();
    assert_eq!(
        ParamStore::from_text(&text).unwrap().0.get("COM_DL_LOSS_T"),
        Some(12.5)
    );
}

/// The parameter-file temporaries (`.params.txt.tmpPID`) in `dir`.
fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".params.txt.tmp"))
        .collect()
}

/// A tlog's records (8-byte big-endian µs timestamp, then one frame) up to the first that is
/// not whole; returns (complete records, bytes after the last one).
fn tlog_records(path: &Path) -> (usize, usize) {
    let bytes = std::fs::read(path).unwrap();
    let mut at = 0;
    let mut n = 0;
    while at + 8 < bytes.len() {
        let ts = u64::from_be_bytes(bytes[at..at + 8].try_into().unwrap());
        assert!(
            ts > 1_600_000_000_000_000,
            "record {n}: timestamp {ts} is not Unix µs"
        );
        match parse_frame(&bytes[at + 8..]) {
            (used, Parsed::Frame(_)) => {
                at += 8 + used;
                n += 1;
            }
            (_, Parsed::Incomplete) => break,
            (_, other) => panic!(
                "{}: record {n} at byte {at} is not a frame: {other:?}",
                path.display()
            ),
        }
    }
    (n, bytes.len() - at)
}

fn tlogs(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "tlog"))
        .collect()
}

/// Flies the paper scenario in lockstep paced at 2x with a GCS link and a tlog for about
/// 1.5 s of wall time, stops the autopilot with `signal`, and checks its logs.
fn logs_after(signal: &str) -> (usize, usize, usize, usize) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (mut plant, addr) = start_plant(
        d,
        "plant",
        &[
            s("--sim"),
            s("udpin:127.0.0.1:0"),
            s("--scenario"),
            scenarios::paper().display().to_string(),
            s("--speed"),
            s("2"),
            s("--peer-timeout"),
            s("0"),
        ],
    )
    .unwrap();
    let mut gcs = GroundStation::bind();
    let flight = d.join("flight.csv");
    let mut ap = start_autopilot(
        d,
        "autopilot",
        &[
            s("--sim"),
            format!("udpout:{addr}"),
            s("--scenario"),
            scenarios::paper().display().to_string(),
            s("--gcs"),
            gcs.url(),
            s("--log-dir"),
            d.join("logs").display().to_string(),
            s("--flight-log"),
            flight.display().to_string(),
        ],
    )
    .unwrap();
    assert!(
        gcs.wait_vehicle(Duration::from_secs(20)),
        "{}",
        ap.log_text()
    );
    let end = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < end {
        gcs.pump();
    }
    ap.signal(signal);
    let status = ap.wait_exit(Duration::from_secs(10));
    plant.kill();
    let log = Log::read(&flight);
    let rows = log.rows.len();
    let torn = torn_tail(&flight);
    assert!(rows > 500, "{signal}: only {rows} rows:\n{}", ap.log_text());
    assert!(
        log.rows.iter().all(|r| r.len() == log.header.len()),
        "{signal}: a row with missing columns"
    );
    assert_eq!(
        first_not_k_dt(&log.times_usec(), 1000),
        None,
        "{signal}: rows out of sequence"
    );
    let t = tlogs(&d.join("logs"));
    assert_eq!(t.len(), 1, "{t:?}");
    let (records, tail) = tlog_records(&t[0]);
    if signal == "KILL" {
        assert!(status.is_some_and(|s| !s.success()));
    } else {
        assert!(
            status.is_some_and(|s| s.success()),
            "{signal}: {status:?}\n{}",
            ap.log_text()
        );
        assert_eq!(torn, 0, "{signal}: the flight log ends in a partial row");
        assert_eq!(tail, 0, "{signal}: the tlog ends in a partial record");
        assert!(records > 100, "{signal}: {records} tlog records");
    }
    (rows, torn, records, tail)
}

#[test]
fn flight_log_and_tlog_are_whole_after_sigint_and_sigterm() {
    for sig in ["INT", "TERM"] {
        let (rows, _, records, _) = logs_after(sig);
        eprintln!(
            "SIG{sig}: flight log {rows} whole rows, tlog {records} whole records, nothing partial"
        );
    }
}

#[test]
fn flight_log_and_tlog_are_readable_to_the_last_complete_record_after_sigkill() {
    let (rows, torn, records, tail) = logs_after("KILL");
    // After SIGKILL what was still buffered is lost (up to 64 KiB of each); what reached the
    // file reads back record by record up to a possibly partial last one.
    eprintln!(
        "SIGKILL: flight log {rows} whole rows (+{torn} bytes of a partial one), tlog {records} whole records (+{tail} bytes)"
    );
}
