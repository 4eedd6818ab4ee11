//! The run report: `metrics.json`, one `steps.csv` per run, Figs. 2–6 (PNG and SVG), and the side-by-side
//! table, all computed from [`RunRecord`]s, whichever way they were produced (in one process,
//! or joined from the two processes' logs).
//!
//! Layout of the report directory:
//!
//! ```text
//! DIR/metrics.json                 {"scenario", "dt_s", "t_end_s", "fault_onset_s", "runs": {LAW: RUN}, ...}
//! DIR/<law>/steps.csv              one row per sample (columns: crate::steps_csv)
//! DIR/fig2_fault_estimates.png     ΔF and ΔF̂ per motor
//! DIR/fig3_tracking.png            φ, θ, ψ [deg], h [m] against the reference
//! DIR/fig4_forces.png              F1 … F4
//! DIR/fig5_tracking_errors.png     e = ξ1 − ξ1d per axis
//! DIR/fig6_fault_onsets.png        ΔF and ΔF̂ zoomed on each onset
//! DIR/fig*.svg                     the same figures as SVG
//! ```

use crate::metrics::{self, CriteriaOutcome, CriterionFailure, RunMetrics};
use crate::plots;
use crate::record::RunRecord;
use crate::steps_csv;
use anyhow::Context;
use dobc::Law;
use scenario::Scenario;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The name of the metrics file in a report directory.
pub const METRICS_FILE: &str = "metrics.json";
/// The name of each run's per-step log, in `DIR/<law>/`.
pub const STEPS_FILE: &str = "steps.csv";

/// A computed report.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Scenario name.
    pub scenario: String,
    /// First fault onset [s], the end of the pre-fault window.
    pub fault_onset_s: Option<f64>,
    /// Per-run metrics, in the order of the records, criteria evaluated.
    pub runs: Vec<RunMetrics>,
    /// The whole `metrics.json` document.
    pub json: Value,
    /// The directory written ([`write_report`]); `None` for [`compute_report`].
    pub out_dir: Option<PathBuf>,
    /// Files written, `metrics.json` first.
    pub files: Vec<PathBuf>,
}

impl Report {
    /// True when every criterion of every run passed.
    pub fn passed(&self) -> bool {
        self.runs.iter().all(|r| r.criteria.passed)
    }

    /// Every failed criterion, across runs.
    pub fn failures(&self) -> impl Iterator<Item = &CriterionFailure> {
        self.runs.iter().flat_map(|r| r.criteria.failures.iter())
    }

    /// The metrics of the run flown by `law`.
    pub fn run(&self, law: Law) -> Option<&RunMetrics> {
        self.runs.iter().find(|r| r.law == law.name())
    }

    /// The RUN object of `law` in `metrics.json`.
    pub fn run_json(&self, law: Law) -> Option<&Value> {
        self.json.get("runs").and_then(|r| r.get(law.name()))
    }
}

/// Computes the report of `runs` on `scenario` (metrics and criteria) without writing files.
pub fn compute_report(scenario: &Scenario, runs: &[RunRecord]) -> anyhow::Result<Report> {
    let onset = scenario.fault_onset_s();
    let mut run_metrics = Vec::with_capacity(runs.len());
    let mut runs_json = serde_json::Map::new();
    for record in runs {
        let mut m = metrics::run_metrics(record, onset, scenario.dt_s);
        let waypoints = match &scenario.horizontal {
            scenario::Horizontal::Waypoints(w) => Some(w.as_slice()),
            _ => None,
        };
        m.position = metrics::position_metrics(record, onset, waypoints);
        if let (Some(l), Some(t)) = (scenario.recovery_landing, onset) {
            m.recovery = Some(crate::recovery_metrics::recovery_metrics(record, t, l.at_s));
        }
        let (m, value) =
            metrics::judge(m, record.law, &scenario.criteria).context("serialising run metrics")?;
        runs_json.insert(record.law.name().to_string(), value);
        run_metrics.push(m);
    }
    let failures: Vec<&CriterionFailure> = run_metrics
        .iter()
        .flat_map(|r| r.criteria.failures.iter())
        .collect();
    let checked: usize = run_metrics.iter().map(|r| r.criteria.checked).sum();
    let onsets: Vec<f64> = scenario.faults.events().iter().map(|e| e.start_s).collect();
    let json = json!({
        "scenario": scenario.name,
        "description": scenario.description,
        "origin": scenario.origin,
        "dt_s": scenario.dt_s,
        "rate_hz": scenario.rate_hz,
        "t_end_s": scenario.duration_s,
        "steps": scenario.steps,
        "fault_onset_s": onset,
        "fault_onsets_s": onsets,
        "runs": runs_json,
        "criteria": {"passed": failures.is_empty(), "checked": checked, "failures": failures},
    });
    Ok(Report {
        scenario: scenario.name.clone(),
        fault_onset_s: onset,
        runs: run_metrics,
        json,
        out_dir: None,
        files: Vec::new(),
    })
}

/// Computes the report of `runs` on `scenario` and writes it into `out` (created if needed):
/// `metrics.json`, `<law>/steps.csv` per run, and the PNG figures.
pub fn write_report(out: &Path, scenario: &Scenario, runs: &[RunRecord]) -> anyhow::Result<Report> {
    write_report_with(out, scenario, runs, true)
}

