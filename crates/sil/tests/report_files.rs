//! What `write_report` leaves in the report directory: `metrics.json` with the contract's
//! shape, the per-step CSV logs (and that they read back to the same records), and the
//! figures as PNG and SVG.

mod common;

use common::paper;
use dobc::Law;
use serde_json::Value;
use sil::report::{METRICS_FILE, Report, STEPS_FILE};
use sil::steps_csv::{self, STEPS_COLUMNS};
use sil::{RunRecord, compute_report, write_report};
use std::path::PathBuf;
use std::sync::OnceLock;

/// The paper report, written once into a temporary directory.
fn written() -> &'static (tempfile::TempDir, Report) {
    static W: OnceLock<(tempfile::TempDir, Report)> = OnceLock::new();
    W.get_or_init(|| {
        let dir = tempfile::tempdir().expect("temp dir");
        let p = paper();
        let report = write_report(
            dir.path(),
            &p.scenario,
            &[p.dobc.clone(), p.backstepping.clone()],
        )
        .expect("report written");
        (dir, report)
    })
}

fn metrics_json() -> Value {
    let (dir, _) = written();
    let text = std::fs::read_to_string(dir.path().join(METRICS_FILE)).expect("metrics.json");
    serde_json::from_str(&text).expect("metrics.json is JSON")
}

fn number(v: &Value, path: &str) -> f64 {
    sil::metrics::lookup(v, path)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("`{path}` is not a number in {v}"))
}

#[test]
fn metrics_json_has_every_key_of_the_contract() {
    let m = metrics_json();
    assert_eq!(m["scenario"], "paper");
    assert_eq!(number(&m, "dt_s"), 0.001);
    assert_eq!(number(&m, "t_end_s"), 25.0);
    assert_eq!(number(&m, "fault_onset_s"), 8.0);
    let runs = m["runs"].as_object().expect("runs is an object");
    assert_eq!(runs.keys().collect::<Vec<_>>(), ["backstepping", "dobc"]);
    for (law, run) in runs {
        for window in ["pre_fault", "post_fault"] {
            for axis in ["phi_deg", "theta_deg", "psi_deg", "h_m"] {
                for stat in ["rms", "max_abs"] {
                    let v = number(run, &format!("tracking.{window}.{axis}.{stat}"));
                    assert!(
                        v.is_finite() && v >= 0.0,
                        "{law}: tracking.{window}.{axis}.{stat} = {v}"
                    );
                }
            }
        }
        for axis in ["phi_deg", "theta_deg", "psi_deg", "h_m"] {
            number(run, &format!("tracking.final_2s_mean.{axis}"));
        }
        for key in [
            "fault_estimate.post_fault.rms_n",
            "fault_estimate.post_fault.max_abs_n",
            "force_n.min",
            "force_n.max",
        ] {
            let arr = sil::metrics::lookup(run, key)
                .and_then(Value::as_array)
                .unwrap_or_else(|| panic!("{law}: `{key}` is not an array"));
            assert_eq!(arr.len(), 4, "{law}: `{key}` has 4 motors");
            assert!(
                arr.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)),
                "{law}: `{key}` = {arr:?}"
            );
        }
        assert!(
            run["saturated_steps"].is_u64(),
            "{law}: saturated_steps is a count"
        );
        assert!(
            run["criteria"]["passed"].is_boolean(),
            "{law}: criteria.passed"
        );
        assert!(
            run["criteria"]["failures"].is_array(),
            "{law}: criteria.failures"
        );
        assert!(
            number(run, "perf.wall_s") > 0.0 && number(run, "perf.steps_per_s") > 0.0,
            "{law}: perf"
        );
        // Every path a scenario's criteria may name resolves to a finite number (the
        // `position.*` ones only in runs that fly the position loop: tests/position_scenarios.rs;
        // `recovery.*` only with `[recovery]`: tests/lost_rotor_recovery.rs).
        for path in scenario::METRIC_PATHS
            .iter()
            .filter(|p| !p.starts_with("position.") && !p.starts_with("recovery."))
        {
            assert!(number(run, path).is_finite(), "{law}: `{path}`");
        }
    }
    // The shipped paper criteria pass.
    assert_eq!(m["criteria"]["passed"], true, "{}", m["criteria"]);
    assert_eq!(m["runs"]["dobc"]["criteria"]["passed"], true);
}

#[test]
fn steps_csv_has_one_si_header_row_and_one_row_per_sample() {
    let (dir, _) = written();
    for law in ["dobc", "backstepping"] {
        let text =
            std::fs::read_to_string(dir.path().join(law).join(STEPS_FILE)).expect("steps.csv");
        let mut lines = text.lines();
        let header = lines.next().expect("header");
        assert_eq!(header, STEPS_COLUMNS.join(","));
        for col in [
            "t_s",
            "phi_rad",
            "h_m",
            "phi_ref_rad",
            "h_ref_m",
            "df_hat1_n",
            "df_true1_n",
            "f1_n",
            "sat1",
            "true_h_m",
        ] {
            assert!(header.split(',').any(|c| c == col), "missing column {col}");
        }
        assert_eq!(lines.count(), 25_001, "{law}: samples k = 0 ..= 25000");
    }
}

