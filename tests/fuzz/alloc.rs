//! The largest single allocation made by the current thread since the last [`reset`]: a small
//! input that makes a decoder allocate hundreds of megabytes is a finding, like a panic.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, remembering the largest request per thread.
pub struct Tracking;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

/// When set, an allocation over 1 GiB aborts the process: run under gdb to see who asked.
pub static TRAP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

fn note(size: usize) {
    if size > 1 << 30 && TRAP.load(std::sync::atomic::Ordering::Relaxed) {
        std::process::abort();
    }
    // `try_with`: a thread being torn down has no slot any more; nothing to note then.
    let _ = LARGEST.try_with(|l| {
        if size > l.get() {
            l.set(size);
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`; only a thread-local counter is added.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

/// Forgets the largest allocation of this thread.
pub fn reset() {
    LARGEST.with(|l| l.set(0));
}

/// The largest allocation (bytes) this thread made since [`reset`].
pub fn largest() -> usize {
    LARGEST.with(Cell::get)
}
