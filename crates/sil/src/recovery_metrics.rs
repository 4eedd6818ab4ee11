//! Figures of a lost-rotor recovery with a landing (`[recovery]` scenarios), from the logged
//! truth alone, so `sil batch` and `sil run` records are measured the same way: the altitude
//! held between the loss and the land command, how long the vehicle stayed in the air after the
//! loss, the touchdown speed and where it touched down relative to the point below the failure.

use crate::record::RunRecord;
use serde::Serialize;

/// The altitude below which the vehicle is on the ground [m] (the plant's contact is at 0).
const GROUND_M: f64 = 1e-3;

/// `runs.<law>.recovery` in `metrics.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RecoveryMetrics {
    /// Largest |h − h_ref| from the loss to the land command (or the end) [m].
    pub hold_h_max_abs_m: f64,
    /// Time from the loss to the first ground contact (or the end of the run) [s].
    pub airborne_after_loss_s: f64,
    /// 1 when the vehicle reached the ground, else 0.
    pub landed: u8,
    /// Descent speed at the last sample before ground contact [m/s] (`null`: never landed).
    pub touchdown_speed_m_s: Option<f64>,
    /// Horizontal distance of the touchdown point from the point below the vehicle at the
    /// loss [m] (`null`: never landed or no horizontal log).
    pub landing_error_m: Option<f64>,
    /// Time of the ground contact [s].
    pub touchdown_s: Option<f64>,
}

/// The recovery figures of `record` for a loss at `onset_s` with the land command at `land_s`.
pub fn recovery_metrics(record: &RunRecord, onset_s: f64, land_s: Option<f64>) -> RecoveryMetrics {
    let s = &record.samples;
    let hold_end = land_s.unwrap_or(f64::INFINITY);
    let hold_h_max_abs_m = s
        .iter()
        .filter(|x| x.t_s >= onset_s && x.t_s < hold_end)
        .map(|x| (x.true_state.xi1[3] - x.reference.pos[3]).abs())
        .fold(0.0, f64::max);
    let contact = s
        .iter()
        .position(|x| x.t_s > onset_s && x.true_state.xi1[3] <= GROUND_M);
    let end_s = s.last().map_or(onset_s, |x| x.t_s);
    let touchdown_s = contact.map(|i| s[i].t_s);
    let touchdown_speed_m_s = contact
        .and_then(|i| i.checked_sub(1))
        .map(|i| -s[i].true_state.xi2[3]);
    let position_at = |t: f64| {
        record
            .position
            .iter()
            .find(|p| p.t_s >= t - 1e-9)
            .map(|p| p.pos_ne_m)
    };
    let landing_error_m = touchdown_s.and_then(|t| {
        let (a, b) = (position_at(onset_s)?, position_at(t)?);
        Some((b[0] - a[0]).hypot(b[1] - a[1]))
    });
    RecoveryMetrics {
        hold_h_max_abs_m,
        airborne_after_loss_s: touchdown_s.unwrap_or(end_s) - onset_s,
        landed: u8::from(contact.is_some()),
        touchdown_speed_m_s,
        landing_error_m,
        touchdown_s,
    }
}
