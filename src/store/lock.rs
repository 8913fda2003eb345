//! One writer per sweep folder. A sweep, a resume or a merge holds the folder's lock
//! (`DIR/lock`); a shard of a sharded sweep holds its own (`DIR/locks/shard-K-of-N`), so the
//! shards of one Slurm array still run side by side. Locks are files created atomically
//! (`create_new`) that name their holder (PID, host, process start); a lock whose holder is dead
//! on this host is taken over with a note. Dropping the guard removes the file.

use super::layout::{FOLDER_LOCK, SHARD_LOCKS};
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Who holds a lock.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Holder {
    pub(crate) pid: u32,
    pub(crate) host: String,
    /// The holder's start time in clock ticks since boot (Linux), to tell a reused PID apart.
    pub(crate) start: Option<u64>,
}

impl Holder {
    /// This process.
    pub(crate) fn me() -> Holder {
        let pid = std::process::id();
        Holder { pid, host: hostname(), start: process_start(pid) }
    }

    fn render(&self) -> String {
        let start = self.start.map_or(String::new(), |s| format!("start = {s}\n"));
        format!("pid = {}\nhost = {:?}\n{start}", self.pid, self.host)
    }

    fn parse(s: &str) -> Option<Holder> {
        let t: toml::Table = toml::from_str(s).ok()?;
        let pid = u32::try_from(t.get("pid")?.as_integer()?).ok()?;
        let host = t.get("host")?.as_str()?.to_string();
        let start = t.get("start").and_then(|v| v.as_integer()).and_then(|v| u64::try_from(v).ok());
        Some(Holder { pid, host, start })
    }

    /// Whether the holder is known to be gone: on this host, and no process with its PID (and
    /// start time) is alive. A holder on another host is never taken for dead.
    fn is_dead(&self) -> bool {
        if self.host != hostname() {
            return false;
        }
        if !Path::new("/proc").join(self.pid.to_string()).exists() {
            return Path::new("/proc/self").exists(); // without /proc we cannot tell: alive
        }
        matches!((self.start, process_start(self.pid)), (Some(a), Some(b)) if a != b)
    }
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "crossanchor process {} on {}", self.pid, self.host)
    }
}

/// Whether no process with this PID runs on this host (a temporary file named by it is then a
/// leftover of a killed process).
pub(crate) fn pid_is_dead(pid: u32) -> bool {
    Holder { pid, host: hostname(), start: None }.is_dead()
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown-host".into())
}

/// Field 22 of `/proc/PID/stat`: the process's start time (after the command, which may hold
/// spaces and parentheses, so counted from the last `)`).
fn process_start(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &s[s.rfind(')')? + 1..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// A held lock; dropping it releases the lock.
#[derive(Debug)]
pub(crate) struct Lock {
    path: PathBuf,
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        crate::fsutil::untrack(&self.path);
    }
}

/// What a lock is for: the whole folder, or one shard of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scope {
    Folder,
    Shard { index: u64, count: u64 },
}

fn lock_path(dir: &Path, scope: Scope) -> PathBuf {
    match scope {
        Scope::Folder => dir.join(FOLDER_LOCK),
        Scope::Shard { index, count } => dir.join(SHARD_LOCKS).join(format!("shard-{index}-of-{count}")),
    }
}

/// The live holders of the locks of `dir` other than `mine`.
fn others(dir: &Path, mine: &Path) -> Vec<(PathBuf, Holder)> {
    let mut paths = vec![dir.join(FOLDER_LOCK)];
    if let Ok(rd) = std::fs::read_dir(dir.join(SHARD_LOCKS)) {
        paths.extend(rd.flatten().map(|e| e.path()).filter(|p| !is_temp(p)));
    }
    paths
        .into_iter()
        .filter(|p| p != mine)
        .filter_map(|p| {
            let h = Holder::parse(&crate::fsutil::read_regular_text(&p, 4096).ok()?)?;
            (!h.is_dead()).then_some((p, h))
        })
        .collect()
}

fn is_temp(p: &Path) -> bool {
    p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'))
}

fn busy(dir: &Path, lock: &Path, holder: &Holder) -> Error {
    Error::file(
        dir,
        format!(
            "is in use by {holder} (lock {}); wait for it to finish, or remove the lock file if that process is gone",
            lock.display()
        ),
    )
}

/// Creates `path` holding `me`, atomically: written to a temporary file and hard-linked into
/// place, so the lock never exists half-written. `Ok(false)` when it already exists. It is not
/// fsynced (an fsync of a fresh folder costs milliseconds here): after a crash its holder is gone
/// anyway, and a lock that came back empty or garbled is taken over as unreadable.
fn create(path: &Path, me: &Holder) -> Result<bool> {
    let tmp = path.with_file_name(format!(".{}.tmp{}", path.file_name().unwrap_or_default().to_string_lossy(), me.pid));
    // (Tracked, so that a signal ending the process in between removes it too.)
    crate::fsutil::track(&tmp);
    let written = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(me.render().as_bytes())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        crate::fsutil::untrack(&tmp);
        return Err(Error::file(path, format!("cannot write the lock: {e}")));
    }
    let linked = std::fs::hard_link(&tmp, path);
    let _ = std::fs::remove_file(&tmp);
    crate::fsutil::untrack(&tmp);
    match linked {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(Error::file(path, format!("cannot take the lock: {e}"))),
    }
}

