//! `sil batch`'s progress bar follows each in-process flight: the hook is called with the sim
//! time once a second of flight, in order, and flying with it changes nothing in the record.

use dobc::Law;
use scenario::Scenario;
use sil::{run_in_process, run_in_process_with_progress};
use std::path::Path;

fn load(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    Scenario::load(&path).expect("scenario loads")
}

#[test]
fn the_progress_hook_sees_every_second_of_each_flight_and_changes_nothing() {
    // The attitude path (paper.toml, 25 s) and the position path (hover-position.toml).
    for name in ["paper", "hover-position"] {
        let s = load(name);
        let mut seen = Vec::new();
        let with = run_in_process_with_progress(&s, Law::Dobc, &mut |t| seen.push(t));
        let without = run_in_process(&s, Law::Dobc);
        // The same flight to the bit (the wall time aside).
        assert_eq!(with.samples, without.samples, "{name}");
        assert_eq!(with.position, without.position, "{name}");
        // Once per 1000 steps (1 s at 1 kHz), from the start to the end, increasing.
        let n = s.steps / 1000 + 1;
        assert_eq!(seen.len() as u64, n, "{name}: {seen:?}");
        assert!(seen.windows(2).all(|w| w[1] > w[0]), "{name}: {seen:?}");
        assert!(seen[0] <= 1e-3, "{name}: starts at {}", seen[0]);
        let last = *seen.last().unwrap();
        assert!(
            (s.duration_s - last).abs() <= 1.0,
            "{name}: ends at {last} of {} s",
            s.duration_s
        );
    }
}
