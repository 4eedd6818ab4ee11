//! Cost of logging one control step into `flight.ulg` (all topics due at that step on the
//! paper scenario's 1 kHz loop, averaged over steps: the `dobc_*` topics every step, PX4's
//! every 10th, the status topics every 100th, a hand-over to the file every 100th), written to
//! a real file in the temporary directory: through the writer thread as the autopilot does, on
//! the calling thread, and encoding alone.
use autopilot::flight_computer::initial_params;
use autopilot::flight_ulog::BackgroundFile;
use autopilot::{ControlStep, FlightUlog, ModeColumns};
use criterion::{Criterion, criterion_group, criterion_main};
use dobc::kinematics::RigidState;
use dobc::{Law, Reference, State, StepStatus, Vec4};
use scenario::Scenario;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let file = tempfile::tempfile().unwrap();
    bench_into(
        c,
        "flight ULog: one control step, through BackgroundFile (what the autopilot does)",
        BackgroundFile::new(file).unwrap(),
    );
    let file = tempfile::tempfile().unwrap();
    bench_into(
        c,
        "flight ULog: one control step, to a file on this thread",
        file,
    );
    bench_into(
        c,
        "flight ULog: one control step, encoding only (io::sink)",
        std::io::sink(),
    );
}

fn bench_into<W: std::io::Write>(c: &mut Criterion, name: &str, out: W) {
    let scenario = Scenario::paper();
    let (params, _) = initial_params(&scenario, Law::Dobc);
    let mut log = FlightUlog::new(out, "paper", 1000.0, 7.0, &params).unwrap();
    let mut step = ControlStep {
        t_s: 0.0,
        state: State::new(Vec4::new(0.01, -0.02, 0.1, 5.0), Vec4::repeat(0.001)),
        reference: Reference {
            pos: Vec4::new(0.0, 0.0, 0.1, 5.0),
            vel: Vec4::zeros(),
            acc: Vec4::zeros(),
        },
        status: StepStatus {
            df_hat: Vec4::new(-1.2, 0.0, 0.01, 0.0),
            force_n: Vec4::repeat(3.5),
            force_demand_n: Vec4::repeat(3.5),
            ..StepStatus::default()
        },
        controls: [0.5; 4],
        armed: true,
        position: None,
    };
    let state = RigidState::default();
    let mode = ModeColumns {
        dobc_en: true,
        px4_main_mode: 4,
        px4_sub_mode: 4,
    };
    let mut k = 0u64;
    c.bench_function(name, |b| {
        b.iter(|| {
            k += 1;
            step.t_s = k as f64 * 1e-3;
            log.step(black_box(&step), &state, k * 1000, mode, [false; 4])
                .unwrap();
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
