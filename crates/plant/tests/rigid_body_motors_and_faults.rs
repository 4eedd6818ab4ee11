//! Rotor forces in the rigid body: the first-order motor lag, and faults applied exactly as the
//! schedule says.

use dobc::kinematics::RigidState;
use dobc::{Vec4, Vehicle};
use nalgebra::Vector3;
use plant::{FaultEvent, FaultKind, FaultSchedule, Plant, RigidBody, RigidBodyOptions};

fn airborne() -> RigidState {
    RigidState {
        position_ned_m: Vector3::new(0.0, 0.0, -100.0),
        ..RigidState::default()
    }
}

fn lagged(tau_s: f64) -> RigidBodyOptions {
    RigidBodyOptions {
        motor_time_constant_s: tau_s,
        ground_contact: false,
        ..RigidBodyOptions::default()
    }
}

/// Fraction of a command step reached by motor 1 after `t_s`, stepping at `dt_s`.
fn step_response(tau_s: f64, dt_s: f64, t_s: f64) -> f64 {
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(v, airborne(), FaultSchedule::default(), lagged(tau_s));
    let f0 = v.hover_force_n();
    assert_eq!(rb.truth().force_applied_n[0], f0, "starts at hover");
    let cmd = Vec4::repeat(f0 + 2.0);
    let n = (t_s / dt_s).round() as usize;
    for _ in 0..n {
        rb.step(dt_s, &cmd);
    }
    (rb.truth().force_applied_n[0] - f0) / 2.0
}

#[test]
fn motor_lag_reaches_63_percent_of_a_step_after_one_time_constant() {
    let tau = 0.05;
    let after_tau = step_response(tau, 1e-3, tau);
    let expect = 1.0 - (-1.0_f64).exp(); // 0.632
    eprintln!("after τ: {after_tau:.12} (exact {expect:.12})");
    // RK4 on Ḟ = (u − F)/τ with dt/τ = 0.02: local error ≈ (dt/τ)⁵/120 per step, measured
    // |error| 5.0e-10 after 50 steps. Bound 1e-8.
    assert!((after_tau - expect).abs() < 1e-8, "{after_tau}");
    let after_5tau = step_response(tau, 1e-3, 5.0 * tau);
    assert!(
        (after_5tau - (1.0 - (-5.0_f64).exp())).abs() < 1e-8,
        "{after_5tau}"
    );
}

#[test]
fn motor_lag_shorter_than_the_step_is_resolved_by_sub_steps() {
    // dt = 10 ms, τ = 5 ms: two time constants per step; RK4 over the whole step would be
    // inaccurate (dt/τ = 2), the sub-steps of τ/2 keep it accurate.
    let r = step_response(0.005, 0.01, 0.01);
    let expect = 1.0 - (-2.0_f64).exp();
    eprintln!("τ = dt/2, after one step: {r:.9} (exact {expect:.9})");
    // Four RK4 sub-steps of h/τ = 0.5: measured |error| 2.1e-4 (a single RK4 step of
    // h/τ = 2 would be off by 0.2). Bound 1e-3.
    assert!((r - expect).abs() < 1e-3, "{r}");
}

#[test]
fn motor_lag_far_below_the_step_is_instantaneous() {
    // τ < dt / (2 · MAX_SUBSTEPS) is not resolved: the rotors produce the command at once.
    let r = step_response(1e-6, 1e-3, 1e-3);
    assert_eq!(r, 1.0);
}

#[test]
fn lagged_thrust_drives_the_vertical_acceleration() {
    // The accelerometer (specific force) reads the lagged force, not the command.
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(v, airborne(), FaultSchedule::default(), lagged(0.05));
    rb.step(1e-3, &Vec4::zeros());
    let t = rb.truth();
    assert!(
        t.force_applied_n.sum() > 0.9 * 4.0 * v.hover_force_n(),
        "lag keeps most of the thrust after 1 ms"
    );
    assert!((t.specific_force_frd_m_s2.z + t.force_applied_n.sum() / v.mass_kg).abs() < 1e-12);
}

/// The paper's kinds of fault and the others, on all four motors, including one that ends.
fn mixed_faults() -> FaultSchedule {
    FaultSchedule::new(vec![
        FaultEvent {
            motor: 0,
            start_s: 0.2,
            ramp_s: 0.3,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 1.0,
                amp_n: 0.5,
                omega_rad_s: 20.0,
                phase_rad: 0.3,
            },
        },
        FaultEvent {
            motor: 1,
            start_s: 0.4,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Partial { fraction: 0.3 },
        },
        FaultEvent {
            motor: 2,
            start_s: 0.6,
            ramp_s: 0.0,
            end_s: Some(0.8),
            kind: FaultKind::Total,
        },
        FaultEvent {
            motor: 3,
            start_s: 0.1,
            ramp_s: 0.0,
            end_s: None,
            // Larger than the command: the applied force clamps at 0.
            kind: FaultKind::Offset {
                bias_n: 6.0,
                amp_n: 0.0,
                omega_rad_s: 0.0,
                phase_rad: 0.0,
            },
        },
    ])
}

