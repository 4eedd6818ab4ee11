//! The rigid body's free dynamics: conservation laws without torque, hover equilibrium, free
//! fall, robustness to bad commands, and use through `Box<dyn Plant + Send>`.

use dobc::kinematics::{RigidState, rigid_state};
use dobc::{Model, State, Vec4, Vehicle};
use nalgebra::{UnitQuaternion, Vector3};
use plant::{FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};
use proptest::prelude::*;

fn no_ground() -> RigidBodyOptions {
    RigidBodyOptions {
        ground_contact: false,
        ..RigidBodyOptions::default()
    }
}

/// A small quadrotor with clearly unequal principal inertias, so `ω × I ω` matters.
fn asymmetric_vehicle() -> Vehicle {
    Vehicle {
        mass_kg: 1.5,
        inertia_kg_m2: [0.02, 0.035, 0.05],
        ..Vehicle::paper()
    }
}

fn at(position_ned_m: Vector3<f64>) -> RigidState {
    RigidState {
        position_ned_m,
        ..RigidState::default()
    }
}

/// Runs a torque-free body for 10 s at step `dt_s`; returns the largest relative drift of the
/// inertial angular momentum `R I ω` and of the rotational energy `½ ωᵀ I ω`, and the largest
/// change of the body rates.
fn torque_free_drift(dt_s: f64) -> (f64, f64, f64) {
    let v = asymmetric_vehicle();
    let i = Vector3::from(v.inertia_kg_m2);
    let initial = RigidState {
        position_ned_m: Vector3::new(0.0, 0.0, -100.0),
        attitude: UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        // Mostly about the (stable) major axis with large components on the other two: the
        // body rates precess strongly, so the gyroscopic term does real work.
        rates_frd_rad_s: Vector3::new(1.5, -0.8, 3.0),
        ..RigidState::default()
    };
    let mut rb = RigidBody::new(v, initial, FaultSchedule::default(), no_ground());
    let momentum = |s: &RigidState| s.attitude * i.component_mul(&s.rates_frd_rad_s);
    let energy = |s: &RigidState| 0.5 * s.rates_frd_rad_s.dot(&i.component_mul(&s.rates_frd_rad_s));
    let (l0, e0, w0) = (
        momentum(&initial),
        energy(&initial),
        initial.rates_frd_rad_s,
    );
    let (mut max_dl, mut max_de, mut max_dw) = (0.0_f64, 0.0_f64, 0.0_f64);
    let steps = (10.0 / dt_s).round() as usize;
    for _ in 0..steps {
        // Zero thrust: gravity acts on the translation only.
        rb.step(dt_s, &Vec4::zeros());
        let s = rb.truth().state;
        max_dl = max_dl.max((momentum(&s) - l0).norm() / l0.norm());
        max_de = max_de.max((energy(&s) - e0).abs() / e0);
        max_dw = max_dw.max((s.rates_frd_rad_s - w0).norm());
    }
    eprintln!(
        "10 s torque-free, dt {dt_s}: max rel |ΔL| {max_dl:.3e}, max rel |ΔE| {max_de:.3e}, max |Δω| {max_dw:.3}"
    );
    (max_dl, max_de, max_dw)
}

#[test]
fn torque_free_body_conserves_inertial_angular_momentum_and_rotational_energy() {
    let (dl, de, dw) = torque_free_drift(1e-3);
    // The body rates themselves must change a lot (else the gyroscopic term was idle).
    assert!(dw > 1.0, "body rates barely moved: {dw}");
    // Measured over 10 s at dt = 1 ms: relative drift of L 7.4e-13, of E 7.2e-14 (RK4's
    // truncation error is at round-off level here). Bound 1e-11.
    assert!(dl < 1e-11, "angular momentum drift {dl:.3e}");
    assert!(de < 1e-11, "rotational energy drift {de:.3e}");
}

#[test]
fn torque_free_drift_shrinks_as_dt_to_the_fourth() {
    // Where truncation dominates round-off, halving dt must cut the drift by about 2⁴ = 16:
    // the conservation holds to RK4 accuracy, not by accident.
    let (dl_a, de_a, _) = torque_free_drift(0.02);
    let (dl_b, de_b, _) = torque_free_drift(0.01);
    eprintln!("ratios: L {:.2}, E {:.2}", dl_a / dl_b, de_a / de_b);
    // Measured (dt 20 ms → 10 ms): L drift 1.17e-7 → 7.31e-9, ratio 15.9; E drift 2.0e-8 →
    // 9.0e-10, ratio 22.4 (order ≈ 4.5: the energy error's leading term partly cancels).
    // Bounds: ratio in 12–32, i.e. observed order between 3.6 and 5.
    assert!(
        (12.0..32.0).contains(&(dl_a / dl_b)),
        "L ratio {}",
        dl_a / dl_b
    );
    assert!(
        (12.0..32.0).contains(&(de_a / de_b)),
        "E ratio {}",
        de_a / de_b
    );
}

