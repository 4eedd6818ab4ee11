//! One sample flown, both controllers, with `sil batch`'s own loop and report code
//! ([`crate::closed_loop::run_in_process`], [`crate::report::compute_report`]); and many
//! samples on every core, in sample order out.

use crate::batch::LAWS;
use crate::closed_loop::run_in_process;
use crate::metrics::lookup;
use crate::report::compute_report;
use crate::sweep::campaign::Campaign;
use crate::sweep::table::Row;
use scenario::{METRIC_PATHS, Scenario};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;

/// Steps flown by one valid sample (both controllers), for the timing line.
pub fn steps_of(s: &Scenario) -> u64 {
    (s.steps + 1) * LAWS.len() as u64
}

/// Flies sample `index` of `campaign` with both controllers and returns its row and the steps
/// flown. A sample whose scenario is refused is an invalid row carrying the reason.
pub fn run_sample(campaign: &Campaign, index: u64) -> anyhow::Result<(Row, u64)> {
    let invalid = |values, reason: String| Row {
        sample: index,
        valid: false,
        invalid_reason: reason,
        values,
        pass: vec![false; LAWS.len()],
        metrics: vec![vec![f64::NAN; METRIC_PATHS.len()]; LAWS.len()],
    };
    let sampled = match campaign.sample(index) {
        Ok(s) => s,
        Err(reason) => return Ok((invalid(vec![None; campaign.columns.len()], reason), 0)),
    };
    let scenario = match Scenario::from_table(&sampled.table, &campaign.sample_origin(index)) {
        Ok(s) => s,
        Err(e) => return Ok((invalid(sampled.values, e.to_string()), 0)),
    };
    let mut pass = Vec::with_capacity(LAWS.len());
    let mut metrics = Vec::with_capacity(LAWS.len());
    for &law in &LAWS {
        // One record at a time: the per-step log of a run is dropped once its metrics are out.
        let record = run_in_process(&scenario, law);
        let report = compute_report(&scenario, std::slice::from_ref(&record))?;
        let json = report
            .run_json(law)
            .ok_or_else(|| anyhow::anyhow!("report without a {} run", law.name()))?;
        metrics.push(
            METRIC_PATHS
                .iter()
                .map(|p| {
                    lookup(json, p)
                        .and_then(serde_json::Value::as_f64)
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        );
        pass.push(report.passed());
    }
    Ok((
        Row {
            sample: index,
            valid: true,
            invalid_reason: String::new(),
            values: sampled.values,
            pass,
            metrics,
        },
        steps_of(&scenario),
    ))
}

/// What [`run_range`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RangeOutcome {
    /// Rows handed to the sink (samples `first .. first + done`).
    pub done: u64,
    /// Control steps flown.
    pub steps: u64,
}

/// Flies samples `first..end` on `threads` threads and hands the rows to `sink` in sample
/// order. Workers take the next index from a shared counter, so the rows waiting for an
/// earlier one are at most about one per thread: memory does not grow with the range.
/// `stop()` true ends it early: no new sample starts, those in flight finish, and the rows
/// handed out are exactly `first .. first + done`.
pub fn run_range(
    campaign: &Campaign,
    first: u64,
    end: u64,
    threads: usize,
    stop: &(dyn Fn() -> bool + Sync),
    mut sink: impl FnMut(Row) -> anyhow::Result<()>,
) -> anyhow::Result<RangeOutcome> {
    let next = AtomicU64::new(first);
    let failed = AtomicBool::new(false);
    let (tx, rx) = mpsc::sync_channel::<anyhow::Result<(Row, u64)>>(threads * 4);
    let mut outcome = RangeOutcome { done: 0, steps: 0 };
    let mut error = None;
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            let tx = tx.clone();
            let (next, failed) = (&next, &failed);
            scope.spawn(move || {
                loop {
                    if stop() || failed.load(Ordering::Relaxed) {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= end {
                        break;
                    }
                    if tx.send(run_sample(campaign, i)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<u64, Row> = BTreeMap::new();
        let mut want = first;
        for result in rx {
            match result {
                Ok((row, steps)) => {
                    outcome.steps += steps;
                    pending.insert(row.sample, row);
                    while let Some(row) = pending.remove(&want) {
                        if error.is_none() {
                            if let Err(e) = sink(row) {
                                failed.store(true, Ordering::Relaxed);
                                error = Some(e);
                            }
                        }
                        want += 1;
                        outcome.done += 1;
                    }
                }
                Err(e) => {
                    failed.store(true, Ordering::Relaxed);
                    error.get_or_insert(e);
                }
            }
        }
    });
    match error {
        Some(e) => Err(e),
        None => Ok(outcome),
    }
}
