//! The parameters a scenario flies with: the one mapping from a scenario's gains and law to
//! [`fcs::params`] values, used by the autopilot at start and by `sil params`.

use crate::Scenario;
use dobc::Law;
use fcs::params::{Param, ParamStore};

/// The parameters a run starts with: the defaults, the scenario's gains and `law` on top
/// (a scenario defines its controller); a parameter file's values go on top of that.
/// Returns the store and what could not be applied, for the log.
pub fn initial_params(scenario: &Scenario, law: Law) -> (ParamStore, Vec<String>) {
    let mut p = ParamStore::new();
    let mut problems = Vec::new();
    let g = scenario.gains;
    let entries = [
        (Param::CTL_K1_R, g.k1[0]),
        (Param::CTL_K1_P, g.k1[1]),
        (Param::CTL_K1_Y, g.k1[2]),
        (Param::CTL_K1_H, g.k1[3]),
        (Param::CTL_K2_R, g.k2[0]),
        (Param::CTL_K2_P, g.k2[1]),
        (Param::CTL_K2_Y, g.k2[2]),
        (Param::CTL_K2_H, g.k2[3]),
        (Param::DOBC_A1, g.a[0]),
        (Param::DOBC_A2, g.a[1]),
        (Param::DOBC_A3, g.a[2]),
        (Param::DOBC_A4, g.a[3]),
        (Param::DOBC_EN, if law == Law::Dobc { 1.0 } else { 0.0 }),
    ];
    for (param, v) in entries {
        if let Err(e) = p.set_param(param, v as f32) {
            problems.push(format!(
                "scenario value not representable as a parameter: {e}"
            ));
        }
    }
    (p, problems)
}