#[test]
fn hover_force_holds_both_plants_still() {
    let v = Vehicle::paper();
    let hover = Vec4::repeat(v.hover_force_n());
    let mut rb = RigidBody::new(
        v,
        at(Vector3::new(1.0, 2.0, -5.0)),
        FaultSchedule::default(),
        no_ground(),
    );
    let mut pp = PaperPlant::new(
        Model::paper(),
        State::new(Vec4::new(0.0, 0.0, 0.0, 5.0), Vec4::zeros()),
        FaultSchedule::default(),
    );
    for _ in 0..10_000 {
        rb.step(1e-3, &hover);
        pp.step(1e-3, &hover);
    }
    let s = rb.truth().state;
    let dp = (s.position_ned_m - Vector3::new(1.0, 2.0, -5.0)).norm();
    let dh = (pp.state().xi1[3] - 5.0).abs();
    eprintln!(
        "10 s hover: rigid |Δp| {dp:.3e} m, |v| {:.3e}; paper |Δh| {dh:.3e}",
        s.velocity_ned_m_s.norm()
    );
    // 4 · (m g / 4) = m g exactly in floating point for Table I: measured drift 0.
    // Bound 1e-9 m, far below anything a controller would notice, in case of round-off.
    assert!(dp < 1e-9 && s.velocity_ned_m_s.norm() < 1e-9 && s.rates_frd_rad_s.norm() < 1e-12);
    assert!(s.attitude.angle() < 1e-12);
    assert!(dh < 1e-9 && pp.state().xi2.norm() < 1e-9);
    // And the accelerometer reads the thrust: −g along body z.
    assert!(
        (rb.truth().specific_force_frd_m_s2 - Vector3::new(0.0, 0.0, -v.gravity_m_s2)).norm()
            < 1e-12
    );
}

#[test]
fn zero_thrust_without_ground_falls_as_g_t_squared_over_two() {
    let v = Vehicle::paper();
    let mut rb = RigidBody::new(
        v,
        at(Vector3::new(0.0, 0.0, -50.0)),
        FaultSchedule::default(),
        no_ground(),
    );
    let mut max_err = 0.0_f64;
    for k in 1..=3000 {
        rb.step(1e-3, &Vec4::zeros());
        let t = k as f64 * 1e-3;
        let s = rb.truth().state;
        max_err = max_err.max((s.position_ned_m.z - (-50.0 + 0.5 * v.gravity_m_s2 * t * t)).abs());
        max_err = max_err.max((s.velocity_ned_m_s.z - v.gravity_m_s2 * t).abs());
    }
    eprintln!("3 s free fall: max |z − z0 − g t²/2|, |vz − g t| = {max_err:.3e}");
    // RK4 is exact for constant acceleration: measured 2.1e-12 (round-off accumulated over
    // 3000 steps at |z| ≈ 50 m). Bound 1e-10.
    assert!(max_err < 1e-10);
    // Free fall: the accelerometer reads zero.
    assert_eq!(rb.truth().specific_force_frd_m_s2, Vector3::zeros());
    assert!(!rb.truth().on_ground);
}

#[test]
fn linear_drag_gives_terminal_velocity_relative_to_the_wind() {
    // m v̇ = m g − k (v − w): v → w + m g / k along z, and → w horizontally.
    let v = Vehicle::paper();
    let k = 2.0;
    let wind = Vector3::new(3.0, -1.0, 0.0);
    let opts = RigidBodyOptions {
        ground_contact: false,
        wind_ned_m_s: wind,
        linear_drag_n_s_m: k,
        ..RigidBodyOptions::default()
    };
    let mut rb = RigidBody::new(
        v,
        at(Vector3::new(0.0, 0.0, -1000.0)),
        FaultSchedule::default(),
        opts,
    );
    for _ in 0..20_000 {
        rb.step(1e-3, &Vec4::zeros()); // time constant m / k = 1 s: 20 s is 20 time constants
    }
    let expect = wind + Vector3::new(0.0, 0.0, v.mass_kg * v.gravity_m_s2 / k);
    let t = rb.truth();
    // e^−20 · 9.81 m/s ≈ 2e-8: bound 1e-6.
    assert!(
        (t.state.velocity_ned_m_s - expect).norm() < 1e-6,
        "{:?}",
        t.state.velocity_ned_m_s
    );
    // At terminal velocity drag balances weight: the accelerometer reads −g (drag pushes up).
    assert!((t.specific_force_frd_m_s2 - Vector3::new(0.0, 0.0, -v.gravity_m_s2)).norm() < 1e-6);
}