/// [`write_report`], with `<law>/steps.csv` only when `steps_csv`.
pub fn write_report_with(
    out: &Path,
    scenario: &Scenario,
    runs: &[RunRecord],
    steps_csv: bool,
) -> anyhow::Result<Report> {
    let mut report = compute_report(scenario, runs)?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating report directory {}", out.display()))?;
    let metrics_path = out.join(METRICS_FILE);
    let text = serde_json::to_string_pretty(&report.json).context("serialising metrics.json")?;
    std::fs::write(&metrics_path, text + "\n")
        .with_context(|| format!("writing {}", metrics_path.display()))?;
    report.files.push(metrics_path);
    for record in runs.iter().filter(|_| steps_csv) {
        let dir = out.join(record.law.name());
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(STEPS_FILE);
        steps_csv::write_steps_file(&path, &record.samples)?;
        report.files.push(path);
    }
    let onsets = plots::Onset::of_faults(scenario.faults.events());
    report.files.extend(
        plots::write_figures(out, &scenario.name, runs, &onsets).context("drawing figures")?,
    );
    report.out_dir = Some(out.to_path_buf());
    Ok(report)
}

fn num(v: f64) -> String {
    if !v.is_finite() {
        "—".to_string()
    } else if v != 0.0 && v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

fn criteria_cell(c: &CriteriaOutcome) -> String {
    match (c.checked, c.failures.len()) {
        (0, _) => "no criteria".to_string(),
        (n, 0) => format!("PASS ({n})"),
        (n, f) => format!("FAIL ({f} of {n})"),
    }
}

/// The side-by-side table of the report's runs, as text.
pub fn format_table(report: &Report) -> String {
    let mut rows: Vec<(String, Vec<String>)> = Vec::new();
    let mut add = |label: String, cell: &dyn Fn(&RunMetrics) -> String| {
        rows.push((label, report.runs.iter().map(cell).collect()))
    };
    let axes: [(&str, &str, usize); 4] = [
        ("φ", "deg", 0),
        ("θ", "deg", 1),
        ("ψ", "deg", 2),
        ("h", "m", 3),
    ];
    let stats = |a: &metrics::AxisStats, i: usize| [a.phi_deg, a.theta_deg, a.psi_deg, a.h_m][i];
    for (window, post) in [("pre-fault", false), ("post-fault", true)] {
        let pick = |m: &RunMetrics| {
            if post {
                m.tracking.post_fault
            } else {
                m.tracking.pre_fault
            }
        };
        for (name, unit, i) in axes {
            add(format!("{window} RMS e_{name} [{unit}]"), &|m| {
                num(stats(&pick(m), i).rms)
            });
            add(format!("{window} max |e_{name}| [{unit}]"), &|m| {
                num(stats(&pick(m), i).max_abs)
            });
        }
    }
    for (name, unit, i) in axes {
        add(format!("final 2 s mean e_{name} [{unit}]"), &|m| {
            let a = &m.tracking.final_2s_mean;
            num([a.phi_deg, a.theta_deg, a.psi_deg, a.h_m][i])
        });
    }
    for i in 0..4 {
        add(
            format!("post-fault RMS estimate error, motor {} [N]", i + 1),
            &|m| num(m.fault_estimate.post_fault.rms_n[i]),
        );
    }
    for i in 0..4 {
        add(format!("F{} min / max [N]", i + 1), &|m| {
            format!("{} / {}", num(m.force_n.min[i]), num(m.force_n.max[i]))
        });
    }
    if report.runs.iter().any(|m| m.position.is_some()) {
        let pos = |m: &RunMetrics, post: bool, rms: bool| {
            m.position.as_ref().map_or(f64::NAN, |p| {
                let w = if post { p.post_fault } else { p.pre_fault };
                if rms {
                    w.horizontal_error_m.rms
                } else {
                    w.horizontal_error_m.max_abs
                }
            })
        };
        for (window, post) in [("pre-fault", false), ("post-fault", true)] {
            add(format!("{window} RMS horizontal error [m]"), &|m| {
                num(pos(m, post, true))
            });
            add(format!("{window} max horizontal error [m]"), &|m| {
                num(pos(m, post, false))
            });
        }
        if report
            .runs
            .iter()
            .any(|m| m.position.as_ref().is_some_and(|p| p.mission.is_some()))
        {
            let mission = |m: &RunMetrics| m.position.as_ref().and_then(|p| p.mission.clone());
            add("cross-track RMS / max [m]".to_string(), &|m| {
                mission(m).map_or("—".into(), |x| {
                    format!(
                        "{} / {}",
                        num(x.cross_track_m.rms),
                        num(x.cross_track_m.max_abs)
                    )
                })
            });
            add("waypoints reached".to_string(), &|m| {
                mission(m).map_or("—".into(), |x| {
                    format!("{} of {}", x.waypoints_reached, x.waypoints_total)
                })
            });
            add("mission complete at [s]".to_string(), &|m| {
                mission(m).map_or("—".into(), |x| x.complete_s.map_or("no".into(), num))
            });
        }
    }
    add("saturated steps".to_string(), &|m| {
        m.saturated_steps.to_string()
    });
    add("steps per second (wall clock)".to_string(), &|m| {
        format!("{:.3e}", m.perf.steps_per_s)
    });
    add("criteria".to_string(), &|m| criteria_cell(&m.criteria));

    let label_width = rows
        .iter()
        .map(|(l, _)| l.chars().count())
        .max()
        .unwrap_or(0)
        + 2;
    const COL: usize = 20;
    let mut out = format!("scenario: {}\n{:<label_width$}", report.scenario, "");
    for r in &report.runs {
        out += &format!("{:>COL$}", r.law);
    }
    out.push('\n');
    for (label, cells) in &rows {
        out += &format!("{label:<label_width$}");
        for c in cells {
            out += &format!("{c:>COL$}");
        }
        out.push('\n');
    }
    out
}

/// Prints [`format_table`] to standard output.
pub fn print_table(report: &Report) {
    print!("{}", format_table(report));
}
