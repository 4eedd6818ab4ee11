//! Every documented key lands in the right field, and every documented default applies.

mod common;

use common::{MINIMAL, parse};
use dobc::{Law, Rotor, Spin, Vec4, Vehicle};
use nalgebra::Vector3;
use plant::{FaultEvent, FaultKind, RigidBodyOptions};
use scenario::{Harmonic, OutputMapping, PlantKind, SmoothStep, Term};

#[test]
fn top_level_keys_and_their_defaults() {
    let s = parse(MINIMAL);
    assert_eq!(s.name, "minimal");
    assert_eq!(s.description, "", "description defaults to empty");
    assert_eq!(
        s.output,
        OutputMapping::NormalizedForce,
        "output defaults to normalized_force"
    );
    assert_eq!(s.origin, "test.toml");
    assert!(s.faults.events().is_empty() && s.criteria.is_empty());
    assert_eq!(s.fault_onset_s(), None);

    let s = parse(&MINIMAL.replace(
        "name = \"minimal\"",
        "name = \"m2\"\ndescription = \"two\"\noutput = \"normalized_rotor_speed\"",
    ));
    assert_eq!((s.name.as_str(), s.description.as_str()), ("m2", "two"));
    assert_eq!(s.output, OutputMapping::NormalizedRotorSpeed);
}

#[test]
fn vehicle_preset_fields_are_overridable_one_by_one() {
    let s = parse(&MINIMAL.replace(
        "preset = \"paper\"",
        "preset = \"paper\"\nmass_kg = 1.5\narm_m = 0.25\ninertia_kg_m2 = [0.02, 0.03, 0.04]\n\
         drag_coeff_n_m_s2 = 1e-6\nthrust_coeff_n_s2 = 4e-5\ngravity_m_s2 = 9.8\nforce_max_n = 8.0",
    ));
    let v = s.vehicle;
    assert_eq!(v.mass_kg, 1.5);
    assert_eq!(v.arm_m, 0.25);
    assert_eq!(v.inertia_kg_m2, [0.02, 0.03, 0.04]);
    assert_eq!(v.drag_coeff_n_m_s2, 1e-6);
    assert_eq!(v.thrust_coeff_n_s2, 4e-5);
    assert_eq!(v.gravity_m_s2, 9.8);
    assert_eq!(v.force_max_n, 8.0);
    // The preset's frame ("plus") follows the overridden arm.
    assert_eq!(v.rotors, Vehicle::plus_rotors(0.25));
    assert_eq!(*s.model.vehicle(), v);
    // Only one field overridden: the rest is Table I.
    let s = parse(&MINIMAL.replace("preset = \"paper\"", "preset = \"paper\"\nmass_kg = 1.8"));
    assert_eq!(
        s.vehicle,
        Vehicle {
            mass_kg: 1.8,
            ..Vehicle::paper()
        }
    );
}

#[test]
fn vehicle_without_preset_and_x_frame() {
    let s = parse(&MINIMAL.replace(
        "preset = \"paper\"",
        "mass_kg = 1.5\narm_m = 0.25\ninertia_kg_m2 = [0.02, 0.03, 0.04]\n\
         drag_coeff_n_m_s2 = 1e-6\nthrust_coeff_n_s2 = 4e-5\ngravity_m_s2 = 9.8\nforce_max_n = 8.0\nframe = \"x\"",
    ));
    assert_eq!(s.vehicle.rotors, Vehicle::x_rotors(0.25));
    assert_eq!(s.vehicle.mass_kg, 1.5);
    let s = parse(&MINIMAL.replace("preset = \"paper\"", "preset = \"paper\"\nframe = \"x\""));
    assert_eq!(
        s.vehicle,
        Vehicle {
            rotors: Vehicle::x_rotors(0.2),
            ..Vehicle::paper()
        }
    );
}

