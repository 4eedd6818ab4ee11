//! PNG figures in the style of the paper's Figs. 2–4, drawn with `plotters` on its bitmap
//! backend. Text is rendered with DejaVu Sans embedded in the binary
//! (`assets/DejaVuSans.ttf`, licence beside it), so the figures do not depend on the fonts of
//! the machine.

use crate::record::{RunRecord, Sample};
use anyhow::{Context, anyhow};
use dobc::Law;
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::{Path, PathBuf};
use std::sync::Once;

pub(crate) const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Largest number of points drawn per curve (curves are decimated by a stride above it; the
/// signals are smooth at this scale).
const MAX_POINTS: usize = 5000;

const WIDTH_PX: u32 = 1600;
const HEIGHT_PX: u32 = 1100;

pub(crate) fn register_font() {
    REGISTER.call_once(|| {
        // The embedded file is a valid TrueType font; a failure here would mean a broken build.
        if plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_err() {
            tracing::error!("embedded plot font could not be loaded; figures will have no text");
        }
    });
}

/// How a curve is stroked.
#[derive(Debug, Clone, Copy)]
enum Stroke {
    Solid,
    Dashed,
}

#[derive(Debug)]
struct Curve {
    label: String,
    color: RGBColor,
    width: u32,
    stroke: Stroke,
    points: Vec<(f64, f64)>,
}

#[derive(Debug)]
struct Panel {
    title: String,
    y_label: String,
    curves: Vec<Curve>,
    /// The y axis spans at least this much (a flat curve is not blown up to rounding noise).
    min_span: f64,
}

const TRUE_COLOR: RGBColor = RGBColor(0, 0, 0);
const DOBC_COLOR: RGBColor = RGBColor(0, 90, 200);
const BACKSTEPPING_COLOR: RGBColor = RGBColor(220, 40, 30);
const ONSET_COLOR: RGBColor = RGBColor(150, 150, 150);

fn law_color(law: Law) -> RGBColor {
    match law {
        Law::Dobc => DOBC_COLOR,
        Law::Backstepping => BACKSTEPPING_COLOR,
    }
}

fn law_label(law: Law) -> &'static str {
    match law {
        Law::Dobc => "DOBC",
        Law::Backstepping => "backstepping",
    }
}

fn curve_of(samples: &[Sample], value: impl Fn(&Sample) -> f64) -> Vec<(f64, f64)> {
    let stride = samples.len().div_ceil(MAX_POINTS).max(1);
    let mut points: Vec<(f64, f64)> = samples
        .iter()
        .step_by(stride)
        .map(|s| (s.t_s, value(s)))
        .collect();
    if let Some(last) = samples.last() {
        if points.last().is_some_and(|p| p.0 != last.t_s) {
            points.push((last.t_s, value(last)));
        }
    }
    points
}

/// A y-axis tick label with as many decimals as the axis span needs (scientific notation for
/// spans below 1e-3), and no "-0".
fn tick_label(v: f64, span: f64) -> String {
    if span < 1e-3 {
        return if v.abs() < span * 1e-6 {
            "0".to_string()
        } else {
            format!("{v:.2e}")
        };
    }
    let decimals = (-(span / 10.0).log10().floor()).max(0.0) as usize;
    let text = format!("{v:.decimals$}");
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_string()
    } else {
        text
    }
}

/// The corner of the plot whose box (40 % of the width, 30 % of the height) holds the fewest
/// curve points: where the legend hides the least.
fn emptiest_corner(
    curves: &[Curve],
    (t0, t1): (f64, f64),
    (y0, y1): (f64, f64),
) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::LowerLeft, false, false),
        (SeriesLabelPosition::LowerRight, true, false),
    ];
    let count = |right: bool, upper: bool| {
        curves
            .iter()
            .flat_map(|c| c.points.iter())
            .filter(|(t, y)| {
                let fx = (t - t0) / (t1 - t0);
                let fy = (y - y0) / (y1 - y0);
                (if right { fx > 0.6 } else { fx < 0.4 })
                    && (if upper { fy > 0.7 } else { fy < 0.3 })
            })
            .count()
    };
    corners
        .into_iter()
        .min_by_key(|(_, right, upper)| count(*right, *upper))
        .map_or(SeriesLabelPosition::UpperLeft, |c| c.0)
}

