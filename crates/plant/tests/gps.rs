//! The simulated GPS: PX4 SIH's rate (8 Hz), exact without noise, seeded, and its Gauss–Markov
//! noise of the stationary size the model's coefficients give in closed form.

use dobc::kinematics::RigidState;
use nalgebra::Vector3;
use plant::Truth;
use plant::sensors::{GPS_RATE_HZ, Gps, GpsNoise};

fn truth_at(t_s: f64) -> Truth {
    Truth {
        time_s: t_s,
        state: RigidState {
            position_ned_m: Vector3::new(1.0, -2.0, -5.0),
            velocity_ned_m_s: Vector3::new(0.5, 0.0, -0.1),
            ..RigidState::default()
        },
        specific_force_frd_m_s2: Vector3::new(0.0, 0.0, -9.81),
        force_cmd_n: dobc::Vec4::zeros(),
        force_applied_n: dobc::Vec4::zeros(),
        delta_f_n: dobc::Vec4::zeros(),
        on_ground: false,
    }
}

#[test]
fn fixes_come_at_8_hz_on_a_1_khz_clock_and_are_exact_without_noise() {
    let mut gps = Gps::new(GpsNoise::Exact, 3);
    let mut times = Vec::new();
    for k in 0..=2000u32 {
        let t = f64::from(k) * 1e-3;
        if let Some(f) = gps.sample_if_due(&truth_at(t)) {
            assert_eq!(f.position_ned_m, truth_at(t).state.position_ned_m);
            assert_eq!(f.velocity_ned_m_s, truth_at(t).state.velocity_ned_m_s);
            times.push(t);
        }
    }
    assert_eq!(GPS_RATE_HZ, 8.0);
    assert_eq!(times.len(), 17, "{times:?}"); // t = 0, 0.125, …, 2.0
    for (i, t) in times.iter().enumerate() {
        assert!((t - i as f64 * 0.125).abs() < 1e-9, "{times:?}");
    }
}

#[test]
fn px4_sih_noise_is_seeded_and_of_its_stationary_size() {
    // x_{k+1} = a x_k + s w has the stationary std s / sqrt(1 − a²): position 0.016 / sqrt(1 −
    // 0.76²) = 0.0246 m (down 0.0369), velocity 0.02 / sqrt(1 − 0.54²) = 0.0238 m/s (down
    // 0.0285). Over 40,000 fixes (correlated with lag-1 0.76) the sample std is within 3 %.
    let run = |seed| {
        let mut gps = Gps::new(GpsNoise::Px4Sih, seed);
        let mut pos = Vec::new();
        let mut vel = Vec::new();
        for k in 0..40_000u32 {
            let t = f64::from(k) / GPS_RATE_HZ;
            let f = gps.sample_if_due(&truth_at(t)).expect("one fix per period");
            pos.push(f.position_ned_m - truth_at(t).state.position_ned_m);
            vel.push(f.velocity_ned_m_s - truth_at(t).state.velocity_ned_m_s);
        }
        (pos, vel)
    };
    let (pos, vel) = run(7);
    assert_eq!(run(7).0[..100], pos[..100], "same seed, same fixes");
    assert_ne!(run(8).0[..100], pos[..100]);
    let std = |v: &[Vector3<f64>], i: usize| {
        (v.iter().map(|x| x[i] * x[i]).sum::<f64>() / v.len() as f64).sqrt()
    };
    let expect_pos = [0.016, 0.016, 0.024].map(|s: f64| s / (1.0 - 0.76f64.powi(2)).sqrt());
    let expect_vel = [0.02, 0.02, 0.024].map(|s: f64| s / (1.0 - 0.54f64.powi(2)).sqrt());
    for i in 0..3 {
        assert!(
            (std(&pos, i) / expect_pos[i] - 1.0).abs() < 0.03,
            "pos {i}: {}",
            std(&pos, i)
        );
        assert!(
            (std(&vel, i) / expect_vel[i] - 1.0).abs() < 0.03,
            "vel {i}: {}",
            std(&vel, i)
        );
    }
}
