//! # ftquad-reliability — the reliability tests across processes, and what they share
//!
//! The tests (`tests/`) run the real binaries (`plant-sim`, `autopilot`, `sil`, `netem`) on free
//! loopback ports and check what `docs/reliability.md` claims: link faults through
//! [`netem`], hostile input, floods, MAVLink 2 signing, durable state, failsafes. Binaries come
//! from `$FTQUAD_BIN_DIR` or the target directory the tests were built into (`scripts/test`
//! builds every binary first).
//!
//! - [`procs`]: the binaries, a guard that stops a process by its PID whatever happens.
//! - [`gcs`]: a small ground station over the autopilot's `udpout:` GCS link.
//! - [`logs`]: reading the flight and truth logs (CSV).
//! - [`hostile`]: the message-handling path fed with arbitrary bytes (the fuzz target in
//!   `fuzz/`, the deterministic proptest in CI, the flood test).
//! - [`scenarios`]: scenario files the tests fly.
//! - [`vehicle`]: the serving plant and the autopilot on the ground most tests start.

pub mod gcs;
pub mod hostile;
pub mod logs;
pub mod procs;
pub mod scenarios;
pub mod vehicle;

/// True when the long variants are asked for (`FTQUAD_SLOW=1`, see `scripts/test`).
pub fn slow() -> bool {
    std::env::var("FTQUAD_SLOW").is_ok_and(|v| v == "1")
}
