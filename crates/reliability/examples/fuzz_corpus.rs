//! Writes a seed corpus for the `hostile` fuzz target (`fuzz/corpus/hostile/`): inputs in the
//! target's format (length-prefixed datagrams, first byte picks the link) made of the
//! generator's hostile datagrams, so the fuzzer starts from frames with valid checksums.
//!
//! `cargo run -p ftquad-reliability --example fuzz_corpus -- fuzz/corpus/hostile`

use reliability::hostile::Generator;

fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "fuzz/corpus/hostile".into());
    std::fs::create_dir_all(&dir).expect("corpus directory");
    let mut g = Generator::new(1);
    for i in 0..64 {
        let mut input = Vec::new();
        for k in 0..4 {
            let (link, d) = if (i + k) % 3 == 0 {
                (1u8, g.sim_datagram())
            } else {
                (0u8, g.any_datagram())
            };
            let d = &d[..d.len().min(254)];
            input.push(d.len() as u8 + 1);
            input.push(link);
            input.extend_from_slice(d);
        }
        std::fs::write(format!("{dir}/seed-{i:02}"), input).expect("write");
    }
    println!("64 seeds in {dir}");
}
