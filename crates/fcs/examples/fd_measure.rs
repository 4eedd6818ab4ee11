//! Measures the fault detector (detection delay, isolation, reported size, false alarms) on
//! closed loops and prints the tables of `docs/fault-detection.md`:
//!
//! ```text
//! cargo run --release -p ftquad-fcs --example fd_measure
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use common::{PlantKind, false_alarm_run, measure_detection, moderate_noise};

fn main() {
    let minutes: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10.0);
    println!("## Detection: hover at 5 m, partial loss on one motor at t = 2 s\n");
    println!(
        "| plant | noise | loss | onset | motor 1 | motor 2 | motor 3 | motor 4 | reported at detection | last reported (true) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for kind in [PlantKind::Paper, PlantKind::Rigid, PlantKind::RigidLag] {
        for noisy in [false, true] {
            if noisy && kind != PlantKind::Rigid {
                continue;
            }
            for ramp in [0.0, 1.0] {
                for frac in [0.15, 0.30, 0.60] {
                    let mut cells = vec![];
                    let mut rep = String::new();
                    let mut last = String::new();
                    for m in 0..4 {
                        let noise = noisy.then(|| (moderate_noise(), 7 + m as u64));
                        let d = measure_detection(kind, m, frac, ramp, noise);
                        let cell = match d.first {
                            Some((who, t)) if who == m && !d.wrong_motor_flagged => {
                                let from_true = d
                                    .true_crossing_s
                                    .map(|c| {
                                        format!(" ({:.0} ms after true crossing)", 1e3 * (t - c))
                                    })
                                    .unwrap_or_default();
                                if ramp > 0.0 {
                                    format!("{:.0} ms{from_true}", 1e3 * t)
                                } else {
                                    format!("{:.0} ms", 1e3 * t)
                                }
                            }
                            Some((who, t)) => {
                                format!("**wrong: motor {} at {:.0} ms**", who + 1, 1e3 * t)
                            }
                            None => "**missed**".to_string(),
                        };
                        cells.push(cell);
                        if m == 1 {
                            rep = format!(
                                "{:.0} % ({:.2} N)",
                                100.0 * d.reported_at_detection.1,
                                d.reported_at_detection.0
                            );
                            last = format!(
                                "{:.0} % ({:.2} N; true {:.2} N)",
                                100.0 * d.reported_last.1,
                                d.reported_last.0,
                                d.reported_last.2
                            );
                        }
                    }
                    println!(
                        "| {} | {} | {:.0} % | {} | {} | {} | {} | {} | {rep} | {last} |",
                        kind.name(),
                        if noisy { "moderate" } else { "none" },
                        100.0 * frac,
                        if ramp > 0.0 {
                            "ramped 1 s".to_string()
                        } else {
                            "abrupt".to_string()
                        },
                        cells[0],
                        cells[1],
                        cells[2],
                        cells[3]
                    );
                }
            }
        }
    }
    println!("\n## False alarms: {minutes} min of healthy flight along the paper references\n");
    println!(
        "| plant | noise | detections | largest filtered loss estimate | RMS | largest altitude error |"
    );
    println!("|---|---|---|---|---|---|");
    for kind in [PlantKind::Paper, PlantKind::Rigid, PlantKind::RigidLag] {
        for noisy in [false, true] {
            let r = false_alarm_run(kind, minutes * 60.0, noisy.then(|| (moderate_noise(), 42)));
            println!(
                "| {} | {} | {} | {:.3} N | {:.3} N | {:.4} m |",
                kind.name(),
                if noisy { "moderate" } else { "none" },
                r.detections,
                r.max_loss_n,
                r.rms_loss_n,
                r.max_alt_err_m
            );
        }
    }
}
