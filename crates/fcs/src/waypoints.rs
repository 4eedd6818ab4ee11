//! Waypoints flown as straight legs with a C⁴ speed profile: the horizontal reference
//! (position, velocity, acceleration, jerk, snap) the position loop ([`crate::position`])
//! follows, and the sequencing that waits for the vehicle at each waypoint.
//!
//! A leg goes from rest at one point to rest at the next along the straight line. Its speed
//! ramps up and down with the degree-7 smoothstep σ(x) = 35x⁴ − 84x⁵ + 70x⁶ − 20x⁷, whose
//! first three derivatives vanish at both ends, so the path coordinate s(t) is C⁴: the
//! acceleration (hence the tilt) is C², the snap (hence the tilt's second derivative)
//! continuous. Peak acceleration is (35/16) V / T for cruise speed V and ramp time T, so
//! T = (35/16) V / A for an acceleration limit A; a leg too short to reach V
//! (L < V T) flies at V = √(16 A L / 35) with no cruise.
//!
//! Sequencing (closed loop, as a ground station's mission is flown): the reference flies leg i
//! to waypoint i and holds there; the waypoint is **reached** at the first sample at which the
//! reference has arrived and the vehicle is within the waypoint's acceptance radius; after its
//! hold time the next leg starts from that waypoint (so the reference never jumps). After the
//! last waypoint's hold the mission is complete and the reference holds the last point.
//!
//! Pure: the waypoint list is stored once at construction; [`WaypointFollower::step`] does not
//! allocate.

use crate::position::HorizontalReference;

/// One waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    /// Position (north, east) [m].
    pub pos_ne_m: [f64; 2],
    /// Reached when the vehicle is within this horizontal distance [m], > 0.
    pub acceptance_radius_m: f64,
    /// Time to hold at the waypoint once reached before the next leg starts [s], ≥ 0.
    pub hold_s: f64,
    /// Cruise speed of the leg that ends here [m/s], > 0.
    pub speed_m_s: f64,
}

/// Degree-7 smoothstep: σ, σ', σ'', σ''' and its integral Σ on [0, 1].
fn sigma7(x: f64) -> [f64; 5] {
    let x = x.clamp(0.0, 1.0);
    let x2 = x * x;
    let x3 = x2 * x;
    let x4 = x3 * x;
    [
        x4 * (35.0 - 84.0 * x + 70.0 * x2 - 20.0 * x3),
        x3 * (140.0 - 420.0 * x + 420.0 * x2 - 140.0 * x3),
        x2 * (420.0 - 1680.0 * x + 2100.0 * x2 - 840.0 * x3),
        x * (840.0 - 5040.0 * x + 8400.0 * x2 - 4200.0 * x3),
        x4 * x * (7.0 - 14.0 * x + 10.0 * x2 - 2.5 * x3),
    ]
}

/// Peak of σ' (at x = 1/2): peak acceleration = this × V / T.
pub const SIGMA7_PEAK_SLOPE: f64 = 35.0 / 16.0;

/// A rest-to-rest straight leg with the C⁴ speed profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg {
    from_ne_m: [f64; 2],
    to_ne_m: [f64; 2],
    dir: [f64; 2],
    length_m: f64,
    speed_m_s: f64,
    ramp_s: f64,
    cruise_s: f64,
}

