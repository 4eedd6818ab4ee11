//! From a rigid-body state (what a simulator or estimator reports) to the paper's generalised
//! coordinates ξ1 = (φ, θ, ψ, h), ξ2 = (φ̇, θ̇, ψ̇, ḣ), and back.
//!
//! Frames: NED world, FRD body; the attitude quaternion rotates body FRD vectors into NED
//! (as in MAVLink `ODOMETRY` / `HIL_STATE_QUATERNION`); Euler angles are ZYX (yaw ψ, then pitch θ,
//! then roll φ), the usual aerospace sequence.

use crate::Vec4;
use crate::model::State;
use nalgebra::{UnitQuaternion, Vector3};

/// Rigid-body state in NED/FRD, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidState {
    /// Position of the centre of mass in NED [m] (z down: altitude h = −z).
    pub position_ned_m: Vector3<f64>,
    /// Velocity in NED [m/s].
    pub velocity_ned_m_s: Vector3<f64>,
    /// Attitude: rotation from body FRD to NED.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rates (p, q, r) in FRD [rad/s].
    pub rates_frd_rad_s: Vector3<f64>,
}

impl Default for RigidState {
    fn default() -> Self {
        Self {
            position_ned_m: Vector3::zeros(),
            velocity_ned_m_s: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            rates_frd_rad_s: Vector3::zeros(),
        }
    }
}

impl RigidState {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position_ned_m.iter().all(|v| v.is_finite())
            && self.velocity_ned_m_s.iter().all(|v| v.is_finite())
            && self.attitude.coords.iter().all(|v| v.is_finite())
            && self.rates_frd_rad_s.iter().all(|v| v.is_finite())
    }
}

/// Euler-angle rates (φ̇, θ̇, ψ̇) from body rates (p, q, r) at attitude (φ, θ):
/// φ̇ = p + (q sin φ + r cos φ) tan θ, θ̇ = q cos φ − r sin φ, ψ̇ = (q sin φ + r cos φ) / cos θ.
pub fn euler_rates_from_body(phi: f64, theta: f64, pqr: &Vector3<f64>) -> Vector3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (p, q, r) = (pqr.x, pqr.y, pqr.z);
    let w = q * sp + r * cp;
    Vector3::new(p + w * st / ct, q * cp - r * sp, w / ct)
}

/// Body rates (p, q, r) from Euler-angle rates: the inverse of [`euler_rates_from_body`].
/// p = φ̇ − ψ̇ sin θ, q = θ̇ cos φ + ψ̇ sin φ cos θ, r = −θ̇ sin φ + ψ̇ cos φ cos θ.
pub fn body_rates_from_euler(phi: f64, theta: f64, rates: &Vector3<f64>) -> Vector3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    let (dphi, dtheta, dpsi) = (rates.x, rates.y, rates.z);
    Vector3::new(
        dphi - dpsi * st,
        dtheta * cp + dpsi * sp * ct,
        -dtheta * sp + dpsi * cp * ct,
    )
}

/// The paper's state from a rigid-body state.
pub fn paper_state(s: &RigidState) -> State {
    let (phi, theta, psi) = s.attitude.euler_angles();
    let er = euler_rates_from_body(phi, theta, &s.rates_frd_rad_s);
    State {
        xi1: Vec4::new(phi, theta, psi, -s.position_ned_m.z),
        xi2: Vec4::new(er.x, er.y, er.z, -s.velocity_ned_m_s.z),
    }
}

/// A rigid-body state whose paper coordinates are `state`, at horizontal position and velocity
/// `(north, east)` given.
pub fn rigid_state(
    state: &State,
    north_east_m: [f64; 2],
    north_east_vel_m_s: [f64; 2],
) -> RigidState {
    let (phi, theta, psi) = (state.xi1[0], state.xi1[1], state.xi1[2]);
    RigidState {
        position_ned_m: Vector3::new(north_east_m[0], north_east_m[1], -state.xi1[3]),
        velocity_ned_m_s: Vector3::new(north_east_vel_m_s[0], north_east_vel_m_s[1], -state.xi2[3]),
        attitude: UnitQuaternion::from_euler_angles(phi, theta, psi),
        rates_frd_rad_s: body_rates_from_euler(
            phi,
            theta,
            &Vector3::new(state.xi2[0], state.xi2[1], state.xi2[2]),
        ),
    }
}

/// The quintic smoothstep s5(x) = 10x³ − 15x⁴ + 6x⁵ on [0, 1] (0 below, 1 above) with its first
/// and second derivatives in x. C² everywhere: used for C² references and ramped faults.
pub fn smoothstep5(x: f64) -> (f64, f64, f64) {
    if x <= 0.0 {
        (0.0, 0.0, 0.0)
    } else if x >= 1.0 {
        (1.0, 0.0, 0.0)
    } else {
        let x2 = x * x;
        let x3 = x2 * x;
        (
            x3 * (10.0 - 15.0 * x + 6.0 * x2),
            30.0 * x2 * (1.0 - x) * (1.0 - x),
            60.0 * x * (1.0 - x) * (1.0 - 2.0 * x),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_body_rates_round_trip() {
        let rates = Vector3::new(0.3, -0.2, 0.7);
        let pqr = body_rates_from_euler(0.4, -0.3, &rates);
        let back = euler_rates_from_body(0.4, -0.3, &pqr);
        assert!((back - rates).norm() < 1e-14);
    }

    #[test]
    fn paper_state_round_trips_through_rigid_state() {
        let s = State::new(
            Vec4::new(0.1, -0.2, 2.5, 3.0),
            Vec4::new(0.05, 0.1, -0.3, 0.7),
        );
        let back = paper_state(&rigid_state(&s, [1.0, 2.0], [0.0, 0.0]));
        assert!((back.xi1 - s.xi1).norm() < 1e-13, "{:?}", back.xi1 - s.xi1);
        assert!((back.xi2 - s.xi2).norm() < 1e-13, "{:?}", back.xi2 - s.xi2);
    }

    #[test]
    fn smoothstep_derivatives_match_finite_differences() {
        let h = 1e-6;
        for &x in &[0.1, 0.3, 0.5, 0.77, 0.95] {
            let (v0, d0, dd0) = smoothstep5(x);
            let (vp, dp, _) = smoothstep5(x + h);
            let (vm, dm, _) = smoothstep5(x - h);
            assert!(((vp - vm) / (2.0 * h) - d0).abs() < 1e-8);
            assert!(((dp - dm) / (2.0 * h) - dd0).abs() < 1e-6);
            assert!((0.0..=1.0).contains(&v0));
        }
        assert_eq!(smoothstep5(0.5).0, 0.5);
    }
}
