//! The binaries under test, and a guard that always stops them.

use anyhow::Context;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// Where the binaries are: `$FTQUAD_BIN_DIR`, else the target directory of this test
/// executable (`target/debug/deps/x` → `target/debug`).
pub fn bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("FTQUAD_BIN_DIR") {
        return PathBuf::from(d);
    }
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps dir");
    if deps.file_name().is_some_and(|n| n == "deps") {
        deps.parent().expect("target dir").to_path_buf()
    } else {
        deps.to_path_buf()
    }
}

/// The path of binary `name`; panics with how to build it when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        p.is_file(),
        "{} not found: build the binaries first (`cargo build --workspace --bins`, as scripts/test does) \
         or set FTQUAD_BIN_DIR",
        p.display()
    );
    p
}

/// A child process with its stderr in a log file and its stdout lines on a channel. Dropping
/// it kills it (SIGKILL, by its PID) and reaps it.
#[derive(Debug)]
pub struct Proc {
    child: Option<Child>,
    /// Name in messages.
    pub name: String,
    /// Its stderr.
    pub log: PathBuf,
    stdout: Receiver<String>,
}

impl Proc {
    /// Starts `cmd` (stdin closed, stdout captured, stderr to `log`).
    pub fn start(name: &str, mut cmd: Command, log: &Path) -> anyhow::Result<Proc> {
        let file =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        cmd.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::from(file));
        let mut child = cmd.spawn().with_context(|| format!("starting {name}"))?;
        let out = child.stdout.take().context("stdout")?;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Ok(Proc {
            child: Some(child),
            name: name.to_string(),
            log: log.to_path_buf(),
            stdout: rx,
        })
    }

    /// The PID.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Sends a signal by name (`STOP`, `CONT`, `INT`, `TERM`, `KILL`) to this PID only.
    pub fn signal(&self, sig: &str) {
        let pid = self.pid();
        if pid == 0 {
            return;
        }
        let status = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(pid.to_string())
            .status();
        assert!(
            status.is_ok_and(|s| s.success()),
            "kill -{sig} {pid} ({}) failed",
            self.name
        );
    }

    /// Waits up to `timeout` for it to exit.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Some(s) = self
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                return Some(s);
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Still running.
    pub fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// Kills it now (SIGKILL) and reaps it.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Stops it with SIGINT and asserts it exits 0 within 10 s (the panic shows its log).
    pub fn interrupt(&mut self) {
        self.signal("INT");
        let status = self.wait_exit(Duration::from_secs(10));
        assert!(
            status.is_some_and(|s| s.success()),
            "{} after SIGINT: {status:?}\n{}",
            self.name,
            self.log_text()
        );
    }

    /// The last line of its stderr containing `needle`, or "" if none does.
    pub fn last_log_line(&self, needle: &str) -> String {
        self.log_text()
            .lines()
            .rev()
            .find(|l| l.contains(needle))
            .unwrap_or("")
            .to_string()
    }

    /// Its stderr so far.
    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The rest of the first stdout line starting with `prefix`, waiting up to `timeout`.
    pub fn stdout_after(&self, prefix: &str, timeout: Duration) -> Option<String> {
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.stdout.recv_timeout(left) {
                Ok(line) => {
                    if let Some(rest) = line.strip_prefix(prefix) {
                        return Some(rest.trim().to_string());
                    }
                }
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return None,
            }
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Starts `plant-sim` with `args` (add `--sim udpin:127.0.0.1:0` or a fixed port yourself)
/// and returns it with the address it reports.
pub fn start_plant(dir: &Path, name: &str, args: &[String]) -> anyhow::Result<(Proc, SocketAddr)> {
    let mut cmd = Command::new(bin("plant-sim"));
    cmd.args(args);
    let p = Proc::start(name, cmd, &dir.join(format!("{name}.log")))?;
    let addr = p
        .stdout_after("plant-sim: listening on ", Duration::from_secs(20))
        .with_context(|| format!("{name} did not report its address:\n{}", p.log_text()))?;
    let addr: SocketAddr = addr.parse().with_context(|| format!("address `{addr}`"))?;
    Ok((p, addr))
}

/// Starts `autopilot` with `args`.
pub fn start_autopilot(dir: &Path, name: &str, args: &[String]) -> anyhow::Result<Proc> {
    let mut cmd = Command::new(bin("autopilot"));
    cmd.args(args);
    Proc::start(name, cmd, &dir.join(format!("{name}.log")))
}

/// `["--flag", "value", …]` from pairs, for building argument lists.
pub fn args<const N: usize>(pairs: [(&str, String); N]) -> Vec<String> {
    let mut v = Vec::new();
    for (k, val) in pairs {
        v.push(k.to_string());
        if !val.is_empty() {
            v.push(val);
        }
    }
    v
}

/// Reads a `--summary` JSON file.
pub fn summary(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parsing {}: {e}", path.display()))
}

/// A number from a summary.
pub fn num(v: &serde_json::Value, key: &str) -> f64 {
    v.get(key)
        .and_then(serde_json::Value::as_f64)
        .unwrap_or_else(|| panic!("summary has no number `{key}`: {v}"))
}

/// Waits until `f` is true or `timeout` passed; true if it became true.
pub fn wait_until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    f()
}
