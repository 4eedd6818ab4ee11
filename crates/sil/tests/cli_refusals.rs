//! Command-line values out of range are refused before anything starts, with the valid range
//! in the message: what a new user typed (`--cpu 99`, `--speed -1`, `--gcs udp:…`) and what
//! they were told.

use std::path::Path;
use std::process::{Command, Output};

fn sil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sil"))
        .args(args)
        .output()
        .expect("sil runs")
}

fn refused(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "exit code; stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

fn paper() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/paper.toml")
        .display()
        .to_string()
}

#[test]
fn a_cpu_the_machine_does_not_have_is_refused_with_the_range() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().display().to_string();
    let err = refused(&sil(&["run", &paper(), "--out", &out_dir, "--cpu", "99"]));
    assert!(
        err.contains("--cpu 99") && err.contains("CPUs 0..="),
        "{err}"
    );
}

#[test]
fn a_negative_speed_is_refused_with_the_range_by_run_and_up() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().display().to_string();
    for args in [
        vec!["run", &paper(), "--out", &out_dir, "--speed", "-1"],
        vec!["up", "--log-dir", &out_dir, "--speed", "-1"],
    ] {
        let err = refused(&sil(&args));
        assert!(
            err.contains("--speed -1") && err.contains("≥ 0"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn an_ambiguous_udp_gcs_link_is_refused_naming_udpin_and_udpout() {
    let autopilot = Path::new(env!("CARGO_BIN_EXE_sil")).with_file_name("autopilot");
    let out = Command::new(&autopilot)
        .args(["--scenario", &paper(), "--gcs", "udp:127.0.0.1:14550"])
        .output()
        .unwrap_or_else(|e| panic!("{} runs (cargo build --bins): {e}", autopilot.display()));
    let err = refused(&out);
    assert!(
        err.contains("udp:127.0.0.1:14550") && err.contains("udpin:") && err.contains("udpout:"),
        "{err}"
    );
}

#[test]
fn a_busy_sim_port_is_named_with_a_way_out() {
    // The port another `sil up` would hold, held here by a plain socket.
    let holder = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = holder.local_addr().unwrap().port();
    let dir = tempfile::tempdir().unwrap();
    let log_dir = dir.path().display().to_string();
    let sim = format!("udpin:127.0.0.1:{port}");
    let out = sil(&[
        "up",
        "--sim",
        &sim,
        "--gcs",
        "udpin:127.0.0.1:0",
        "--log-dir",
        &log_dir,
    ]);
    let err = refused(&out);
    assert!(
        err.contains(&format!("port {port} in use")) && err.contains("udpin:127.0.0.1:0"),
        "{err}"
    );
    assert!(!err.contains("channel is empty"), "{err}");
}

#[test]
fn a_busy_gcs_port_stops_sil_up_before_it_says_ready() {
    // A GCS port another program holds: the autopilot cannot open its link. `sil up` used to
    // print "ready" and only then the autopilot's error.
    let holder = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = holder.local_addr().unwrap().port();
    let dir = tempfile::tempdir().unwrap();
    let log_dir = dir.path().display().to_string();
    let gcs = format!("udpin:127.0.0.1:{port}");
    let out = sil(&[
        "up",
        "--sim",
        "udpin:127.0.0.1:0",
        "--gcs",
        &gcs,
        "--log-dir",
        &log_dir,
    ]);
    let err = refused(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!stdout.contains("sil up: ready"), "ready said: {stdout}");
    assert!(
        err.contains("autopilot stopped before it was ready")
            && err.contains(&gcs)
            && err.contains("Address already in use"),
        "{err}"
    );
}
