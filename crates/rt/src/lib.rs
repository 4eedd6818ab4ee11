//! # ftquad-rt — the wall clock, for binaries only
//!
//! Architecture invariant: only binaries (`autopilot`, `plant-sim`, `sil`) use this crate; the
//! control and physics paths never read the wall clock in lockstep.
//!
//! - [`sleep_until`]: an absolute-deadline wait that sleeps to just before the deadline and
//!   spins the rest (Linux `nanosleep` wakes up to ~50 µs late: the default timer slack).
//! - [`Histogram`]: microsecond-resolution latency statistics without allocation per sample.
//! - [`Shutdown`]: a flag set by SIGINT/SIGTERM.
//! - [`cpu_time_s`]: this process's CPU time.
//! - [`process`]: the start-up of the `autopilot` and `plant-sim` binaries (die with `sil`, pin
//!   to a CPU, the shutdown flag, the error line).

pub mod process;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Default spin margin of [`sleep_until`]: sleeping ends this long before the deadline.
/// Linux wakes sleeping threads up to ~50 µs late (timer slack) plus scheduling latency;
/// 200 µs was the smallest margin with no late wake-up over 60 s on the 2-core CI machine
/// (docs/performance.md § Two-process SIL).
pub const DEFAULT_SPIN_MARGIN: Duration = Duration::from_micros(200);

/// Waits until `deadline`: sleeps until `deadline − spin_margin`, then spins. Returns at once
/// if the deadline has passed.
pub fn sleep_until(deadline: Instant, spin_margin: Duration) {
    let now = Instant::now();
    if deadline <= now {
        return;
    }
    let left = deadline - now;
    if left > spin_margin {
        std::thread::sleep(left - spin_margin);
    }
    while Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Latency statistics in microseconds: a fixed histogram of 1 µs bins up to
/// [`Histogram::RANGE_US`] (larger values land in the last bin; the exact maximum is kept).
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Vec<u64>,
    count: u64,
    max_us: f64,
    sum_us: f64,
}

/// Summary of a [`Histogram`], as printed and logged.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Percentiles {
    /// Number of samples.
    pub count: u64,
    /// Median [µs].
    pub p50_us: f64,
    /// 99th percentile [µs].
    pub p99_us: f64,
    /// 99.9th percentile [µs].
    pub p999_us: f64,
    /// Largest value [µs].
    pub max_us: f64,
    /// Mean [µs].
    pub mean_us: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Upper end of the binned range [µs].
    pub const RANGE_US: usize = 100_000;

    /// An empty histogram (allocates its bins once).
    pub fn new() -> Self {
        Self {
            bins: vec![0; Self::RANGE_US + 1],
            count: 0,
            max_us: 0.0,
            sum_us: 0.0,
        }
    }

    /// Records a duration.
    pub fn record(&mut self, d: Duration) {
        self.record_us(d.as_secs_f64() * 1e6);
    }

    /// Records a value in µs (negative values count as 0).
    pub fn record_us(&mut self, us: f64) {
        let us = if us.is_finite() {
            us.max(0.0)
        } else {
            Self::RANGE_US as f64
        };
        let bin = (us.floor() as usize).min(Self::RANGE_US);
        self.bins[bin] += 1;
        self.count += 1;
        self.sum_us += us;
        if us > self.max_us {
            self.max_us = us;
        }
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The value below which a fraction `q` of the samples lie (upper edge of its 1 µs bin).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (i, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return ((i + 1) as f64).min(self.max_us.max(i as f64));
            }
        }
        self.max_us
    }

    /// p50, p99, p99.9, max and mean.
    pub fn percentiles(&self) -> Percentiles {
        Percentiles {
            count: self.count,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us: self.max_us,
            mean_us: if self.count > 0 {
                self.sum_us / self.count as f64
            } else {
                0.0
            },
        }
    }
}