#[test]
fn steps_csv_reads_back_to_the_same_samples_and_report() {
    let (dir, report) = written();
    let p = paper();
    let mut runs = Vec::new();
    for record in [&p.dobc, &p.backstepping] {
        let samples =
            steps_csv::read_steps_file(&dir.path().join(record.law.name()).join(STEPS_FILE))
                .expect("readable");
        // Shortest round-trip formatting: bit-identical.
        assert!(
            samples == record.samples,
            "{:?}: samples differ after a CSV round trip",
            record.law
        );
        runs.push(RunRecord {
            law: record.law,
            samples,
            wall_s: record.wall_s,
            position: Vec::new(),
        });
    }
    let again = compute_report(&p.scenario, &runs).expect("report");
    assert_eq!(again.runs, report.runs);
}

#[test]
fn csv_reader_names_the_line_and_column_of_a_bad_value() {
    let err = steps_csv::CsvTable::parse("t_s,h_m\n0,1\n0.001,abc\n", "flight.csv").unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("flight.csv") && msg.contains("line 3") && msg.contains("h_m"),
        "{msg}"
    );
    let table = steps_csv::CsvTable::parse("t_s,h_m\n0,1\n", "flight.csv").unwrap();
    let msg = format!("{:#}", steps_csv::samples_from_table(&table).unwrap_err());
    assert!(msg.contains("missing column `phi_rad`"), "{msg}");
}

fn png_size(path: &PathBuf) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    // A blank 1600×1100 image compresses to a few kB; the figures measured 340–430 kB.
    assert!(
        bytes.len() > 100_000,
        "{} is only {} bytes: nothing drawn?",
        path.display(),
        bytes.len()
    );
    (w, h)
}

/// What a figure's SVG holds: its size, its text, and the vertices of each polyline of `stroke`
/// colour (plotters draws a solid curve as one polyline).
struct Svg {
    size: (String, String),
    texts: Vec<(f64, String)>,
    polylines: Vec<(String, Vec<(f64, f64)>)>,
}

fn parse_svg(path: &PathBuf) -> Svg {
    use quick_xml::events::Event;
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        text.starts_with("<svg"),
        "{} does not start with <svg",
        path.display()
    );
    let mut reader = quick_xml::Reader::from_str(&text);
    let attr = |e: &quick_xml::events::BytesStart, name: &str| -> String {
        e.try_get_attribute(name)
            .ok()
            .flatten()
            .map(|a| String::from_utf8_lossy(&a.value).into_owned())
            .unwrap_or_default()
    };
    let mut svg = Svg {
        size: (String::new(), String::new()),
        texts: Vec::new(),
        polylines: Vec::new(),
    };
    let (mut depth, mut text_y) = (0usize, None);
    loop {
        match reader.read_event() {
            Ok(Event::Eof) => break,
            Ok(Event::Start(e)) => {
                if depth == 0 {
                    assert_eq!(e.name().as_ref(), b"svg", "{}: root", path.display());
                    svg.size = (attr(&e, "width"), attr(&e, "height"));
                }
                if e.name().as_ref() == b"text" {
                    text_y = attr(&e, "y").parse::<f64>().ok();
                }
                depth += 1;
            }
            Ok(Event::End(_)) => depth -= 1,
            Ok(Event::Empty(e)) if e.name().as_ref() == b"polyline" => {
                let points = attr(&e, "points")
                    .split_whitespace()
                    .filter_map(|p| p.split_once(','))
                    .map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap()))
                    .collect();
                svg.polylines.push((attr(&e, "stroke"), points));
            }
            Ok(Event::Text(t)) => {
                if let Some(y) = text_y {
                    svg.texts.push((y, t.decode().unwrap().trim().to_string()));
                }
            }
            Ok(_) => {}
            Err(e) => panic!("{} is not well-formed XML: {e}", path.display()),
        }
    }
    assert_eq!(depth, 0, "{}: unclosed elements", path.display());
    svg
}

