//! Fuzz target: arbitrary bytes through the autopilot's message-handling path — framing, the
//! GCS protocol, the flight computer and a control step; the sim-link decoders — with the
//! invariants of `reliability::hostile` (every command answered once, parameters changed only
//! by an accepted write, every output finite and in range). The input is split into
//! datagrams by length bytes; each datagram's first byte picks the link.
//!
//! With libFuzzer (`cargo fuzz run hostile`), or, built with `--no-default-features`, a
//! plain harness that replays the files or directories given as arguments (a corpus, or
//! crashes found elsewhere) through the same body.
#![cfg_attr(feature = "libfuzzer", no_main)]

#[cfg(feature = "libfuzzer")]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    reliability::hostile::fuzz_one(data);
});

#[cfg(not(feature = "libfuzzer"))]
fn main() {
    let mut inputs = Vec::new();
    for arg in std::env::args_os().skip(1) {
        let p = std::path::PathBuf::from(arg);
        if p.is_dir() {
            let mut files: Vec<_> = std::fs::read_dir(&p)
                .expect("corpus directory")
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect();
            files.sort();
            inputs.extend(files);
        } else {
            inputs.push(p);
        }
    }
    for p in &inputs {
        let data = std::fs::read(p).expect("input file");
        reliability::hostile::fuzz_one(&data);
    }
    println!("hostile: {} inputs replayed without a failure", inputs.len());
}