#[test]
fn explicit_rotor_list_sets_positions_and_spins_in_motor_order() {
    let rotors = r#"
[[vehicle.rotor]]
x_m = 0.15
y_m = 0.2
spin = "ccw"
[[vehicle.rotor]]
x_m = -0.15
y_m = -0.2
spin = "ccw"
[[vehicle.rotor]]
x_m = 0.15
y_m = -0.2
spin = "cw"
[[vehicle.rotor]]
x_m = -0.15
y_m = 0.2
spin = "cw"
"#;
    let s = parse(&MINIMAL.replace("[plant]", &format!("{rotors}\n[plant]")));
    assert_eq!(
        s.vehicle.rotors,
        [
            Rotor {
                x_m: 0.15,
                y_m: 0.2,
                spin: Spin::Ccw
            },
            Rotor {
                x_m: -0.15,
                y_m: -0.2,
                spin: Spin::Ccw
            },
            Rotor {
                x_m: 0.15,
                y_m: -0.2,
                spin: Spin::Cw
            },
            Rotor {
                x_m: -0.15,
                y_m: 0.2,
                spin: Spin::Cw
            },
        ]
    );
    // B is derived from them: motor 1 at y = +0.2 gives roll row −y/l = −1.
    assert_eq!(s.model.b()[(0, 0)], -1.0);
}

#[test]
fn plant_rigid_body_options_and_their_defaults() {
    let s = parse(&MINIMAL.replace("model = \"paper\"", "model = \"rigid_body\""));
    assert_eq!(s.plant, PlantKind::RigidBody(RigidBodyOptions::default()));
    let s = parse(&MINIMAL.replace(
        "model = \"paper\"",
        "model = \"rigid_body\"\nmotor_time_constant_s = 0.03\nground_contact = false\n\
         wind_ned_m_s = [1.0, -2.0, 0.5]\nlinear_drag_n_s_m = 0.1",
    ));
    assert_eq!(
        s.plant,
        PlantKind::RigidBody(RigidBodyOptions {
            motor_time_constant_s: 0.03,
            ground_contact: false,
            wind_ned_m_s: Vector3::new(1.0, -2.0, 0.5),
            linear_drag_n_s_m: 0.1,
            ..RigidBodyOptions::default()
        })
    );
    assert_eq!(parse(MINIMAL).plant, PlantKind::Paper);
}

#[test]
fn controller_gains_and_rate() {
    let s = parse(&MINIMAL.replace(
        "k1 = [2.0, 2.0, 0.1, 2.0]\nk2 = [2.0, 2.0, 0.1, 2.0]\na = [10.0, 10.0, 10.0, 10.0]\nrate_hz = 1000",
        "k1 = [1, 2, 3, 4]\nk2 = [5, 6, 7, 8]\na = [9, 10, 11, 12]\nrate_hz = 400",
    ));
    assert_eq!(s.gains.k1, Vec4::new(1.0, 2.0, 3.0, 4.0));
    assert_eq!(s.gains.k2, Vec4::new(5.0, 6.0, 7.0, 8.0));
    assert_eq!(s.gains.a, Vec4::new(9.0, 10.0, 11.0, 12.0));
    assert_eq!(s.rate_hz, 400.0);
    assert_eq!(s.dt_s, 1.0 / 400.0);
    assert_eq!(s.steps, 4000);
}

#[test]
fn sim_duration_gives_the_step_count() {
    let s = parse(&MINIMAL.replace("duration_s = 10.0", "duration_s = 0.25"));
    assert_eq!((s.duration_s, s.steps), (0.25, 250));
    assert!((s.time_of_step(s.steps) - 0.25).abs() < 1e-15);
}

#[test]
fn initial_state_keys_and_zero_defaults() {
    assert_eq!(parse(MINIMAL).initial, dobc::State::default());
    let s = parse(&MINIMAL.replace(
        "[initial]",
        "[initial]\nphi_rad = 0.1\ntheta_rad = -0.2\npsi_rad = 0.3\nh_m = 4.0\n\
         phi_rate_rad_s = 0.01\ntheta_rate_rad_s = -0.02\npsi_rate_rad_s = 0.03\nh_rate_m_s = -0.5",
    ));
    assert_eq!(s.initial.xi1, Vec4::new(0.1, -0.2, 0.3, 4.0));
    assert_eq!(s.initial.xi2, Vec4::new(0.01, -0.02, 0.03, -0.5));
}

