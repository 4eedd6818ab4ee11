//! One sample flown, both controllers, with `sil batch`'s own loop and metrics
//! ([`crate::closed_loop::simulate_with`] into a [`crate::metrics::RunAccumulator`], no
//! per-step log; position-loop flights through [`crate::report::compute_report`]); and many
//! samples on every core, in sample order out.

use crate::batch::LAWS;
use crate::closed_loop::{ClosedLoop, run_in_process, simulate_with};
use crate::metrics::{RunAccumulator, judge, lookup};
use crate::report::compute_report;
use crate::sweep::campaign::Campaign;
use crate::sweep::table::Row;
use dobc::Law;
use scenario::{METRIC_PATHS, PositionFrontEnd, Scenario};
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
        let (passed, json) = fly_and_judge(&scenario, law)?;
        metrics.push(
            METRIC_PATHS
                .iter()
                .map(|p| {
                    lookup(&json, p)
                        .and_then(serde_json::Value::as_f64)
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        );
        pass.push(passed);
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

/// Flies `scenario` with `law` and returns whether its criteria passed and its RUN object, the
/// same as `sil batch`'s report holds. An attitude-reference flight keeps no per-step log: its
/// samples go straight into a [`RunAccumulator`] (the same sums, in the same order, as the
/// report computes from a log). A position-loop flight, whose figures need the whole path, is
/// logged and reported as `sil batch` does.
pub fn fly_and_judge(scenario: &Scenario, law: Law) -> anyhow::Result<(bool, serde_json::Value)> {
    if PositionFrontEnd::for_scenario(scenario).is_some() {
        let record = run_in_process(scenario, law);
        let report = compute_report(scenario, std::slice::from_ref(&record))?;
        let json = report
            .run_json(law)
            .ok_or_else(|| anyhow::anyhow!("report without a {} run", law.name()))?;
        return Ok((report.passed(), json.clone()));
    }
    let mut acc = RunAccumulator::new(
        law,
        scenario.fault_onset_s(),
        scenario.time_of_step(scenario.steps),
        scenario.dt_s,
    );
    let closed_loop = ClosedLoop::for_scenario(scenario, law);
    let wall_s = if scenario.steps > REFERENCE_TABLE_MAX_STEPS {
        let reference = &scenario.reference;
        simulate_with(
            closed_loop,
            scenario.steps,
            |t| reference.eval(t),
            |s| acc.push(s),
        )
    } else {
        REFERENCES.with_borrow_mut(|cache| {
            let table = ReferenceTable::for_scenario(cache, scenario);
            let mut k = 0;
            simulate_with(
                closed_loop,
                scenario.steps,
                |t| {
                    // The loop asks for t_k = k dt, k = 0, 1, … in order, once each.
                    debug_assert_eq!(t.to_bits(), scenario.time_of_step(k as u64).to_bits());
                    let r = table[k];
                    k += 1;
                    r
                },
                |s| acc.push(s),
            )
        })
    };
    let (m, json) = judge(acc.finish(wall_s), law, &scenario.criteria)?;
    Ok((m.criteria.passed, json))
}

/// Longest flight whose reference is tabulated (2.4 MB per worker for a 25 s flight at 1 kHz,
/// at most ~19 MB); longer ones evaluate it at every step.
const REFERENCE_TABLE_MAX_STEPS: u64 = 200_000;

/// The reference ξ1d, ξ̇1d, ξ̈1d at every sample t_k = k dt of a flight, evaluated once and
/// flown by both controllers and by every later sample with the same reference, period and
/// length (every sample of a campaign that varies no reference key). Evaluating the paper's
/// harmonics is ~1000 instructions a step, ~40 % of the core step; a table entry is a copy.
/// The entries are the values [`scenario::Trajectory::eval`] gives at the same t_k, so the
/// flight is the same to the bit.
struct ReferenceTable {
    reference: scenario::Trajectory,
    dt_s: f64,
    values: Vec<dobc::Reference>,
}

impl ReferenceTable {
    /// The table of `scenario` in `cache`, rebuilt when it holds another reference.
    fn for_scenario<'a>(cache: &'a mut Option<Self>, scenario: &Scenario) -> &'a [dobc::Reference] {
        let n = usize::try_from(scenario.steps).map_or(usize::MAX, |n| n.saturating_add(1));
        let fits = |t: &Self| {
            t.values.len() == n
                && t.dt_s.to_bits() == scenario.dt_s.to_bits()
                && t.reference == scenario.reference
        };
        if !cache.as_ref().is_some_and(fits) {
            *cache = Some(Self {
                reference: scenario.reference.clone(),
                dt_s: scenario.dt_s,
                values: (0..=scenario.steps)
                    .map(|k| scenario.reference.eval(scenario.time_of_step(k)))
                    .collect(),
            });
        }
        cache.as_ref().map_or(&[], |t| t.values.as_slice())
    }
}

