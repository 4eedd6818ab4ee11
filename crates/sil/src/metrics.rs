//! The numbers of a run report, computed from a [`RunRecord`]: the RUN object of
//! `metrics.json` (shape fixed by the cross-crate contract, more keys welcome), and the pass
//! criteria evaluated on it by dotted path.
//!
//! Windows over the logged samples t_k = k dt, k = 0 … N: `pre_fault` is t < first fault
//! onset, `post_fault` the rest (with no fault, every sample is pre-fault and the post-fault
//! statistics are `null`). Tracking error e = ξ1 − ξ1d on the true state, angles in degrees,
//! h in metres. Fault-estimation error ΔF − ΔF̂ per motor.

use crate::record::{RunRecord, Sample};
use dobc::Vec4;
use scenario::Criterion;
use serde::Serialize;
use serde_json::Value;

/// RMS and largest magnitude of a signal over a window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Root mean square (NaN, written `null`, over an empty window).
    pub rms: f64,
    /// Largest |value| (NaN, written `null`, over an empty window).
    pub max_abs: f64,
}

impl Stats {
    fn of(values: impl Iterator<Item = f64>) -> Self {
        let mut acc = StatsAcc::EMPTY;
        values.for_each(|v| acc.push(v));
        acc.stats()
    }
}

/// The running sums behind one [`Stats`], added to one value at a time in sample order (the
/// same arithmetic in the same order whether the values come from a log or from a flight).
#[derive(Debug, Clone, Copy, PartialEq)]
struct StatsAcc {
    n: usize,
    sq: f64,
    max: f64,
}

impl StatsAcc {
    const EMPTY: Self = Self {
        n: 0,
        sq: 0.0,
        max: 0.0,
    };

    #[inline]
    fn push(&mut self, v: f64) {
        self.n += 1;
        self.sq += v * v;
        self.max = self.max.max(v.abs());
    }

    fn stats(&self) -> Stats {
        if self.n == 0 {
            Stats {
                rms: f64::NAN,
                max_abs: f64::NAN,
            }
        } else {
            Stats {
                rms: (self.sq / self.n as f64).sqrt(),
                max_abs: self.max,
            }
        }
    }
}

/// Per-axis statistics of the tracking error: angles in degrees, h in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisStats {
    /// Roll error [deg].
    pub phi_deg: Stats,
    /// Pitch error [deg].
    pub theta_deg: Stats,
    /// Yaw error [deg].
    pub psi_deg: Stats,
    /// Altitude error [m].
    pub h_m: Stats,
}

/// Per-axis mean tracking error: angles in degrees, h in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisMean {
    /// Roll [deg].
    pub phi_deg: f64,
    /// Pitch [deg].
    pub theta_deg: f64,
    /// Yaw [deg].
    pub psi_deg: f64,
    /// Altitude [m].
    pub h_m: f64,
}

/// Tracking-error statistics over the report's windows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tracking {
    /// t < first fault onset.
    pub pre_fault: AxisStats,
    /// t ≥ first fault onset.
    pub post_fault: AxisStats,
    /// Mean error over the last 2 s (t ≥ t_end − 2 s).
    pub final_2s_mean: AxisMean,
}

/// Per-motor statistics of the fault-estimation error ΔF − ΔF̂ over one window [N].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EstimateStats {
    /// RMS per motor [N].
    pub rms_n: [f64; 4],
    /// Largest |ΔF − ΔF̂| per motor [N].
    pub max_abs_n: [f64; 4],
}

/// Fault-estimation error statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultEstimate {
    /// t < first fault onset: the observer's error with no fault (discretisation only).
    pub pre_fault: EstimateStats,
    /// t ≥ first fault onset.
    pub post_fault: EstimateStats,
}

/// Range of the commanded (limited) rotor forces over the run [N].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ForceRange {
    /// Smallest commanded force per motor [N].
    pub min: [f64; 4],
    /// Largest commanded force per motor [N].
    pub max: [f64; 4],
}

/// One failed pass criterion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriterionFailure {
    /// The run it applies to ("dobc", "backstepping").
    pub controller: String,
    /// Dotted path into the RUN object.
    pub metric: String,
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Upper bound, if any.
    pub max: Option<f64>,
    /// The value found (`None` when the path does not lead to a number).
    pub value: Option<f64>,
}

impl std::fmt::Display for CriterionFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let bound = match (self.min, self.max) {
            (Some(lo), Some(hi)) => format!("in [{lo}, {hi}]"),
            (Some(lo), None) => format!("≥ {lo}"),
            (None, Some(hi)) => format!("≤ {hi}"),
            (None, None) => "a number".to_string(),
        };
        match self.value {
            Some(v) => write!(
                f,
                "{}: {} = {v}, required {bound}",
                self.controller, self.metric
            ),
            None => write!(
                f,
                "{}: {} has no numeric value, required {bound}",
                self.controller, self.metric
            ),
        }
    }
}

