//! One observer + controller step (issue goal: ≤ 150 ns on the 2-core CI machine).
use criterion::{Criterion, criterion_group, criterion_main};
use dobc::{Dobc, Gains, Law, Model, Reference, State, Vec4};
use std::hint::black_box;

fn bench_step(c: &mut Criterion) {
    let model = Model::paper();
    let state = State::new(
        Vec4::new(0.05, -0.02, 0.01, 4.9),
        Vec4::new(0.01, 0.02, -0.01, 0.1),
    );
    let reference = Reference {
        pos: Vec4::new(0.04, -0.01, 0.0, 5.0),
        vel: Vec4::new(0.0, 0.01, 0.0, 0.2),
        acc: Vec4::new(-0.01, 0.0, 0.0, 0.0),
    };
    for law in [Law::Dobc, Law::Backstepping] {
        let mut ctl = Dobc::new(model, Gains::paper(), law, 1e-3, &state);
        c.bench_function(&format!("observer+controller step ({})", law.name()), |b| {
            b.iter(|| black_box(ctl.step(black_box(&state), black_box(&reference))))
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
