//! The rigid body's air and rotational-drag terms against closed forms: rotational damping
//! (linear: exponential spin-down, steady spin τ/D₁; quadratic: √(τ/D₂)), a lost rotor's zero
//! thrust and torque, translational drag (linear and quadratic velocity relaxations), the drag
//! moment about the centre of pressure, the 1-cosine gust and the Dryden turbulence statistics.

use dobc::kinematics::RigidState;
use dobc::{Vec4, Vehicle};
use nalgebra::Vector3;
use plant::{
    FaultEvent, FaultKind, FaultSchedule, Gust, MAX_GUSTS, Plant, RigidBody, RigidBodyOptions,
    Turbulence,
};

fn aloft() -> RigidState {
    RigidState {
        position_ned_m: Vector3::new(0.0, 0.0, -1000.0),
        ..RigidState::default()
    }
}

fn free(options: RigidBodyOptions) -> RigidBodyOptions {
    RigidBodyOptions {
        ground_contact: false,
        ..options
    }
}

fn hover(v: &Vehicle) -> Vec4 {
    Vec4::repeat(v.hover_force_n())
}

/// Linear yaw damping alone: r(t) = r₀ e^{−D₁ t / I_z} (level, balanced rotors).
#[test]
fn linear_yaw_damping_spins_down_exponentially() {
    let v = Vehicle::paper();
    let d1 = 0.5;
    let opts = free(RigidBodyOptions {
        angular_damping_n_m_s_rad: Vector3::new(0.0, 0.0, d1),
        ..RigidBodyOptions::default()
    });
    let initial = RigidState {
        rates_frd_rad_s: Vector3::new(0.0, 0.0, 5.0),
        ..aloft()
    };
    let mut rb = RigidBody::new(v, initial, FaultSchedule::default(), opts);
    for _ in 0..2000 {
        rb.step(1e-3, &hover(&v));
    }
    let expected = 5.0 * (-d1 * 2.0 / v.inertia_kg_m2[2]).exp();
    let r = rb.truth().state.rates_frd_rad_s.z;
    // RK4 at 1 ms on a 2.5 s time constant: error ~1e-13 relative.
    assert!((r - expected).abs() < 1e-9, "{r} vs {expected}");
}

/// Unbalanced reaction torque τ = k (F₂ + F₄ − F₁ − F₃) on the "+" frame against damping: the
/// yaw rate settles at τ / D₁ (linear) and at √(τ / D₂) (quadratic).
#[test]
fn unbalanced_rotors_spin_up_to_the_damping_balance() {
    let v = Vehicle::paper();
    let k = v.yaw_moment_per_force_m();
    let fh = v.hover_force_n();
    let cmd = Vec4::new(fh - 1.0, fh + 1.0, fh - 1.0, fh + 1.0);
    let tau = k * 4.0;
    for (opts, expected) in [
        (
            RigidBodyOptions {
                angular_damping_n_m_s_rad: Vector3::new(0.0, 0.0, 0.2),
                ..RigidBodyOptions::default()
            },
            tau / 0.2,
        ),
        (
            RigidBodyOptions {
                angular_drag_n_m_s2_rad2: Vector3::new(0.0, 0.0, 0.05),
                ..RigidBodyOptions::default()
            },
            (tau / 0.05_f64).sqrt(),
        ),
    ] {
        let mut rb = RigidBody::new(v, aloft(), FaultSchedule::default(), free(opts));
        // 240 s: over 25 time constants of either model near the balance (linear:
        // I_z / D₁ = 6.2 s; quadratic: I_z / (2 D₂ r) = 9.0 s), so within 1e-6 of it.
        for _ in 0..24_000 {
            rb.step(1e-2, &cmd);
        }
        let r = rb.truth().state.rates_frd_rad_s.z;
        assert!((r - expected).abs() < 1e-6 * expected, "{r} vs {expected}");
    }
}

/// A stopped rotor gives neither thrust nor reaction torque: with motor 1 of the "+" frame off
/// and the others at F, the yaw acceleration is k (F₂ − F₃ + F₄) / I_z = k F / I_z and the
/// pitch acceleration x₃ F / I_y (the front rotor's moment, now unopposed).
#[test]
fn a_lost_rotor_has_zero_thrust_and_zero_torque() {
    let v = Vehicle::paper();
    let f = v.hover_force_n();
    let faults = FaultSchedule::new(vec![FaultEvent {
        motor: 0,
        start_s: 0.0,
        ramp_s: 0.0,
        end_s: None,
        kind: FaultKind::Total,
    }]);
    let mut rb = RigidBody::new(v, aloft(), faults, free(RigidBodyOptions::default()));
    let dt = 1e-4;
    rb.step(dt, &Vec4::repeat(f));
    let t = rb.truth();
    assert_eq!(t.force_applied_n[0], 0.0);
    let w = t.state.rates_frd_rad_s;
    let k = v.yaw_moment_per_force_m();
    let r_dot = w.z / dt;
    let q_dot = w.y / dt;
    let [_, iy, iz] = v.inertia_kg_m2;
    assert!((r_dot - k * f / iz).abs() < 1e-9, "{r_dot}");
    assert!((q_dot - v.arm_m * f / iy).abs() < 1e-6, "{q_dot}");
}

