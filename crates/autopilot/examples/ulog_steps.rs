//! Logs N control steps of `flight.ulg` into `io::sink` (encoding and buffering only), for an
//! instruction count that does not depend on the machine's load:
//!
//! ```sh
//! cargo build --release -p ftquad-autopilot --example ulog_steps
//! valgrind --tool=callgrind target/release/examples/ulog_steps 100000   # minus N = 0, / N
//! ```
use dobc::kinematics::RigidState;

#[path = "../benches/common/mod.rs"]
mod common;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(100_000);
    let mut log = common::paper_log(std::io::sink());
    let mut step = common::sample_step();
    let mode = common::sample_mode();
    let state = RigidState::default();
    for k in 0..n {
        step.t_s = k as f64 * 1e-3;
        log.step(
            std::hint::black_box(&step),
            &state,
            k * 1000,
            mode,
            [false; 4],
        )
        .unwrap();
    }
    log.flush().unwrap();
}
