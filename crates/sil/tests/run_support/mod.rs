//! Shared by the `run_*` tests: where the binaries are, the paper scenario file, a lossy UDP
//! relay, and a look at which processes are still alive.
#![allow(dead_code)]

use sil::run::Binaries;
use std::collections::VecDeque;
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// plant-sim and autopilot from the same target directory as this test's `sil`
/// (`scripts/test` builds every binary before the tests).
pub fn bins() -> Binaries {
    let dir = Path::new(env!("CARGO_BIN_EXE_sil"))
        .parent()
        .expect("target dir")
        .to_path_buf();
    Binaries::in_dir(&dir).expect("plant-sim and autopilot are built (cargo build --bins)")
}

/// `scenarios/paper.toml`.
pub fn paper_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/paper.toml")
}

/// PIDs of the processes whose command line mentions `needle` (e.g. a unique temp dir).
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|n| n.parse::<u32>().ok()) else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        // (A killed but unreaped child would be a zombie with an empty command line: the
        // guards reap what they kill, so the command line is the test.)
        let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        if String::from_utf8_lossy(&cmdline).contains(needle) {
            out.push(pid);
        }
    }
    out
}

/// Counters of a [`LossyRelay`].
#[derive(Debug, Default)]
pub struct RelayStats {
    pub forwarded: AtomicU64,
    pub dropped: AtomicU64,
    pub delayed: AtomicU64,
}

/// A UDP relay between the autopilot (which sends to [`LossyRelay::front`]) and plant-sim:
/// in each direction, independently, it drops a datagram with probability 1/`drop_every` and
/// holds one with probability 1/`delay_every` for `delay` before passing it on (so it arrives
/// late, after newer traffic). The choice is a fixed pseudo-random sequence per direction
/// (not a period, which would hit both directions at the same step).
pub struct LossyRelay {
    pub front: SocketAddr,
    pub stats: Arc<RelayStats>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl LossyRelay {
    pub fn start(
        plant: SocketAddr,
        drop_every: u64,
        delay_every: u64,
        delay: Duration,
    ) -> std::io::Result<Self> {
        let front = Arc::new(UdpSocket::bind("127.0.0.1:0")?);
        let back = Arc::new(UdpSocket::bind("127.0.0.1:0")?);
        front.set_read_timeout(Some(Duration::from_millis(1)))?;
        back.set_read_timeout(Some(Duration::from_millis(1)))?;
        let autopilot: Arc<Mutex<Option<SocketAddr>>> = Arc::new(Mutex::new(None));
        let stats = Arc::new(RelayStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        for upstream in [true, false] {
            let (rx, tx) = if upstream {
                (front.clone(), back.clone())
            } else {
                (back.clone(), front.clone())
            };
            let (autopilot, stats, stop) = (autopilot.clone(), stats.clone(), stop.clone());
            threads.push(std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                // xorshift64*, a different seed per direction.
                let mut state: u64 = if upstream {
                    0x9E37_79B9_7F4A_7C15
                } else {
                    0xD1B5_4A32_D192_ED03
                };
                let mut next = move || {
                    state ^= state >> 12;
                    state ^= state << 25;
                    state ^= state >> 27;
                    state.wrapping_mul(0x2545_F491_4F6C_DD1D)
                };
                let mut held: VecDeque<(Instant, Vec<u8>)> = VecDeque::new();
                while !stop.load(Ordering::Relaxed) {
                    let dest = if upstream {
                        Some(plant)
                    } else {
                        *autopilot.lock().unwrap()
                    };
                    while let Some((due, _)) = held.front() {
                        if *due > Instant::now() {
                            break;
                        }
                        let (_, bytes) = held.pop_front().unwrap();
                        if let Some(d) = dest {
                            let _ = tx.send_to(&bytes, d);
                            stats.forwarded.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    let Ok((n, from)) = rx.recv_from(&mut buf) else {
                        continue;
                    };
                    if upstream {
                        *autopilot.lock().unwrap() = Some(from);
                    }
                    let Some(dest) = (if upstream {
                        Some(plant)
                    } else {
                        *autopilot.lock().unwrap()
                    }) else {
                        continue;
                    };
                    let r = next();
                    if drop_every > 0 && r % drop_every == 0 {
                        stats.dropped.fetch_add(1, Ordering::Relaxed);
                    } else if delay_every > 0 && (r >> 32) % delay_every == 0 {
                        stats.delayed.fetch_add(1, Ordering::Relaxed);
                        held.push_back((Instant::now() + delay, buf[..n].to_vec()));
                    } else {
                        let _ = tx.send_to(&buf[..n], dest);
                        stats.forwarded.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }));
        }
        Ok(Self {
            front: front.local_addr()?,
            stats,
            stop,
            threads,
        })
    }
}

impl Drop for LossyRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The sim times in column `t_s` of a CSV log, as written.
pub fn times(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "t_s").unwrap();
    lines
        .map(|l| l.split(',').nth(col).unwrap().to_string())
        .collect()
}

/// Asserts that `times` are t_k = k dt for k = 0 … n − 1 exactly as the wire carries them
/// (integer microseconds k · dt_us), in order, with none missing or repeated.
pub fn assert_times_are_k_dt(times: &[String], dt_us: u64, n: usize, what: &str) {
    assert_eq!(times.len(), n, "{what}: {} rows, expected {n}", times.len());
    for (k, t) in times.iter().enumerate() {
        let v: f64 = t.parse().unwrap();
        let us = (v * 1e6).round() as u64;
        assert_eq!(
            us,
            k as u64 * dt_us,
            "{what}: row {k} has t_s = {t}, expected {} µs",
            k as u64 * dt_us
        );
        assert_eq!(
            v,
            us as f64 / 1e6,
            "{what}: row {k}: t_s = {t} is not the wire time µs / 1e6"
        );
    }
}
