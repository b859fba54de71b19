//! The binary's global allocator: the system allocator, with big blocks backed by
//! transparent huge pages where the kernel offers them (Linux).
//!
//! Checking a million-triangle model fills a few hundred megabytes of fresh memory
//! (the file, the weld's tables, the clean-up's and the scan's arrays, the hierarchy). With 4 KiB pages each
//! first touch is a page fault: ~130 000 of them for `info` of a 793k-triangle model,
//! about an eighth of its run time. Most Linux systems ship transparent huge pages in
//! `madvise` mode, so a block only gets 2 MiB pages when asked: this allocator asks for
//! every block of at least [`HUGE_FROM`] bytes (`madvise(MADV_HUGEPAGE)`), which cuts the
//! faults to ~38 000. glibc's own tunable (`GLIBC_TUNABLES=glibc.malloc.hugetlb=1`) does
//! the same, but only from the environment a process is started in.
//!
//! Nothing else changes: the blocks come from [`System`], the advice only changes how the
//! kernel backs them (never their contents), and a refused advice (another kernel, page
//! size or platform) is ignored.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};

/// The system allocator, asking for huge pages for blocks of [`HUGE_FROM`] bytes or more.
pub struct HugePages;

/// Blocks from this size (bytes) are advised: only big arrays, which are mostly filled
/// whole, so huge pages cost little memory that 4 KiB pages would not. glibc serves blocks
/// below its mmap threshold (which grows up to 32 MiB) from its heap, where the advice
/// outlives the block: later blocks in that range get huge pages too.
pub const HUGE_FROM: usize = 4 << 20;

// SAFETY: every call is passed to `System` unchanged; `advise` only reads the address
// and size of a block `System` just returned.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller's contract for `alloc` is `System::alloc`'s.
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as for `alloc`.
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` (every block here does) with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: as for `dealloc`; `new_size` is the caller's, checked by its contract.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

/// Asks the kernel to back the whole pages of the block `[p, p + len)` with huge pages.
#[cfg(target_os = "linux")]
fn advise(p: *mut u8, len: usize) {
    use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
    static PAGE: AtomicUsize = AtomicUsize::new(0);
    if p.is_null() || len < HUGE_FROM {
        return;
    }
    let mut page = PAGE.load(Relaxed);
    if page == 0 {
        // SAFETY: `sysconf` reads a constant of the system; it touches no memory of ours.
        let s = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        page = if s > 0 { s as usize } else { 4096 };
        PAGE.store(page, Relaxed);
    }
    let start = (p as usize).next_multiple_of(page);
    let end = (p as usize + len) & !(page - 1);
    if end > start {
        // SAFETY: `[start, end)` lies inside the block just allocated, which this process
        // owns; `MADV_HUGEPAGE` changes how pages are backed, not what they hold, and its
        // failure (EINVAL where THP is off) leaves the block as it was.
        // `errno` is kept: an allocation must not change it.
        unsafe {
            let errno = *libc::__errno_location();
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            *libc::__errno_location() = errno;
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_p: *mut u8, _len: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_big_and_small_hold_what_is_written() {
        let a = HugePages;
        for size in [16, HUGE_FROM - 1, HUGE_FROM, 3 * HUGE_FROM + 12345] {
            let layout = Layout::from_size_align(size, 64).unwrap();
            // SAFETY: a non-zero layout; the block is written within its size, grown,
            // read back and freed with the layout it has.
            unsafe {
                let p = a.alloc_zeroed(layout);
                assert!(!p.is_null());
                assert_eq!(p as usize % 64, 0);
                assert!(std::slice::from_raw_parts(p, size).iter().all(|&b| b == 0));
                for i in (0..size).step_by(4093) {
                    *p.add(i) = (i % 251) as u8;
                }
                let q = a.realloc(p, layout, 2 * size);
                assert!(!q.is_null());
                for i in (0..size).step_by(4093) {
                    assert_eq!(*q.add(i), (i % 251) as u8);
                }
                a.dealloc(q, Layout::from_size_align(2 * size, 64).unwrap());
            }
        }
    }
}