#[test]
fn every_figure_is_also_a_valid_svg_with_its_curves_legend_and_onset_labels() {
    let (dir, report) = written();
    // (panels, legend labels) per figure; the paper scenario's onsets are 8, 12, 16 s on
    // motors 1, 2, 3, labelled on every full-length panel and on its own zoom panel in Fig. 6.
    let estimate = [
        "estimate of ΔF (DOBC run)",
        "estimate of ΔF (backstepping run)",
    ];
    let laws = ["DOBC", "backstepping"];
    let expected: [(usize, &[&str]); 5] = [
        (4, &estimate),
        (4, &laws),
        (4, &laws),
        (4, &laws),
        (3, &estimate),
    ];
    for (name, (panels, legend)) in sil::plots::FIGURE_SVG_FILES.iter().zip(expected) {
        let path = dir.path().join(name);
        assert!(
            report.files.contains(&path),
            "{name} not listed in the report"
        );
        let svg = parse_svg(&path);
        assert_eq!(svg.size, ("1600".into(), "1100".into()), "{name}");
        // DOBC is drawn solid: one polyline per panel with the curve's points, plus the
        // short legend sample (2 points).
        let dobc: Vec<&Vec<(f64, f64)>> = svg
            .polylines
            .iter()
            .filter(|(stroke, _)| stroke == "#005AC8")
            .map(|(_, p)| p)
            .collect();
        let curves: Vec<_> = dobc.iter().filter(|p| p.len() > 50).collect();
        assert_eq!(curves.len(), panels, "{name}: DOBC curves");
        assert_eq!(
            dobc.len(),
            panels + 1,
            "{name}: DOBC curves and legend sample"
        );
        // Each legend label once, above every data point (outside the plots).
        let top_of_data = curves
            .iter()
            .flat_map(|p| p.iter().map(|q| q.1))
            .fold(f64::INFINITY, f64::min);
        for label in legend {
            let at: Vec<f64> = svg
                .texts
                .iter()
                .filter(|t| t.1 == *label)
                .map(|t| t.0)
                .collect();
            assert_eq!(at.len(), 1, "{name}: legend `{label}` in {:?}", svg.texts);
            assert!(
                at[0] + 20.0 < top_of_data,
                "{name}: legend `{label}` at y = {} over data from y = {top_of_data}",
                at[0]
            );
        }
        let count = |s: &str| svg.texts.iter().filter(|t| t.1 == s).count();
        for (m, label) in ["motor 1 fault", "motor 2 fault", "motor 3 fault"]
            .iter()
            .enumerate()
        {
            let want = if panels == 3 { 1 } else { 4 };
            assert_eq!(
                count(label),
                want,
                "{name}: onset label `{label}` (onset {m})"
            );
        }
    }
}

#[test]
fn every_figure_is_a_non_trivial_png() {
    let (dir, report) = written();
    for name in sil::plots::FIGURE_FILES {
        let path = dir.path().join(name);
        assert!(
            report.files.contains(&path),
            "{name} not listed in the report"
        );
        assert_eq!(png_size(&path), (1600, 1100), "{name}");
    }
}

#[test]
fn the_table_shows_both_controllers_and_the_verdict() {
    let (_, report) = written();
    let table = sil::format_table(report);
    let header = table.lines().nth(1).unwrap();
    assert!(
        header.contains("dobc") && header.contains("backstepping"),
        "{table}"
    );
    for row in [
        "post-fault RMS e_h [m]",
        "final 2 s mean e_h [m]",
        "saturated steps",
        "criteria",
    ] {
        assert!(
            table.lines().any(|l| l.starts_with(row)),
            "no row `{row}` in\n{table}"
        );
    }
    assert!(report.run(Law::Dobc).is_some() && report.run(Law::Backstepping).is_some());
}

#[test]
fn a_flight_log_joined_with_a_truth_log_gives_the_steps_samples() {
    // Split a steps.csv into the autopilot's and the plant's halves (with an extra column
    // each, as the real logs have), shift the truth times by a rounding error, join them back.
    let p = paper();
    let mut full = Vec::new();
    steps_csv::write_steps(&mut full, &p.dobc.samples[..500]).unwrap();
    let table =
        steps_csv::CsvTable::parse(std::str::from_utf8(&full).unwrap(), "steps.csv").unwrap();
    let pick = |names: &[&str], extra: &str, dt: f64| {
        let cols: Vec<usize> = names.iter().map(|n| table.column(n).unwrap()).collect();
        let mut names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        names.push(extra.to_string());
        let rows = table
            .rows
            .iter()
            .map(|r| {
                let mut row: Vec<f64> = cols.iter().map(|&c| r[c]).collect();
                row[0] += dt;
                row.push(1.0);
                row
            })
            .collect();
        steps_csv::CsvTable { names, rows }
    };
    let flight = pick(steps_csv::FLIGHT_COLUMNS, "mode", 0.0);
    let mut truth = pick(steps_csv::TRUTH_COLUMNS, "on_ground", 1e-12);
    truth.rows.insert(0, vec![-0.001; truth.names.len()]); // a physics sample before the first control step
    let joined = steps_csv::join_on_time(&flight, &truth, 1e-7).unwrap();
    let samples = steps_csv::samples_from_table(&joined).unwrap();
    assert!(samples == p.dobc.samples[..500], "joined samples differ");
    assert!(joined.column("mode").is_some() && joined.column("on_ground").is_some());

    truth.rows.remove(100);
    let err = steps_csv::join_on_time(&flight, &truth, 1e-7).unwrap_err();
    assert!(format!("{err}").contains("t_s = 0.099"), "{err}");
}