impl Leg {
    /// A leg from `from_ne_m` to `to_ne_m` at cruise speed `speed_m_s` with acceleration limit
    /// `accel_max_m_s2` (both > 0).
    pub fn new(
        from_ne_m: [f64; 2],
        to_ne_m: [f64; 2],
        speed_m_s: f64,
        accel_max_m_s2: f64,
    ) -> Self {
        let d = [to_ne_m[0] - from_ne_m[0], to_ne_m[1] - from_ne_m[1]];
        let length_m = d[0].hypot(d[1]);
        if length_m.is_nan() || length_m <= 1e-9 {
            return Self {
                from_ne_m: to_ne_m,
                to_ne_m,
                dir: [0.0, 0.0],
                length_m: 0.0,
                speed_m_s: 0.0,
                ramp_s: 0.0,
                cruise_s: 0.0,
            };
        }
        let speed = speed_m_s.min((length_m * accel_max_m_s2 / SIGMA7_PEAK_SLOPE).sqrt());
        let ramp_s = SIGMA7_PEAK_SLOPE * speed / accel_max_m_s2;
        let cruise_s = ((length_m - speed * ramp_s) / speed).max(0.0);
        Self {
            from_ne_m,
            to_ne_m,
            dir: [d[0] / length_m, d[1] / length_m],
            length_m,
            speed_m_s: speed,
            ramp_s,
            cruise_s,
        }
    }

    /// Time from start to arrival at rest [s].
    pub fn duration_s(&self) -> f64 {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// Cruise speed actually flown (≤ the one asked for) [m/s].
    pub fn speed_m_s(&self) -> f64 {
        self.speed_m_s
    }

    /// Length [m].
    pub fn length_m(&self) -> f64 {
        self.length_m
    }

    /// Start point and unit direction (north, east).
    pub fn line(&self) -> ([f64; 2], [f64; 2]) {
        (self.from_ne_m, self.dir)
    }

    /// Path coordinate s and its first four derivatives at `tau_s` after the start.
    pub fn path(&self, tau_s: f64) -> [f64; 5] {
        let (v, t) = (self.speed_m_s, self.ramp_s);
        if self.length_m == 0.0 || tau_s <= 0.0 {
            return [0.0; 5];
        }
        if tau_s < t {
            let [s, s1, s2, s3, integral] = sigma7(tau_s / t);
            return [
                v * t * integral,
                v * s,
                v * s1 / t,
                v * s2 / (t * t),
                v * s3 / (t * t * t),
            ];
        }
        let t1 = t + self.cruise_s;
        if tau_s < t1 {
            return [v * t / 2.0 + v * (tau_s - t), v, 0.0, 0.0, 0.0];
        }
        if tau_s < t1 + t {
            let x = (tau_s - t1) / t;
            let [s, s1, s2, s3, integral] = sigma7(x);
            return [
                v * t / 2.0 + v * self.cruise_s + v * t * (x - integral),
                v * (1.0 - s),
                -v * s1 / t,
                -v * s2 / (t * t),
                -v * s3 / (t * t * t),
            ];
        }
        [self.length_m, 0.0, 0.0, 0.0, 0.0]
    }

    /// The horizontal reference at `tau_s` after the start: exactly the end point, at rest,
    /// from [`Leg::duration_s`] on.
    pub fn eval(&self, tau_s: f64) -> HorizontalReference {
        if tau_s >= self.duration_s() {
            return HorizontalReference::hold(self.to_ne_m);
        }
        let p = self.path(tau_s);
        let d = self.dir;
        HorizontalReference {
            pos_ne_m: [
                self.from_ne_m[0] + d[0] * p[0],
                self.from_ne_m[1] + d[1] * p[0],
            ],
            vel_ne_m_s: [d[0] * p[1], d[1] * p[1]],
            acc_ne_m_s2: [d[0] * p[2], d[1] * p[2]],
            jerk_ne_m_s3: [d[0] * p[3], d[1] * p[3]],
            snap_ne_m_s4: [d[0] * p[4], d[1] * p[4]],
        }
    }
}

/// What the follower says at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerStatus {
    /// The horizontal reference.
    pub reference: HorizontalReference,
    /// Index of the waypoint being flown to or held at (the last one once complete).
    pub target: usize,
    /// The waypoint reached at this sample, if any.
    pub reached: Option<usize>,
    /// A leg is being flown: its waypoint is not reached yet (the reference may already wait
    /// there for the vehicle).
    pub on_leg: bool,
    /// Every waypoint has been reached and held.
    pub complete: bool,
}

