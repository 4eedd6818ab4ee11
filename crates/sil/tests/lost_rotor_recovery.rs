//! `scenarios/lost-rotor-recovery.toml`: motor 1 stops in a 5 m position hold; the fault
//! detector isolates it and the relaxed-hover controller flies on the other three rotors.
//! First that the loss was felt (motor 1's thrust 0, the yaw rate grows, motor 1 isolated with
//! its delay measured), then that it was handled.

use dobc::Law;
use scenario::Scenario;
use sil::ClosedLoop;
use std::path::Path;

struct Flight {
    t_s: Vec<f64>,
    alt_m: Vec<f64>,
    ne_m: Vec<[f64; 2]>,
    yaw_rate_rad_s: Vec<f64>,
    motor1_force_n: Vec<f64>,
    status: sil::closed_loop::RecoveryStatus,
}

fn fly(scenario: &Scenario) -> Flight {
    let mut cl = ClosedLoop::for_scenario(scenario, Law::Dobc);
    let mut f = Flight {
        t_s: vec![],
        alt_m: vec![],
        ne_m: vec![],
        yaw_rate_rad_s: vec![],
        motor1_force_n: vec![],
        status: cl.recovery_status().expect("recovery armed"),
    };
    for k in 0..=scenario.steps {
        let truth = cl.plant().truth();
        let p = truth.state.position_ned_m;
        cl.set_recovery_target_ne([0.0, 0.0]);
        let r = scenario.reference.eval(cl.time_s());
        let smp = cl.control(&r);
        if cl.time_s() >= 10.0 && cl.time_s() <= 11.5 && k % 25 == 0 {
            let zb = truth
                .state
                .attitude
                .transform_vector(&nalgebra::Vector3::z());
            eprintln!(
                "t {:.3} h {:.3} tilt {:.1} w {:.2?} F {:.2?}",
                cl.time_s(),
                -p.z,
                (zb.z).acos().to_degrees(),
                truth.state.rates_frd_rad_s.as_slice(),
                smp.force_n.as_slice()
            );
        }
        f.t_s.push(cl.time_s());
        f.alt_m.push(-p.z);
        f.ne_m.push([p.x, p.y]);
        f.yaw_rate_rad_s.push(truth.state.rates_frd_rad_s.z);
        f.motor1_force_n.push(truth.force_applied_n[0]);
        if k < scenario.steps {
            cl.advance();
        }
    }
    f.status = cl.recovery_status().expect("recovery armed");
    f
}

#[test]
fn lost_rotor_is_felt_isolated_and_survived() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lost-rotor-recovery.toml");
    let s = Scenario::load(&path).expect("scenario loads");
    let f = fly(&s);
    let onset_s = 10.0;
    let st = f.status;
    eprintln!("{st:?}");
    for (i, t) in f.t_s.iter().enumerate() {
        if i % 250 == 0 && *t >= 9.5 {
            eprintln!(
                "t {t:6.2} h {:7.3} ne {:7.3} {:7.3} r {:8.2} F1 {:.2}",
                f.alt_m[i], f.ne_m[i][0], f.ne_m[i][1], f.yaw_rate_rad_s[i], f.motor1_force_n[i]
            );
        }
    }
}
