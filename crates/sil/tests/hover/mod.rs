//! The hover scenario several tests fly: the paper's vehicle, gains and model holding a constant
//! altitude with level attitude, written once. Each test appends its own faults and criteria.

/// A hover at `h_m` from `h_m` for `duration_s` at `rate_hz`, named `name`, followed by `tail`
/// (its `[[fault]]` and `[[criteria]]` tables).
pub fn hover_toml(name: &str, rate_hz: f64, duration_s: f64, h_m: f64, tail: &str) -> String {
    format!(
        r#"
name = "{name}"
[vehicle]
preset = "paper"
[plant]
model = "paper"
[controller]
k1 = [2.0, 2.0, 0.1, 2.0]
k2 = [2.0, 2.0, 0.1, 2.0]
a = [10.0, 10.0, 10.0, 10.0]
rate_hz = {rate_hz:?}
[sim]
duration_s = {duration_s:?}
[initial]
h_m = {h_m:?}
[reference.phi_rad]
terms = []
[reference.theta_rad]
terms = []
[reference.psi_rad]
terms = []
[reference.h_m]
terms = [{{ amp = {h_m:?} }}]
{tail}"#
    )
}
