//! Every file in `scenarios/` loads, and each one sets up what its comments say it does.

mod common;

use dobc::{Law, Vehicle};
use plant::FaultKind;
use scenario::{PlantKind, Scenario};

fn load(name: &str) -> Scenario {
    let path = common::scenarios_dir().join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn every_file_in_scenarios_loads_and_is_named_after_its_file() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(common::scenarios_dir()).expect("scenarios/ exists") {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(
                Some(s.name.as_str()),
                path.file_stem().and_then(|n| n.to_str()),
                "{}",
                path.display()
            );
            assert!(
                !s.description.is_empty(),
                "{} has no description",
                path.display()
            );
            names.push(s.name);
        }
    }
    names.sort();
    assert_eq!(
        names,
        [
            "abrupt-fault",
            "gusty",
            "gusty-loss",
            "hover",
            "hover-position",
            "lost-rotor",
            "lost-rotor-opposite-pair",
            "lost-rotor-paper",
            "lost-rotor-second-partial",
            "lost-rotor-x-lag-noise",
            "noisy",
            "noisy-estimator",
            "paper",
            "rotorpy",
            "saturation",
            "saturation-tw1.4",
            "saturation-tw1.6",
            "square-mission",
            "x-frame"
        ]
    );
}

#[test]
fn rotorpy_is_rotorpys_px4_preset_with_f_max_from_its_rotor_speed_and_the_gyro_rates() {
    let s = load("rotorpy");
    let v = s.model.vehicle();
    // px4_sihsim_quadx_params: k_eta = 5e-6, rotor_speed_max = 1000 rad/s -> 5 N per rotor.
    assert_eq!(v.force_max_n, 5e-6 * 1000.0 * 1000.0);
    assert_eq!((v.mass_kg, v.inertia_kg_m2), (1.0, [0.025, 0.025, 0.030]));
    // Rotors 0.17 m forward/aft and left/right, PX4 numbering, 1 and 2 CCW (rotor_directions -1).
    let r = v.rotors;
    for (i, (x, y, spin)) in [
        (0.17, 0.17, dobc::Spin::Ccw),
        (-0.17, -0.17, dobc::Spin::Ccw),
        (0.17, -0.17, dobc::Spin::Cw),
        (-0.17, 0.17, dobc::Spin::Cw),
    ]
    .into_iter()
    .enumerate()
    {
        assert!(
            (r[i].x_m - x).abs() < 1e-12 && (r[i].y_m - y).abs() < 1e-12,
            "rotor {i}"
        );
        assert_eq!(r[i].spin, spin, "rotor {i}");
    }
    assert_eq!(s.output, scenario::OutputMapping::NormalizedRotorSpeed);
    assert_eq!(s.rates, scenario::RateSource::Gyro);
    // Yaw torque per newton k_m / k_eta = 0.02 m.
    assert!((v.drag_coeff_n_m_s2 / v.thrust_coeff_n_s2 - 0.02).abs() < 1e-15);
}

#[test]
fn abrupt_fault_is_a_30_percent_step_on_motor_2_at_hover_on_the_rigid_body() {
    let s = load("abrupt-fault");
    assert!(matches!(s.plant, PlantKind::RigidBody(o) if o.ground_contact));
    let [e] = s.faults.events() else {
        panic!("one fault expected")
    };
    assert_eq!(
        (e.motor, e.ramp_s, e.start_s, e.end_s),
        (1, 0.0, 10.0, None)
    );
    assert_eq!(e.kind, FaultKind::Partial { fraction: 0.3 });
    // Hovering at 5 m with zero attitude reference when the fault hits.
    let r = s.reference.eval(10.0);
    assert_eq!((r.pos[3], r.vel[3], r.acc[3]), (5.0, 0.0, 0.0));
    assert_eq!(r.pos.xyz(), nalgebra::Vector3::zeros());
}

#[test]
fn saturation_loss_needs_more_than_f_max_in_transient_but_not_in_steady_state() {
    let s = load("saturation");
    let [e] = s.faults.events() else {
        panic!("one fault expected")
    };
    let FaultKind::Partial { fraction } = e.kind else {
        panic!("partial loss expected")
    };
    let f_h = s.vehicle.hover_force_n();
    let steady_demand = f_h / (1.0 - fraction);
    // Steady compensation is feasible but within 5 % of the limit (9.43 N of 9.81 N) ...
    assert!(steady_demand < s.vehicle.force_max_n && steady_demand > 0.95 * s.vehicle.force_max_n);
    // ... and the criteria ask for the saturation to have happened.
    assert!(
        s.criteria.iter().any(|c| c.controller == Law::Dobc
            && c.metric == "saturated_steps"
            && c.min == Some(1.0))
    );
}

#[test]
fn lost_rotor_is_a_total_loss_with_no_tracking_criterion() {
    let s = load("lost-rotor-paper");
    let [e] = s.faults.events() else {
        panic!("one fault expected")
    };
    assert_eq!(e.kind, FaultKind::Total);
    assert!(
        s.criteria
            .iter()
            .all(|c| !c.metric.starts_with("tracking.")),
        "tracking is impossible after a lost rotor"
    );
}

