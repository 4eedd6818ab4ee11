//! Flies samples of a campaign exactly as `sil sweep` flies each one (both controllers,
//! [`sil::sweep::runner::run_sample`]: the loop, the metrics and the pass criteria; no table,
//! no threads) and prints each sample's saturated steps and bits of its metrics. Made for
//! instruction counts of the sweep's per-flight work, which unlike wall times do not depend on
//! the machine's load (the `sil` binary itself does not run under valgrind: its vDSO lookup
//! faults there):
//!
//! ```sh
//! cargo build --release -p ftquad-sil --example sweep_samples
//! valgrind --tool=callgrind target/release/examples/sweep_samples campaigns/single-fault.toml 0 1 2 3
//! valgrind --tool=callgrind target/release/examples/sweep_samples campaigns/single-fault.toml
//! # instructions per flight = (A − B) / (2 × samples)        (docs/performance.md)
//! ```

use sil::sweep::campaign::Campaign;
use sil::sweep::runner::run_sample;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let Some(path) = args.next() else {
        anyhow::bail!("usage: sweep_samples CAMPAIGN.toml [I ...]");
    };
    let campaign = Campaign::load(Path::new(&path))?;
    let saturated = scenario::METRIC_PATHS
        .iter()
        .position(|p| *p == "saturated_steps")
        .ok_or_else(|| anyhow::anyhow!("no saturated_steps metric"))?;
    for a in args {
        let i: u64 = a
            .parse()
            .map_err(|e| anyhow::anyhow!("sample index {a:?}: {e}"))?;
        let (row, steps) = run_sample(&campaign, i)?;
        // A digest of every metric's bits, to compare builds without writing a table.
        let digest = row
            .metrics
            .iter()
            .flatten()
            .fold(0u64, |h, v| h.rotate_left(5) ^ v.to_bits());
        println!(
            "sample {i}: valid {} pass {:?} steps {steps} saturated {:?} digest {digest:016x}",
            row.valid,
            row.pass,
            row.metrics.iter().map(|m| m[saturated]).collect::<Vec<_>>(),
        );
    }
    Ok(())
}
