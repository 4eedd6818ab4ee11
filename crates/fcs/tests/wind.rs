//! Wind is not a fault: `scenarios/gusty.toml` (8 m/s mean wind, Dryden turbulence, gusts to
//! 12 m/s) flown by DOBC through `fcs::FaultDetector` with the default parameters, and
//! `scenarios/gusty-loss.toml`, the same wind with a real 20 % loss on motor 3.
//!
//! Each test first checks that the wind was felt (the vehicle carried downwind, the attitude
//! and the estimates moved), then that the detector stays quiet, or names the right motor.

use dobc::{Dobc, Law, Vec4};
use fcs::detector::{DetectorEvent, DetectorParams, FaultDetector};
use fcs::params::ParamStore;
use scenario::Scenario;
use std::path::Path;

struct Flight {
    events: Vec<DetectorEvent>,
    /// Largest |ΔF̂ᵢ| over all motors and samples after the first second [N].
    max_abs_df_hat_n: f64,
    /// Largest filtered loss −ΔF̂ᵢ the detector saw, and for how long in one stretch it stayed
    /// above the trigger level (what the rule without the isolation margin would have
    /// flagged after FD_TRIG_S) [N], [s].
    max_filtered_loss_n: f64,
    longest_raw_above_trigger_s: f64,
    /// Largest horizontal distance from the start [m] and largest |φ|, |θ| [rad].
    max_drift_m: f64,
    max_tilt_rad: f64,
    trigger_n: f64,
}

fn load(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn fly(sc: &Scenario) -> Flight {
    let mut plant = sc.build_plant();
    let mut dobc = Dobc::new(sc.model, sc.gains, Law::Dobc, sc.dt_s, &plant.paper_state());
    let params = DetectorParams::from_params(&ParamStore::new(), sc.vehicle.hover_force_n());
    let mut det = FaultDetector::new();
    let mut f = Flight {
        events: Vec::new(),
        max_abs_df_hat_n: 0.0,
        max_filtered_loss_n: 0.0,
        longest_raw_above_trigger_s: 0.0,
        max_drift_m: 0.0,
        max_tilt_rad: 0.0,
        trigger_n: params.trigger_n,
    };
    let mut above_since: [Option<f64>; 4] = [None; 4];
    for k in 0..=sc.steps {
        let t = sc.time_of_step(k);
        let xi = plant.paper_state();
        let st = dobc.step(&xi, &sc.reference.eval(t));
        f.events
            .extend(det.update(t, &st.df_hat, &st.force_n, &params).iter());
        if t >= 1.0 {
            f.max_abs_df_hat_n = f.max_abs_df_hat_n.max(st.df_hat.amax());
        }
        let loss: &Vec4 = det.loss_n();
        for i in 0..4 {
            f.max_filtered_loss_n = f.max_filtered_loss_n.max(loss[i]);
            if loss[i] > params.trigger_n {
                let since = *above_since[i].get_or_insert(t);
                f.longest_raw_above_trigger_s = f.longest_raw_above_trigger_s.max(t - since);
            } else {
                above_since[i] = None;
            }
        }
        let truth = plant.truth();
        let p = truth.state.position_ned_m;
        f.max_drift_m = f.max_drift_m.max(p.x.hypot(p.y));
        f.max_tilt_rad = f.max_tilt_rad.max(xi.xi1[0].abs().max(xi.xi1[1].abs()));
        if k < sc.steps {
            plant.step(sc.dt_s, &st.force_n);
        }
    }
    f
}

/// Measured on gusty.toml (default detector parameters): carried 111 m downwind, max tilt
/// 0.050°, max |ΔF̂| 0.368 N, largest filtered loss 0.362 N against the 0.392 N trigger, no
/// event. The "felt" thresholds below keep a factor of two or more from those figures.
#[test]
fn a_gusty_hover_is_felt_but_raises_no_motor_alarm() {
    let f = fly(&load("gusty.toml"));
    // Felt: the wind carried the vehicle off and moved its attitude and estimates.
    assert!(f.max_drift_m > 40.0, "drift {} m", f.max_drift_m);
    assert!(
        f.max_tilt_rad.to_degrees() > 0.02,
        "tilt {}°",
        f.max_tilt_rad.to_degrees()
    );
    assert!(
        f.max_abs_df_hat_n > 0.15,
        "max |ΔF̂| {} N",
        f.max_abs_df_hat_n
    );
    // Handled: no motor alarm.
    assert!(f.events.is_empty(), "false alarms in wind: {:?}", f.events);
}

/// The same wind with the drag acting 8 cm above the centre of mass instead of 3 cm: the
/// wind's pitch moment now loads motors 1 and 3 as an opposite-sign pair beyond the trigger
/// level, which a per-motor threshold alone would flag (measured: filtered loss 0.585 N,
/// above the 0.392 N trigger for 1.64 s in one stretch, FD_TRIG_S being 0.1 s). The isolation margin sees a pair, not one motor, and stays quiet.
#[test]
fn a_drag_moment_beyond_the_trigger_is_not_read_as_a_motor() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/gusty.toml"),
    )
    .unwrap();
    let text = text.replace(
        "centre_of_pressure_frd_m = [0.0, 0.0, -0.03]",
        "centre_of_pressure_frd_m = [0.0, 0.0, -0.08]",
    );
    assert!(text.contains("-0.08]"));
    let sc = Scenario::from_toml_str(&text, "gusty.toml, centre of pressure 8 cm up").unwrap();
    let f = fly(&sc);
    assert!(
        f.max_filtered_loss_n > f.trigger_n && f.longest_raw_above_trigger_s > 0.1,
        "the per-motor loss alone must cross the trigger for longer than FD_TRIG_S here: \
         {} N for {} s",
        f.max_filtered_loss_n,
        f.longest_raw_above_trigger_s
    );
    assert!(f.events.is_empty(), "false alarms in wind: {:?}", f.events);
}

/// Measured on gusty-loss.toml: motor 3 detected 151 ms after the onset, reported as a 17 %
/// loss at detection (23 % and then 21 % as the estimate converged in the gust); no other
/// motor ever flagged.
#[test]
fn a_real_loss_in_the_same_wind_is_isolated_to_the_right_motor() {
    let sc = load("gusty-loss.toml");
    let onset = sc.fault_onset_s().unwrap();
    let f = fly(&sc);
    assert!(f.max_drift_m > 40.0, "drift {} m", f.max_drift_m);
    let detected: Vec<_> = f
        .events
        .iter()
        .filter_map(|e| match *e {
            DetectorEvent::Detected {
                motor_index,
                time_s,
                loss_frac,
                ..
            } => Some((motor_index, time_s, loss_frac)),
            _ => None,
        })
        .collect();
    assert_eq!(detected.len(), 1, "{:?}", f.events);
    let (motor, t, frac) = detected[0];
    assert_eq!(motor, 2, "isolated to motor {} instead of 3", motor + 1);
    let delay = t - onset;
    assert!((0.0..0.3).contains(&delay), "detection delay {delay} s");
    assert!((0.1..0.3).contains(&frac), "reported loss {frac}");
    assert!(
        !f.events
            .iter()
            .any(|e| matches!(e, DetectorEvent::Cleared { .. })),
        "{:?}",
        f.events
    );
}
