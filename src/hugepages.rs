//! A global allocator that asks Linux for transparent huge pages on large buffers.
//!
//! The grid's fields are megabytes each and the advection gathers from several of them
//! at scattered points: with 4 KiB pages every few gathers miss the TLB. Where the
//! kernel's transparent huge pages are in "madvise" mode (the common default) a buffer
//! gets 2 MiB pages only when asked, so allocations of 4 MiB and more are marked
//! `MADV_HUGEPAGE` (the 2 MiB-aligned part of them) right after they are made — before
//! their pages are touched for fresh allocations (the grid's buffers, made once); a
//! reallocation is advised after the system allocator has copied into it, so its
//! copied pages keep small pages until the kernel collapses them. It changes no value, only where pages come from; where huge
//! pages are off or unavailable the call is a no-op. Written by hand: it is one system
//! call around the system allocator, which no crate wraps for this.

use std::alloc::{GlobalAlloc, Layout, System};

/// The system allocator, with `MADV_HUGEPAGE` on allocations of 4 MiB and more.
pub struct HugePages;

const LARGE: usize = 4 << 20;
const HUGE: usize = 2 << 20;

fn advise(p: *mut u8, len: usize) {
    #[cfg(target_os = "linux")]
    if len >= LARGE && !p.is_null() {
        let start = (p as usize).next_multiple_of(HUGE);
        let end = (p as usize + len) / HUGE * HUGE;
        if end > start {
            // SAFETY: [start, end) lies inside the allocation just made; madvise only
            // changes how its pages are backed (an error leaves them as they are).
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, len);
}

/// Makes the system allocator give every allocation of `LARGE_FREED` bytes or more its
/// own mapping, returned to the kernel when freed.
///
/// glibc starts with a 128 KiB mmap threshold and raises it (up to 32 MiB) to the size of
/// each mapped block freed, so after the first field is freed every field of 16 MiB is
/// carved from the heap instead, and a sparse window that resizes leaves holes there that
/// the heap never gives back: the 256³ sparse Jet peaked at 626–638 MB RSS with 492 MB in
/// use. A fixed threshold turns that adaptation off (BENCHMARKS.md, "Memory"). Call it
/// first thing in `main`, before any allocation that should follow it; elsewhere than
/// glibc it does nothing.
pub fn map_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's tuning; it is called before the
    // program starts its threads.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, LARGE_FREED as libc::c_int);
    }
}

/// The fixed mmap threshold `map_large_blocks` sets.
const LARGE_FREED: usize = 1 << 20;

// SAFETY: every call is forwarded to `System`; `advise` only adds a hint on the memory
// `System` returned.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) }
    }

    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, layout, new_size) };
        advise(q, new_size);
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_blocks_keep_their_contents_through_the_allocator() {
        let a = HugePages;
        let layout = Layout::from_size_align(6 << 20, 64).unwrap();
        unsafe {
            let p = a.alloc_zeroed(layout);
            assert!(!p.is_null());
            let s = std::slice::from_raw_parts_mut(p, layout.size());
            assert!(s.iter().all(|&b| b == 0), "alloc_zeroed gives zeros");
            for (i, b) in s.iter_mut().enumerate() {
                *b = (i % 251) as u8;
            }
            let q = a.realloc(p, layout, 9 << 20);
            assert!(!q.is_null());
            let s = std::slice::from_raw_parts(q, layout.size());
            assert!(
                s.iter().enumerate().all(|(i, &b)| b == (i % 251) as u8),
                "realloc keeps the data"
            );
            a.dealloc(q, Layout::from_size_align(9 << 20, 64).unwrap());
        }
    }
}