#[test]
fn reference_terms_with_every_factor_and_their_defaults() {
    let s = parse(&MINIMAL.replace(
        "[reference.psi_rad]\nterms = []",
        "[reference.psi_rad]\nterms = [\n  { amp = 0.2, sin = { omega_rad_s = 1.5, start_s = 2.0, phase_rad = 0.3 },\n    \
         cos = { omega_rad_s = 0.7 }, smoothstep = { start_s = 1.0, duration_s = 4.0 } },\n  { amp = -0.1 },\n]",
    ));
    let terms = s.reference.terms(2);
    assert_eq!(terms.len(), 2);
    assert_eq!(
        terms[0],
        Term {
            amp: 0.2,
            sin: Some(Harmonic {
                omega_rad_s: 1.5,
                start_s: 2.0,
                phase_rad: 0.3
            }),
            // start_s and phase_rad default to 0.
            cos: Some(Harmonic {
                omega_rad_s: 0.7,
                start_s: 0.0,
                phase_rad: 0.0
            }),
            smoothstep: Some(SmoothStep {
                start_s: 1.0,
                duration_s: 4.0
            }),
        }
    );
    assert_eq!(terms[1], Term::constant(-0.1));
    // Empty axes are identically zero; the h axis is the constant 1 m of MINIMAL.
    assert!(s.reference.terms(0).is_empty());
    let t = 3.3_f64;
    let x = (t - 1.0) / 4.0;
    let s5 = 10.0 * x.powi(3) - 15.0 * x.powi(4) + 6.0 * x.powi(5);
    let want = 0.2 * (1.5 * (t - 2.0) + 0.3).sin() * (0.7 * t).cos() * s5 - 0.1;
    let r = s.reference.eval(t);
    assert!((r.pos[2] - want).abs() < 1e-15, "{} vs {want}", r.pos[2]);
    assert_eq!(r.pos[3], 1.0);
    // The array-of-tables spelling is the same data.
    let s2 = parse(&MINIMAL.replace(
        "[reference.psi_rad]\nterms = []",
        "[[reference.psi_rad.terms]]\namp = 0.2\nsin = { omega_rad_s = 1.5, start_s = 2.0, phase_rad = 0.3 }\n\
         cos = { omega_rad_s = 0.7 }\nsmoothstep = { start_s = 1.0, duration_s = 4.0 }\n[[reference.psi_rad.terms]]\namp = -0.1",
    ));
    assert_eq!(s2.reference, s.reference);
}

#[test]
fn fault_kinds_with_their_keys_and_defaults() {
    let faults = r#"
[[fault]]
motor = 1
kind = "offset"
start_s = 1.0
ramp_s = 0.5
bias_n = 2.0

[[fault]]
motor = 2
kind = "offset"
start_s = 2.0
ramp_s = 0.0
end_s = 3.0
bias_n = 1.0
amp_n = 0.5
omega_rad_s = 4.0
phase_rad = 0.25

[[fault]]
motor = 3
kind = "partial"
start_s = 2.0
ramp_s = 1.0
fraction = 0.3

[[fault]]
motor = 4
kind = "total"
start_s = 5.0
ramp_s = 0.0
"#;
    let s = parse(&format!("{MINIMAL}{faults}"));
    assert_eq!(
        s.faults.events(),
        &[
            FaultEvent {
                motor: 0,
                start_s: 1.0,
                ramp_s: 0.5,
                end_s: None,
                // amp_n, omega_rad_s and phase_rad default to 0.
                kind: FaultKind::Offset {
                    bias_n: 2.0,
                    amp_n: 0.0,
                    omega_rad_s: 0.0,
                    phase_rad: 0.0
                },
            },
            FaultEvent {
                motor: 1,
                start_s: 2.0,
                ramp_s: 0.0,
                end_s: Some(3.0),
                kind: FaultKind::Offset {
                    bias_n: 1.0,
                    amp_n: 0.5,
                    omega_rad_s: 4.0,
                    phase_rad: 0.25
                },
            },
            FaultEvent {
                motor: 2,
                start_s: 2.0,
                ramp_s: 1.0,
                end_s: None,
                kind: FaultKind::Partial { fraction: 0.3 }
            },
            FaultEvent {
                motor: 3,
                start_s: 5.0,
                ramp_s: 0.0,
                end_s: None,
                kind: FaultKind::Total
            },
        ]
    );
    assert_eq!(s.fault_onset_s(), Some(1.0));
}

