//! The position-loop front end of a run: the scenario's horizontal reference (terms, or the
//! waypoint follower given the vehicle's position) and `fcs::position::PositionLoop`, whose
//! φd, θd and derivatives replace the first two axes of the scenario's reference.
//!
//! Both ways of flying a scenario use it: `sil batch` with the plant's true state, the
//! autopilot (`sil run`) with the state received on the sim link. It owns what it needs (cloned
//! from the scenario once, at construction) and does not allocate per step.

use crate::{Horizontal, HorizontalTrajectory, Scenario, Trajectory};
use dobc::Reference;
use fcs::position::{HorizontalReference, HorizontalState, Jet, OtherAxes, PositionLoop};
use fcs::waypoints::WaypointFollower;

/// What the outer position loop saw and did at one sample (only in runs whose scenario flies
/// the position loop: `reference.x_m`/`y_m` or `[[waypoint]]`s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionSample {
    /// Sample time t_k [s].
    pub t_s: f64,
    /// Horizontal position (north, east) the loop was given [m].
    pub pos_ne_m: [f64; 2],
    /// Horizontal velocity (north, east) the loop was given [m/s].
    pub vel_ne_m_s: [f64; 2],
    /// The horizontal reference the loop followed.
    pub reference: HorizontalReference,
    /// Waypoints: the one being flown to or held at.
    pub target: Option<usize>,
    /// Waypoints: the one reached at this sample.
    pub reached: Option<usize>,
    /// Waypoints: every one reached and held.
    pub complete: bool,
    /// Waypoints, while a leg is flown (target not yet reached): distance of the vehicle from
    /// the leg's straight line [m].
    pub cross_track_m: Option<f64>,
    /// The position loop projected its acceleration onto the tilt limit.
    pub tilt_limited: bool,
}

impl PositionSample {
    /// Horizontal distance from the reference, |p − p_r| [m].
    pub fn horizontal_error_m(&self) -> f64 {
        (self.pos_ne_m[0] - self.reference.pos_ne_m[0])
            .hypot(self.pos_ne_m[1] - self.reference.pos_ne_m[1])
    }
}

/// Where the horizontal reference comes from.
#[derive(Debug, Clone)]
enum Source {
    Terms(HorizontalTrajectory),
    Waypoints(WaypointFollower),
}

/// The position-loop front end of one run: the horizontal reference source, the scenario's
/// (ψ, h) reference and the loop.
#[derive(Debug, Clone)]
pub struct PositionFrontEnd {
    trajectory: Trajectory,
    source: Source,
    position_loop: PositionLoop,
}

impl PositionFrontEnd {
    /// The front end for `scenario`, or `None` when it flies attitude references.
    pub fn for_scenario(scenario: &Scenario) -> Option<Self> {
        let source = match &scenario.horizontal {
            Horizontal::Attitude => return None,
            Horizontal::Position(traj) => Source::Terms(traj.clone()),
            Horizontal::Waypoints(w) => Source::Waypoints(WaypointFollower::new(
                w.clone(),
                scenario.start_ne_m(),
                0.0,
                scenario.position.leg_accel_max_m_s2,
            )),
        };
        // The configuration was validated for this period when the scenario was loaded.
        let position_loop = PositionLoop::new(scenario.position.config, scenario.dt_s).ok()?;
        Some(Self {
            trajectory: scenario.reference.clone(),
            source,
            position_loop,
        })
    }

    /// The inner-loop reference at `t_s` with the vehicle at `pos_ned_m` moving at
    /// `vel_ned_m_s`: the scenario's ψ and h axes, φd and θd from the position loop (whose
    /// command filter advances one period). Returns it with the position sample to log.
    /// Allocation-free.
    pub fn reference(
        &mut self,
        t_s: f64,
        pos_ned_m: [f64; 3],
        vel_ned_m_s: [f64; 3],
    ) -> (Reference, PositionSample) {
        let hs = HorizontalState {
            pos_ne_m: [pos_ned_m[0], pos_ned_m[1]],
            vel_ne_m_s: [vel_ned_m_s[0], vel_ned_m_s[1]],
        };
        let mut sample = PositionSample {
            t_s,
            pos_ne_m: hs.pos_ne_m,
            vel_ne_m_s: hs.vel_ne_m_s,
            ..PositionSample::default()
        };
        let hr = match &mut self.source {
            Source::Terms(traj) => traj.eval(t_s),
            Source::Waypoints(f) => {
                let st = f.step(t_s, hs.pos_ne_m);
                sample.target = Some(st.target);
                sample.reached = st.reached;
                sample.complete = st.complete;
                if st.on_leg {
                    let (from, dir) = f.leg().line();
                    let (dx, dy) = (hs.pos_ne_m[0] - from[0], hs.pos_ne_m[1] - from[1]);
                    sample.cross_track_m = Some((dx * dir[1] - dy * dir[0]).abs());
                }
                st.reference
            }
        };
        sample.reference = hr;
        let mut reference = self.trajectory.eval(t_s);
        let h = self.trajectory.jet4(3, t_s);
        let other = OtherAxes {
            yaw_rad: Jet::new(reference.pos[2], reference.vel[2], reference.acc[2]),
            h_acc_m_s2: Jet::new(h[2], h[3], h[4]),
        };
        let out = self.position_loop.step(&hr, &hs, &other);
        sample.tilt_limited = out.tilt_limited;
        out.apply(&mut reference);
        (reference, sample)
    }
}
