//! Runs N core closed-loop steps of the paper scenario (paper plant RK4 + observer + DOBC law),
//! from t = 18 s where all three faults act, and prints the wall time per step. Made for
//! instruction counts, which unlike criterion's times do not depend on the machine's load:
//!
//! ```sh
//! cargo build --release -p ftquad-sil --example core_steps
//! valgrind --tool=callgrind target/release/examples/core_steps 200000   # I refs: A
//! valgrind --tool=callgrind target/release/examples/core_steps 0        # I refs: B (set-up)
//! # instructions per core step = (A − B) / 200000       (docs/performance.md)
//! ```

use dobc::{Dobc, Law};
use plant::{PaperPlant, Plant};
use scenario::Scenario;
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let n: u64 = match std::env::args().nth(1).map(|s| s.parse()) {
        None => 1_000_000,
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            eprintln!("usage: core_steps [N]: N must be a step count ({e})");
            std::process::exit(2);
        }
    };
    let scenario = Scenario::paper();
    let mut plant = PaperPlant::new(scenario.model, scenario.initial, scenario.faults.clone());
    let mut ctl = Dobc::new(
        scenario.model,
        scenario.gains,
        Law::Dobc,
        scenario.dt_s,
        &scenario.initial,
    );
    for k in 0..18_000 {
        let r = scenario.reference.eval(scenario.time_of_step(k));
        let f = ctl.step(plant.state(), &r).force_n;
        plant.step(scenario.dt_s, &f);
    }
    // The same held reference as the criterion benchmark `core step`.
    let reference = scenario.reference.eval(plant.time_s());
    let start = Instant::now();
    for _ in 0..n {
        let status = ctl.step(plant.state(), black_box(&reference));
        plant.step(black_box(scenario.dt_s), &status.force_n);
        black_box(status.force_n);
    }
    let wall = start.elapsed();
    if n > 0 {
        println!(
            "{n} core steps: {:.1} ns per step ({:.2} M steps/s)",
            wall.as_nanos() as f64 / n as f64,
            n as f64 / wall.as_secs_f64() / 1e6
        );
    }
}
