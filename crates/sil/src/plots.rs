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
const ONSET_TEXT_COLOR: RGBColor = RGBColor(90, 90, 90);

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

/// A fault onset as the figures mark it: a vertical line at `t_s` labelled `label`
/// ("motor 2 fault").
#[derive(Debug, Clone, PartialEq)]
pub struct Onset {
    pub t_s: f64,
    pub label: String,
}

impl Onset {
    /// One onset per distinct start time of `events`, naming the motors it hits.
    pub fn of_faults(events: &[plant::FaultEvent]) -> Vec<Onset> {
        let mut times: Vec<f64> = events.iter().map(|e| e.start_s).collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        times
            .into_iter()
            .map(|t| {
                let mut motors: Vec<usize> = events
                    .iter()
                    .filter(|e| e.start_s == t)
                    .map(|e| e.motor + 1)
                    .collect();
                motors.sort_unstable();
                motors.dedup();
                let label = match motors.as_slice() {
                    [m] => format!("motor {m} fault"),
                    ms => format!(
                        "motors {} fault",
                        ms.iter()
                            .map(|m| m.to_string())
                            .collect::<Vec<_>>()
                            .join("+")
                    ),
                };
                Onset { t_s: t, label }
            })
            .collect()
    }
}

/// Height of the figure's header: title, caption and the legend rows under them.
const HEAD_PX: u32 = 96;
const LEGEND_ROW_PX: i32 = 26;
const LEGEND_FONT_PX: u32 = 18;

/// One legend entry per distinct (label, colour, stroke) over all panels, in order of first
/// appearance: every panel of a figure draws the same kinds of curve, so one legend above the
/// panels names them all and none sits over data.
fn legend_entries(panels: &[Panel]) -> Vec<(&str, RGBColor, u32, Stroke)> {
    let mut out: Vec<(&str, RGBColor, u32, Stroke)> = Vec::new();
    for c in panels.iter().flat_map(|p| p.curves.iter()) {
        if !out.iter().any(|e| e.0 == c.label) {
            out.push((c.label.as_str(), c.color, c.width, c.stroke));
        }
    }
    out
}

/// Lays the legend entries out in rows of `width_px` (entries wrap); returns each entry's
/// top-left corner and the number of rows.
fn legend_layout(text_widths: &[u32], width_px: i32) -> (Vec<(i32, i32)>, i32) {
    let (x0, sample, gap, spacing) = (30, 40, 8, 36);
    let (mut x, mut row) = (x0, 0);
    let mut at = Vec::with_capacity(text_widths.len());
    for &w in text_widths {
        let need = sample + gap + w as i32;
        if x > x0 && x + need > width_px - x0 {
            (x, row) = (x0, row + 1);
        }
        at.push((x, row * LEGEND_ROW_PX));
        x += need + spacing;
    }
    (at, if text_widths.is_empty() { 0 } else { row + 1 })
}

type DrawResult = anyhow::Result<()>;

fn err<E: std::error::Error + Send + Sync + 'static>(
    e: plotters::drawing::DrawingAreaErrorKind<E>,
) -> anyhow::Error {
    anyhow!("{e}")
}

fn stroke_sample<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    (x, y): (i32, i32),
    len: i32,
    color: RGBColor,
    width: u32,
    stroke: Stroke,
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let style = color.stroke_width(width);
    match stroke {
        Stroke::Solid => area
            .draw(&PathElement::new(vec![(x, y), (x + len, y)], style))
            .map_err(err),
        Stroke::Dashed => {
            for k in (0..len).step_by(16) {
                area.draw(&PathElement::new(
                    vec![(x + k, y), (x + (k + 10).min(len), y)],
                    style,
                ))
                .map_err(err)?;
            }
            Ok(())
        }
    }
}

