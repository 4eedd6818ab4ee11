//! Cost of writing data records: one record of a 20-double topic.
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use ulog::{Field, Format, Type, Writer};

const WIDE: Format = Format {
    name: "wide",
    fields: &[
        Field::scalar("timestamp", Type::U64, "us"),
        Field::array("v", Type::F64, 20, ""),
    ],
};

fn bench(c: &mut Criterion) {
    let mut w = Writer::new(std::io::sink(), 0).unwrap();
    w.format(&WIDE).unwrap();
    let id = w.subscribe("wide", 0).unwrap();
    let v = [1.5f64; 20];
    let mut t = 0u64;
    c.bench_function("ulog data record, 20 doubles", |b| {
        b.iter(|| {
            t += 1000;
            w.data(id, |e| {
                e.u64(t).f64s(black_box(&v));
            })
            .unwrap();
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
