//! Hostile input through the message-handling path (`reliability::hostile::Harness`: framing,
//! the GCS protocol, the flight computer and a control step; the sim-link decoders): random
//! bytes, truncated frames, bad checksums, unknown ids, frames for other systems, NaN,
//! infinite and huge fields. Nothing panics, every command for us is answered, nothing that
//! should be refused changes state, and every drop is counted. The same body is the fuzz
//! target in `fuzz/` (`cargo fuzz run hostile`), where it runs without end.

use proptest::prelude::*;
use reliability::hostile::{Counts, Generator, Harness, Kind, fuzz_one};

/// Cases per property (the whole file runs in a few seconds in the debug build).
fn cases() -> u32 {
    if reliability::slow() { 20_000 } else { 500 }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_on_either_link_never_panic_and_leave_the_parameters(
        datagrams in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..400), 1..6)
    ) {
        let mut h = Harness::new();
        let before = h.params().to_text();
        for d in &datagrams {
            h.gcs_datagram(d);
            h.sim_datagram(d);
        }
        // Random bytes are (almost surely) no valid PARAM_SET.
        prop_assert_eq!(h.params().to_text(), before);
    }

    #[test]
    fn the_fuzz_target_body_holds_its_invariants_on_arbitrary_input(
        data in proptest::collection::vec(any::<u8>(), 0..2000)
    ) {
        fuzz_one(&data);
    }

    #[test]
    fn generated_hostile_datagrams_hold_every_invariant(seed in any::<u64>()) {
        let mut g = Generator::new(seed);
        let mut h = Harness::new();
        for _ in 0..20 {
            h.gcs_datagram(&g.any_datagram());
            h.sim_datagram(&g.sim_datagram());
        }
    }
}

fn delta(a: &Counts, b: &Counts) -> Counts {
    Counts {
        datagrams: b.datagrams - a.datagrams,
        frames: b.frames - a.frames,
        garbage: b.garbage - a.garbage,
        bad_crc: b.bad_crc - a.bad_crc,
        decode_errors: b.decode_errors - a.decode_errors,
        unsupported: b.unsupported - a.unsupported,
        truncated: b.truncated - a.truncated,
        handled: b.handled - a.handled,
        not_for_us: b.not_for_us - a.not_for_us,
        ignored: b.ignored - a.ignored,
        refused: b.refused - a.refused,
        commands: b.commands - a.commands,
        acks: b.acks - a.acks,
        requests: b.requests - a.requests,
        param_changes: b.param_changes - a.param_changes,
        sim_decoded: b.sim_decoded - a.sim_decoded,
        sim_refused: b.sim_refused - a.sim_refused,
        steps: b.steps - a.steps,
    }
}

#[test]
fn a_flood_of_hostile_datagrams_is_counted_by_kind_and_changes_nothing() {
    let n = if reliability::slow() { 200_000 } else { 20_000 };
    let mut g = Generator::new(2026);
    let mut h = Harness::new();
    let params = h.params().to_text();
    let mut by_kind = std::collections::HashMap::<&str, (u64, u64)>::new();
    for _ in 0..n {
        let (kind, bytes) = g.flood_datagram();
        let before = h.counts;
        h.gcs_datagram(&bytes);
        let d = delta(&before, &h.counts);
        // What each kind must be counted as.
        let counted = match kind {
            Kind::Random => d.dropped() + d.handled + d.refused + d.ignored + d.not_for_us >= 1,
            Kind::Truncated => d.truncated == 1,
            Kind::BadCrc | Kind::UnknownId => d.dropped() >= 1,
            Kind::OtherSystem => d.not_for_us == 1 && d.requests == 0,
            Kind::BadValues => d.refused == 1 && d.requests == 0,
            Kind::Harmless => d.handled + d.ignored == 1 && d.requests == 0,
        };
        let e = by_kind.entry(format!("{kind:?}").leak()).or_default();
        e.0 += 1;
        e.1 += u64::from(counted);
        assert!(
            counted || matches!(kind, Kind::BadCrc),
            "{kind:?} {bytes:02x?} counted as {d:?}"
        );
    }
    eprintln!("flood of {n} datagrams through the harness: {:?}", h.counts);
    for (k, (total, ok)) in &by_kind {
        eprintln!("  {k}: {total} sent, {ok} counted as expected");
    }
    // A flipped bit inside a frame can, rarely, leave bytes that parse as something else
    // (a MAVLink 1 marker whose 16-bit checksum happens to match); every one must still be
    // dropped or refused, never carried out: no request reached the flight computer.
    let (total, ok) = by_kind["BadCrc"];
    assert!(ok as f64 >= 0.999 * total as f64, "{ok} of {total}");
    assert_eq!(h.counts.requests, 0, "{:?}", h.counts);
    assert_eq!(h.params().to_text(), params);
    assert_eq!(h.counts.commands, h.counts.acks);
    assert!(h.counts.dropped() > n / 4 && h.counts.refused > n / 5 && h.counts.not_for_us > n / 20);
}

#[test]
fn sim_link_garbage_and_wild_values_are_refused_or_survived_by_the_control_step() {
    let n = if reliability::slow() { 200_000 } else { 20_000 };
    let mut g = Generator::new(7);
    let mut h = Harness::new();
    for _ in 0..n {
        h.sim_datagram(&g.sim_datagram());
    }
    eprintln!("{n} sim-link datagrams through the harness: {:?}", h.counts);
    let c = h.counts;
    // Measured at n = 20 000: about 15 % decoded (half of them states that reached the
    // control step), about half refused by validation, the rest dropped at framing.
    assert!(
        c.sim_refused > n / 10 && c.sim_decoded > n / 20 && c.steps > n / 50,
        "{c:?}"
    );
    assert!(
        c.truncated > n / 20 && c.bad_crc + c.decode_errors > n / 20,
        "{c:?}"
    );
}

#[test]
fn the_fuzz_corpus_replays_without_a_failure() {
    // fuzz/corpus/hostile: the seeds (and whatever a local `cargo fuzz run` added).
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/hostile");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).expect("fuzz/corpus/hostile") {
        let p = e.unwrap().path();
        if p.is_file() {
            fuzz_one(&std::fs::read(&p).unwrap());
            n += 1;
        }
    }
    assert!(n >= 64, "{n} corpus files in {}", dir.display());
}