/// Outcome of the criteria that apply to one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriteriaOutcome {
    /// No criterion failed.
    pub passed: bool,
    /// Number of criteria that applied to this run.
    pub checked: usize,
    /// The failed ones.
    pub failures: Vec<CriterionFailure>,
}

/// Wall-clock performance of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Perf {
    /// Wall time of the loop, logging included [s] (0 for a record read back from a log).
    pub wall_s: f64,
    /// Control steps (samples) per second of wall time.
    pub steps_per_s: f64,
}

/// The RUN object of `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunMetrics {
    /// The law that flew ("dobc", "backstepping").
    pub law: String,
    /// Number of logged samples (N + 1).
    pub samples: usize,
    /// Tracking errors.
    pub tracking: Tracking,
    /// Fault-estimation errors.
    pub fault_estimate: FaultEstimate,
    /// Commanded force range.
    pub force_n: ForceRange,
    /// Samples at which at least one motor was limited.
    pub saturated_steps: usize,
    /// Samples at which each motor was limited.
    pub saturated_steps_per_motor: [usize; 4],
    /// Pass criteria that apply to this run.
    pub criteria: CriteriaOutcome,
    /// Wall-clock performance.
    pub perf: Perf,
    /// Horizontal position and mission figures, only for runs that flew the position loop
    /// (absent from `metrics.json` otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<PositionMetrics>,
    /// Lost-rotor recovery figures, only for scenarios with `[recovery]` and a fault.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recovery: Option<crate::recovery_metrics::RecoveryMetrics>,
}

/// Horizontal position error |p − p_r| over one window [m].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HorizontalWindow {
    /// RMS and largest |p − p_r| [m].
    pub horizontal_error_m: Stats,
}

/// One waypoint's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WaypointOutcome {
    /// Time it was reached [s] (`null`: never).
    pub reached_s: Option<f64>,
    /// Horizontal distance from it when reached [m] (≤ its acceptance radius).
    pub distance_at_reach_m: Option<f64>,
    /// Its acceptance radius [m].
    pub acceptance_radius_m: f64,
    /// Closest the vehicle came to it over the run [m].
    pub closest_m: f64,
}

/// Waypoint mission figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionMetrics {
    /// Number of waypoints.
    pub waypoints_total: usize,
    /// Number reached inside their acceptance radius.
    pub waypoints_reached: usize,
    /// 1 when every waypoint was reached and held, else 0.
    pub complete: u8,
    /// Time the last hold ended [s] (`null`: not complete).
    pub complete_s: Option<f64>,
    /// Distance from each leg's straight line while the leg is flown [m].
    pub cross_track_m: Stats,
    /// The same after the first fault onset [m].
    pub post_fault_cross_track_m: Stats,
    /// Per waypoint, in order.
    pub waypoints: Vec<WaypointOutcome>,
}

/// Horizontal position figures of a run that flew the position loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PositionMetrics {
    /// t < first fault onset.
    pub pre_fault: HorizontalWindow,
    /// t ≥ first fault onset.
    pub post_fault: HorizontalWindow,
    /// Samples at which the loop projected its acceleration onto the tilt limit.
    pub tilt_limited_steps: usize,
    /// Waypoint runs only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionMetrics>,
}

/// The position figures of `record` (`None` when it has no position samples), with
/// `waypoints` the scenario's waypoints when it flew them.
pub fn position_metrics(
    record: &RunRecord,
    fault_onset_s: Option<f64>,
    waypoints: Option<&[fcs::waypoints::Waypoint]>,
) -> Option<PositionMetrics> {
    let p = &record.position;
    if p.is_empty() {
        return None;
    }
    let onset = fault_onset_s.unwrap_or(f64::INFINITY);
    let window = |post: bool| HorizontalWindow {
        horizontal_error_m: Stats::of(
            p.iter()
                .filter(|s| (s.t_s >= onset) == post)
                .map(|s| s.horizontal_error_m()),
        ),
    };
    let mission = waypoints.map(|wps| {
        let outcomes: Vec<WaypointOutcome> = wps
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let dist = |s: &crate::record::PositionSample| {
                    (s.pos_ne_m[0] - w.pos_ne_m[0]).hypot(s.pos_ne_m[1] - w.pos_ne_m[1])
                };
                let at = p.iter().find(|s| s.reached == Some(i));
                WaypointOutcome {
                    reached_s: at.map(|s| s.t_s),
                    distance_at_reach_m: at.map(dist),
                    acceptance_radius_m: w.acceptance_radius_m,
                    closest_m: p.iter().map(dist).fold(f64::INFINITY, f64::min),
                }
            })
            .collect();
        let reached = outcomes
            .iter()
            .filter(|o| {
                o.distance_at_reach_m
                    .is_some_and(|d| d <= o.acceptance_radius_m)
            })
            .count();
        let complete_s = p.iter().find(|s| s.complete).map(|s| s.t_s);
        MissionMetrics {
            waypoints_total: wps.len(),
            waypoints_reached: reached,
            complete: u8::from(complete_s.is_some()),
            complete_s,
            cross_track_m: Stats::of(p.iter().filter_map(|s| s.cross_track_m)),
            post_fault_cross_track_m: Stats::of(
                p.iter()
                    .filter(|s| s.t_s >= onset)
                    .filter_map(|s| s.cross_track_m),
            ),
            waypoints: outcomes,
        }
    });
    Some(PositionMetrics {
        pre_fault: window(false),
        post_fault: window(true),
        tilt_limited_steps: p.iter().filter(|s| s.tilt_limited).count(),
        mission,
    })
}

