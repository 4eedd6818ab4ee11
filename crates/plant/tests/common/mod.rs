//! What several plant tests share: the paper scenario's references and faults
//! (`docs/paper-scenario.md`), written out so the plant crate needs no scenario parser.

use dobc::kinematics::smoothstep5;
use dobc::{Reference, Vec4, Vehicle};
use plant::{FaultEvent, FaultKind, FaultSchedule};

/// The paper scenario's references with exact first and second derivatives.
pub fn reference(t: f64) -> Reference {
    let (s, c) = (0.5 * t).sin_cos();
    let (s4, c4) = (0.25 * t).sin_cos();
    let (a, da, dda) = smoothstep5(t / 5.0);
    let tau = t - 5.0;
    let (w, dw, ddw) = smoothstep5(tau / 2.0);
    let (su, cu) = (0.5 * tau).sin_cos();
    let (u, du, ddu) = (0.5 * su, 0.25 * cu, -0.125 * su);
    let (dw, ddw) = (dw / 2.0, ddw / 4.0);
    Reference {
        pos: Vec4::new(
            0.1 * s,
            0.05 * (1.0 - c),
            0.05 * (1.0 - c4),
            5.0 * a + u * w,
        ),
        vel: Vec4::new(0.05 * c, 0.025 * s, 0.0125 * s4, da + du * w + u * dw),
        acc: Vec4::new(
            -0.025 * s,
            0.0125 * c,
            0.003125 * c4,
            dda / 5.0 + ddu * w + 2.0 * du * dw + u * ddw,
        ),
    }
}

pub fn paper_faults() -> FaultSchedule {
    let fh = Vehicle::paper().hover_force_n();
    let off = |motor, start_s, bias_n, amp_n| FaultEvent {
        motor,
        start_s,
        ramp_s: 1.0,
        end_s: None,
        kind: FaultKind::Offset {
            bias_n,
            amp_n,
            omega_rad_s: 2.0,
            phase_rad: 0.0,
        },
    };
    FaultSchedule::new(vec![
        off(0, 8.0, 1.0, 0.5),
        off(1, 12.0, 0.3 * fh, 0.0),
        off(2, 16.0, 0.4 * fh, 0.0),
    ])
}
