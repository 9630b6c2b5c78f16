//! Keeping resident memory near what the cache accounts for. glibc's allocator keeps
//! freed memory in per-thread arenas (up to 8 per core) and only trims the top of the
//! heap past 128 KiB of its own dynamic threshold, so an extraction's transient hundreds
//! of megabytes stayed resident: RSS 175–207 MB under the mixed load of
//! `examples/memory_load.py` with a 64 MiB cache, 185 MB idle after it. Two arenas and a
//! 1 MiB trim threshold, and a trim after each extraction, give it back
//! (docs/decisions.md has the measurements).

/// Tunes the allocator for a long-running server (glibc; elsewhere nothing).
pub fn tune() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called once at start.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 2);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 20);
    }
}

/// Returns freed memory to the system (after large transient work, e.g. an extraction).
pub fn trim() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim walks the allocator's own free lists; always safe to call.
    unsafe {
        libc::malloc_trim(0);
    }
}
