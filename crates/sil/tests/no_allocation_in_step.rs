//! The closed-loop step (truth → paper state, observer + controller, paper plant RK4 with the
//! faults, the logged sample) does not touch the heap: a counting global allocator sees no
//! allocation on the stepping thread over 1000 steps once the loop is built.

use alloc_count::allocations_in;
use dobc::Law;
use scenario::Scenario;
use sil::ClosedLoop;

// Counts the allocations of the measuring thread (`crates/alloc-count`).
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

#[test]
fn a_thousand_closed_loop_steps_allocate_nothing() {
    let mut scenario = None;
    assert!(
        allocations_in(|| scenario = Some(Scenario::paper())) > 0,
        "the counter sees the scenario being built"
    );
    let scenario = scenario.unwrap();
    for law in [Law::Dobc, Law::Backstepping] {
        let mut cl = ClosedLoop::for_scenario(&scenario, law);
        let mut log = Vec::with_capacity(2000);
        // Into the faults (from t = 8 s): every fault term is evaluated.
        for _ in 0..9000 {
            let r = scenario.reference.eval(cl.time_s());
            log.push(cl.control(&r));
            cl.advance();
            if log.len() == log.capacity() {
                log.clear();
            }
        }
        log.clear();
        let n = allocations_in(|| {
            for _ in 0..1000 {
                let r = scenario.reference.eval(cl.time_s());
                log.push(cl.control(&r));
                cl.advance();
            }
        });
        assert_eq!(n, 0, "{law:?}: {n} allocations in 1000 closed-loop steps");
        assert!(
            log.iter().any(|s| s.df_true_n.amax() > 0.1),
            "the faults were active"
        );
    }
}

/// NED position and velocity of a rigid-body state.
fn ned(s: &dobc::kinematics::RigidState) -> ([f64; 3], [f64; 3]) {
    let (p, v) = (s.position_ned_m, s.velocity_ned_m_s);
    ([p.x, p.y, p.z], [v.x, v.y, v.z])
}

/// The same with the position loop in front (waypoint follower, position loop, rigid body):
/// 2000 steps across a leg and the fault onset of the square mission allocate nothing.
#[test]
fn position_loop_steps_allocate_nothing() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/square-mission.toml");
    let scenario = Scenario::load(&path).expect("square-mission.toml loads");
    let mut cl = ClosedLoop::for_scenario(&scenario, Law::Dobc);
    let mut front = scenario::PositionFrontEnd::for_scenario(&scenario).expect("flies positions");
    let mut log = Vec::with_capacity(2000);
    for _ in 0..19_000 {
        let truth = cl.plant().truth();
        let (p, v) = ned(&truth.state);
        let (r, _) = front.reference(cl.time_s(), p, v);
        cl.control(&r);
        cl.advance();
    }
    let n = allocations_in(|| {
        for _ in 0..2000 {
            let truth = cl.plant().truth();
            let (p, v) = ned(&truth.state);
            let (r, p) = front.reference(cl.time_s(), p, v);
            log.push((cl.control(&r), p));
            cl.advance();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 2000 position-loop steps");
    assert!(
        log.iter().any(|(s, _)| s.df_true_n.amax() > 0.1),
        "the fault was active"
    );
    assert!(
        log.iter().any(|(_, p)| p.cross_track_m.is_some()),
        "a leg was flown"
    );
}

/// The recovery path (detector beside the law, the switch, the relaxed-hover step) on the rigid
/// body: 1000 steps across the switch allocate nothing.
#[test]
fn recovery_steps_allocate_nothing() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/lost-rotor.toml");
    let scenario = Scenario::load(&path).expect("scenario loads");
    let mut cl = ClosedLoop::for_scenario(&scenario, Law::Dobc);
    let mut log = Vec::with_capacity(1000);
    while cl.time_s() < 9.99 {
        let r = scenario.reference.eval(cl.time_s());
        cl.control(&r);
        cl.advance();
    }
    let n = allocations_in(|| {
        for _ in 0..1000 {
            let r = scenario.reference.eval(cl.time_s());
            log.push(cl.control(&r));
            cl.advance();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 1000 recovery steps");
    let st = cl.recovery_status().expect("armed");
    assert!(
        st.switched_s.is_some(),
        "the switch happened inside the measured steps"
    );
}
