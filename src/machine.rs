//! What this machine and process have, from /proc: the memory available to new work and this
//! process's peak resident memory (for the caps of src/spec and the sweep's memory estimate),
//! and the allocator setting that keeps that peak what the buffers need.

/// Blocks of at least this many bytes are mapped on their own and returned to the system when
/// freed (see [`fix_mmap_threshold`]).
const MMAP_THRESHOLD: libc::c_int = 4 << 20;

/// Fixes glibc's mmap threshold at [`MMAP_THRESHOLD`]. By default glibc raises it after each
/// freed mapped block, up to 32 MB, so that the weights and tables of a 2,000-node network (32 MB
/// a matrix) come from the heap once the first run has freed its own, and the heap keeps what
/// is freed: a sweep of slide1d 2,000 x 2,000 on one thread peaked at 311 MB for 176 MB of
/// buffers (139 MB with the threshold fixed; at 4,000 nodes, 128 MB a matrix, it made no
/// difference). Called once at the start of the binary; elsewhere than glibc it does nothing.
pub fn fix_mmap_threshold() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets an allocator parameter; it is called before any other thread
    // exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
    }
}

/// The memory this machine has available (`MemAvailable` of `/proc/meminfo`), where known.
pub(crate) fn available() -> Option<u64> {
    proc_kilobytes("/proc/meminfo", "MemAvailable:")
}

/// The peak resident memory of this process so far (`VmHWM` of `/proc/self/status`), where
/// known.
pub(crate) fn peak_resident() -> Option<u64> {
    proc_kilobytes("/proc/self/status", "VmHWM:")
}

/// The `key: N kB` line of a file of /proc, in bytes.
fn proc_kilobytes(file: &str, key: &str) -> Option<u64> {
    let text = crate::fsutil::read_regular_text(std::path::Path::new(file), 1 << 20).ok()?;
    let kb: u64 = text.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
