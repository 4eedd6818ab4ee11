//! The physics and sensor steps never touch the heap: a counting global allocator sees zero
//! allocations over many steps of every plant configuration and of the sensor models.

use alloc_count::allocations_in;
use dobc::kinematics::{RigidState, rigid_state};
use dobc::{Model, State, Vec4, Vehicle};
use nalgebra::Vector3;
use plant::sensors::{SensorNoise, Sensors};
use plant::{FaultEvent, FaultKind, FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};

// Counts the allocations of the measuring thread (`crates/alloc-count`).
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

fn faults() -> FaultSchedule {
    FaultSchedule::new(vec![
        FaultEvent {
            motor: 0,
            start_s: 0.1,
            ramp_s: 0.2,
            end_s: None,
            kind: FaultKind::Offset {
                bias_n: 1.0,
                amp_n: 0.5,
                omega_rad_s: 2.0,
                phase_rad: 0.0,
            },
        },
        FaultEvent {
            motor: 1,
            start_s: 0.2,
            ramp_s: 0.0,
            end_s: Some(0.4),
            kind: FaultKind::Partial { fraction: 0.3 },
        },
        FaultEvent {
            motor: 2,
            start_s: 0.3,
            ramp_s: 0.0,
            end_s: None,
            kind: FaultKind::Total,
        },
    ])
}

#[test]
fn plant_and_sensor_steps_do_not_allocate() {
    // The counter itself must work, or a zero below would prove nothing.
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);

    let v = Vehicle::paper();
    let initial = State::new(Vec4::new(0.02, -0.01, 0.0, 0.0), Vec4::zeros()); // on the ground
    let mut plants: Vec<Box<dyn Plant + Send>> =
        vec![Box::new(PaperPlant::new(Model::paper(), initial, faults()))];
    for opts in [
        RigidBodyOptions::default(),
        RigidBodyOptions {
            ground_contact: false,
            ..RigidBodyOptions::default()
        },
        RigidBodyOptions {
            motor_time_constant_s: 0.02,
            ground_contact: true,
            wind_ned_m_s: Vector3::new(3.0, 0.0, 0.0),
            linear_drag_n_s_m: 0.3,
            ..RigidBodyOptions::default()
        },
        // Every aerodynamic term: quadratic drag and its moment, rotational damping,
        // turbulence and a gust.
        RigidBodyOptions {
            ground_contact: false,
            wind_ned_m_s: Vector3::new(8.0, 0.0, 0.0),
            linear_drag_n_s_m: 0.3,
            quadratic_drag_n_s2_m2: 0.02,
            centre_of_pressure_frd_m: Vector3::new(0.0, 0.0, -0.05),
            angular_damping_n_m_s_rad: Vector3::new(0.01, 0.01, 0.02),
            angular_drag_n_m_s2_rad2: Vector3::new(0.0, 0.0, 0.005),
            turbulence: Some(plant::Turbulence {
                std_ned_m_s: Vector3::new(1.0, 1.0, 0.5),
                length_ned_m: Vector3::new(50.0, 50.0, 20.0),
                seed: 3,
            }),
            gusts: {
                let mut g = [None; plant::MAX_GUSTS];
                g[0] = Some(plant::Gust {
                    start_s: 0.0,
                    duration_s: 1.0,
                    peak_ned_m_s: Vector3::new(4.0, 0.0, 0.0),
                });
                g
            },
            ..RigidBodyOptions::default()
        },
        // Sub-stepped lag.
        RigidBodyOptions {
            motor_time_constant_s: 0.003,
            ..RigidBodyOptions::default()
        },
    ] {
        plants.push(Box::new(RigidBody::new(
            v,
            rigid_state(&initial, [0.0, 0.0], [0.0, 0.0]),
            faults(),
            opts,
        )));
    }
    let noise = SensorNoise {
        gyro_std_rad_s: 0.01,
        accel_std_m_s2: 0.1,
        baro_std_m: 0.3,
        mag_std_gauss: 0.01,
        attitude_std_rad: 0.01,
        rate_std_rad_s: 0.01,
        altitude_std_m: 0.05,
        climb_rate_std_m_s: 0.05,
    };
    let mut sensors = Sensors::new(noise, 1);
    let fh = v.hover_force_n();
    for (i, p) in plants.iter_mut().enumerate() {
        let (mut rested, mut flew) = (false, false);
        let n = allocations_in(|| {
            // 2 s: through every fault onset and end; with ground, resting then lifting off.
            for k in 0..1000 {
                let up = if k < 300 { 0.0 } else { 3.0 };
                let cmd = Vec4::new(fh + up, fh + up + 0.01, fh + up, fh + up - 0.01);
                p.step(2e-3, &cmd);
                let t = p.truth();
                std::hint::black_box(sensors.sample(&t));
                std::hint::black_box(sensors.observe_state(&t.state));
                rested |= t.on_ground;
                flew |= !t.on_ground;
            }
            let _: RigidState = p.truth().state;
        });
        assert_eq!(n, 0, "plant {i}: allocations in 1000 steps");
        assert!(flew, "plant {i} never flew");
        // Plants 1, 3 and 5 (rigid body, ground on) rest first: the held path ran too.
        assert_eq!(
            rested,
            matches!(i, 1 | 3 | 5),
            "plant {i} on_ground history"
        );
    }
}
