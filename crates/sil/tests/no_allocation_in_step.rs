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