/// Flies a list of waypoints from a start point, one leg at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointFollower {
    waypoints: Vec<Waypoint>,
    accel_max_m_s2: f64,
    target: usize,
    leg: Leg,
    leg_start_s: f64,
    reached_at_s: Option<f64>,
    complete: bool,
}

impl WaypointFollower {
    /// A follower that starts its first leg at `start_s` from `start_ne_m`. Preconditions
    /// (validated where waypoints enter, e.g. scenario files): at least one waypoint, every
    /// field finite, radii and speeds > 0, holds ≥ 0, `accel_max_m_s2` > 0.
    pub fn new(
        waypoints: Vec<Waypoint>,
        start_ne_m: [f64; 2],
        start_s: f64,
        accel_max_m_s2: f64,
    ) -> Self {
        let first = waypoints.first().copied().unwrap_or(Waypoint {
            pos_ne_m: start_ne_m,
            acceptance_radius_m: 1.0,
            hold_s: 0.0,
            speed_m_s: 1.0,
        });
        Self {
            leg: Leg::new(start_ne_m, first.pos_ne_m, first.speed_m_s, accel_max_m_s2),
            waypoints,
            accel_max_m_s2,
            target: 0,
            leg_start_s: start_s,
            reached_at_s: None,
            complete: false,
        }
    }

    /// The waypoints.
    pub fn waypoints(&self) -> &[Waypoint] {
        &self.waypoints
    }

    /// The leg being flown (or the last one).
    pub fn leg(&self) -> &Leg {
        &self.leg
    }

    /// One sample at `t_s` with the vehicle at `vehicle_ne_m`.
    pub fn step(&mut self, t_s: f64, vehicle_ne_m: [f64; 2]) -> FollowerStatus {
        let mut reached = None;
        if !self.complete && !self.waypoints.is_empty() {
            let wp = self.waypoints[self.target];
            let arrived = t_s - self.leg_start_s >= self.leg.duration_s();
            if self.reached_at_s.is_none() && arrived {
                let d = (vehicle_ne_m[0] - wp.pos_ne_m[0]).hypot(vehicle_ne_m[1] - wp.pos_ne_m[1]);
                if d <= wp.acceptance_radius_m {
                    self.reached_at_s = Some(t_s);
                    reached = Some(self.target);
                }
            }
            if let Some(r) = self.reached_at_s
                && t_s - r >= wp.hold_s
            {
                if self.target + 1 < self.waypoints.len() {
                    self.target += 1;
                    let next = self.waypoints[self.target];
                    self.leg = Leg::new(
                        wp.pos_ne_m,
                        next.pos_ne_m,
                        next.speed_m_s,
                        self.accel_max_m_s2,
                    );
                    self.leg_start_s = t_s;
                    self.reached_at_s = None;
                } else {
                    self.complete = true;
                }
            }
        }
        FollowerStatus {
            reference: self.leg.eval(t_s - self.leg_start_s),
            target: self.target,
            reached,
            on_leg: !self.complete && self.reached_at_s.is_none(),
            complete: self.complete,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma7_derivatives_and_integral_match_finite_differences() {
        let h = 1e-5;
        for &x in &[0.1, 0.37, 0.5, 0.81] {
            let [s, s1, s2, s3, integral] = sigma7(x);
            let p = sigma7(x + h);
            let m = sigma7(x - h);
            assert!(((p[4] - m[4]) / (2.0 * h) - s).abs() < 1e-7);
            assert!(((p[0] - m[0]) / (2.0 * h) - s1).abs() < 1e-7);
            assert!(((p[1] - m[1]) / (2.0 * h) - s2).abs() < 1e-6);
            assert!(((p[2] - m[2]) / (2.0 * h) - s3).abs() < 1e-5);
            let _ = integral;
        }
        assert_eq!(sigma7(1.0)[0], 1.0);
        assert_eq!(sigma7(1.0)[4], 0.5);
        assert_eq!(sigma7(0.5)[1], SIGMA7_PEAK_SLOPE);
    }
}
