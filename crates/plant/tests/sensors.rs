//! Sensor models: exact readings without noise, seeded determinism, and noise of the size
//! configured.

use dobc::kinematics::RigidState;
use dobc::{Vec4, Vehicle};
use nalgebra::{UnitQuaternion, Vector3};
use plant::sensors::{
    MAG_FIELD_NED_GAUSS, SensorNoise, SensorSample, Sensors, TEMPERATURE_DEGC,
    isa_pressure_altitude_m, isa_pressure_hpa,
};
use plant::{FaultSchedule, Plant, RigidBody, RigidBodyOptions, Truth};

fn hovering_truth(h_m: f64) -> Truth {
    let v = Vehicle::paper();
    let s = RigidState {
        position_ned_m: Vector3::new(1.0, -2.0, -h_m),
        attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.8),
        rates_frd_rad_s: Vector3::new(0.01, -0.02, 0.03),
        ..RigidState::default()
    };
    let mut rb = RigidBody::new(v, s, FaultSchedule::default(), RigidBodyOptions::default());
    rb.step(1e-3, &Vec4::repeat(v.hover_force_n()));
    rb.truth()
}

fn all_noise() -> SensorNoise {
    SensorNoise {
        gyro_std_rad_s: 0.01,
        accel_std_m_s2: 0.2,
        baro_std_m: 0.5,
        mag_std_gauss: 0.005,
        attitude_std_rad: 0.02,
        rate_std_rad_s: 0.03,
        altitude_std_m: 0.1,
        climb_rate_std_m_s: 0.05,
    }
}

#[test]
fn isa_pressure_matches_the_standard_atmosphere_table() {
    // ISA / U.S. Standard Atmosphere 1976 by geopotential altitude (5 significant figures):
    // 1013.25 hPa at 0 m, 898.75 at 1000 m, 540.20 at 5000 m, 226.32 at 11 000 m, 54.749 at
    // 20 000 m. (Tables by geometric altitude read 898.76 and 540.48: at 5 km the two
    // altitudes differ by 4 m; at a quadrotor's few hundred metres, by centimetres.)
    for (h, p) in [
        (0.0, 1013.25),
        (1000.0, 898.75),
        (5000.0, 540.20),
        (11_000.0, 226.32),
        (20_000.0, 54.749),
    ] {
        let got = isa_pressure_hpa(h);
        assert!((got - p).abs() < 0.01 + 2e-5 * p, "{h} m: {got} hPa vs {p}");
        assert!(
            (isa_pressure_altitude_m(got) - h).abs() < 1e-6,
            "round trip at {h} m"
        );
    }
}

#[test]
fn zero_noise_gives_exact_readings() {
    let h = 5.0;
    let truth = hovering_truth(h);
    let mut s = Sensors::new(SensorNoise::default(), 7);
    let r: SensorSample = s.sample(&truth);
    assert_eq!(r.time_s, truth.time_s);
    assert_eq!(r.gyro_frd_rad_s, truth.state.rates_frd_rad_s);
    // Hovering: the accelerometer reads −g on body z (thrust / m, tiny tilt after 1 ms).
    assert!(
        (r.accel_frd_m_s2 - Vector3::new(0.0, 0.0, -9.81)).norm() < 1e-9,
        "{:?}",
        r.accel_frd_m_s2
    );
    assert_eq!(r.accel_frd_m_s2, truth.specific_force_frd_m_s2);
    assert!((r.pressure_alt_m - h).abs() < 1e-12);
    assert!((r.abs_pressure_hpa - isa_pressure_hpa(h)).abs() < 1e-12);
    assert_eq!(r.temperature_degc, TEMPERATURE_DEGC);
    // Yawed 0.8 rad: the horizontal field turns by −0.8 rad in the body, the vertical stays.
    let expect = truth
        .state
        .attitude
        .inverse_transform_vector(&MAG_FIELD_NED_GAUSS);
    assert!((r.mag_frd_gauss - expect).norm() < 1e-15);
    // (After the 1 ms step the body has tilted by at most |ω| dt ≈ 4e-5 rad: 1e-4 gauss margin.)
    assert!(
        (r.mag_frd_gauss.z - 0.42).abs() < 1e-4
            && (r.mag_frd_gauss.xy().norm() - 0.21).abs() < 1e-4
    );
    let yaw_in_body = r.mag_frd_gauss.y.atan2(r.mag_frd_gauss.x);
    assert!((yaw_in_body + 0.8).abs() < 1e-3, "{yaw_in_body}");
}

#[test]
fn observe_state_without_state_noise_is_bit_identical_and_draws_nothing() {
    let truth = hovering_truth(3.0);
    // Sensor noise on, state noise off.
    let noise = SensorNoise {
        attitude_std_rad: 0.0,
        rate_std_rad_s: 0.0,
        altitude_std_m: 0.0,
        climb_rate_std_m_s: 0.0,
        ..all_noise()
    };
    let mut a = Sensors::new(noise, 11);
    let mut b = Sensors::new(noise, 11);
    for _ in 0..100 {
        assert_eq!(a.observe_state(&truth.state), truth.state);
        // `a` also observes; `b` does not: their sensor sequences stay identical.
        assert_eq!(a.sample(&truth), b.sample(&truth));
    }
}

