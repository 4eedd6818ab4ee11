//! However `sil run` or `sil up` ends — SIGTERM from a CI cancel or `timeout`, or SIGKILL —
//! plant-sim and autopilot do not outlive it: each asked the kernel at start to be sent
//! SIGTERM when `sil` dies (`rt::process`), and stops on it.

mod run_support;

use run_support::{paper_path, processes_mentioning};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Polls until `cond` holds or `timeout` passes; true if it held.
fn wait_for(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs")
        .success();
    assert!(ok, "kill {sig} {}", child.id());
}

/// Starts `sil ARGS` (its children's command lines name `dir`), waits for both children, stops
/// `sil` with `sig`, and checks the children are gone soon after.
fn children_die_with(args: &[&str], dir: &std::path::Path, sig: &str) {
    let needle = dir.display().to_string();
    let mut sil = Command::new(env!("CARGO_BIN_EXE_sil"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("sil starts");
    // sil itself, plant-sim and autopilot all name `dir` on their command lines.
    let both = wait_for(Duration::from_secs(20), || {
        processes_mentioning(&needle).len() >= 3
    });
    if !both {
        let _ = sil.kill();
        let _ = sil.wait();
        panic!(
            "sil {args:?} did not start both children: {:?}",
            processes_mentioning(&needle)
        );
    }
    let children: Vec<u32> = processes_mentioning(&needle)
        .into_iter()
        .filter(|&p| p != sil.id())
        .collect();
    if sig == "-KILL" {
        sil.kill().expect("SIGKILL sil");
    } else {
        signal(&sil, sig);
    }
    let _ = sil.wait();
    // Measured: gone within about 100 ms of the signal (the children poll their stop flag
    // every 50 ms); 5 s leaves room for a loaded machine.
    let gone = wait_for(Duration::from_secs(5), || {
        processes_mentioning(&needle).is_empty()
    });
    assert!(
        gone,
        "after {sig} of sil {args:?}, still running: {:?} (were {children:?})",
        processes_mentioning(&needle)
    );
}

fn run_args(out: &std::path::Path) -> Vec<String> {
    vec![
        "run".into(),
        paper_path().display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--no-pin".into(),
    ]
}

fn up_args(dir: &std::path::Path) -> Vec<String> {
    vec![
        "up".into(),
        "--sim".into(),
        "udpin:127.0.0.1:0".into(),
        "--gcs".into(),
        "udpin:127.0.0.1:0".into(),
        "--log-dir".into(),
        dir.display().to_string(),
    ]
}

#[test]
fn sil_run_killed_or_terminated_takes_its_children_along() {
    for sig in ["-KILL", "-TERM"] {
        let dir = tempfile::tempdir().unwrap();
        let args = run_args(dir.path());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        children_die_with(&args, dir.path(), sig);
    }
}

#[test]
fn sil_up_killed_or_terminated_takes_its_children_along() {
    for sig in ["-KILL", "-TERM"] {
        let dir = tempfile::tempdir().unwrap();
        let args = up_args(dir.path());
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        children_die_with(&args, dir.path(), sig);
    }
}
