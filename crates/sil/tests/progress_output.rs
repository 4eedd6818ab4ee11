//! `sil run` draws its progress bar on a terminal only: the same long flights, once with
//! stderr piped (no bar, no escape codes) and once on a pseudo-terminal made by util-linux
//! `script` (the bar shows: the check above can fail). `sil batch` flies a 25 s flight in
//! under 0.1 s, far under the bar's 2 s delay, so `sil run` (about 35x real time) is the one tested.

use std::process::Command;

/// The paper scenario flown for 100 s: each lockstep flight takes longer than the bar's 2 s
/// delay (measured 2.9 s per flight, 34x real time, on the 2-core CI machine).
fn long_scenario(dir: &std::path::Path) -> std::path::PathBuf {
    let paper = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/paper.toml"
    ))
    .expect("scenarios/paper.toml");
    let text = paper.replacen("duration_s = 25.0", "duration_s = 100.0", 1);
    assert_ne!(text, paper, "paper.toml no longer sets duration_s = 25.0");
    let path = dir.join("long.toml");
    std::fs::write(&path, text).expect("scenario written");
    path
}

fn has_progress(s: &str) -> bool {
    s.contains("s sim") || s.contains("ETA") || s.contains('\u{2588}') || s.contains("\x1b[")
}

#[test]
fn the_progress_bar_shows_on_a_terminal_and_never_on_a_pipe() {
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = long_scenario(dir.path());
    let sil = env!("CARGO_BIN_EXE_sil");

    let piped = Command::new(sil)
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(dir.path().join("piped"))
        .env("RUST_LOG", "warn")
        .env("TERM", "xterm")
        .output()
        .expect("sil runs");
    let stderr = String::from_utf8_lossy(&piped.stderr);
    assert!(
        matches!(piped.status.code(), Some(0 | 2)),
        "sil run failed: {stderr}"
    );
    assert!(!has_progress(&stderr), "progress on a pipe:\n{stderr:?}");

    // `sil batch` on a pipe: nothing but the table on stdout, and no escape codes anywhere.
    let batch = Command::new(sil)
        .args([
            "batch",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/paper.toml"),
        ])
        .arg("--out")
        .arg(dir.path().join("batch"))
        .env("RUST_LOG", "warn")
        .env("TERM", "xterm")
        .output()
        .expect("sil runs");
    let out = String::from_utf8_lossy(&batch.stdout) + String::from_utf8_lossy(&batch.stderr);
    assert!(batch.status.success(), "sil batch failed: {out}");
    assert!(!has_progress(&out), "progress on a pipe:\n{out:?}");

    // `script -qec CMD /dev/null` runs CMD on a pty and copies what it drew to stdout.
    let cmd = format!(
        "RUST_LOG=warn {sil} run {} --out {}",
        scenario.display(),
        dir.path().join("tty").display()
    );
    let tty = Command::new("script")
        .args(["-qec", &cmd, "/dev/null"])
        .env("TERM", "xterm")
        .output()
        .expect("util-linux `script` is installed");
    let drawn = String::from_utf8_lossy(&tty.stdout);
    assert!(
        drawn.contains("s sim") && drawn.contains("ETA"),
        "no progress bar on a terminal:\n{drawn:?}"
    );
}