#[test]
fn observing_the_state_never_changes_the_sensor_sequence() {
    // Separate streams: interleaving noisy state observations leaves HIL_SENSOR unchanged.
    let truth = hovering_truth(3.0);
    let mut a = Sensors::new(all_noise(), 5);
    let mut b = Sensors::new(all_noise(), 5);
    for _ in 0..100 {
        let _ = a.observe_state(&truth.state);
        assert_eq!(a.sample(&truth), b.sample(&truth));
    }
}

#[test]
fn same_seed_repeats_and_different_seed_differs() {
    let truth = hovering_truth(3.0);
    let run = |seed| {
        let mut s = Sensors::new(all_noise(), seed);
        (0..50)
            .map(|_| (s.sample(&truth), s.observe_state(&truth.state)))
            .collect::<Vec<_>>()
    };
    let (a, b, c) = (run(42), run(42), run(43));
    assert_eq!(a, b);
    for ((sa, oa), (sc, oc)) in a.iter().zip(&c) {
        assert_ne!(sa.gyro_frd_rad_s, sc.gyro_frd_rad_s);
        assert_ne!(sa.pressure_alt_m, sc.pressure_alt_m);
        assert_ne!(oa.position_ned_m.z, oc.position_ned_m.z);
    }
}

/// Sample mean and standard deviation.
fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// With N samples of N(0, σ²): the mean has std σ/√N and the sample std σ/√(2N). For
/// N = 20 000 that is 0.71 % and 0.50 % of σ; bounds at 5 of those standard errors (a
/// false alarm about once in 10⁶ per check, and the seed is fixed anyway). Measured with seed
/// 2024 over the ten channels: |mean| ≤ 0.0071 σ, sample std within 0.9909–1.0088 σ.
const N: usize = 20_000;
fn assert_noise(name: &str, x: &[f64], std: f64) {
    let (m, s) = mean_std(x);
    eprintln!("{name}: mean {:+.4} σ, std {:.4} σ", m / std, s / std);
    assert!(
        m.abs() < 5.0 * std / (N as f64).sqrt(),
        "{name}: mean {m} for σ = {std}"
    );
    assert!(
        (s / std - 1.0).abs() < 5.0 / (2.0 * N as f64).sqrt(),
        "{name}: std {s} for σ = {std}"
    );
}

#[test]
fn noise_has_the_configured_standard_deviation() {
    let n = all_noise();
    let truth = hovering_truth(10.0);
    let mut s = Sensors::new(n, 2024);
    let mut cols: Vec<Vec<f64>> = (0..12).map(|_| Vec::with_capacity(N)).collect();
    for _ in 0..N {
        let r = s.sample(&truth);
        let o = s.observe_state(&truth.state);
        let dg = r.gyro_frd_rad_s - truth.state.rates_frd_rad_s;
        let da = r.accel_frd_m_s2 - truth.specific_force_frd_m_s2;
        let dm = r.mag_frd_gauss
            - truth
                .state
                .attitude
                .inverse_transform_vector(&MAG_FIELD_NED_GAUSS);
        // Attitude noise as the body-frame rotation vector from truth to the observation.
        let datt = (truth.state.attitude.inverse() * o.attitude).scaled_axis();
        cols[0].push(dg.x);
        cols[1].push(dg.z);
        cols[2].push(da.y);
        cols[3].push(dm.x);
        cols[4].push(r.pressure_alt_m - 10.0);
        cols[5].push(datt.x);
        cols[6].push(datt.z);
        cols[7].push((o.rates_frd_rad_s - truth.state.rates_frd_rad_s).y);
        cols[8].push(o.position_ned_m.z - truth.state.position_ned_m.z);
        cols[9].push(o.velocity_ned_m_s.z - truth.state.velocity_ned_m_s.z);
        cols[10].push(o.position_ned_m.x - truth.state.position_ned_m.x);
        cols[11].push(isa_pressure_altitude_m(r.abs_pressure_hpa) - r.pressure_alt_m);
    }
    assert_noise("gyro x", &cols[0], n.gyro_std_rad_s);
    assert_noise("gyro z", &cols[1], n.gyro_std_rad_s);
    assert_noise("accel y", &cols[2], n.accel_std_m_s2);
    assert_noise("mag x", &cols[3], n.mag_std_gauss);
    assert_noise("baro alt", &cols[4], n.baro_std_m);
    assert_noise("attitude x", &cols[5], n.attitude_std_rad);
    assert_noise("attitude z", &cols[6], n.attitude_std_rad);
    assert_noise("rate y", &cols[7], n.rate_std_rad_s);
    assert_noise("altitude", &cols[8], n.altitude_std_m);
    assert_noise("climb rate", &cols[9], n.climb_rate_std_m_s);
    // Horizontal position is reported exactly; pressure and pressure altitude agree.
    assert!(cols[10].iter().all(|&d| d == 0.0));
    assert!(cols[11].iter().all(|d| d.abs() < 1e-6));
}

#[test]
fn invalid_noise_is_refused_with_its_name() {
    let bad = SensorNoise {
        baro_std_m: -1.0,
        ..SensorNoise::default()
    };
    let e = bad.validate().unwrap_err();
    assert_eq!(e.name, "baro_std_m");
    assert!(e.to_string().contains("baro_std_m"));
    assert!(
        SensorNoise {
            gyro_std_rad_s: f64::NAN,
            ..SensorNoise::default()
        }
        .validate()
        .is_err()
    );
    assert!(all_noise().validate().is_ok());
}