#[test]
fn noisy_is_the_paper_scenario_plus_state_noise() {
    let (s, p) = (load("noisy"), Scenario::paper());
    let n = s.noise;
    assert!(
        n.attitude_std_rad > 0.0
            && n.rate_std_rad_s > 0.0
            && n.altitude_std_m > 0.0
            && n.climb_rate_std_m_s > 0.0
    );
    assert_eq!(s.seed, 1);
    let without_noise = Scenario {
        name: p.name.clone(),
        description: p.description.clone(),
        origin: p.origin.clone(),
        noise: p.noise,
        seed: p.seed,
        criteria: p.criteria.clone(),
        ..s
    };
    assert_eq!(without_noise, p);
}

#[test]
fn x_frame_is_the_paper_setup_on_an_x_rigid_body_with_20_ms_motor_lag() {
    let (s, p) = (load("x-frame"), Scenario::paper());
    assert_eq!(
        s.vehicle,
        Vehicle {
            rotors: Vehicle::x_rotors(0.2),
            ..Vehicle::paper()
        }
    );
    let PlantKind::RigidBody(o) = s.plant else {
        panic!("rigid body expected")
    };
    assert_eq!(o.motor_time_constant_s, 0.02);
    assert_eq!(
        (s.gains, s.steps, &s.faults, &s.reference),
        (p.gains, p.steps, &p.faults, &p.reference)
    );
}

#[test]
fn every_file_builds_its_plant_at_its_initial_state() {
    for name in [
        "paper",
        "abrupt-fault",
        "saturation",
        "lost-rotor",
        "lost-rotor-paper",
        "noisy",
        "x-frame",
    ] {
        let s = load(name);
        let p = s.build_plant();
        let x = dobc::kinematics::paper_state(&p.truth().state);
        assert!(
            (x.xi1 - s.initial.xi1).amax() < 1e-12 && (x.xi2 - s.initial.xi2).amax() < 1e-12,
            "{name}"
        );
        assert_eq!(p.faults(), &s.faults, "{name}");
    }
}

#[test]
fn saturation_tw_files_are_the_48_percent_loss_at_less_thrust_with_the_prioritized_allocation() {
    for (name, tw) in [("saturation-tw1.6", 1.6), ("saturation-tw1.4", 1.4)] {
        let s = load(name);
        let v = s.vehicle;
        let ratio = 4.0 * v.force_max_n / (v.mass_kg * v.gravity_m_s2);
        assert!(
            (ratio - tw).abs() < 1e-4,
            "{name}: thrust-to-weight {ratio}"
        );
        assert_eq!(s.model.allocation(), dobc::Allocation::Prioritized);
        let [e] = s.faults.events() else {
            panic!("one fault expected")
        };
        assert_eq!((e.motor, e.start_s), (0, 10.0));
        assert_eq!(e.kind, FaultKind::Partial { fraction: 0.48 });
        // No yaw-balanced hover: motor 1 would need F_H / 0.52 > F_max.
        assert!(v.hover_force_n() / 0.52 > v.force_max_n);
    }
}

#[test]
fn gusty_files_blow_8_m_s_with_gusts_to_12_and_only_gusty_loss_has_a_fault() {
    for name in ["gusty", "gusty-loss"] {
        let s = load(name);
        let PlantKind::RigidBody(o) = s.plant else {
            panic!("{name}: rigid body expected")
        };
        assert_eq!(o.wind_ned_m_s.norm(), 8.0);
        assert!(o.turbulence.is_some() && o.linear_drag_n_s_m > 0.0);
        // The strongest gust blows along the mean wind: 8 + 4 m/s at its peak.
        let peak = o
            .gusts
            .iter()
            .flatten()
            .map(|g| (o.wind_ned_m_s + g.peak_ned_m_s).norm())
            .fold(0.0, f64::max);
        assert_eq!(peak, 12.0, "{name}: gusts to {peak} m/s");
    }
    assert!(load("gusty").faults.events().is_empty());
    let [e] = load("gusty-loss").faults.events().to_vec()[..] else {
        panic!("one fault expected")
    };
    assert_eq!((e.motor, e.start_s, e.ramp_s), (2, 12.0, 0.0));
    assert_eq!(e.kind, FaultKind::Partial { fraction: 0.2 });
}

#[test]
fn recovery_is_refused_on_the_paper_vehicle_and_named() {
    // The paper vehicle in lost-rotor-paper.toml has no rotational damping: nothing bounds the
    // spin.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let text =
        std::fs::read_to_string(dir.join("lost-rotor-paper.toml")).expect("lost-rotor-paper.toml");
    let text = format!("{text}\n[recovery]\nmethod = \"relaxed_hover\"\nopposite_share = 0.3\n");
    let e = Scenario::from_toml_str(&text, "lost-rotor-paper.toml").expect_err("refused");
    let msg = e.to_string();
    assert!(
        msg.contains("`recovery`") && msg.contains("no relaxed hover"),
        "{msg}"
    );
    let ok = load("lost-rotor");
    let g = ok.recovery.expect("[recovery] read");
    assert_eq!(g.opposite_share, 0.3);
    let l = ok.recovery_landing.expect("landing read with [recovery]");
    assert_eq!((l.at_s, l.after_switch_s), (Some(22.0), Some(30.0)));
    // A negative land time is refused by name.
    let bad = std::fs::read_to_string(dir.join("lost-rotor.toml"))
        .expect("lost-rotor.toml")
        .replace("land_at_s = 22.0", "land_at_s = -1.0");
    let e = Scenario::from_toml_str(&bad, "lost-rotor.toml").expect_err("refused");
    assert!(e.to_string().contains("recovery.land_at_s"), "{e}");
}