/// Horizontal drag in a steady wind w, level hover: linear, v(t) = w (1 − e^{−k_d t / m});
/// quadratic, the air-relative speed falls as v_a(t) = w / (1 + k_q w t / m).
#[test]
fn drag_carries_the_vehicle_with_the_wind() {
    let v = Vehicle::paper();
    let m = v.mass_kg;
    let w = 8.0;
    let t_end = 4.0;
    for (kd, kq, expected) in [
        (0.25, 0.0, w * (1.0 - (-0.25 * t_end / m).exp())),
        (0.0, 0.02, w - w / (1.0 + 0.02 * w * t_end / m)),
    ] {
        let opts = free(RigidBodyOptions {
            wind_ned_m_s: Vector3::new(w, 0.0, 0.0),
            linear_drag_n_s_m: kd,
            quadratic_drag_n_s2_m2: kq,
            ..RigidBodyOptions::default()
        });
        let mut rb = RigidBody::new(v, aloft(), FaultSchedule::default(), opts);
        for _ in 0..4000 {
            rb.step(1e-3, &hover(&v));
        }
        let vx = rb.truth().state.velocity_ned_m_s.x;
        assert!(
            (vx - expected).abs() < 1e-9,
            "kd {kd} kq {kq}: {vx} vs {expected}"
        );
    }
}

/// Drag acting 3 cm above the centre of mass (FRD z = −0.03): a wind from the south pushes the
/// vehicle north (+x body at ψ = 0) and pitches its nose down: q̇ = −0.03 · k_d w / I_y.
#[test]
fn the_drag_moment_tilts_the_vehicle_downwind() {
    let v = Vehicle::paper();
    let (kd, w) = (0.25, 8.0);
    let opts = free(RigidBodyOptions {
        wind_ned_m_s: Vector3::new(w, 0.0, 0.0),
        linear_drag_n_s_m: kd,
        centre_of_pressure_frd_m: Vector3::new(0.0, 0.0, -0.03),
        ..RigidBodyOptions::default()
    });
    let mut rb = RigidBody::new(v, aloft(), FaultSchedule::default(), opts);
    let dt = 1e-5;
    rb.step(dt, &hover(&v));
    let q_dot = rb.truth().state.rates_frd_rad_s.y / dt;
    let expected = -0.03 * kd * w / v.inertia_kg_m2[1];
    assert!(
        (q_dot - expected).abs() < 1e-6 * expected.abs(),
        "{q_dot} vs {expected}"
    );
}

/// The 1-cosine gust: zero at its ends, its peak at mid-length, held by the plant over a step.
#[test]
fn a_gust_rises_and_returns_as_one_minus_cosine() {
    let g = Gust {
        start_s: 1.0,
        duration_s: 2.0,
        peak_ned_m_s: Vector3::new(4.0, 0.0, -1.0),
    };
    assert_eq!(g.wind_ned_m_s(1.0), Vector3::zeros());
    assert_eq!(g.wind_ned_m_s(3.0), Vector3::zeros());
    assert!((g.wind_ned_m_s(2.0) - g.peak_ned_m_s).norm() < 1e-15);
    assert!((g.wind_ned_m_s(1.5) - g.peak_ned_m_s * 0.5).norm() < 1e-15);
    let v = Vehicle::paper();
    let mut gusts = [None; MAX_GUSTS];
    gusts[0] = Some(g);
    let opts = free(RigidBodyOptions {
        wind_ned_m_s: Vector3::new(8.0, 0.0, 0.0),
        gusts,
        ..RigidBodyOptions::default()
    });
    let mut rb = RigidBody::new(v, aloft(), FaultSchedule::default(), opts);
    for _ in 0..200 {
        rb.step(1e-2, &hover(&v));
    }
    assert!((rb.wind_ned_m_s() - Vector3::new(12.0, 0.0, -1.0)).norm() < 1e-12);
}

/// Dryden turbulence: the samples have the configured standard deviation, the one-step
/// correlation e^{−V dt / L}, the same seed gives the same wind and another seed another.
#[test]
fn turbulence_has_its_variance_and_correlation_and_is_seeded() {
    let v = Vehicle::paper();
    let (sigma, length, wind, dt) = (1.5, 4.0, 8.0, 0.05);
    let opts = |seed| {
        free(RigidBodyOptions {
            wind_ned_m_s: Vector3::new(wind, 0.0, 0.0),
            turbulence: Some(Turbulence {
                std_ned_m_s: Vector3::new(sigma, sigma, sigma),
                length_ned_m: Vector3::new(length, length, length),
                seed,
            }),
            ..RigidBodyOptions::default()
        })
    };
    let sample = |seed| {
        let mut rb = RigidBody::new(v, aloft(), FaultSchedule::default(), opts(seed));
        let mut out = Vec::with_capacity(40_000);
        for _ in 0..40_000 {
            out.push(rb.wind_ned_m_s() - Vector3::new(wind, 0.0, 0.0));
            rb.step(dt, &hover(&v));
        }
        out
    };
    let a = sample(7);
    assert_eq!(a, sample(7), "same seed, same wind");
    assert_ne!(a, sample(8), "another seed, another wind");
    // 2000 s with a correlation time of L / V = 0.5 s: ~2000 independent samples per axis, so
    // the variance is known to ~3 % and the lag-1 correlation to ~0.01; the bounds are 10 %
    // and 0.02.
    let phi = (-wind * dt / length).exp();
    for k in 0..3 {
        let x: Vec<f64> = a.iter().map(|w| w[k]).collect();
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let lag1 = x
            .windows(2)
            .map(|p| (p[0] - mean) * (p[1] - mean))
            .sum::<f64>()
            / (n - 1.0)
            / var;
        assert!(
            (var.sqrt() / sigma - 1.0).abs() < 0.1,
            "axis {k}: σ {}",
            var.sqrt()
        );
        assert!((lag1 - phi).abs() < 0.02, "axis {k}: lag-1 {lag1} vs {phi}");
        assert!(mean.abs() < 0.2, "axis {k}: mean {mean}");
    }
}
