//! Cost of logging one control step into `flight.ulg` (all topics due at that step on the
//! paper scenario's 1 kHz loop, averaged over steps: the `dobc_*` topics every step, PX4's
//! every 10th, the status topics every 100th, a hand-over to the file every 100th), written to
//! a real file in the temporary directory: through the writer thread as the autopilot does, on
//! the calling thread, and encoding alone. Criterion times wall clock: run flat out, the
//! producer outruns the disk, so the writer-thread variant waits for the writer and measures
//! the file system. The control path's own cost is the calling thread's CPU time through the
//! writer thread (the last variant), which is what the loop pays at its real rate.
use autopilot::flight_ulog::BackgroundFile;
use criterion::{Criterion, criterion_group, criterion_main};
use dobc::kinematics::RigidState;
use std::hint::black_box;

mod common;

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
    let file = tempfile::tempfile().unwrap();
    bench_thread_cpu(
        c,
        "flight ULog: one control step, through BackgroundFile, the calling thread's CPU time",
        BackgroundFile::new(file).unwrap(),
    );
}

/// One logged control step after another into `out`, as the autopilot logs them.
fn stepper<W: std::io::Write>(out: W) -> impl FnMut() {
    let mut log = common::paper_log(out);
    let mut step = common::sample_step();
    let state = RigidState::default();
    let mode = common::sample_mode();
    let mut k = 0u64;
    move || {
        k += 1;
        step.t_s = k as f64 * 1e-3;
        log.step(black_box(&step), &state, k * 1000, mode, [false; 4])
            .unwrap();
    }
}

fn bench_into<W: std::io::Write>(c: &mut Criterion, name: &str, out: W) {
    let mut one = stepper(out);
    c.bench_function(name, |b| b.iter(&mut one));
}

/// As [`bench_into`], timed by the calling thread's CPU clock instead of the wall clock.
fn bench_thread_cpu<W: std::io::Write>(c: &mut Criterion, name: &str, out: W) {
    let mut one = stepper(out);
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let t0 = rt::thread_cpu_time_s();
            for _ in 0..iters {
                one();
            }
            std::time::Duration::from_secs_f64(rt::thread_cpu_time_s() - t0)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
