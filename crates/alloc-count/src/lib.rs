//! # ftquad-alloc-count — does this code touch the heap?
//!
//! A global allocator that forwards every call to [`System`] unchanged and counts the
//! allocations (`alloc`, `alloc_zeroed`, `realloc`) made on a thread while it measures. The
//! no-allocation tests of `fcs`, `plant` and `sil` install it and measure their steps:
//!
//! ```
//! #[global_allocator]
//! static GLOBAL: alloc_count::Counting = alloc_count::Counting;
//!
//! fn step(x: &mut [f64; 4]) {
//!     x.iter_mut().for_each(|v| *v *= 0.5);
//! }
//!
//! fn main() {
//!     let mut x = [1.0; 4];
//!     assert_eq!(alloc_count::allocations_in(|| step(&mut x)), 0);
//!     assert_eq!(alloc_count::allocations_in(|| drop(std::hint::black_box(vec![1u8]))), 1);
//! }
//! ```
//!
//! Only the measuring thread counts, so the test harness's other threads do not disturb a
//! measurement. [`allocations_in`] panics when `Counting` is not the global allocator: a
//! zero from an allocator that never counts would prove nothing.
//!
//! `GlobalAlloc` is an unsafe trait, so this crate allows `unsafe_code` (denied in the rest
//! of the workspace); its unsafe blocks only forward to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

/// The counting allocator: install it with `#[global_allocator]`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counting;

thread_local! {
    /// Allocations counted on this thread, while `MEASURING`.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    static MEASURING: Cell<bool> = const { Cell::new(false) };
}

/// Set by the first allocation that goes through [`Counting`].
static INSTALLED: AtomicBool = AtomicBool::new(false);

fn note() {
    INSTALLED.store(true, Ordering::Relaxed);
    // `try_with`: an allocation during thread teardown is simply not counted.
    if MEASURING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every call is forwarded to `System` with its arguments unchanged; the counting
// touches only const-initialised thread-locals (no allocation, no reentrancy).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's contract for `alloc`, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: the caller's contract for `alloc_zeroed`, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: the caller's contract for `realloc`, passed on (`ptr` came from `System`).
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract for `dealloc`, passed on (`ptr` came from `System`).
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// The allocations `f` makes on this thread (those of other threads are not counted).
///
/// # Panics
/// If [`Counting`] is not the global allocator.
pub fn allocations_in(f: impl FnOnce()) -> usize {
    if !INSTALLED.load(Ordering::Relaxed) {
        // The first allocation through it sets the flag; make one.
        drop(std::hint::black_box(Box::new(0u8)));
        assert!(
            INSTALLED.load(Ordering::Relaxed),
            "alloc_count::Counting is not the global allocator: add \
             `#[global_allocator] static GLOBAL: alloc_count::Counting = alloc_count::Counting;`"
        );
    }
    let before = ALLOCATIONS.with(Cell::get);
    let was = MEASURING.with(|m| m.replace(true));
    f();
    MEASURING.with(|m| m.set(was));
    ALLOCATIONS.with(Cell::get) - before
}