thread_local! {
    /// Each worker's last reference table.
    static REFERENCES: std::cell::RefCell<Option<ReferenceTable>> =
        const { std::cell::RefCell::new(None) };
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

#[cfg(test)]
mod tests {
    use super::*;
    use dobc::Vec4;

    /// What `sil batch` reports for `scenario` flown by `law`: the logged flight and the full
    /// report.
    fn logged(scenario: &Scenario, law: Law) -> (bool, serde_json::Value) {
        let record = run_in_process(scenario, law);
        let report = compute_report(scenario, std::slice::from_ref(&record)).unwrap();
        (report.passed(), report.run_json(law).unwrap().clone())
    }

    /// Every metric but the wall-clock ones, compared to the bit.
    fn assert_same(streamed: &serde_json::Value, logged: &serde_json::Value, what: &str) {
        for p in METRIC_PATHS {
            let (a, b) = (lookup(streamed, p), lookup(logged, p));
            let bits = |v: Option<&serde_json::Value>| v.and_then(|v| v.as_f64()).map(f64::to_bits);
            assert_eq!(bits(a), bits(b), "{what}: {p}: {a:?} against {b:?}");
        }
        assert_eq!(streamed["criteria"], logged["criteria"], "{what}: criteria");
        assert_eq!(
            streamed["saturated_steps_per_motor"], logged["saturated_steps_per_motor"],
            "{what}"
        );
    }

    /// The worker's reference table is reused only for the same reference: flights alternating
    /// between two references on one thread (the paper's, then a held one, then the paper's
    /// again) each match the logged flight to the bit.
    #[test]
    fn streamed_flights_match_the_logged_report_to_the_bit_across_reference_changes() {
        let paper = Scenario::paper();
        let mut held = Scenario::paper();
        held.reference = scenario::Trajectory::hold(Vec4::new(0.0, 0.0, 0.0, 1.0));
        // 10 s flights keep the debug-build test fast; the paper's first fault (8 s) is inside
        // them, so both windows have samples.
        held.steps = 10_000;
        let mut paper_short = paper.clone();
        paper_short.steps = 10_000;
        for (name, s) in [
            ("paper", &paper_short),
            ("held", &held),
            ("paper again", &paper_short),
        ] {
            for law in LAWS {
                let (passed, streamed) = fly_and_judge(s, law).unwrap();
                let (logged_passed, logged_json) = logged(s, law);
                assert_eq!(passed, logged_passed, "{name} {}", law.name());
                assert_same(&streamed, &logged_json, &format!("{name} {}", law.name()));
            }
        }
        // The two references differ where it shows: the held one does not track the paper's
        // attitude commands, so the runs are not the same flight.
        let (_, a) = fly_and_judge(&paper_short, Law::Dobc).unwrap();
        let (_, b) = fly_and_judge(&held, Law::Dobc).unwrap();
        assert_ne!(
            lookup(&a, "tracking.pre_fault.phi_deg.max_abs"),
            lookup(&b, "tracking.pre_fault.phi_deg.max_abs")
        );
    }
}
