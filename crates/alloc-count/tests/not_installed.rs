//! Without `Counting` as the global allocator, measuring panics instead of reporting zero.

#[test]
#[should_panic(expected = "not the global allocator")]
fn measuring_without_the_allocator_installed_panics() {
    let _ = alloc_count::allocations_in(|| drop(std::hint::black_box(vec![1u8; 8])));
}