/// Converts a tracking error (rad, rad, rad, m) to report units (deg, deg, deg, m).
fn to_report_units(e: &Vec4) -> Vec4 {
    Vec4::new(
        e[0].to_degrees(),
        e[1].to_degrees(),
        e[2].to_degrees(),
        e[3],
    )
}

/// The RUN object's numbers computed one sample at a time, in sample order, so a flight can
/// be judged without keeping its per-step log (what `sil sweep` does: ~11 MB less to write and
/// read back per 25 s flight). [`run_metrics`] feeds a whole record through the same sums, so
/// both give the same bits.
#[derive(Debug, Clone)]
pub struct RunAccumulator {
    law: dobc::Law,
    onset_s: f64,
    /// Start of the final-2 s window.
    final_from_s: f64,
    /// Per window (pre-fault, post-fault) and axis: tracking error in report units.
    tracking: [[StatsAcc; 4]; 2],
    /// Per window and motor: ΔF − ΔF̂.
    estimate: [[StatsAcc; 4]; 2],
    final_sum: Vec4,
    final_n: usize,
    force: ForceRange,
    saturated_steps: usize,
    saturated_steps_per_motor: [usize; 4],
    samples: usize,
}

impl RunAccumulator {
    /// Sums for a run of `law` whose first fault starts at `fault_onset_s` (`None`: no fault),
    /// whose last sample is at `t_end_s`, sampled every `dt_s`.
    pub fn new(law: dobc::Law, fault_onset_s: Option<f64>, t_end_s: f64, dt_s: f64) -> Self {
        Self {
            law,
            onset_s: fault_onset_s.unwrap_or(f64::INFINITY),
            // Last 2 s, with half a period of slack so that t_k = k dt rounding cannot drop a
            // sample.
            final_from_s: t_end_s - 2.0 - 0.5 * dt_s,
            tracking: [[StatsAcc::EMPTY; 4]; 2],
            estimate: [[StatsAcc::EMPTY; 4]; 2],
            final_sum: Vec4::zeros(),
            final_n: 0,
            force: ForceRange {
                min: [f64::INFINITY; 4],
                max: [f64::NEG_INFINITY; 4],
            },
            saturated_steps: 0,
            saturated_steps_per_motor: [0; 4],
            samples: 0,
        }
    }

    /// Adds the next sample (samples must come in time order).
    #[inline]
    pub fn push(&mut self, s: &Sample) {
        self.samples += 1;
        let e = to_report_units(&s.tracking_error());
        // A sample is pre-fault when t < onset, post-fault when t ≥ onset (a NaN time is in
        // neither window, as the filters of the log-based computation had it).
        let window = if s.t_s < self.onset_s {
            Some(0)
        } else if s.t_s >= self.onset_s {
            Some(1)
        } else {
            None
        };
        if let Some(w) = window {
            let de = s.estimate_error_n();
            for i in 0..4 {
                self.tracking[w][i].push(e[i]);
                self.estimate[w][i].push(de[i]);
            }
        }
        if s.t_s >= self.final_from_s {
            self.final_sum += e;
            self.final_n += 1;
        }
        for i in 0..4 {
            self.force.min[i] = self.force.min[i].min(s.force_n[i]);
            self.force.max[i] = self.force.max[i].max(s.force_n[i]);
            self.saturated_steps_per_motor[i] += usize::from(s.saturated[i]);
        }
        self.saturated_steps += usize::from(s.any_saturated());
    }

