//! Start-up shared by the `autopilot` and `plant-sim` binaries: what a child of `sil` must do
//! before anything else (die with its parent, pin itself to a CPU), the SIGINT/SIGTERM flag, and
//! the error line printed on failure.
//!
//! `sil` cannot run code in a child between `fork` and `exec` (`pre_exec` is `unsafe`, and the
//! workspace denies `unsafe_code`), so it asks through the environment and the child does it
//! first thing in `main`, with safe syscall wrappers (`rustix`):
//! - [`PARENT_PID_ENV`]: `PR_SET_PDEATHSIG` = SIGTERM, so the child stops (through its
//!   [`Shutdown`] flag, flushing its logs) when `sil` dies, however it dies (SIGKILL included).
//!   The PID names the parent that asked: if it is already gone when the child gets there, the
//!   child stops at once. Linux sends the signal when the *thread* that spawned the child
//!   ends, so `sil` spawns children from a thread that outlives them (it waits for them).
//! - [`CPU_ENV`]: `sched_setaffinity` to that one CPU, an error if the kernel refuses.

use crate::Shutdown;
use std::process::ExitCode;

/// Set by `sil` to its own PID: the child dies with it.
pub const PARENT_PID_ENV: &str = "FTQUAD_PARENT_PID";
/// Set by `sil` to a CPU index: the child pins itself (and the threads it starts) to it.
pub const CPU_ENV: &str = "FTQUAD_CPU";

/// The line the autopilot prints on stdout once its sim and GCS links are open, just before its
/// loop starts: what `sil up` waits for before it says the vehicle is ready.
pub const AUTOPILOT_READY_LINE: &str = "autopilot: ready";

/// What went wrong while starting.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// An environment variable `sil` sets had a value that is not a number.
    #[error("{name}={value}: expected a non-negative integer")]
    BadEnv {
        /// The variable.
        name: &'static str,
        /// Its value.
        value: String,
    },
    /// The kernel refused a request.
    #[error("{what}: {source}")]
    Sys {
        /// What was asked.
        what: String,
        /// The error.
        source: std::io::Error,
    },
}

fn env_number(name: &'static str) -> Result<Option<u32>, StartError> {
    match std::env::var(name) {
        Err(_) => Ok(None),
        Ok(value) => value
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| StartError::BadEnv { name, value }),
    }
}

/// Pins the calling thread (and so every thread it starts afterwards) to `cpu`.
pub fn pin_to_cpu(cpu: usize) -> Result<(), StartError> {
    let mut set = rustix::thread::CpuSet::new();
    if cpu >= rustix::thread::CpuSet::MAX_CPU {
        return Err(StartError::Sys {
            what: format!("pinning to CPU {cpu}"),
            source: std::io::Error::from(std::io::ErrorKind::InvalidInput),
        });
    }
    set.set(cpu);
    rustix::thread::sched_setaffinity(None, &set).map_err(|e| StartError::Sys {
        what: format!(
            "pinning to CPU {cpu} (this machine has CPUs 0..{})",
            available_cpus().saturating_sub(1)
        ),
        source: e.into(),
    })
}

/// How many CPUs this process may run on.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Does what `sil` asked through [`PARENT_PID_ENV`] and [`CPU_ENV`], then installs the
/// SIGINT/SIGTERM flag. Call it first in `main`. Returns the flag; it is already set when the
/// parent that asked is gone.
pub fn start() -> Result<Shutdown, StartError> {
    let parent = env_number(PARENT_PID_ENV)?;
    if parent.is_some() {
        rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM))
            .map_err(|e| StartError::Sys {
                what: "asking to die with the parent (PR_SET_PDEATHSIG)".into(),
                source: e.into(),
            })?;
    }
    if let Some(cpu) = env_number(CPU_ENV)? {
        pin_to_cpu(cpu as usize)?;
    }
    let shutdown = Shutdown::install().map_err(|e| StartError::Sys {
        what: "installing the SIGINT/SIGTERM handlers".into(),
        source: e,
    })?;
    // The parent may have died before the death signal was asked for: then no signal comes.
    let ppid = rustix::process::getppid().map_or(0, |p| p.as_raw_nonzero().get() as u32);
    if parent.is_some_and(|p| p != ppid) {
        shutdown.request();
    }
    Ok(shutdown)
}

/// The whole `main` of a binary named `name`: [`start`], then `run` with the flag; an error
/// from either is printed as `NAME: error: …` (with its causes) and exits 1.
pub fn main<E: std::fmt::Display>(
    name: &str,
    run: impl FnOnce(&Shutdown) -> Result<ExitCode, E>,
) -> ExitCode {
    let result = match start() {
        Ok(shutdown) => run(&shutdown).map_err(|e| format!("{e:#}")),
        Err(e) => Err(e.to_string()),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{name}: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A command-line duration in seconds: finite and ≥ 0, else an error naming the flag.
pub fn seconds_arg(flag: &str, v: f64) -> Result<std::time::Duration, String> {
    if v.is_finite() && v >= 0.0 {
        Ok(std::time::Duration::from_secs_f64(v))
    } else {
        Err(format!("--{flag} must be a finite number ≥ 0, got {v}"))
    }
}