/// Draws a figure of up to four panels (2 × 2) on `root`: a header with the title, the caption
/// and the legend, then the panels, each with the fault onsets in its time range as labelled
/// grey vertical lines.
fn draw_figure_on<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    caption: &str,
    panels: &[Panel],
    onsets: &[Onset],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err)?;
    let entries = legend_entries(panels);
    let legend_font = (FONT, LEGEND_FONT_PX).into_font().color(&BLACK);
    let widths: Vec<u32> = entries
        .iter()
        .map(|e| {
            root.estimate_text_size(e.0, &legend_font)
                .map_or(10 * e.0.len() as u32, |s| s.0)
        })
        .collect();
    let (at, rows) = legend_layout(&widths, WIDTH_PX as i32);
    let (head, body) = root.split_vertically(HEAD_PX as i32 + rows * LEGEND_ROW_PX);
    head.draw(&Text::new(
        title.to_string(),
        (30, 12),
        (FONT, 32).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    head.draw(&Text::new(
        caption.to_string(),
        (30, 56),
        (FONT, 20).into_font().color(&RGBColor(70, 70, 70)),
    ))
    .map_err(err)?;
    for ((label, color, width, stroke), (x, y)) in entries.iter().zip(&at) {
        let y = HEAD_PX as i32 - 4 + y;
        stroke_sample(&head, (*x, y + 10), 40, *color, *width, *stroke)?;
        head.draw(&Text::new(
            label.to_string(),
            (x + 48, y),
            legend_font.clone(),
        ))
        .map_err(err)?;
    }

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
        // Onset labels go in rows above the data, right of their line (left of it in the
        // last quarter), stacked where they would overlap a neighbour; the headroom is made
        // tall enough for the rows, so a label never covers a curve.
        let onset_font = (FONT, 16).into_font().color(&ONSET_TEXT_COLOR);
        let (area_w, area_h) = area.dim_in_pixel();
        let plot_w = (area_w as f64 - 100.0 - 36.0).max(1.0);
        let plot_h = (area_h as f64 - 34.0 - 50.0 - 24.0).max(1.0);
        let in_range: Vec<&Onset> = onsets
            .iter()
            .filter(|o| (t_min..=t_max).contains(&o.t_s))
            .collect();
        let mut placed: Vec<(i32, i32, i32)> = Vec::new(); // (row, left, right) in plot pixels
        for onset in &in_range {
            let w = area
                .estimate_text_size(&onset.label, &onset_font)
                .map_or(8 * onset.label.len() as i32, |s| s.0 as i32);
            let frac = (onset.t_s - t_min) / (t_max - t_min);
            let x = (frac * plot_w) as i32;
            let (left, right) = if frac > 0.75 {
                (x - 6 - w, x - 6)
            } else {
                (x + 6, x + 6 + w)
            };
            let row = (0..)
                .find(|r| {
                    !placed
                        .iter()
                        .any(|&(pr, pl, pright)| pr == *r && left < pright + 6 && pl < right + 6)
                })
                .unwrap_or(0);
            placed.push((row, left, right));
        }
        let rows = placed.iter().map(|p| p.0 + 1).max().unwrap_or(0);
        let pad_px = (f64::from(rows) * 19.0 + 8.0).min(0.5 * plot_h);
        let below = 0.06 * span;
        let pad = (pad_px * (span + below) / (plot_h - pad_px)).max(0.06 * span);
        let (lo, hi) = (lo - below, hi + pad);

        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT, 24))
            .margin(12)
            .margin_right(24)
            .x_label_area_size(50)
            .y_label_area_size(100)
            .build_cartesian_2d(t_min..t_max, lo..hi)
            .map_err(err)?;
        let y_tick = |v: &f64| tick_label(*v, hi - lo);
        chart
            .configure_mesh()
            .x_desc("time t [s]")
            .y_desc(panel.y_label.as_str())
            .y_label_formatter(&y_tick)
            .axis_desc_style((FONT, 20))
            .label_style((FONT, 18))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        for onset in &in_range {
            let t = onset.t_s;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(t, lo), (t, hi)],
                    ONSET_COLOR.stroke_width(2),
                )))
                .map_err(err)?;
        }
        // Labels over the lines (on white), in the headroom.
        let (x0, y0) = chart.backend_coord(&(t_min, hi));
        let base = area.get_base_pixel();
        for &(row, left, right) in &placed {
            let (x, y) = (x0 - base.0 + left, y0 - base.1 + 3 + 19 * row);
            area.draw(&Rectangle::new(
                [(x - 2, y), (x0 - base.0 + right + 2, y + 18)],
                WHITE.filled(),
            ))
            .map_err(err)?;
        }
        for (onset, &(row, left, _)) in in_range.iter().zip(&placed) {
            area.draw(&Text::new(
                onset.label.clone(),
                (x0 - base.0 + left, y0 - base.1 + 3 + 19 * row),
                onset_font.clone(),
            ))
            .map_err(err)?;
        }
        for c in &panel.curves {
            let style = c.color.stroke_width(c.width);
            match c.stroke {
                Stroke::Solid => chart
                    .draw_series(LineSeries::new(c.points.iter().copied(), style))
                    .map(|_| ()),
                Stroke::Dashed => chart
                    .draw_series(DashedLineSeries::new(
                        c.points.iter().copied(),
                        10,
                        6,
                        style,
                    ))
                    .map(|_| ()),
            }
            .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// Draws the figure as `<stem>.png` and `<stem>.svg` in `dir`; returns both paths.
fn draw_figure(
    dir: &Path,
    stem: &str,
    title: &str,
    caption: &str,
    panels: &[Panel],
    onsets: &[Onset],
) -> anyhow::Result<[PathBuf; 2]> {
    register_font();
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw_figure_on(
        BitMapBackend::new(&png, (WIDTH_PX, HEIGHT_PX)).into_drawing_area(),
        title,
        caption,
        panels,
        onsets,
    )
    .with_context(|| format!("writing {}", png.display()))?;
    draw_figure_on(
        SVGBackend::new(&svg, (WIDTH_PX, HEIGHT_PX)).into_drawing_area(),
        title,
        caption,
        panels,
        onsets,
    )
    .with_context(|| format!("writing {}", svg.display()))?;
    Ok([png, svg])
}

/// The figures written by [`write_figures`], in order: each as `<stem>.png` and `<stem>.svg`.
pub const FIGURE_STEMS: [&str; 5] = [
    "fig2_fault_estimates",
    "fig3_tracking",
    "fig4_forces",
    "fig5_tracking_errors",
    "fig6_fault_onsets",
];

/// The PNG files of [`FIGURE_STEMS`].
pub const FIGURE_FILES: [&str; 5] = [
    "fig2_fault_estimates.png",
    "fig3_tracking.png",
    "fig4_forces.png",
    "fig5_tracking_errors.png",
    "fig6_fault_onsets.png",
];

/// The SVG files of [`FIGURE_STEMS`].
pub const FIGURE_SVG_FILES: [&str; 5] = [
    "fig2_fault_estimates.svg",
    "fig3_tracking.svg",
    "fig4_forces.svg",
    "fig5_tracking_errors.svg",
    "fig6_fault_onsets.svg",
];

/// The zoom of Fig. 6 around each fault onset [s]: from 0.2 s before to 1 s after.
const ONSET_ZOOM_S: (f64, f64) = (0.2, 1.0);

/// Draws Figs. 2–6 for `runs` into `dir`, each as PNG and SVG, and returns their paths.
/// `scenario_name` goes into the titles; `onsets` are drawn as labelled grey vertical lines.
/// Every curve of every run goes on the same panels: with both controllers flown, each panel
/// overlays them.
pub fn write_figures(
    dir: &Path,
    scenario_name: &str,
    runs: &[RunRecord],
    onsets: &[Onset],
) -> anyhow::Result<Vec<PathBuf>> {
    let Some(first) = runs.first() else {
        return Ok(Vec::new());
    };
    let onsets_s: Vec<f64> = onsets.iter().map(|o| o.t_s).collect();
    let mut paths: Vec<PathBuf> = Vec::with_capacity(2 * FIGURE_STEMS.len());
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
                label: format!("true ΔF ({} run)", law_label(first.law)),
                color: TRUE_COLOR,
                width: 2,
                stroke: Stroke::Solid,
                points: curve_of(&first.samples, |s| s.df_true_n[i]),
            }];
            curves.extend(runs.iter().map(|r| Curve {
                label: format!("estimate of ΔF ({} run)", law_label(r.law)),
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
    paths.extend(draw_figure(
        dir,
        "fig2_fault_estimates",
        &format!("Fig. 2 — fault ΔF and its observer estimate, per motor — {scenario_name}"),
        "ΔF < 0: force lost by the motor; the estimate follows with the lag set by the observer gain A; grey lines: fault onsets",
        &fig2,
        onsets,
    )?);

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
    paths.extend(draw_figure(
        dir,
        "fig3_tracking",
        &format!("Fig. 3 — attitude and altitude tracking — {scenario_name}"),
        "true state of the plant against the reference ξ1d; grey lines: fault onsets",
        &fig3,
        onsets,
    )?);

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
    paths.extend(draw_figure(
        dir,
        "fig4_forces",
        &format!("Fig. 4 — commanded rotor forces F1…F4 — {scenario_name}"),
        "force asked of each rotor after limiting to [0, F_max]; grey lines: fault onsets",
        &fig4,
        onsets,
    )?);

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
    paths.extend(draw_figure(
        dir,
        "fig5_tracking_errors",
        &format!("Fig. 5 — tracking errors — {scenario_name}"),
        "e = true ξ1 − reference ξ1d per axis, both controllers; grey lines: fault onsets",
        &fig5,
        onsets,
    )?);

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
                label: "true ΔF".to_string(),
                color: TRUE_COLOR,
                width: 2,
                stroke: Stroke::Solid,
                points: curve_of(&zoom, |s| s.df_true_n[m]),
            }];
            curves.extend(runs.iter().map(|r| {
                let z: Vec<Sample> = r.samples.iter().filter(window).copied().collect();
                Curve {
                    label: format!("estimate of ΔF ({} run)", law_label(r.law)),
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
    paths.extend(draw_figure(
        dir,
        "fig6_fault_onsets",
        &format!("Fig. 6 — fault onsets, zoomed — {scenario_name}"),
        "ΔF and its estimate from 0.2 s before to 1 s after each onset: the estimate's lag",
        &fig6,
        onsets,
    )?);
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::{FaultEvent, FaultKind};

    fn event(motor: usize, start_s: f64) -> FaultEvent {
        FaultEvent {
            motor,
            start_s,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 1.0,
                amp_n: 0.0,
                omega_rad_s: 0.0,
                phase_rad: 0.0,
            },
        }
    }

    #[test]
    fn onsets_are_labelled_with_the_motors_they_hit_in_time_order() {
        let onsets = Onset::of_faults(&[
            event(2, 12.0),
            event(0, 8.0),
            event(3, 12.0),
            event(2, 12.0),
        ]);
        assert_eq!(
            onsets,
            [
                Onset {
                    t_s: 8.0,
                    label: "motor 1 fault".into()
                },
                Onset {
                    t_s: 12.0,
                    label: "motors 3+4 fault".into()
                },
            ]
        );
        assert!(Onset::of_faults(&[]).is_empty());
    }

    #[test]
    fn legend_entries_wrap_onto_a_new_row_when_the_figure_is_full() {
        // 30 px margin, 40 px sample + 8 px gap + text, 36 px between entries.
        let (at, rows) = legend_layout(&[100, 100], 1600);
        assert_eq!((at, rows), (vec![(30, 0), (214, 0)], 1));
        let (at, rows) = legend_layout(&[700, 700, 100], 1600);
        assert_eq!(rows, 2);
        assert_eq!(at[2], (30, LEGEND_ROW_PX));
        assert_eq!(legend_layout(&[], 1600).1, 0);
    }
}