    /// The RUN object of the samples pushed, with the loop's wall time `wall_s` (criteria
    /// outcome empty, no position figures: see [`run_metrics`]).
    pub fn finish(&self, wall_s: f64) -> RunMetrics {
        let axes = |a: &[StatsAcc; 4]| AxisStats {
            phi_deg: a[0].stats(),
            theta_deg: a[1].stats(),
            psi_deg: a[2].stats(),
            h_m: a[3].stats(),
        };
        let estimate = |a: &[StatsAcc; 4]| {
            let stats = a.map(|s| s.stats());
            EstimateStats {
                rms_n: stats.map(|s| s.rms),
                max_abs_n: stats.map(|s| s.max_abs),
            }
        };
        let mean = if self.final_n == 0 {
            Vec4::repeat(f64::NAN)
        } else {
            self.final_sum / self.final_n as f64
        };
        RunMetrics {
            law: self.law.name().to_string(),
            samples: self.samples,
            tracking: Tracking {
                pre_fault: axes(&self.tracking[0]),
                post_fault: axes(&self.tracking[1]),
                final_2s_mean: AxisMean {
                    phi_deg: mean[0],
                    theta_deg: mean[1],
                    psi_deg: mean[2],
                    h_m: mean[3],
                },
            },
            fault_estimate: FaultEstimate {
                pre_fault: estimate(&self.estimate[0]),
                post_fault: estimate(&self.estimate[1]),
            },
            force_n: self.force,
            saturated_steps: self.saturated_steps,
            saturated_steps_per_motor: self.saturated_steps_per_motor,
            criteria: CriteriaOutcome {
                passed: true,
                checked: 0,
                failures: Vec::new(),
            },
            perf: Perf {
                wall_s,
                steps_per_s: if wall_s > 0.0 {
                    self.samples as f64 / wall_s
                } else {
                    0.0
                },
            },
            position: None,
            recovery: None,
        }
    }
}

/// Computes the RUN object of `record`, with `fault_onset_s` the end of the pre-fault window
/// (`None`: no fault) and `dt_s` the sample period. The criteria outcome is left empty
/// (passed, none checked): see [`evaluate_criteria`].
pub fn run_metrics(record: &RunRecord, fault_onset_s: Option<f64>, dt_s: f64) -> RunMetrics {
    let t_end = record.samples.last().map_or(0.0, |s| s.t_s);
    let mut acc = RunAccumulator::new(record.law, fault_onset_s, t_end, dt_s);
    record.samples.iter().for_each(|s| acc.push(s));
    let mut m = acc.finish(record.wall_s);
    m.perf.steps_per_s = record.steps_per_s();
    m
}

/// `m` with the criteria of `criteria` that apply to its controller evaluated, and its RUN
/// object as it goes into `metrics.json`.
pub fn judge(
    mut m: RunMetrics,
    law: dobc::Law,
    criteria: &[Criterion],
) -> serde_json::Result<(RunMetrics, Value)> {
    let value = serde_json::to_value(&m)?;
    m.criteria = evaluate_criteria(&value, law, criteria);
    let value = serde_json::to_value(&m)?;
    Ok((m, value))
}

/// The value at a dotted path in a JSON object: object keys by name, array elements by index
/// (`"tracking.post_fault.h_m.rms"`, `"fault_estimate.post_fault.rms_n.1"`).
pub fn lookup<'a>(value: &'a Value, path: &str) -> Option<&'a Value> {
    path.split('.').try_fold(value, |v, key| match v {
        Value::Object(map) => map.get(key),
        Value::Array(items) => key.parse::<usize>().ok().and_then(|i| items.get(i)),
        _ => None,
    })
}

/// Evaluates the criteria of `criteria` that apply to `run_json`'s controller (`law`) by
/// walking its dotted [`Criterion::metric`] path. A path that does not lead to a finite
/// number fails.
pub fn evaluate_criteria(
    run_json: &Value,
    law: dobc::Law,
    criteria: &[Criterion],
) -> CriteriaOutcome {
    let mut checked = 0;
    let mut failures = Vec::new();
    for c in criteria.iter().filter(|c| c.controller == law) {
        checked += 1;
        let value = lookup(run_json, &c.metric)
            .and_then(Value::as_f64)
            .filter(|v| v.is_finite());
        let ok =
            value.is_some_and(|v| c.min.is_none_or(|lo| v >= lo) && c.max.is_none_or(|hi| v <= hi));
        if !ok {
            failures.push(CriterionFailure {
                controller: law.name().to_string(),
                metric: c.metric.clone(),
                min: c.min,
                max: c.max,
                value,
            });
        }
    }
    CriteriaOutcome {
        passed: failures.is_empty(),
        checked,
        failures,
    }
}
