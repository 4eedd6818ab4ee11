//! The `netem` binary: its options reach the proxy (late delivery, per direction) and bad
//! values are refused with the option's name.
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn netem(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_netem"));
    c.args(args);
    c
}

#[test]
fn bad_late_options_are_refused_with_their_name() {
    for (args, needle) in [
        (&["--late", "1.5"][..], "late = 1.5 must be in [0, 1]"),
        (&["--down-late=-0.1"][..], "down: late = -0.1"),
        (
            &["--late-by-ms", "70000"][..],
            "--late-by-ms must be in [0, 60000] ms",
        ),
        (
            &["--up-late-by-ms", "NaN"][..],
            "--up-late-by-ms must be in [0, 60000] ms",
        ),
    ] {
        let o = netem(&[&["--target", "127.0.0.1:9"][..], args].concat())
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} accepted");
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

#[test]
fn every_datagram_late_upstream_arrives_after_its_lateness_and_downstream_is_untouched() {
    // An echo target on loopback.
    let target = UdpSocket::bind("127.0.0.1:0").unwrap();
    let target_addr = target.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        while let Ok((n, from)) = target.recv_from(&mut buf) {
            let _ = target.send_to(&buf[..n], from);
        }
    });
    let late_ms = 150u64;
    let mut child = netem(&[
        "--target",
        &target_addr.to_string(),
        "--up-late",
        "1",
        "--up-late-by-ms",
        &late_ms.to_string(),
        "--max-seconds",
        "60",
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr = line
        .trim()
        .strip_prefix("netem: listening on ")
        .unwrap_or_else(|| panic!("first line: {line:?}"));
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let sent = Instant::now();
    client.send_to(b"ping", addr).unwrap();
    let mut buf = [0u8; 64];
    let (n, _) = client.recv_from(&mut buf).expect("the echo, late");
    let rtt = sent.elapsed();
    assert_eq!(&buf[..n], b"ping");
    // A lower bound only: the lateness cannot be skipped; how much longer it took depends on
    // the machine (printed).
    eprintln!("round trip {rtt:?} with {late_ms} ms late upstream");
    assert!(rtt >= Duration::from_millis(late_ms), "{rtt:?}");
    // SIGTERM (to the PID this test started) stops it with its counters.
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("stopped (signal)"), "{err}");
    // The configuration it printed: late upstream only.
    let up = err.split("up Impairment").nth(1).unwrap_or_default();
    let (up, down) = up.split_once("down Impairment").unwrap_or_default();
    assert!(
        up.contains("late: 1.0") && up.contains("late_by: 150ms"),
        "{err}"
    );
    assert!(down.contains("late: 0.0"), "{err}");
}