fn draw_figure(
    path: &Path,
    title: &str,
    caption: &str,
    panels: &[Panel],
    onsets_s: &[f64],
) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (WIDTH_PX, HEIGHT_PX)).into_drawing_area();
    root.fill(&WHITE)?;
    let (head, body) = root.split_vertically(90);
    head.draw(&Text::new(
        title.to_string(),
        (30, 12),
        (FONT, 32).into_font().color(&BLACK),
    ))?;
    head.draw(&Text::new(
        caption.to_string(),
        (30, 56),
        (FONT, 20).into_font().color(&RGBColor(70, 70, 70)),
    ))?;

    let t_max = panels
        .iter()
        .flat_map(|p| p.curves.iter())
        .filter_map(|c| c.points.last())
        .map(|p| p.0)
        .fold(0.0f64, f64::max);
    let t_min = panels
        .iter()
        .flat_map(|p| p.curves.iter())
        .filter_map(|c| c.points.first())
        .map(|p| p.0)
        .fold(t_max, f64::min);
    let t_max = if t_max > t_min { t_max } else { t_min + 1.0 };

    for (area, panel) in body.split_evenly((2, 2)).iter().zip(panels) {
        // Each panel's own time range (a zoom panel's is short).
        let (t_min, t_max) = panel
            .curves
            .iter()
            .flat_map(|c| c.points.first().into_iter().chain(c.points.last()))
            .fold((t_max, t_min), |(a, b), p| (a.min(p.0), b.max(p.0)));
        let t_max = if t_max > t_min { t_max } else { t_min + 1.0 };
        let (mut lo, mut hi) = panel
            .curves
            .iter()
            .flat_map(|c| c.points.iter())
            .filter(|p| p.1.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.1), hi.max(p.1))
            });
        if !(lo.is_finite() && hi.is_finite()) {
            (lo, hi) = (-1.0, 1.0);
        }
        let span = (hi - lo)
            .max(1e-3 * hi.abs().max(lo.abs()))
            .max(panel.min_span)
            .max(1e-9);
        let (lo, hi) = if hi - lo < span {
            let mid = 0.5 * (hi + lo);
            (mid - 0.5 * span, mid + 0.5 * span)
        } else {
            (lo, hi)
        };
        let (lo, hi) = (lo - 0.08 * span, hi + 0.08 * span);

        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT, 24))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(90)
            .build_cartesian_2d(t_min..t_max, lo..hi)?;
        let y_tick = |v: &f64| tick_label(*v, hi - lo);
        chart
            .configure_mesh()
            .x_desc("time t [s]")
            .y_desc(panel.y_label.as_str())
            .y_label_formatter(&y_tick)
            .axis_desc_style((FONT, 20))
            .label_style((FONT, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for &t in onsets_s.iter().filter(|t| (t_min..=t_max).contains(*t)) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(t, lo), (t, hi)],
                ONSET_COLOR.stroke_width(1),
            )))?;
        }
        for c in &panel.curves {
            let style = c.color.stroke_width(c.width);
            let series = match c.stroke {
                Stroke::Solid => {
                    chart.draw_series(LineSeries::new(c.points.iter().copied(), style))?
                }
                Stroke::Dashed => chart.draw_series(DashedLineSeries::new(
                    c.points.iter().copied(),
                    10,
                    6,
                    style,
                ))?,
            };
            let (color, width, stroke) = (c.color, c.width, c.stroke);
            series
                .label(c.label.as_str())
                .legend(move |(x, y)| match stroke {
                    Stroke::Solid => {
                        PathElement::new(vec![(x, y), (x + 30, y)], color.stroke_width(width))
                    }
                    Stroke::Dashed => {
                        PathElement::new(vec![(x, y), (x + 12, y)], color.stroke_width(width))
                    }
                });
        }
        chart
            .configure_series_labels()
            .position(emptiest_corner(&panel.curves, (t_min, t_max), (lo, hi)))
            .legend_area_size(44)
            .label_font((FONT, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()?;
    }
    root.present()
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The figures written by [`write_figures`], in order.
pub const FIGURE_FILES: [&str; 5] = [
    "fig2_fault_estimates.png",
    "fig3_tracking.png",
    "fig4_forces.png",
    "fig5_tracking_errors.png",
    "fig6_fault_onsets.png",
];

/// The zoom of Fig. 6 around each fault onset [s]: from 0.2 s before to 1 s after.
const ONSET_ZOOM_S: (f64, f64) = (0.2, 1.0);

/// Draws Figs. 2–4 for `runs` into `dir` and returns their paths. `scenario_name` goes into
/// the titles; `onsets_s` (fault onset times) are drawn as grey vertical lines.
pub fn write_figures(
    dir: &Path,
    scenario_name: &str,
    runs: &[RunRecord],
    onsets_s: &[f64],
) -> anyhow::Result<Vec<PathBuf>> {
    let Some(first) = runs.first() else {
        return Ok(Vec::new());
    };
    let paths: Vec<PathBuf> = FIGURE_FILES.iter().map(|f| dir.join(f)).collect();
    let laws = runs
        .iter()
        .map(|r| law_label(r.law))
        .collect::<Vec<_>>()
        .join(" and ");

    // Fig. 2: ΔF and ΔF̂ per motor. The true ΔF is that of the first run (the two runs' true
    // ΔF are the same for additive faults; they differ for command-proportional ones).
    let fig2: Vec<Panel> = (0..4)
        .map(|i| {
            let mut curves = vec![Curve {
                label: format!("true ΔF{} ({} run)", i + 1, law_label(first.law)),
                color: TRUE_COLOR,
                width: 2,
                stroke: Stroke::Solid,
                points: curve_of(&first.samples, |s| s.df_true_n[i]),
            }];
            curves.extend(runs.iter().map(|r| Curve {
                label: format!(
                    "observer estimate of ΔF{} ({} run)",
                    i + 1,
                    law_label(r.law)
                ),
                color: law_color(r.law),
                width: 2,
                stroke: if r.law == Law::Dobc {
                    Stroke::Solid
                } else {
                    Stroke::Dashed
                },
                points: curve_of(&r.samples, |s| s.df_hat_n[i]),
            }));
            let faulted = first.samples.iter().any(|s| s.df_true_n[i] != 0.0);
            Panel {
                title: if faulted {
                    format!("Motor {}", i + 1)
                } else {
                    format!("Motor {} (no fault: ΔF = 0 throughout)", i + 1)
                },
                y_label: format!("ΔF{} [N]", i + 1),
                curves,
                // An unfaulted motor's estimate stays within ~1e-5 N: show it on a 0.2 N axis.
                min_span: if faulted { 0.0 } else { 0.2 },
            }
        })
        .collect();
    draw_figure(
        &paths[0],
        &format!("Fig. 2 — fault ΔF and its observer estimate, per motor — {scenario_name}"),
        "ΔF < 0: force lost by the motor; the estimate follows with the lag set by the observer gain A; grey vertical lines: fault onsets",
        &fig2,
        onsets_s,
    )?;

    // Fig. 3: tracking of φ, θ, ψ (degrees) and h (metres).
    let axes = [
        ("roll φ", "φ [deg]", true),
        ("pitch θ", "θ [deg]", true),
        ("yaw ψ", "ψ [deg]", true),
        ("altitude h", "h [m]", false),
    ];
    let fig3: Vec<Panel> = axes
        .iter()
        .enumerate()
        .map(|(i, (name, unit, angle))| {
            let scale = if *angle {
                180.0 / std::f64::consts::PI
            } else {
                1.0
            };
            let mut curves: Vec<Curve> = runs
                .iter()
                .map(|r| Curve {
                    label: law_label(r.law).to_string(),
                    color: law_color(r.law),
                    width: 2,
                    stroke: Stroke::Solid,
                    points: curve_of(&r.samples, |s| s.true_state.xi1[i] * scale),
                })
                .collect();
            curves.push(Curve {
                label: "reference".to_string(),
                color: TRUE_COLOR,
                width: 2,
                stroke: Stroke::Dashed,
                points: curve_of(&first.samples, |s| s.reference.pos[i] * scale),
            });
            Panel {
                title: format!("{name}: {laws} against the reference"),
                y_label: unit.to_string(),
                curves,
                min_span: 0.0,
            }
        })
        .collect();
    draw_figure(
        &paths[1],
        &format!("Fig. 3 — attitude and altitude tracking — {scenario_name}"),
        "true state of the plant against the reference ξ1d; grey vertical lines: fault onsets",
        &fig3,
        onsets_s,
    )?;

    // Fig. 4: commanded rotor forces.
    let fig4: Vec<Panel> = (0..4)
        .map(|i| Panel {
            title: format!("Motor {}", i + 1),
            y_label: format!("F{} [N]", i + 1),
            curves: runs
                .iter()
                .map(|r| Curve {
                    label: law_label(r.law).to_string(),
                    color: law_color(r.law),
                    width: 2,
                    stroke: if r.law == Law::Dobc {
                        Stroke::Solid
                    } else {
                        Stroke::Dashed
                    },
                    points: curve_of(&r.samples, |s| s.force_n[i]),
                })
                .collect(),
            min_span: 0.0,
        })
        .collect();
    draw_figure(
        &paths[2],
        &format!("Fig. 4 — commanded rotor forces F1…F4 — {scenario_name}"),
        "force asked of each rotor after limiting to [0, F_max]; grey vertical lines: fault onsets",
        &fig4,
        onsets_s,
    )?;

    // Fig. 5: tracking errors e = ξ1 − ξ1d of the true state, which Fig. 3 hides under the
    // reference line when they are centimetres.
    let fig5: Vec<Panel> = axes
        .iter()
        .enumerate()
        .map(|(i, (name, unit, angle))| {
            let scale = if *angle {
                180.0 / std::f64::consts::PI
            } else {
                1.0
            };
            Panel {
                title: format!("{name} tracking error e = ξ1 − ξ1d"),
                y_label: format!("e_{unit}"),
                curves: runs
                    .iter()
                    .map(|r| Curve {
                        label: law_label(r.law).to_string(),
                        color: law_color(r.law),
                        width: 2,
                        stroke: if r.law == Law::Dobc {
                            Stroke::Solid
                        } else {
                            Stroke::Dashed
                        },
                        points: curve_of(&r.samples, |s| s.tracking_error()[i] * scale),
                    })
                    .collect(),
                min_span: 0.0,
            }
        })
        .collect();
    draw_figure(
        &paths[3],
        &format!("Fig. 5 — tracking errors — {scenario_name}"),
        "e = true ξ1 − reference ξ1d per axis, both controllers; grey vertical lines: fault onsets",
        &fig5,
        onsets_s,
    )?;

    // Fig. 6: ΔF and ΔF̂ of the motor each onset hits, zoomed on the onset so the observer's
    // lag shows (at most four onsets).
    let fig6: Vec<Panel> = onsets_s
        .iter()
        .take(4)
        .map(|&t0| {
            let window = |s: &&Sample| s.t_s >= t0 - ONSET_ZOOM_S.0 && s.t_s <= t0 + ONSET_ZOOM_S.1;
            let zoom: Vec<Sample> = first.samples.iter().filter(window).copied().collect();
            // The motor whose true ΔF changes most over the window.
            let change = |i: usize| {
                let (a, b) = (zoom.first(), zoom.last());
                a.zip(b)
                    .map_or(0.0, |(a, b)| (b.df_true_n[i] - a.df_true_n[i]).abs())
            };
            let m = (0..4)
                .max_by(|&a, &b| change(a).total_cmp(&change(b)))
                .unwrap_or(0);
            let mut curves = vec![Curve {
                label: format!("true ΔF{}", m + 1),
                color: TRUE_COLOR,
                width: 2,
                stroke: Stroke::Solid,
                points: curve_of(&zoom, |s| s.df_true_n[m]),
            }];
            curves.extend(runs.iter().map(|r| {
                let z: Vec<Sample> = r.samples.iter().filter(window).copied().collect();
                Curve {
                    label: format!("estimate ({} run)", law_label(r.law)),
                    color: law_color(r.law),
                    width: 2,
                    stroke: if r.law == Law::Dobc {
                        Stroke::Solid
                    } else {
                        Stroke::Dashed
                    },
                    points: curve_of(&z, |s| s.df_hat_n[m]),
                }
            }));
            Panel {
                title: format!("onset at {t0} s: motor {}", m + 1),
                y_label: format!("ΔF{} [N]", m + 1),
                curves,
                min_span: 0.0,
            }
        })
        .collect();
    draw_figure(
        &paths[4],
        &format!("Fig. 6 — fault onsets, zoomed — {scenario_name}"),
        "ΔF and its estimate from 0.2 s before to 1 s after each onset: the estimate's lag; grey line: the onset",
        &fig6,
        onsets_s,
    )?;
    Ok(paths)
}
