//! Closed-loop benchmarks on the paper scenario (issue goal: ≥ 5 million closed-loop steps per
//! second on one core with the paper plant). Results and commands: docs/performance.md.
//!
//! - `closed-loop step`: one [`ClosedLoop::control`] + [`ClosedLoop::advance`], i.e. the truth
//!   sampled and converted to the paper's coordinates, observer + controller step, and one RK4
//!   step of the paper plant with the faults evaluated at the stage times.
//! - its parts: the plant's RK4 step alone, and truth → paper state.
//! - `paper run 25 s`: a whole 25 001-sample run with logging, as `sil batch` does it.
//! - `sweep flight 25 s`: one flight of `campaigns/single-fault.toml` as `sil sweep` flies it
//!   (no log; metrics summed as it flies; criteria judged), an unsaturated sample (3) and one
//!   whose demand is outside the rotor limits on about half its steps (5).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use dobc::kinematics::paper_state;
use dobc::{Dobc, Law};
use plant::{PaperPlant, Plant};
use scenario::Scenario;
use sil::{ClosedLoop, run_in_process};
use std::hint::black_box;
use std::time::Duration;

fn bench_closed_loop(c: &mut Criterion) {
    let scenario = Scenario::paper();
    // Start from the middle of the run (t = 18 s, all three faults active), where every fault
    // term is evaluated, not from rest.
    let start_k: u64 = 18_000;

    for law in [Law::Dobc, Law::Backstepping] {
        let mut cl = ClosedLoop::for_scenario(&scenario, law);
        for _ in 0..start_k {
            let r = scenario.reference.eval(cl.time_s());
            cl.control(&r);
            cl.advance();
        }
        let reference = scenario.reference.eval(cl.time_s());
        c.bench_function(
            &format!("closed-loop step, paper plant ({})", law.name()),
            |b| {
                b.iter(|| {
                    let s = cl.control(black_box(&reference));
                    cl.advance();
                    black_box(s)
                })
            },
        );
    }

    // The core of the loop without the sim-link view: the paper plant's own state fed straight
    // to the controller (no truth → RigidState → paper-state round trip, no log record).
    {
        let mut plant = PaperPlant::new(scenario.model, scenario.initial, scenario.faults.clone());
        let mut ctl = Dobc::new(
            scenario.model,
            scenario.gains,
            Law::Dobc,
            scenario.dt_s,
            &scenario.initial,
        );
        for k in 0..start_k {
            let r = scenario.reference.eval(scenario.time_of_step(k));
            let f = ctl.step(plant.state(), &r).force_n;
            plant.step(scenario.dt_s, &f);
        }
        let reference = scenario.reference.eval(plant.time_s());
        c.bench_function(
            "core step: paper plant RK4 + observer + controller (dobc)",
            |b| {
                b.iter(|| {
                    let status = ctl.step(plant.state(), black_box(&reference));
                    plant.step(black_box(scenario.dt_s), &status.force_n);
                    black_box(status.force_n)
                })
            },
        );
    }

    // The parts, at the same point of the same closed-loop run (t = 18 s): one RK4 step of the
    // paper plant (a fresh clone per iteration, cloned outside the timing), and the conversion
    // of its truth to the paper's coordinates that the loop does at every sample.
    let mut plant = PaperPlant::new(scenario.model, scenario.initial, scenario.faults.clone());
    let mut ctl = Dobc::new(
        scenario.model,
        scenario.gains,
        Law::Dobc,
        scenario.dt_s,
        &scenario.initial,
    );
    let mut force = dobc::Vec4::zeros();
    for k in 0..start_k {
        let r = scenario.reference.eval(scenario.time_of_step(k));
        force = ctl.step(plant.state(), &r).force_n;
        plant.step(scenario.dt_s, &force);
    }
    c.bench_function("paper plant RK4 step (3 faults active)", |b| {
        b.iter_batched_ref(
            || plant.clone(),
            |p| p.step(black_box(scenario.dt_s), black_box(&force)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("truth → paper state", |b| {
        b.iter(|| black_box(paper_state(&black_box(&plant).truth().state)))
    });
    c.bench_function("reference eval (paper)", |b| {
        b.iter(|| black_box(scenario.reference.eval(black_box(18.3))))
    });
}

fn bench_paper_run(c: &mut Criterion) {
    let scenario = Scenario::paper();
    let mut group = c.benchmark_group("paper run 25 s");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(10));
    for law in [Law::Dobc, Law::Backstepping] {
        group.bench_function(law.name(), |b| {
            b.iter(|| black_box(run_in_process(black_box(&scenario), law)))
        });
    }
    group.finish();
}

fn bench_sweep_flight(c: &mut Criterion) {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../campaigns/single-fault.toml");
    let campaign = sil::sweep::campaign::Campaign::load(&path).expect("shipped campaign loads");
    let mut group = c.benchmark_group("sweep flight 25 s");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(10));
    for (label, index) in [("unsaturated, sample 3", 3), ("saturated, sample 5", 5)] {
        let sampled = campaign.sample(index).expect("sample draws");
        let scenario = Scenario::from_table(&sampled.table, &campaign.sample_origin(index))
            .expect("sample is a valid scenario");
        for law in [Law::Dobc, Law::Backstepping] {
            group.bench_function(format!("{label}/{}", law.name()), |b| {
                b.iter(|| {
                    black_box(
                        sil::sweep::runner::fly_and_judge(black_box(&scenario), law)
                            .expect("flight is judged"),
                    )
                })
            });
        }
    }
    group.finish();
}

criterion_group!(
    benches,
    bench_closed_loop,
    bench_paper_run,
    bench_sweep_flight
);
criterion_main!(benches);