#[test]
fn noise_keys_seed_and_the_no_noise_default() {
    let s = parse(MINIMAL);
    assert_eq!(
        (s.noise, s.seed),
        (plant::sensors::SensorNoise::default(), 0)
    );
    let s = parse(&format!(
        "{MINIMAL}\n[noise]\nseed = 1234\ngyro_std_rad_s = 0.1\naccel_std_m_s2 = 0.2\nbaro_std_m = 0.3\n\
         mag_std_gauss = 0.4\nattitude_std_rad = 0.5\nrate_std_rad_s = 0.6\naltitude_std_m = 0.7\nclimb_rate_std_m_s = 0.8\n"
    ));
    assert_eq!(s.seed, 1234);
    let n = s.noise;
    assert_eq!(
        [
            n.gyro_std_rad_s,
            n.accel_std_m_s2,
            n.baro_std_m,
            n.mag_std_gauss
        ],
        [0.1, 0.2, 0.3, 0.4]
    );
    assert_eq!(
        [
            n.attitude_std_rad,
            n.rate_std_rad_s,
            n.altitude_std_m,
            n.climb_rate_std_m_s
        ],
        [0.5, 0.6, 0.7, 0.8]
    );
    // Stds not given are 0 (exact).
    let s = parse(&format!(
        "{MINIMAL}\n[noise]\nseed = 7\naltitude_std_m = 0.01\n"
    ));
    assert_eq!(
        s.noise,
        plant::sensors::SensorNoise {
            altitude_std_m: 0.01,
            ..Default::default()
        }
    );
}

#[test]
fn criteria_keys_with_min_max_and_controller() {
    let s = parse(&format!(
        "{MINIMAL}\n[[criteria]]\ncontroller = \"dobc\"\nmetric = \"tracking.post_fault.h_m.rms\"\nmax = 0.05\n\
         [[criteria]]\ncontroller = \"backstepping\"\nmetric = \"force_n.max.3\"\nmin = 1.0\nmax = 9.0\n"
    ));
    assert_eq!(s.criteria.len(), 2);
    let (a, b) = (&s.criteria[0], &s.criteria[1]);
    assert_eq!(
        (a.controller, a.metric.as_str(), a.min, a.max),
        (Law::Dobc, "tracking.post_fault.h_m.rms", None, Some(0.05))
    );
    assert_eq!(
        (b.controller, b.metric.as_str(), b.min, b.max),
        (Law::Backstepping, "force_n.max.3", Some(1.0), Some(9.0))
    );
    assert!(b.passes(1.0) && b.passes(9.0) && !b.passes(0.99) && !b.passes(f64::NAN));
}

#[test]
fn metric_paths_cover_the_run_object_of_the_contract() {
    let paths = scenario::METRIC_PATHS;
    // The paper's run object, then 13 position-loop paths (only in runs that fly it) and 6
    // lost-rotor recovery paths (only in runs with `[recovery]`).
    assert_eq!(paths.len(), 4 * 2 * 2 + 4 + 2 * 4 + 2 * 4 + 1 + 13 + 6);
    let mut sorted = paths.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), paths.len(), "duplicate metric path");
    for p in [
        "tracking.pre_fault.psi_deg.max_abs",
        "fault_estimate.post_fault.rms_n.1",
        "force_n.min.0",
        "saturated_steps",
    ] {
        assert!(paths.contains(&p), "{p}");
    }
}

