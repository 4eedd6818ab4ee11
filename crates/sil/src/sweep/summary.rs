//! `summary.json` from a sample table: pass rate per controller with its Wilson 95 % interval,
//! percentiles of every metric, the most influential sampled values, and the worst samples.
//! Read from the written table a column at a time, so the single-process run and `sweep merge`
//! compute it the same way from the same bytes.

use crate::batch::LAWS;
use crate::sweep::campaign::Campaign;
use crate::sweep::table::{TableReader, ValueType, metric_column, pass_column, value_types};
use serde_json::{Value, json};

/// z of a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// Wilson score interval of `k` successes in `n` trials at 95 % (`None` for n = 0).
pub fn wilson_95(k: u64, n: u64) -> Option<(f64, f64)> {
    if n == 0 {
        return None;
    }
    let (n, p) = (n as f64, k as f64 / n as f64);
    let z2 = Z95 * Z95;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = Z95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    // At k = 0 and k = n the bounds are 0 and 1 exactly (rounding can miss them by an ulp).
    let lo = if k == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k as f64 == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    Some((lo, hi))
}

/// The q-quantile (0..=1) of sorted finite values, linear between order statistics (the
/// default of numpy and pandas).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// Pearson correlation of x and y over the pairs where both are finite (NaN when one is
/// constant or fewer than 3 pairs).
fn correlation(x: &[Option<f64>], y: &[f64]) -> f64 {
    let pairs: Vec<(f64, f64)> = x
        .iter()
        .zip(y)
        .filter_map(|(a, b)| a.filter(|a| a.is_finite()).map(|a| (a, *b)))
        .filter(|(_, b)| b.is_finite())
        .collect();
    let n = pairs.len() as f64;
    if pairs.len() < 3 {
        return f64::NAN;
    }
    let (mx, my) = (
        pairs.iter().map(|p| p.0).sum::<f64>() / n,
        pairs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in &pairs {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        return f64::NAN;
    }
    sxy / (sxx * syy).sqrt()
}

/// The numeric sampled columns ranked by |correlation| with failing (summed over controllers;
/// with no failure or no success anywhere, with the worst-sample metric instead): the
/// influence the pass/fail plot is drawn over. Returns what was correlated with and
/// (column, correlation) best first.
pub fn influence(t: &TableReader, c: &Campaign) -> anyhow::Result<(String, Vec<(String, f64)>)> {
    let valid = t.bools("valid")?;
    let mut fails = vec![0.0; valid.len()];
    for law in 0..LAWS.len() {
        for (f, p) in fails.iter_mut().zip(t.bools(&pass_column(law))?) {
            *f += f64::from(u8::from(!p));
        }
    }
    for (f, v) in fails.iter_mut().zip(&valid) {
        if !v {
            *f = f64::NAN;
        }
    }
    let finite: Vec<f64> = fails.iter().copied().filter(|f| f.is_finite()).collect();
    let varies = finite.iter().any(|f| *f != finite[0]);
    let against = if varies {
        "failures".to_owned()
    } else {
        c.worst_metric.clone()
    };
    let target = if varies {
        fails
    } else {
        t.doubles(&c.worst_metric)?
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect()
    };
    let mut out = Vec::new();
    for (col, ty) in c.columns.iter().zip(value_types(c)) {
        if ty == ValueType::Number {
            let r = correlation(&t.doubles(col)?, &target);
            out.push((col.clone(), r));
        }
    }
    out.sort_by(|a, b| {
        let key = |r: f64| if r.is_finite() { r.abs() } else { -1.0 };
        key(b.1).total_cmp(&key(a.1))
    });
    Ok((against, out))
}

/// The indices of the `count` valid samples with the largest `metric` (NaN skipped).
pub fn worst(t: &TableReader, metric: &str, count: usize) -> anyhow::Result<Vec<(u64, f64)>> {
    let samples = t.samples()?;
    let values = t.doubles(metric)?;
    let mut v: Vec<(u64, f64)> = samples
        .into_iter()
        .zip(values)
        .filter_map(|(s, v)| v.filter(|v| v.is_finite()).map(|v| (s, v)))
        .collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v.truncate(count);
    Ok(v)
}

/// Pass counts of one controller: (passed, valid samples).
pub fn pass_count(t: &TableReader, law: usize) -> anyhow::Result<(u64, u64)> {
    let valid = t.bools("valid")?;
    let pass = t.bools(&pass_column(law))?;
    let n = valid.iter().filter(|v| **v).count() as u64;
    let k = valid.iter().zip(&pass).filter(|(v, p)| **v && **p).count() as u64;
    Ok((k, n))
}

/// Sorted finite values of a metric column over valid samples, and how many were not finite.
pub fn sorted_metric(t: &TableReader, column: &str) -> anyhow::Result<(Vec<f64>, usize)> {
    let valid = t.bools("valid")?;
    let mut nan = 0;
    let mut v = Vec::new();
    for (x, ok) in t.doubles(column)?.into_iter().zip(valid) {
        if !ok {
            continue;
        }
        match x.filter(|x| x.is_finite()) {
            Some(x) => v.push(x),
            None => nan += 1,
        }
    }
    v.sort_by(f64::total_cmp);
    Ok((v, nan))
}

/// The whole `summary.json` of table `t` of campaign `c`. `worst_files` are the emitted
/// scenario files of the worst samples, relative to the output directory.
pub fn summary(
    t: &TableReader,
    c: &Campaign,
    worst_list: &[(u64, f64)],
    worst_files: &[String],
) -> anyhow::Result<Value> {
    let valid = t.bools("valid")?;
    let n_valid = valid.iter().filter(|v| **v).count();
    let reasons: Vec<String> = t
        .strings("invalid_reason")?
        .into_iter()
        .flatten()
        .filter(|r| !r.is_empty())
        .take(10)
        .collect();
    let criteria = scenario::Scenario::from_table(
        &c.sample(0).map(|s| s.table).unwrap_or_default(),
        "criteria",
    )
    .map(|s| s.criteria)
    .unwrap_or_default();
    let mut controllers = serde_json::Map::new();
    for (i, law) in LAWS.iter().enumerate() {
        let (k, n) = pass_count(t, i)?;
        let checked = criteria.iter().filter(|cr| cr.controller == *law).count();
        let ci = wilson_95(k, n);
        controllers.insert(
            law.name().to_owned(),
            json!({
                "criteria": checked,
                "passed": k,
                "valid": n,
                "pass_rate": if n > 0 { num(k as f64 / n as f64) } else { Value::Null },
                "wilson_95": ci.map(|(lo, hi)| json!([lo, hi])),
            }),
        );
    }
    let mut metrics = serde_json::Map::new();
    for law in 0..LAWS.len() {
        for m in 0..scenario::METRIC_PATHS.len() {
            let col = metric_column(law, m);
            let (v, nan) = sorted_metric(t, &col)?;
            let mean = if v.is_empty() {
                f64::NAN
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            };
            metrics.insert(
                col,
                json!({
                    "n": v.len(), "no_value": nan,
                    "min": num(v.first().copied().unwrap_or(f64::NAN)),
                    "p5": num(quantile(&v, 0.05)), "p50": num(quantile(&v, 0.5)),
                    "p95": num(quantile(&v, 0.95)), "p99": num(quantile(&v, 0.99)),
                    "max": num(v.last().copied().unwrap_or(f64::NAN)), "mean": num(mean),
                }),
            );
        }
    }
    let worst: Vec<Value> = worst_list
        .iter()
        .zip(worst_files)
        .map(|((s, v), f)| json!({"sample": s, "metric": c.worst_metric, "value": num(*v), "scenario": f}))
        .collect();
    let (against, ranked) = influence(t, c)?;
    let influence: Vec<Value> = ranked
        .into_iter()
        .map(|(col, r)| json!({"column": col, "correlation": num(r), "with": against}))
        .collect();
    Ok(json!({
        "campaign": c.name,
        "description": c.description,
        "campaign_file": c.origin,
        "base_scenario": c.base_origin,
        "campaign_hash": c.hash,
        "samples": c.samples,
        "done": valid.len(),
        "complete": t.meta.complete,
        "seed": c.seed,
        "valid": n_valid,
        "invalid": valid.len() - n_valid,
        "invalid_reasons_first": reasons,
        "controllers": controllers,
        "metrics": metrics,
        "influence": influence,
        "worst": worst,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_published_values() {
        // Wilson (1927) intervals as tabulated by Newcombe (1998), Table I: 0/10 → (0, 0.2775),
        // 1/29 → (0.0061, 0.1718), 81/263 → (0.2553, 0.3662).
        let (lo, hi) = wilson_95(0, 10).unwrap();
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 5e-5, "{lo} {hi}");
        let (lo, hi) = wilson_95(1, 29).unwrap();
        assert!(
            (lo - 0.0061).abs() < 5e-5 && (hi - 0.1718).abs() < 5e-5,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_95(81, 263).unwrap();
        assert!(
            (lo - 0.2553).abs() < 5e-5 && (hi - 0.3662).abs() < 5e-5,
            "{lo} {hi}"
        );
        assert_eq!(wilson_95(0, 0), None);
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        // numpy.quantile([1, 2, 3, 4], [0, 0.5, 0.95, 1]) = [1, 2.5, 3.85, 4]
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert!((quantile(&v, 0.95) - 3.85).abs() < 1e-12);
        assert_eq!(quantile(&v, 1.0), 4.0);
    }
}
