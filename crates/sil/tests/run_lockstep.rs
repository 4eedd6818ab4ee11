//! Lockstep through two processes is deterministic, and lost or late datagrams on the sim
//! link neither deadlock it nor skew its clock (PX4 users' most common SITL complaint).

mod run_support;

use dobc::Law;
use netem::{Config, Impairment, Proxy};
use run_support::{assert_times_are_k_dt, bins, paper_path, times};
use scenario::Scenario;
use sil::flight_logs::{FLIGHT_ULOG_FILE, LogChoice, TRUTH_ULOG_FILE};
use sil::run::{FLIGHT_FILE, FlightOptions, TRUTH_FILE, fly};
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn read(p: &std::path::Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn two_lockstep_runs_write_byte_identical_flight_and_truth_logs() {
    let scenario = Scenario::load(&paper_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let options = FlightOptions {
        logs: LogChoice::All,
        ..FlightOptions::lockstep(&scenario)
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        &a,
        &options,
    )
    .unwrap();
    fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        &b,
        &options,
    )
    .unwrap();
    for f in [FLIGHT_FILE, TRUTH_FILE, FLIGHT_ULOG_FILE, TRUTH_ULOG_FILE] {
        let (x, y) = (read(&a.join(f)), read(&b.join(f)));
        assert!(x.len() > 1_000_000, "{f} is only {} bytes", x.len());
        assert!(x == y, "{f} differs between two lockstep runs");
    }
    // The logs hold every sample t_k = k dt, k = 0 … N.
    assert_times_are_k_dt(
        &times(&a.join(FLIGHT_FILE)),
        1000,
        scenario.steps as usize + 1,
        "flight.csv",
    );
}

#[test]
fn lost_and_late_datagrams_neither_deadlock_nor_skew_the_sim_clock() {
    let scenario = Scenario::load(&paper_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // Reference: a clean run.
    let clean = dir.path().join("clean");
    fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        &clean,
        &FlightOptions {
            logs: LogChoice::All,
            ..FlightOptions::lockstep(&scenario)
        },
    )
    .unwrap();

    // Through netem, each way independently: drop about one datagram in 211, and deliver about
    // one in 997 30 ms late. 30 ms is longer than the resend timeout (5 ms asked; the kernel
    // rounds socket timeouts up to its tick, measured 10–13 ms here), so a late datagram
    // arrives after its resent copy and the step after it: a late answer, or a late sample.
    let relay: Arc<Mutex<Option<Proxy>>> = Arc::new(Mutex::new(None));
    let slot = relay.clone();
    let mut options = FlightOptions::lockstep(&scenario);
    options.logs = LogChoice::All;
    options.plant_args = vec!["--resend-timeout-ms".into(), "5".into()];
    options.relay = Some(Arc::new(move |plant| {
        let lossy = Impairment {
            drop: 1.0 / 211.0,
            late: 1.0 / 997.0,
            late_by: Duration::from_millis(30),
            ..Impairment::NONE
        };
        let p = Proxy::start(Config {
            seed: 211,
            ..Config::transparent("127.0.0.1:0".parse().expect("addr"), plant).both(lossy)
        })
        .map_err(|e| std::io::Error::other(e.to_string()))?;
        let front = p.local_addr();
        *slot.lock().unwrap() = Some(p);
        Ok(front)
    }));
    let lossy = dir.path().join("lossy");
    let flight = fly(
        &bins(),
        &scenario,
        Some(&paper_path()),
        Law::Dobc,
        &lossy,
        &options,
    )
    .expect("completes through a lossy link");
    let stats = relay.lock().unwrap().take().unwrap().stop();
    let dropped = stats.up.dropped + stats.down.dropped;
    let delayed = stats.up.delayed + stats.down.delayed;

    // The loss happened: ~25 000 datagrams each way → ~240 dropped, ~50 delayed in all.
    assert!(
        dropped > 150 && delayed > 30,
        "dropped {dropped}, delayed {delayed}"
    );
    let p = &flight.plant_summary;
    let a = &flight.autopilot_summary;
    eprintln!("relay dropped {dropped}, delayed {delayed}\nplant-sim: {p}\nautopilot: {a}");
    let num =
        |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
    // Every lost sample or answer cost a resend; lost answers were re-sent from the cache
    // (duplicates), late copies were recognised as stale. Nothing was stepped twice.
    assert!(
        num(p, "resends") >= dropped / 2,
        "plant-sim resends {} for {dropped} drops",
        num(p, "resends")
    );
    assert!(
        num(a, "duplicates") > 0,
        "autopilot answered no repeated sample: {a}"
    );
    assert!(
        num(p, "stale_answers") > 0,
        "no late answer was seen as stale: {p}"
    );
    assert!(num(a, "stale") > 0, "no late sample was seen as stale: {a}");
    assert_eq!(
        num(a, "clock_gaps"),
        0,
        "the autopilot saw its clock jump: {a}"
    );
    assert_eq!(num(a, "steps"), scenario.steps + 1);

    // The clock: every sample t_k = k dt exactly, none missing or repeated, in both logs.
    let n = scenario.steps as usize + 1;
    assert_times_are_k_dt(
        &times(&lossy.join(FLIGHT_FILE)),
        1000,
        n,
        "lossy flight.csv",
    );
    assert_times_are_k_dt(&times(&lossy.join(TRUTH_FILE)), 1000, n, "lossy truth.csv");
    // And the flight itself is unchanged by the loss, bit for bit.
    for f in [FLIGHT_FILE, TRUTH_FILE] {
        assert!(
            read(&clean.join(f)) == read(&lossy.join(f)),
            "{f}: the lossy run differs from the clean run"
        );
    }
}
