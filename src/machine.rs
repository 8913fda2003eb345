//! What this machine and process have, from /proc: the memory available to new work and this
//! process's peak resident memory (for the caps of src/spec and the sweep's memory estimate).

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
