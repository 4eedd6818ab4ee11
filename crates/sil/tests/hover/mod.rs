//! The hover several tests fly, from the one shipped file `scenarios/hover.toml` (the paper's
//! vehicle, gains and model holding a constant altitude, level). Each test sets its rate,
//! duration and altitude here and appends its own faults and criteria.

use std::path::Path;

/// `scenarios/hover.toml` named `name`, at `rate_hz` for `duration_s`, holding `h_m` from `h_m`,
/// without the file's fault and criteria, followed by `tail` (the test's `[[fault]]` and
/// `[[criteria]]` tables).
pub fn hover_toml(name: &str, rate_hz: f64, duration_s: f64, h_m: f64, tail: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/hover.toml");
    let text = std::fs::read_to_string(&path).expect("scenarios/hover.toml is readable");
    let mut t: toml::Table = text.parse().expect("scenarios/hover.toml is TOML");
    let table = |t: &toml::Table, key: &str| -> toml::Table {
        t[key].as_table().cloned().expect("a table in hover.toml")
    };
    t.insert("name".into(), name.into());
    t.remove("fault");
    t.remove("criteria");
    let mut controller = table(&t, "controller");
    controller.insert("rate_hz".into(), rate_hz.into());
    t.insert("controller".into(), controller.into());
    let mut sim = table(&t, "sim");
    sim.insert("duration_s".into(), duration_s.into());
    t.insert("sim".into(), sim.into());
    let mut initial = table(&t, "initial");
    initial.insert("h_m".into(), h_m.into());
    t.insert("initial".into(), initial.into());
    let mut reference = table(&t, "reference");
    let mut hold = toml::Table::new();
    hold.insert("amp".into(), h_m.into());
    let mut h = toml::Table::new();
    h.insert("terms".into(), toml::Value::Array(vec![hold.into()]));
    reference.insert("h_m".into(), h.into());
    t.insert("reference".into(), reference.into());
    format!("{}\n{tail}", toml::to_string(&t).expect("serialises"))
}
