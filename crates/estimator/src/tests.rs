//! The filter against closed forms: exact alignment, first- and second-order convergence on
//! constant inputs, steady states of the vertical and rate filters, and refused input.

use super::*;

const G: f64 = 9.81;
const DT: f64 = 0.001;

fn field() -> Vector3<f64> {
    Config::default().mag_field_ned_gauss
}

/// Readings of an exact IMU at attitude `q`, at rest (specific force −g along NED down).
fn at_rest(t_s: f64, q: &UnitQuaternion<f64>, alt_m: f64) -> ImuSample {
    ImuSample {
        time_s: t_s,
        gyro_frd_rad_s: Vector3::zeros(),
        accel_frd_m_s2: q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -G)),
        mag_frd_gauss: q.inverse_transform_vector(&field()),
        pressure_alt_m: alt_m,
    }
}

fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

#[test]
fn static_alignment_from_accel_and_mag_is_exact() {
    for &(r, p, y) in &[
        (0.0, 0.0, 0.0),
        (0.3, -0.2, 1.0),
        (-1.0, 0.7, -2.5),
        (0.05, 0.01, 3.1),
    ] {
        let q = UnitQuaternion::from_euler_angles(r, p, y);
        let s = at_rest(0.0, &q, 0.0);
        let got = align(&s.accel_frd_m_s2, &s.mag_frd_gauss, 0.0).expect("aligned");
        // Exact up to rounding (a few ulps through the normalisations and the matrix → quaternion).
        assert!(
            angle_between(&got, &q) < 1e-12,
            "{r} {p} {y}: {}",
            angle_between(&got, &q)
        );
    }
    // With a declination the field's horizontal part points that far east of north.
    let decl = 0.2_f64;
    let m_ned = Vector3::new(0.21 * decl.cos(), 0.21 * decl.sin(), 0.42);
    let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let got = align(
        &q.inverse_transform_vector(&Vector3::new(0.0, 0.0, -G)),
        &q.inverse_transform_vector(&m_ned),
        decl,
    )
    .unwrap();
    assert!(angle_between(&got, &q) < 1e-12);
    // Degenerate input: no gravity, or a field along gravity.
    assert!(align(&Vector3::zeros(), &field(), 0.0).is_none());
    assert!(
        align(
            &Vector3::new(0.0, 0.0, -G),
            &Vector3::new(0.0, 0.0, 0.4),
            0.0
        )
        .is_none()
    );
}

#[test]
fn the_first_sample_at_rest_aligns_and_free_fall_waits() {
    let mut e = Estimator::new(Config {
        align_samples: 1,
        ..Config::default()
    });
    let q = UnitQuaternion::from_euler_angles(0.1, -0.1, 0.5);
    let mut falling = at_rest(0.0, &q, 3.0);
    falling.accel_frd_m_s2 = Vector3::zeros();
    e.update_imu(&falling);
    assert!(!e.aligned());
    assert_eq!(e.counters().align_waits, 1);
    e.update_imu(&at_rest(0.001, &q, 3.0));
    assert!(e.aligned());
    assert!(angle_between(&e.state().attitude, &q) < 1e-12);
    assert_eq!(e.state().position_ned_m.z, -3.0);
}

/// Runs `e` on `sample(t)` at 1 kHz (GPS at 8 Hz, at rest at the origin, when `gps`) for
/// `seconds`, calling `probe(t, &e)` after each step.
fn run(
    e: &mut Estimator,
    seconds: f64,
    gps: bool,
    mut sample: impl FnMut(f64) -> ImuSample,
    mut probe: impl FnMut(f64, &Estimator),
) {
    let n = (seconds / DT).round() as u64;
    for k in 1..=n {
        let t = k as f64 * DT;
        e.update_imu(&sample(t));
        if gps && k % 125 == 0 {
            e.update_gps(&GpsSample {
                time_s: t,
                position_ned_m: Vector3::zeros(),
                velocity_ned_m_s: Vector3::zeros(),
            });
        }
        probe(t, e);
    }
}

#[test]
fn heading_error_decays_as_exp_minus_k_t() {
    // Without bias estimation the yaw error obeys δ' = −k δ: δ(t) = δ0 exp(−k t).
    let config = Config {
        heading_gain_1_s: 0.5,
        gyro_bias_gain_1_s: 0.0,
        align_samples: 1,
        ..Config::default()
    };
    let mut e = Estimator::new(config);
    let truth = UnitQuaternion::identity();
    let delta0 = 0.2;
    e.reset_to(&RigidState {
        attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, delta0),
        ..RigidState::default()
    });
    e.update_imu(&at_rest(0.0, &truth, 0.0));
    let mut checked = 0;
    run(
        &mut e,
        6.0,
        false,
        |t| at_rest(t, &truth, 0.0),
        |t, e| {
            if ((t * 1000.0).round() as u64) % 2000 == 0 {
                let (_, _, yaw) = e.state().attitude.euler_angles();
                let expected = delta0 * (-0.5 * t).exp();
                // Forward Euler at dt = 1 ms: (1 − k dt)^n against exp(−k n dt), relative error
                // ≈ k² dt t / 2 ≤ 1e-3 here.
                assert!(
                    (yaw - expected).abs() < 2e-3 * delta0,
                    "t={t}: {yaw} vs {expected}"
                );
                checked += 1;
            }
        },
    );
    assert_eq!(checked, 3);
}