#[test]
fn roll_torque_from_rotor_geometry_matches_the_allocation_matrix() {
    // Motor 4 (left, y = −l) pushes harder than motor 2 (right): positive roll acceleration
    // τx = l (F4 − F2) / Ix, eq. (1), in both plants.
    let v = Vehicle::paper();
    let fh = v.hover_force_n();
    let cmd = Vec4::new(fh, fh - 0.1, fh, fh + 0.1);
    let mut rb = RigidBody::new(
        v,
        at(Vector3::new(0.0, 0.0, -5.0)),
        FaultSchedule::default(),
        no_ground(),
    );
    rb.step(1e-3, &cmd);
    let p_dot = rb.truth().state.rates_frd_rad_s.x / 1e-3;
    let expect = v.arm_m * 0.2 / v.inertia_kg_m2[0];
    assert!(
        (p_dot - expect).abs() < 1e-9 * expect.abs().max(1.0),
        "{p_dot} vs {expect}"
    );
}

#[test]
fn non_finite_commands_act_as_zero_force_and_bad_dt_changes_nothing() {
    let v = Vehicle::paper();
    let fh = v.hover_force_n();
    let mut a = RigidBody::new(
        v,
        at(Vector3::new(0.0, 0.0, -5.0)),
        FaultSchedule::default(),
        no_ground(),
    );
    let mut b = a.clone();
    for _ in 0..100 {
        a.step(1e-3, &Vec4::new(f64::NAN, fh, f64::INFINITY, fh));
        b.step(1e-3, &Vec4::new(0.0, fh, 0.0, fh));
    }
    assert_eq!(a.truth(), b.truth());
    assert!(a.truth().state.is_finite());
    let before = a.truth();
    a.step(f64::NAN, &Vec4::repeat(fh));
    a.step(-1e-3, &Vec4::repeat(fh));
    a.step(0.0, &Vec4::repeat(fh));
    assert_eq!(a.truth(), before);

    // The paper plant follows the same rules.
    let initial = State::new(Vec4::new(0.0, 0.0, 0.0, 5.0), Vec4::zeros());
    let mut p = PaperPlant::new(Model::paper(), initial, FaultSchedule::default());
    let mut q = p.clone();
    for _ in 0..100 {
        p.step(1e-3, &Vec4::new(fh, f64::NEG_INFINITY, fh, f64::NAN));
        q.step(1e-3, &Vec4::new(fh, 0.0, fh, 0.0));
    }
    assert_eq!(p.truth(), q.truth());
    let before = p.truth();
    p.step(f64::INFINITY, &Vec4::repeat(fh));
    p.step(-1.0, &Vec4::repeat(fh));
    assert_eq!(p.truth(), before);
}

#[test]
fn both_plants_run_behind_a_boxed_trait_object() {
    let v = Vehicle::paper();
    let initial = State::new(Vec4::new(0.0, 0.0, 0.0, 2.0), Vec4::zeros());
    let mut plants: Vec<Box<dyn Plant + Send>> = vec![
        Box::new(PaperPlant::new(
            Model::paper(),
            initial,
            FaultSchedule::default(),
        )),
        Box::new(RigidBody::new(
            v,
            rigid_state(&initial, [0.0, 0.0], [0.0, 0.0]),
            FaultSchedule::default(),
            RigidBodyOptions::default(),
        )),
    ];
    let climb = Vec4::repeat(v.hover_force_n() * 1.1);
    for p in &mut plants {
        for _ in 0..1000 {
            p.step(1e-3, &climb);
        }
        // 1 s at 0.1 g up: h = 2 + 0.981 / 2 (to within the RK4 round-off).
        let h = -p.truth().state.position_ned_m.z;
        assert!((h - (2.0 + 0.5 * 0.1 * v.gravity_m_s2)).abs() < 1e-9, "{h}");
        assert!((p.time_s() - 1.0).abs() < 1e-12);
        assert_eq!(p.truth().force_cmd_n, climb);
    }
    // Send: a boxed plant moves to another thread.
    let p = plants.pop().unwrap();
    let t = std::thread::spawn(move || p.truth().time_s).join().unwrap();
    assert!((t - 1.0).abs() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    /// Whatever the commands, the attitude stays a unit quaternion and the state finite.
    #[test]
    fn attitude_stays_unit_and_state_finite(
        f in prop::array::uniform4(-5.0f64..20.0),
        w in prop::array::uniform3(-10.0f64..10.0),
        steps in 1usize..400,
        lag in prop::sample::select(vec![0.0, 0.005, 0.05]),
    ) {
        let v = asymmetric_vehicle();
        let initial = RigidState { rates_frd_rad_s: Vector3::from(w), ..at(Vector3::new(0.0, 0.0, -1.0)) };
        let opts = RigidBodyOptions { motor_time_constant_s: lag, ..RigidBodyOptions::default() };
        let mut rb = RigidBody::new(v, initial, FaultSchedule::default(), opts);
        let cmd = Vec4::from(f);
        for _ in 0..steps {
            rb.step(2e-3, &cmd);
            let s = rb.truth().state;
            prop_assert!(s.is_finite());
            prop_assert!((s.attitude.quaternion().norm() - 1.0).abs() < 1e-12);
            // The ground (on by default) is never penetrated.
            prop_assert!(s.position_ned_m.z <= 0.0);
        }
    }
}