#[test]
fn applied_force_and_reported_delta_are_exactly_the_schedule() {
    let v = Vehicle::paper();
    let faults = mixed_faults();
    let mut rb = RigidBody::new(v, airborne(), faults.clone(), lagged(0.0));
    let mut felt = [false; 4];
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        let cmd = Vec4::new(5.0 + (3.0 * t).sin(), 4.9, 5.1 - t, 4.8);
        rb.step(1e-3, &cmd);
        let tr = rb.truth();
        let t1 = rb.time_s();
        assert_eq!(tr.force_cmd_n, cmd);
        assert_eq!(tr.force_applied_n, faults.apply(t1, &cmd), "t = {t1}");
        assert_eq!(tr.delta_f_n, faults.delta_f(t1, &cmd), "t = {t1}");
        assert!(
            (tr.specific_force_frd_m_s2.z + tr.force_applied_n.sum() / v.mass_kg).abs() < 1e-12
        );
        for (i, f) in felt.iter_mut().enumerate() {
            *f |= tr.delta_f_n[i] < -0.1;
        }
    }
    assert_eq!(felt, [true; 4], "every fault was felt");
    // The total fault on motor 3 ended at 0.8 s.
    assert_eq!(rb.truth().delta_f_n[2], 0.0);
}

#[test]
fn constant_faults_act_like_the_reduced_command() {
    // With abrupt constant faults from t = 0, commanding F to the faulty vehicle is the same as
    // commanding the reduced force to a healthy one, step by step, to the bit: the fault acts
    // on the force and nowhere else.
    let v = Vehicle::paper();
    let faults = FaultSchedule::new(vec![
        FaultEvent {
            motor: 1,
            start_s: 0.0,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 1.4715,
                amp_n: 0.0,
                omega_rad_s: 0.0,
                phase_rad: 0.0,
            },
        },
        FaultEvent {
            motor: 3,
            start_s: 0.0,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Total,
        },
    ]);
    let mut faulty = RigidBody::new(v, airborne(), faults, lagged(0.0));
    let mut healthy = RigidBody::new(v, airborne(), FaultSchedule::default(), lagged(0.0));
    let cmd = Vec4::new(5.0, 6.0, 5.0, 4.0);
    let reduced = Vec4::new(5.0, 6.0 - 1.4715, 5.0, 0.0);
    for _ in 0..1000 {
        faulty.step(1e-3, &cmd);
        healthy.step(1e-3, &reduced);
    }
    assert_eq!(faulty.truth().state, healthy.truth().state);
    // And the fault made a difference: with motor 4 (left, y = −l) dead, τx = l (F4 − F2) < 0
    // and the vehicle rolls left, p < 0.
    assert!(faulty.truth().state.rates_frd_rad_s.x < -0.1);
}

#[test]
fn live_injection_takes_effect_from_the_next_step() {
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(v, airborne(), FaultSchedule::default(), lagged(0.0));
    let hover = Vec4::repeat(v.hover_force_n());
    for _ in 0..100 {
        rb.step(1e-3, &hover);
    }
    assert_eq!(rb.truth().delta_f_n, Vec4::zeros());
    let now = rb.time_s();
    rb.faults_mut().inject(FaultEvent {
        motor: 2,
        start_s: now,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Partial { fraction: 0.5 },
    });
    rb.step(1e-3, &hover);
    assert!((rb.truth().delta_f_n[2] + 0.5 * v.hover_force_n()).abs() < 1e-12);
    let now = rb.time_s();
    rb.faults_mut().clear(None, now);
    rb.step(1e-3, &hover);
    assert_eq!(rb.truth().delta_f_n, Vec4::zeros());
}

#[test]
fn lagged_motor_follows_the_faulted_command() {
    // With lag, a total fault makes the rotor spin down with the lag, not at once, while the
    // reported ΔF (the fault itself) is the full loss at once.
    let v = Vehicle::paper();
    let fh = v.hover_force_n();
    let onset_s = 0.1;
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor: 0,
        start_s: onset_s,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Total,
    }]);
    let mut rb = RigidBody::new(v, airborne(), faults, lagged(0.05));
    let hover = Vec4::repeat(fh);
    let mut just_after = None;
    for k in 1..=150 {
        rb.step(1e-3, &hover);
        if k == 101 {
            just_after = Some(rb.truth());
        }
    }
    let just_after = just_after.unwrap();
    assert_eq!(just_after.delta_f_n[0], -fh);
    assert!(
        just_after.force_applied_n[0] > 0.95 * fh,
        "spun down at once: {}",
        just_after.force_applied_n[0]
    );
    let f = rb.truth().force_applied_n[0];
    let expect = fh * (-1.0_f64).exp();
    eprintln!("τ after a total fault: F = {f:.6} N, F_H e^-1 = {expect:.6} N");
    // The abrupt onset falls on a step boundary, so RK4 sees it in one stage of the step
    // before (weight 1/6): an error of about F_H dt / (6 τ) e^-1 ≈ 6e-3 N expected, measured
    // 6.0e-3 N. Bound 1.5e-2 N (0.3 % of F_H).
    assert!((f - expect).abs() < 1.5e-2, "{f} vs {expect}");
    assert_eq!(rb.truth().delta_f_n[0], -fh);
}
