//! A scenario table changed key by key (`set_key`) and validated like a file (`from_table`):
//! what `sil sweep` does with each sample.

use scenario::{PAPER_TOML, Problem, Scenario, get_key, set_key, to_toml_text};
use toml::{Table, Value};

fn paper_table() -> Table {
    PAPER_TOML.parse().expect("paper.toml is TOML")
}

#[test]
fn the_paper_table_written_out_and_read_back_is_the_paper_scenario() {
    let s = Scenario::from_table(&paper_table(), "t").expect("valid");
    assert_eq!(
        Scenario {
            origin: Scenario::paper().origin,
            ..s
        },
        Scenario::paper()
    );
    // And the text round-trips to the same table (every float to the bit).
    let text = to_toml_text(&paper_table()).unwrap();
    assert_eq!(text.parse::<Table>().unwrap(), paper_table());
}

#[test]
fn an_override_reaches_the_validated_scenario() {
    let mut t = paper_table();
    set_key(&mut t, "fault[1].bias_n", Value::Float(2.0)).unwrap();
    set_key(&mut t, "vehicle.inertia_kg_m2[0]", Value::Float(1.5)).unwrap();
    let s = Scenario::from_table(&t, "t").unwrap();
    assert_eq!(s.vehicle.inertia_kg_m2, [1.5, 1.2416, 1.2416]);
    assert_eq!(get_key(&t, "fault[1].bias_n"), Some(&Value::Float(2.0)));
}

#[test]
fn an_unknown_or_out_of_range_override_is_refused_with_its_key() {
    let mut t = paper_table();
    set_key(&mut t, "vehicle.mass_lb", Value::Float(2.0)).unwrap();
    let e = Scenario::from_table(&t, "camp").unwrap_err();
    assert_eq!(e.key(), Some("vehicle.mass_lb"));
    assert_eq!(e.problem(), Some(Problem::UnknownKey));
    let mut t = paper_table();
    set_key(&mut t, "fault[0].ramp_s", Value::Float(-1.0)).unwrap();
    let e = Scenario::from_table(&t, "camp").unwrap_err();
    assert_eq!(e.key(), Some("fault[0].ramp_s"));
    assert_eq!(e.problem(), Some(Problem::OutOfRange));
    assert!(
        e.to_string().starts_with("camp: key `fault[0].ramp_s`"),
        "{e}"
    );
}

#[test]
fn plant_vehicle_changes_the_simulated_vehicle_only() {
    let mut t = paper_table();
    set_key(&mut t, "plant.vehicle.mass_kg", Value::Float(2.2)).unwrap();
    set_key(
        &mut t,
        "plant.vehicle.inertia_kg_m2",
        Value::Array(vec![
            Value::Float(1.0),
            Value::Float(1.1),
            Value::Float(1.2),
        ]),
    )
    .unwrap();
    let s = Scenario::from_table(&t, "t").unwrap();
    let p = Scenario::paper();
    assert_eq!(s.model, p.model, "the controller's model is unchanged");
    assert_eq!(s.plant_model.vehicle().mass_kg, 2.2);
    assert_eq!(s.plant_model.vehicle().inertia_kg_m2, [1.0, 1.1, 1.2]);
    assert_eq!(
        p.plant_model, p.model,
        "no [plant.vehicle]: the same vehicle"
    );

    let mut t = paper_table();
    set_key(
        &mut t,
        "plant.vehicle.thrust_coeff_n_s2",
        Value::Float(-1.0),
    )
    .unwrap();
    let e = Scenario::from_table(&t, "t").unwrap_err();
    assert_eq!(e.key(), Some("plant.vehicle.thrust_coeff_n_s2"));
    assert_eq!(e.problem(), Some(Problem::OutOfRange));
}