#[test]
fn air_and_allocation_keys_reach_the_plant_and_the_model() {
    let s = parse(&MINIMAL.replace(
        "model = \"paper\"",
        "model = \"rigid_body\"\nquadratic_drag_n_s2_m2 = 0.02\n\
         centre_of_pressure_frd_m = [0.0, 0.0, -0.03]\n\
         angular_damping_n_m_s_rad = [0.01, 0.02, 0.03]\n\
         angular_drag_n_m_s2_rad2 = [0.0, 0.0, 0.005]\n\
         turbulence = { seed = 8, std_ned_m_s = [1.5, 1.5, 0.8], length_ned_m = [36.0, 36.0, 5.0] }\n\
         gust = [{ start_s = 11.0, duration_s = 2.0, peak_ned_m_s = [4.0, 0.0, -1.0] }]",
    ));
    let PlantKind::RigidBody(o) = s.plant else {
        panic!("rigid body expected")
    };
    assert_eq!(o.quadratic_drag_n_s2_m2, 0.02);
    assert_eq!(o.centre_of_pressure_frd_m, Vector3::new(0.0, 0.0, -0.03));
    assert_eq!(o.angular_damping_n_m_s_rad, Vector3::new(0.01, 0.02, 0.03));
    assert_eq!(o.angular_drag_n_m_s2_rad2, Vector3::new(0.0, 0.0, 0.005));
    let t = o.turbulence.unwrap();
    assert_eq!((t.seed, t.std_ned_m_s.z, t.length_ned_m.x), (8, 0.8, 36.0));
    let g = o.gusts[0].unwrap();
    assert_eq!((g.start_s, g.duration_s), (11.0, 2.0));
    assert_eq!(g.peak_ned_m_s, Vector3::new(4.0, 0.0, -1.0));
    assert!(o.gusts[1].is_none());
    assert_eq!(s.model.allocation(), dobc::Allocation::Prioritized);
    let clip = parse(&MINIMAL.replace("rate_hz = 1000", "rate_hz = 1000\nallocation = \"clip\""));
    assert_eq!(clip.model.allocation(), dobc::Allocation::Clip);
}

#[test]
fn rotor_speed_max_derives_f_max_from_the_thrust_coefficient() {
    // F_max = c · ω_max²: 3.13e-5 · 600² = 11.268 N, the preset's 9.81 N replaced.
    let s = parse(&MINIMAL.replace(
        "preset = \"paper\"",
        "preset = \"paper\"\nrotor_speed_max_rad_s = 600.0",
    ));
    assert_eq!(s.vehicle.force_max_n, 3.13e-5 * 600.0 * 600.0);
    assert_eq!(s.model.vehicle().force_max_n, s.vehicle.force_max_n);
    // Given both, they must agree (to decimal round-off).
    let s = parse(&MINIMAL.replace(
        "preset = \"paper\"",
        "preset = \"paper\"\nthrust_coeff_n_s2 = 5e-6\nrotor_speed_max_rad_s = 1000.0\nforce_max_n = 5.0",
    ));
    assert_eq!(s.vehicle.force_max_n, 5.0);
    common::refuse(
        &MINIMAL.replace(
            "preset = \"paper\"",
            "preset = \"paper\"\nthrust_coeff_n_s2 = 5e-6\nrotor_speed_max_rad_s = 1000.0\nforce_max_n = 6.0",
        ),
        "vehicle.force_max_n",
        scenario::Problem::Invalid,
        &["6 N disagrees", "= 5 N", "give one of the two"],
    );
    common::refuse(
        &MINIMAL.replace(
            "preset = \"paper\"",
            "preset = \"paper\"\nrotor_speed_max_rad_s = -1.0",
        ),
        "vehicle.rotor_speed_max_rad_s",
        scenario::Problem::OutOfRange,
        &[],
    );
    // Too slow a rotor to hover (4 · c · ω² < m g) is refused like a too small F_max.
    common::refuse(
        &MINIMAL.replace(
            "preset = \"paper\"",
            "preset = \"paper\"\nrotor_speed_max_rad_s = 100.0",
        ),
        "vehicle.force_max_n",
        scenario::Problem::OutOfRange,
        &[],
    );
}

#[test]
fn sim_rates_defaults_to_the_state_and_takes_the_gyro() {
    assert_eq!(parse(MINIMAL).rates, scenario::RateSource::State);
    let s = parse(&MINIMAL.replace("duration_s = 10.0", "duration_s = 10.0\nrates = \"gyro\""));
    assert_eq!(s.rates, scenario::RateSource::Gyro);
    let s = parse(&MINIMAL.replace("duration_s = 10.0", "duration_s = 10.0\nrates = \"state\""));
    assert_eq!(s.rates, scenario::RateSource::State);
    common::refuse(
        &MINIMAL.replace("duration_s = 10.0", "duration_s = 10.0\nrates = \"imu\""),
        "sim.rates",
        scenario::Problem::UnknownValue,
        &[],
    );
}
