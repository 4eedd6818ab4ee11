//! One RK4 physics step (dt = 1 ms) of each plant, with the paper's three fault kinds active
//! and mid-ramp (so `FaultSchedule::apply` does its full work at every stage). Every measured
//! step starts from the same airborne, slightly tilted state (a fresh clone per iteration,
//! cloned outside the timing), so the numbers do not depend on where millions of open-loop
//! steps would have taken the vehicle.
#[path = "../tests/common/mod.rs"]
#[allow(dead_code)] // the bench uses the faults, not the references
mod common;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use dobc::kinematics::rigid_state;
use dobc::{Model, State, Vec4, Vehicle};
use nalgebra::Vector3;
use plant::{FaultEvent, FaultSchedule, PaperPlant, Plant, RigidBody, RigidBodyOptions};
use std::hint::black_box;

/// The paper's three faults, each moved so that its 1 s ramp is half done at the benched step
/// (t = 0 … 1 ms).
fn paper_faults() -> FaultSchedule {
    FaultSchedule::new(
        common::paper_faults()
            .events()
            .iter()
            .map(|e| FaultEvent {
                start_s: -0.5,
                ..*e
            })
            .collect(),
    )
}

fn bench_step(c: &mut Criterion) {
    let dt_s = 1e-3;
    let initial = State::new(
        Vec4::new(0.05, -0.02, 0.01, 4.9),
        Vec4::new(0.01, 0.02, -0.01, 0.1),
    );
    let cmd = Vec4::new(4.8, 5.0, 4.9, 4.95);

    let paper = PaperPlant::new(Model::paper(), initial, paper_faults());
    c.bench_function("PaperPlant RK4 step", |b| {
        b.iter_batched_ref(
            || paper.clone(),
            |p| p.step(black_box(dt_s), black_box(&cmd)),
            BatchSize::SmallInput,
        )
    });

    let rigid0 = rigid_state(&initial, [0.0, 0.0], [0.0, 0.0]);
    let options = RigidBodyOptions {
        ground_contact: false,
        ..RigidBodyOptions::default()
    };
    let rigid = RigidBody::new(Vehicle::paper(), rigid0, paper_faults(), options);
    c.bench_function("RigidBody RK4 step", |b| {
        b.iter_batched_ref(
            || rigid.clone(),
            |p| p.step(black_box(dt_s), black_box(&cmd)),
            BatchSize::SmallInput,
        )
    });

    let options = RigidBodyOptions {
        motor_time_constant_s: 0.02,
        ground_contact: true,
        wind_ned_m_s: Vector3::new(2.0, -1.0, 0.0),
        linear_drag_n_s_m: 0.3,
        ..RigidBodyOptions::default()
    };
    let rigid = RigidBody::new(Vehicle::paper(), rigid0, paper_faults(), options);
    assert!(
        !rigid.truth().on_ground,
        "the benched state must be airborne"
    );
    c.bench_function("RigidBody RK4 step (lag, drag, wind, ground)", |b| {
        b.iter_batched_ref(
            || rigid.clone(),
            |p| p.step(black_box(dt_s), black_box(&cmd)),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
