//! Test support for the kvs workspace: [`CountingAllocator`], a global allocator that forwards
//! to the system allocator and counts calls, so a test can prove that a code path allocates
//! nothing. Install it in a test binary:
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: kvs_testkit::CountingAllocator = kvs_testkit::CountingAllocator;
//! ```
//!
//! Counts are kept per thread ([`thread_allocations`], so tests running in parallel do not
//! count each other's), and for the threads that called [`track_this_thread`] also in one
//! process-wide counter ([`tracked_allocations`], readable from another thread).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The counting allocator.
pub struct CountingAllocator;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static TRACKED: Cell<bool> = const { Cell::new(false) };
}

static TRACKED_ALLOCS: AtomicU64 = AtomicU64::new(0);

fn count() {
    // `try_with`: the allocator may be called while a thread's locals are being torn down.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
    if TRACKED.try_with(Cell::get).unwrap_or(false) {
        TRACKED_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Allocations (and reallocations) made on the calling thread so far.
pub fn thread_allocations() -> u64 {
    ALLOCS.with(Cell::get)
}

/// From now on the calling thread's allocations also go into [`tracked_allocations`].
pub fn track_this_thread() {
    TRACKED.with(|c| c.set(true));
}

/// Allocations made so far by the threads that called [`track_this_thread`].
pub fn tracked_allocations() -> u64 {
    TRACKED_ALLOCS.load(Ordering::Relaxed)
}

// SAFETY: forwards every call to the system allocator unchanged; it only counts them.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static GLOBAL: CountingAllocator = CountingAllocator;

    #[test]
    fn counts_this_threads_allocations_and_the_tracked_ones() {
        let a = thread_allocations();
        let v: Vec<u64> = Vec::with_capacity(16);
        assert_eq!(thread_allocations(), a + 1);
        drop(v);
        let t0 = tracked_allocations();
        std::thread::spawn(|| {
            track_this_thread();
            let b = Box::new([0u8; 64]);
            std::hint::black_box(&b);
        })
        .join()
        .unwrap();
        assert!(tracked_allocations() > t0);
    }
}
