//! `docs/ground-station.md` lists every telemetry stream with its default rate as
//! `link::gcs::STREAMS` declares it; this fails when the two drift apart.

use link::gcs::STREAMS;

#[test]
fn the_telemetry_table_of_the_ground_station_guide_matches_the_stream_declarations() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ground-station.md");
    let doc = std::fs::read_to_string(path).expect("docs/ground-station.md");
    for def in &STREAMS {
        let hz = 1e6 / def.default_interval_us.expect("every stream has a default") as f64;
        let row = format!("| `{}` ({}) | {} Hz", def.name, def.message_id, hz);
        assert!(
            doc.lines().any(|l| l.starts_with(&row)),
            "docs/ground-station.md has no telemetry row starting `{row}`"
        );
    }
}