/// Set once SIGINT or SIGTERM arrived.
#[derive(Debug, Clone)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    /// Installs the handlers (a thread with a tiny tokio runtime waits for the signals).
    pub fn install() -> std::io::Result<Self> {
        let flag = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<std::io::Result<()>>();
        let f = flag.clone();
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                rt.block_on(async move {
                    use tokio::signal::unix::{SignalKind, signal};
                    let (mut int, mut term) = match (
                        signal(SignalKind::interrupt()),
                        signal(SignalKind::terminate()),
                    ) {
                        (Ok(i), Ok(t)) => (i, t),
                        (Err(e), _) | (_, Err(e)) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    let _ = ready_tx.send(Ok(()));
                    tokio::select! {
                        _ = int.recv() => {}
                        _ = term.recv() => {}
                    }
                    f.store(true, Ordering::SeqCst);
                });
            })?;
        ready_rx
            .recv()
            .map_err(|_| std::io::Error::other("signal thread ended during start-up"))??;
        Ok(Self(flag))
    }

    /// A flag no signal sets (tests, library use).
    pub fn never() -> Self {
        Self(Arc::new(AtomicBool::new(false)))
    }

    /// True once a signal arrived.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Sets the flag (as a signal would).
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

/// CPU time this process has used [s]: all its threads, also those that have already ended
/// (`CLOCK_PROCESS_CPUTIME_ID`, nanosecond resolution).
///
/// Summing `/proc/self/task/*/schedstat` instead loses the time of threads that have exited
/// and races with threads exiting while the directory is read.
pub fn cpu_time_s() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ProcessCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// CPU time the calling thread has used [s] (`CLOCK_THREAD_CPUTIME_ID`): what a loop itself
/// costs, without the time it waits or other threads run (a benchmark of the control path).
pub fn thread_cpu_time_s() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_percentiles_of_a_known_distribution() {
        let mut h = Histogram::new();
        for us in 0..1000 {
            h.record_us(f64::from(us) + 0.5);
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        assert_eq!(p.p50_us, 500.0);
        assert_eq!(p.p99_us, 990.0);
        assert_eq!(p.p999_us, 999.0);
        assert_eq!(p.max_us, 999.5);
        assert!((p.mean_us - 500.0).abs() < 1e-9);
    }

    #[test]
    fn sleep_until_is_never_early() {
        for _ in 0..20 {
            let deadline = Instant::now() + Duration::from_micros(700);
            sleep_until(deadline, DEFAULT_SPIN_MARGIN);
            assert!(Instant::now() >= deadline);
        }
    }

    #[test]
    fn cpu_time_grows_with_work() {
        // Busy work must show up as CPU time; the machine is shared, so wall time is only a cap.
        let a = cpu_time_s();
        let t = Instant::now();
        let mut x = 0u64;
        let mut b = a;
        while b - a < 0.02 && t.elapsed() < Duration::from_secs(10) {
            for _ in 0..100_000 {
                x = x.wrapping_add(std::hint::black_box(1));
            }
            b = cpu_time_s();
        }
        assert!(b - a >= 0.02, "{a} → {b} after {:?} ({x})", t.elapsed());
    }

    #[test]
    fn cpu_time_of_threads_that_have_ended_is_kept() {
        // The sum over /proc/self/task lost an exited thread's time (and CI once caught it
        // reading a task that vanished mid-scan); the process clock keeps it.
        let a = cpu_time_s();
        std::thread::spawn(|| {
            let t = Instant::now();
            // This thread's own clock, so that other tests' threads cannot do its work.
            let own = || {
                let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
                t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
            };
            let start = own();
            let mut x = 0u64;
            while own() - start < 0.02 && t.elapsed() < Duration::from_secs(10) {
                for _ in 0..100_000 {
                    x = x.wrapping_add(std::hint::black_box(1));
                }
            }
            std::hint::black_box(x);
        })
        .join()
        .unwrap();
        let b = cpu_time_s();
        assert!(
            b - a >= 0.02,
            "{a} → {b}: the ended thread's CPU time was lost"
        );
    }
}
