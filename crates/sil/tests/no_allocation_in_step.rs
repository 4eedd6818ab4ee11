//! The closed-loop step (truth → paper state, observer + controller, paper plant RK4 with the
//! faults, the logged sample) does not touch the heap: a counting global allocator sees no
//! allocation over 1000 steps once the loop is built.

use dobc::Law;
use scenario::Scenario;
use sil::ClosedLoop;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// `GlobalAlloc` is an unsafe trait: the workspace denies unsafe code, allowed here only, for
// a wrapper that forwards every call to the system allocator.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_thousand_closed_loop_steps_allocate_nothing() {
    let at_start = ALLOCATIONS.load(Ordering::SeqCst);
    let scenario = Scenario::paper();
    assert!(
        ALLOCATIONS.load(Ordering::SeqCst) > at_start,
        "the counter sees the scenario being built"
    );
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
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for _ in 0..1000 {
            let r = scenario.reference.eval(cl.time_s());
            log.push(cl.control(&r));
            cl.advance();
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert_eq!(
            after - before,
            0,
            "{law:?}: {} allocations in 1000 closed-loop steps",
            after - before
        );
        assert!(
            log.iter().any(|s| s.df_true_n.amax() > 0.1),
            "the faults were active"
        );
    }
}
