//! A filter step never touches the heap (counting allocator, `crates/alloc-count`).

use estimator::{Config, Estimator, GpsSample, ImuSample};
use nalgebra::Vector3;

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

#[test]
fn imu_and_gps_updates_allocate_nothing() {
    let mut e = Estimator::new(Config::default());
    let imu = |t: f64| ImuSample {
        time_s: t,
        gyro_frd_rad_s: Vector3::new(0.01, -0.02, 0.003),
        accel_frd_m_s2: Vector3::new(0.1, -0.2, -9.8),
        mag_frd_gauss: Vector3::new(0.2, 0.01, 0.43),
        pressure_alt_m: 1.0 + t,
    };
    e.update_imu(&imu(0.0));
    let n = alloc_count::allocations_in(|| {
        for k in 1..=2_000u32 {
            let t = f64::from(k) * 1e-3;
            e.update_imu(&imu(t));
            if k % 125 == 0 {
                e.update_gps(&GpsSample {
                    time_s: t,
                    position_ned_m: Vector3::new(0.1, 0.2, -1.0),
                    velocity_ned_m_s: Vector3::new(0.0, 0.1, -1.0),
                });
            }
            std::hint::black_box(e.state());
        }
    });
    assert_eq!(n, 0);
    assert!(e.state().is_finite());
}