/// Takes the lock of `scope` in `dir` (which must exist), or fails with a one-line error that
/// names the holder. A folder lock also waits for no shard: it fails while any shard lock is
/// live, and a shard lock fails while the folder lock is live. (Each side takes its own lock
/// before it looks at the others, so two of them racing may both fail, never both proceed.)
pub(crate) fn acquire(dir: &Path, scope: Scope) -> Result<Lock> {
    let path = lock_path(dir, scope);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| Error::file(parent, format!("cannot create: {e}")))?;
    }
    let me = Holder::me();
    let mut took_over = None;
    loop {
        if create(&path, &me)? {
            break;
        }
        let text = crate::fsutil::read_regular_text(&path, 4096).unwrap_or_default();
        match Holder::parse(&text) {
            Some(h) if !h.is_dead() => return Err(busy(dir, &path, &h)),
            // A dead holder, or a lock file that is not one of ours: only one process may
            // remove it, so rename it aside first (the rename of a missing file fails).
            h => {
                let aside = path.with_file_name(format!(".stale-{}", me.pid));
                if std::fs::rename(&path, &aside).is_ok() {
                    let _ = std::fs::remove_file(&aside);
                    took_over = Some(h.map_or_else(|| "an unreadable lock".to_string(), |h| h.to_string()));
                }
                if took_over.is_none() {
                    return Err(Error::file(&path, "the lock changed while it was being taken over; try again"));
                }
            }
        }
    }
    crate::fsutil::track(&path);
    let lock = Lock { path };
    if let Some((p, h)) = others(dir, &lock.path).into_iter().find(|(p, _)| match scope {
        Scope::Folder => true,
        Scope::Shard { .. } => p.file_name().is_some_and(|n| n == FOLDER_LOCK),
    }) {
        return Err(busy(dir, &p, &h));
    }
    if let Some(h) = took_over {
        eprintln!("note: took over the lock of {} from {h}, which is no longer running", dir.display());
    }
    Ok(lock)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_holder(path: &Path, h: &Holder) {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, h.render()).unwrap();
    }

    /// A PID that no process has: above the kernel's maximum.
    fn dead_pid() -> u32 {
        let max: u32 = std::fs::read_to_string("/proc/sys/kernel/pid_max")
            .ok()
            .and_then(|s| s.trim().parse().ok())
            .unwrap_or(1 << 22);
        max + 1
    }

    #[test]
    fn second_holder_is_refused_and_release_frees() {
        let d = tempfile::tempdir().unwrap();
        let a = acquire(d.path(), Scope::Folder).unwrap();
        // A live holder (this very process, through another guard) is refused, naming it.
        let e = acquire(d.path(), Scope::Folder).unwrap_err().to_string();
        assert!(e.contains(&format!("process {}", std::process::id())) && !e.contains('\n'), "{e}");
        let e = acquire(d.path(), Scope::Shard { index: 0, count: 2 }).unwrap_err().to_string();
        assert!(e.contains("in use"), "{e}");
        drop(a);
        assert!(!d.path().join(FOLDER_LOCK).exists());
        // Shards run side by side, and keep the folder lock out while they run.
        let s0 = acquire(d.path(), Scope::Shard { index: 0, count: 2 }).unwrap();
        let s1 = acquire(d.path(), Scope::Shard { index: 1, count: 2 }).unwrap();
        assert!(acquire(d.path(), Scope::Folder).is_err());
        // (A failed attempt leaves no lock behind.)
        assert!(!d.path().join(FOLDER_LOCK).exists());
        drop((s0, s1));
        acquire(d.path(), Scope::Folder).unwrap();
    }

    #[test]
    fn stale_locks_are_taken_over() {
        let d = tempfile::tempdir().unwrap();
        let me = Holder::me();
        // A holder that died on this host, and one whose PID now belongs to another process.
        for stale in [
            Holder { pid: dead_pid(), host: me.host.clone(), start: None },
            Holder { pid: me.pid, host: me.host.clone(), start: me.start.map(|s| s + 1) },
        ] {
            write_holder(&d.path().join(FOLDER_LOCK), &stale);
            let l = acquire(d.path(), Scope::Folder).unwrap();
            assert_eq!(Holder::parse(&std::fs::read_to_string(d.path().join(FOLDER_LOCK)).unwrap()), Some(me.clone()));
            drop(l);
        }
        // A lock that a crash left empty or garbled (it is not fsynced) is taken over.
        for garbled in ["", "pid = \u{0}\u{0}", "\u{0}\u{0}\u{0}"] {
            std::fs::write(d.path().join(FOLDER_LOCK), garbled).unwrap();
            drop(acquire(d.path(), Scope::Folder).unwrap());
        }
        // A holder on another host is never taken for dead.
        write_holder(&d.path().join(FOLDER_LOCK), &Holder { pid: dead_pid(), host: "elsewhere".into(), start: None });
        let e = acquire(d.path(), Scope::Folder).unwrap_err().to_string();
        assert!(e.contains("on elsewhere"), "{e}");
    }
}