#[test]
fn gyro_bias_converges_with_the_double_pole_of_the_heading_loop() {
    // Yaw-rate bias β, heading gain k, bias gain k_b = k / 4: x = β − b̂ and the yaw error δ
    // obey δ' = x − k δ, x' = −k_b k δ: a double pole at −k/2, and from δ(0) = 0, x(0) = β,
    // x(t) = β (1 + k t / 2) exp(−k t / 2).
    let k = 1.0;
    let config = Config {
        heading_gain_1_s: k,
        gyro_bias_gain_1_s: k / 4.0,
        align_samples: 1,
        ..Config::default()
    };
    let beta = 0.01;
    let truth = UnitQuaternion::identity();
    let mut e = Estimator::new(config);
    e.update_imu(&at_rest(0.0, &truth, 0.0));
    let biased = |t: f64| {
        let mut s = at_rest(t, &truth, 0.0);
        s.gyro_frd_rad_s.z = beta;
        s
    };
    let mut checked = 0;
    run(&mut e, 20.0, false, biased, |t, e| {
        let ms = (t * 1000.0).round() as u64;
        if ms % 4000 == 0 {
            let x = beta - e.gyro_bias_rad_s().z;
            let expected = beta * (1.0 + k * t / 2.0) * (-k * t / 2.0).exp();
            // Forward-Euler discretisation: measured deviation < 1e-5 (0.1 % of β).
            assert!(
                (x - expected).abs() < 1e-3 * beta,
                "t={t}: {x} vs {expected}"
            );
            checked += 1;
        }
    });
    assert_eq!(checked, 5);
    // x(20 s) = 11 e^−10 β = 5e-4 β.
    assert!((e.gyro_bias_rad_s().z - beta).abs() < 1e-3 * beta);
}

#[test]
fn vertical_filter_settles_on_the_accelerometer_bias_and_a_steady_climb() {
    // Constant input: level, accelerometer reading a vertical bias β (NED z) while the barometer
    // climbs at 1 m/s. The third-order filter (type 3) follows a ramp with zero error and its
    // bias state converges to β; triple pole at −ω = −2 rad/s, so 15 s is 30 time constants.
    let beta = 0.3;
    let climb = 1.0;
    let truth = UnitQuaternion::identity();
    let mut e = Estimator::new(Config {
        align_samples: 1,
        ..Config::default()
    });
    e.update_imu(&at_rest(0.0, &truth, 0.0));
    run(
        &mut e,
        15.0,
        false,
        |t| {
            let mut s = at_rest(t, &truth, climb * t);
            s.accel_frd_m_s2.z += beta;
            s
        },
        |_, _| {},
    );
    let s = e.state();
    assert!(
        (e.accel_bias_z_m_s2() - beta).abs() < 1e-6,
        "{}",
        e.accel_bias_z_m_s2()
    );
    assert!(
        (s.velocity_ned_m_s.z + climb).abs() < 1e-6,
        "{}",
        s.velocity_ned_m_s.z
    );
    assert!(
        (s.position_ned_m.z + climb * 15.0).abs() < 1e-6,
        "{}",
        s.position_ned_m.z
    );
}

#[test]
fn rate_output_is_a_first_order_low_pass_of_the_gyro() {
    // Step of the gyro from 0 to ω0: the output reaches (1 − e^−1) ω0 at τ = 1 / (2π f_c) and
    // ω0 in steady state (the bias estimate stays 0: no heading error at rest with yaw still).
    let config = Config {
        heading_gain_1_s: 0.0,
        gyro_bias_gain_1_s: 0.0,
        tilt_omega_rad_s: 0.0,
        align_samples: 1,
        ..Config::default()
    };
    let tau = 1.0 / (2.0 * std::f64::consts::PI * config.rate_cutoff_hz);
    let w0 = Vector3::new(0.02, -0.01, 0.03);
    let mut e = Estimator::new(config);
    let truth = UnitQuaternion::identity();
    e.update_imu(&at_rest(0.0, &truth, 0.0));
    let mut at_tau = None;
    run(
        &mut e,
        1.0,
        false,
        |t| {
            let mut s = at_rest(t, &truth, 0.0);
            s.gyro_frd_rad_s = w0;
            s
        },
        |t, e| {
            if at_tau.is_none() && t >= tau {
                at_tau = Some((t, e.state().rates_frd_rad_s));
            }
        },
    );
    let (t, r) = at_tau.unwrap();
    let expected = w0 * (1.0 - (-t / tau).exp());
    assert!((r - expected).amax() < 1e-9, "{r:?} vs {expected:?}");
    assert!((e.state().rates_frd_rad_s - w0).amax() < 1e-12 * 1e3);
}

