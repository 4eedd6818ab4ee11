//! The counter counts what it should: allocations and reallocations on the measuring thread,
//! nested measurements, not other threads, not frees.

#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

use alloc_count::allocations_in;
use std::hint::black_box;

#[test]
fn counts_allocations_and_reallocations_on_this_thread_only() {
    assert_eq!(allocations_in(|| ()), 0);
    assert_eq!(allocations_in(|| drop(black_box(Box::new(1u64)))), 1);
    assert_eq!(allocations_in(|| drop(black_box(vec![0u8; 1 << 20]))), 1); // alloc_zeroed
    let mut v: Vec<u8> = Vec::with_capacity(1);
    let n = allocations_in(|| {
        v.extend_from_slice(black_box(&[1, 2, 3, 4, 5, 6, 7, 8, 9]));
    });
    assert_eq!(n, 1, "one realloc");
    // Freeing is not allocating.
    assert_eq!(
        allocations_in(|| drop(black_box(std::mem::take(&mut v)))),
        0
    );
    // Nested: the inner count is part of the outer one.
    let mut inner = 0;
    let outer = allocations_in(|| {
        drop(black_box(Box::new(1u8)));
        inner = allocations_in(|| drop(black_box(Box::new(2u8))));
    });
    assert_eq!((inner, outer), (1, 2));
    // Another thread's allocations are not this thread's.
    let t = std::thread::spawn(|| {
        for _ in 0..1000 {
            drop(black_box(Box::new([0u8; 64])));
        }
    });
    let n = allocations_in(|| {
        while !t.is_finished() {
            std::hint::spin_loop();
        }
    });
    t.join().unwrap();
    assert_eq!(n, 0);
}
