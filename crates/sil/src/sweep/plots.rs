//! The campaign's figures, with `plotters` as `crate::plots` draws a run's (same embedded font):
//! pass/fail over the two most influential sampled values (one panel per controller), and the
//! CDF of the post-fault altitude error per controller.

use crate::batch::LAWS;
use crate::plots::{FONT, register_font};
use anyhow::anyhow;
use plotters::prelude::*;
use std::path::Path;

/// File of the pass/fail scatter.
pub const PASS_FAIL_FILE: &str = "pass_fail.png";
/// File of the CDF.
pub const CDF_FILE: &str = "cdf_post_fault_h.png";

const PASS: RGBColor = RGBColor(30, 150, 60);
const FAIL: RGBColor = RGBColor(210, 40, 30);
const LAW_COLORS: [RGBColor; 2] = [RGBColor(0, 90, 200), RGBColor(220, 40, 30)];

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.04).max(1e-9 * hi.abs().max(1.0));
    (lo - pad, hi + pad)
}

/// Pass/fail of each valid sample at (x, y), one panel per controller: `points[law]` holds
/// (x, y, passed).
pub fn pass_fail(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    points: &[Vec<(f64, f64, bool)>],
) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1600, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root.titled(title, (FONT, 26)).map_err(|e| anyhow!("{e}"))?;
    let panels = root.split_evenly((1, LAWS.len()));
    let xs = range(points.iter().flatten().map(|p| p.0));
    let ys = range(points.iter().flatten().map(|p| p.1));
    for (i, (panel, pts)) in panels.iter().zip(points).enumerate() {
        let passed = pts.iter().filter(|p| p.2).count();
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{}: {passed} of {} pass (green), {} fail (red)",
                    LAWS[i].name(),
                    pts.len(),
                    pts.len() - passed
                ),
                (FONT, 20),
            )
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style((FONT, 16))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for pass in [true, false] {
            let color = if pass { PASS } else { FAIL };
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.2 == pass)
                        .map(|p| Circle::new((p.0, p.1), 3, color.filled())),
                )
                .map_err(|e| anyhow!("{e}"))?;
        }
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Empirical CDF of `sorted[law]` (sorted finite values), one curve per controller, on a log
/// x axis when the values span more than two decades.
pub fn cdf(path: &Path, title: &str, x_label: &str, sorted: &[Vec<f64>]) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let all = || sorted.iter().flatten().copied().filter(|x| *x > 0.0);
    let lo = all().fold(f64::INFINITY, f64::min);
    let hi = all().fold(f64::NEG_INFINITY, f64::max);
    let curve = |v: &Vec<f64>| -> Vec<(f64, f64)> {
        let n = v.len() as f64;
        let stride = v.len().div_ceil(4000).max(1);
        v.iter()
            .enumerate()
            .step_by(stride)
            .chain(v.last().map(|x| (v.len() - 1, x)))
            .map(|(k, x)| (*x, (k + 1) as f64 / n))
            .collect()
    };
    let draw = |log: bool| -> anyhow::Result<()> {
        let legend = |i: usize, v: &Vec<f64>| format!("{} ({} samples)", LAWS[i].name(), v.len());
        if log {
            let mut chart = ChartBuilder::on(&root)
                .caption(title, (FONT, 24))
                .margin(25)
                .x_label_area_size(55)
                .y_label_area_size(70)
                .build_cartesian_2d((lo * 0.9..hi * 1.1).log_scale(), 0.0..1.0)
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_desc(format!("{x_label} (log scale)"))
                .y_desc("fraction of samples ≤ x")
                .label_style((FONT, 16))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (i, v) in sorted.iter().enumerate() {
                let c = LAW_COLORS[i % 2];
                chart
                    .draw_series(LineSeries::new(
                        curve(v).into_iter().filter(|p| p.0 > 0.0),
                        c.stroke_width(3),
                    ))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(legend(i, v))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 25, y)], c.stroke_width(3))
                    });
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 18))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        } else {
            let (a, b) = range(sorted.iter().flatten().copied());
            let mut chart = ChartBuilder::on(&root)
                .caption(title, (FONT, 24))
                .margin(25)
                .x_label_area_size(55)
                .y_label_area_size(70)
                .build_cartesian_2d(a..b, 0.0..1.0)
                .map_err(|e| anyhow!("{e}"))?;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc("fraction of samples ≤ x")
                .label_style((FONT, 16))
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
            for (i, v) in sorted.iter().enumerate() {
                let c = LAW_COLORS[i % 2];
                chart
                    .draw_series(LineSeries::new(curve(v), c.stroke_width(3)))
                    .map_err(|e| anyhow!("{e}"))?
                    .label(legend(i, v))
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 25, y)], c.stroke_width(3))
                    });
            }
            chart
                .configure_series_labels()
                .label_font((FONT, 18))
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(|e| anyhow!("{e}"))?;
        }
        Ok(())
    };
    draw(lo.is_finite() && hi / lo > 100.0)?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}
