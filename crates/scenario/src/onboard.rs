//! The onboard estimator of a `sim.state = "estimator"` scenario, as both ways of flying it use
//! it: `sil batch` feeds it the plant's simulated sensors in process, the autopilot the
//! `HIL_SENSOR` and `HIL_GPS` it receives. One place turns the plant's sensor types into the
//! filter's, so the two paths run the same filter on the same numbers (up to the wire's f32).

use crate::{Scenario, StateSource};
use dobc::kinematics::RigidState;
use estimator::{Estimator, GpsSample, ImuSample};
use plant::sensors::{GpsFix, SensorSample};

/// The scenario's estimator (`[estimator]` tuning), fed sensor samples, read as a state.
#[derive(Debug, Clone)]
pub struct OnboardEstimator {
    filter: Estimator,
}

impl OnboardEstimator {
    /// The estimator of `scenario`, or `None` when it flies on the plant's state message.
    pub fn for_scenario(scenario: &Scenario) -> Option<Self> {
        (scenario.state_source == StateSource::Estimator).then(|| Self {
            filter: Estimator::new(scenario.estimator),
        })
    }

    /// A `HIL_SENSOR` sample.
    pub fn sensors(&mut self, s: &SensorSample) {
        self.filter.update_imu(&ImuSample {
            time_s: s.time_s,
            gyro_frd_rad_s: s.gyro_frd_rad_s,
            accel_frd_m_s2: s.accel_frd_m_s2,
            mag_frd_gauss: s.mag_frd_gauss,
            pressure_alt_m: s.pressure_alt_m,
        });
    }

    /// A `HIL_GPS` fix.
    pub fn gps(&mut self, g: &GpsFix) {
        self.filter.update_gps(&GpsSample {
            time_s: g.time_s,
            position_ned_m: g.position_ned_m,
            velocity_ned_m_s: g.velocity_ned_m_s,
        });
    }

    /// The estimated state.
    pub fn state(&self) -> RigidState {
        self.filter.state()
    }

    /// The filter.
    pub fn filter(&self) -> &Estimator {
        &self.filter
    }
}
