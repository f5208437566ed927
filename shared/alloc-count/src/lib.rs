//! A counting global allocator for the real-time discipline tests.
//!
//! A test binary installs [`CountingAllocator`] as its global allocator; [`count_allocations`]
//! then counts the allocations (and reallocations) that the calling thread makes while a closure
//! runs. The count is per thread, so the other tests of the same binary, running in parallel on
//! other threads, never disturb it, and the counted closures need no lock. Counts nest: what an
//! inner [`count_allocations`] sees is its own and is left out of the outer count, so a caller
//! can count a part apart (for example the solver inside a control loop).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, with the allocations of threads inside [`count_allocations`] counted.
pub struct CountingAllocator;

thread_local! {
    /// The allocations made since this thread's innermost [`count_allocations`] began, or
    /// `None` outside one.
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}

/// Adds one to this thread's count when one is open. `try_with` because allocations also happen
/// while a thread's locals are being torn down.
fn count_one() {
    let _ = COUNT.try_with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`; counting touches only a `Cell` in a
// const-initialised thread local, which neither allocates nor re-enters the allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its value with the number of allocations this thread made meanwhile
/// (an inner `count_allocations` keeps its own and leaves them out of this count).
///
/// # Panics
/// When [`CountingAllocator`] is not the global allocator of the binary: a count that cannot see
/// allocations would prove nothing.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    /// Gives the outer count back when the inner one ends, by return or by unwinding.
    struct Restore(Option<u64>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let _ = COUNT.try_with(|c| c.set(self.0));
        }
    }
    let restore = Restore(COUNT.with(|c| c.replace(Some(0))));
    drop(std::hint::black_box(Box::new(0u64)));
    let probe = COUNT.with(|c| c.replace(Some(0)));
    assert_eq!(
        probe,
        Some(1),
        "kmpc-alloc-count: CountingAllocator is not this binary's #[global_allocator]"
    );
    let value = f();
    let counted = COUNT.with(|c| c.get()).unwrap_or(0);
    drop(restore);
    (value, counted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[global_allocator]
    static ALLOCATOR: CountingAllocator = CountingAllocator;

    #[test]
    fn counts_this_threads_allocations() {
        let ((), n) = count_allocations(|| {
            let v: Vec<u8> = Vec::with_capacity(8);
            drop(std::hint::black_box(v));
            drop(std::hint::black_box(String::from("x")));
        });
        assert_eq!(n, 2);
        let ((), none) = count_allocations(|| std::hint::black_box(()));
        assert_eq!(none, 0);
    }

    #[test]
    fn inner_counts_are_left_out_of_the_outer() {
        let (inner, outer) = count_allocations(|| {
            drop(std::hint::black_box(Box::new(1u8)));
            let ((), inner) = count_allocations(|| {
                drop(std::hint::black_box(Box::new(2u8)));
                drop(std::hint::black_box(Box::new(3u8)));
            });
            inner
        });
        assert_eq!((inner, outer), (2, 1));
    }

    #[test]
    fn an_unwinding_count_gives_the_outer_count_back() {
        let ((), outer) = count_allocations(|| {
            drop(std::hint::black_box(Box::new(1u8)));
            let unwound = std::panic::catch_unwind(|| {
                count_allocations(|| {
                    drop(std::hint::black_box(Box::new(2u8)));
                    panic!("inside the inner count");
                })
            });
            assert!(unwound.is_err());
            drop(std::hint::black_box(Box::new(3u8)));
        });
        // The outer count is open again after the unwinding: it sees its own two boxes (and
        // whatever catching the panic allocates).
        assert!(outer >= 2, "{outer}");
        let ((), after) = count_allocations(|| drop(std::hint::black_box(Box::new(4u8))));
        assert_eq!(after, 1, "the thread's count is closed again");
    }

    #[test]
    fn other_threads_are_not_counted() {
        let ((), n) = count_allocations(|| {
            std::thread::scope(|s| {
                s.spawn(|| {
                    for i in 0..100 {
                        drop(std::hint::black_box(vec![i; 4]));
                    }
                });
            });
        });
        // Spawning a thread allocates on this thread (its handle and name), a fixed few; the 100
        // allocations of the spawned thread are not among them.
        assert!(n < 20, "{n} allocations counted");
    }
}