#[test]
fn tilt_error_is_removed_by_the_gps_velocity() {
    // Hovering level at rest, the filter started with 0.05 rad of roll error: the rotated
    // accelerometer then reads a horizontal acceleration g δ the GPS velocity (0) does not
    // confirm. The loop s² + k_v s + k_t g (ζ = 1, ω = 0.5 rad/s) gives
    // δ(t) = δ0 (1 + ω t) e^(−ω t) in continuous time: 0.41 δ0 at 4 s, 5e-4 δ0 at 20 s; GPS at
    // 8 Hz makes it a sampled loop, so the checks are loose at 4 s and tight at 30 s.
    let config = Config {
        heading_gain_1_s: 0.0,
        gyro_bias_gain_1_s: 0.0,
        align_samples: 1,
        ..Config::default()
    };
    let truth = UnitQuaternion::identity();
    let delta0 = 0.05;
    let mut e = Estimator::new(config);
    e.reset_to(&RigidState {
        attitude: UnitQuaternion::from_euler_angles(delta0, 0.0, 0.0),
        ..RigidState::default()
    });
    e.update_imu(&at_rest(0.0, &truth, 0.0));
    let mut at_4 = 0.0;
    run(
        &mut e,
        30.0,
        true,
        |t| at_rest(t, &truth, 0.0),
        |t, e| {
            if (t - 4.0).abs() < DT / 2.0 {
                at_4 = e.state().attitude.euler_angles().0;
            }
        },
    );
    assert!(
        (0.25 * delta0..0.6 * delta0).contains(&at_4),
        "δ(4 s) = {at_4}"
    );
    let end = e.state().attitude.euler_angles().0;
    assert!(end.abs() < 1e-3 * delta0, "δ(30 s) = {end}");
}

#[test]
fn non_finite_samples_are_refused_and_counted() {
    let truth = UnitQuaternion::identity();
    let mut e = Estimator::new(Config {
        align_samples: 1,
        ..Config::default()
    });
    e.update_imu(&at_rest(0.0, &truth, 1.0));
    let before = e.state();
    let mut bad = at_rest(0.001, &truth, 1.0);
    bad.gyro_frd_rad_s.x = f64::NAN;
    e.update_imu(&bad);
    e.update_gps(&GpsSample {
        time_s: 0.001,
        position_ned_m: Vector3::new(f64::INFINITY, 0.0, 0.0),
        velocity_ned_m_s: Vector3::zeros(),
    });
    e.update_imu(&at_rest(0.0, &truth, 1.0)); // not later than the last accepted
    assert_eq!(e.state(), before);
    let c = e.counters();
    assert_eq!(
        (c.imu_refused, c.gps_refused, c.imu_out_of_order),
        (1, 1, 1)
    );
}

#[test]
fn config_validation_names_the_field() {
    let bad = Config {
        rate_cutoff_hz: 0.0,
        ..Config::default()
    };
    assert_eq!(bad.validate(), Err("rate_cutoff_hz"));
    let bad = Config {
        mag_field_ned_gauss: Vector3::new(0.0, 0.0, 0.4),
        ..Config::default()
    };
    assert_eq!(bad.validate(), Err("mag_field_ned_gauss"));
    let bad = Config {
        align_samples: 0,
        ..Config::default()
    };
    assert_eq!(bad.validate(), Err("align_samples"));
    assert_eq!(Config::default().validate(), Ok(()));
}

#[test]
fn alignment_averages_the_configured_window() {
    // The mean of n samples: samples alternating ±δ about the true readings align exactly.
    let config = Config {
        align_samples: 4,
        ..Config::default()
    };
    let q = UnitQuaternion::from_euler_angles(0.05, -0.02, 1.2);
    let mut e = Estimator::new(config);
    for k in 0..4 {
        let mut s = at_rest(f64::from(k) * DT, &q, 2.0);
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        s.mag_frd_gauss.y += sign * 0.01;
        s.accel_frd_m_s2.x += sign * 0.1;
        s.pressure_alt_m += sign * 0.2;
        assert!(!e.aligned());
        e.update_imu(&s);
    }
    assert!(e.aligned());
    assert!(angle_between(&e.state().attitude, &q) < 1e-12);
    assert!((e.state().position_ned_m.z + 2.0).abs() < 1e-12);
}
