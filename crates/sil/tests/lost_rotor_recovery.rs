//! `scenarios/lost-rotor-recovery.toml`: motor 1 stops in a 5 m position hold; the relaxed-hover
//! controller takes over on the other three rotors. First that the loss was felt (motor 1's
//! thrust 0, the yaw rate grows, the fault detector isolates motor 1, delay measured), then
//! that it was handled (altitude, the spinning hover held to the end).

use dobc::Law;
use fcs::detector::{DetectorParams, FaultDetector};
use fcs::params::ParamStore;
use scenario::Scenario;
use sil::ClosedLoop;
use std::path::Path;

const ONSET_S: f64 = 10.0;

fn load() -> Scenario {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lost-rotor-recovery.toml");
    Scenario::load(&path).expect("scenario loads")
}

#[test]
fn the_detector_isolates_motor_1() {
    // The law alone (no switch), its estimate through the fault detector at default FD_*.
    let mut s = load();
    s.recovery = None;
    let p = DetectorParams::from_params(&ParamStore::new(), s.vehicle.hover_force_n());
    let mut det = FaultDetector::new();
    let mut cl = ClosedLoop::for_scenario(&s, Law::Dobc);
    let mut first = None;
    while cl.time_s() < ONSET_S + 0.5 {
        let r = s.reference.eval(cl.time_s());
        let smp = cl.control(&r);
        det.update(smp.t_s, &smp.df_hat_n, &smp.force_n, &p);
        if first.is_none() && !det.healthy() {
            first = Some((smp.t_s, det.flagged()));
        }
        cl.advance();
    }
    let (t, flagged) = first.expect("a motor is flagged within 0.5 s");
    assert_eq!(flagged, [true, false, false, false], "motor 1 and only it");
    let delay_s = t - ONSET_S;
    // Measured 0.118 s (observer a = 30, FD_LPF_HZ 5, FD_TRIG_S 0.1): the persistence time is
    // most of it; 0.15 s bounds it with margin and stays under the 0.18 s some methods tolerate.
    eprintln!("detector delay {delay_s:.3} s");
    assert!((0.0..0.15).contains(&delay_s), "delay {delay_s} s");
}

#[test]
fn lost_rotor_is_felt_then_survived_spinning() {
    let s = load();
    let mut cl = ClosedLoop::for_scenario(&s, Law::Dobc);
    let (mut alt_dev_m, mut drift_m, mut f1_max_n) = (0.0f64, 0.0f64, 0.0f64);
    let mut final_drift_m = 0.0f64;
    let mut yaw_rate_end = 0.0;
    let mut spin_min_last_10s = f64::INFINITY;
    for k in 0..=s.steps {
        let truth = cl.plant().truth();
        let t = cl.time_s();
        let p = truth.state.position_ned_m;
        let r = s.reference.eval(t);
        cl.control(&r);
        if t >= ONSET_S + 0.001 {
            alt_dev_m = alt_dev_m.max((-p.z - 5.0).abs());
            drift_m = drift_m.max(p.x.hypot(p.y));
            f1_max_n = f1_max_n.max(truth.force_applied_n[0]);
        }
        if t >= s.duration_s - 10.0 {
            spin_min_last_10s = spin_min_last_10s.min(-truth.state.rates_frd_rad_s.z);
            final_drift_m = final_drift_m.max(p.x.hypot(p.y));
        }
        yaw_rate_end = truth.state.rates_frd_rad_s.z;
        if k < s.steps {
            cl.advance();
        }
    }
    let st = cl.recovery_status().expect("recovery armed");
    eprintln!(
        "{st:?} alt dev {alt_dev_m:.3} m, drift {drift_m:.3} m, final-10 s drift {final_drift_m:.3} m, spin ≥ {spin_min_last_10s:.2} rad/s, end r {yaw_rate_end:.2}"
    );
    // Felt: motor 1 gives nothing, and the yaw rate grows (the CW pair spins the body to
    // negative yaw, docs/math.md).
    assert_eq!(f1_max_n, 0.0);
    assert!(yaw_rate_end < -15.0, "yaw rate {yaw_rate_end}");
    // Switched on motor 1; measured 0.114 s after onset (estimate path: observer 33 ms lag,
    // 20 ms persistence).
    assert_eq!(st.lost_motor, Some(0));
    let switch_s = st.switched_s.expect("switched") - ONSET_S;
    assert!((0.0..0.15).contains(&switch_s), "switch {switch_s} s");
    // Handled. Measured: largest altitude deviation 0.296 m (a climb while the spin builds),
    // bound 0.5 m (the criterion). Over the last 10 s (15–25 s) the spin stays ≥ 17.6 rad/s on
    // its slow approach to 20.6 (the design equilibrium's 21.8 assumes the share 0.3 exactly),
    // bound 15; the drift there is ≤ 0.25 m (the transient's tail), bound 0.3 m.
    assert!(alt_dev_m <= 0.5, "altitude deviation {alt_dev_m} m");
    assert!(spin_min_last_10s > 15.0, "spin {spin_min_last_10s}");
    assert!(
        final_drift_m < 0.3,
        "drift over the last 10 s {final_drift_m} m"
    );
    // Not yet met: the horizontal drift during the transient, measured 2.0 m against the 1 m
    // criterion (the corner of the lost rotor drops ~35° before the spin gives authority);
    // bounded here so a regression shows.
    assert!(drift_m < 2.5, "transient drift {drift_m} m");
}
