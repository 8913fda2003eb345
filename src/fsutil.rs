//! Safe file input and output: read regular files only, with a size limit checked before
//! reading (a FIFO or a device is refused at once, never waited on); write to a temporary file
//! beside the target, fsync, then rename, and never replace an existing file unless asked to.
//! Temporaries in flight are tracked, so that a process ended by a signal removes them.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `target` as a path relative to the folder `base` (which need not exist yet): both made
/// absolute, with symlinks resolved where they exist, then `..` up to their common ancestor.
/// `target` as absolute when it cannot be resolved.
pub(crate) fn relative_to(target: &Path, base: &Path) -> PathBuf {
    let (Some(t), Some(b)) = (resolved(target), resolved(base)) else { return target.to_path_buf() };
    let common = t.components().zip(b.components()).take_while(|(x, y)| x == y).count();
    let mut rel: PathBuf = b.components().skip(common).map(|_| std::path::Component::ParentDir).collect();
    rel.extend(t.components().skip(common));
    rel
}

/// `path` absolute and without `.` or `..`: its longest existing ancestor canonicalised (symlinks
/// resolved), the rest appended.
fn resolved(path: &Path) -> Option<PathBuf> {
    let abs = std::path::absolute(path).ok()?;
    let mut missing = Vec::new();
    let mut head = abs.as_path();
    loop {
        if let Ok(c) = head.canonicalize() {
            let mut out = c;
            for part in missing.iter().rev() {
                match part {
                    std::path::Component::ParentDir => {
                        out.pop();
                    }
                    std::path::Component::Normal(n) => out.push(n),
                    _ => {}
                }
            }
            return Some(out);
        }
        missing.push(head.components().next_back()?);
        head = head.parent()?;
    }
}

/// Reads the regular file `path` whole, refusing at once anything else (a FIFO, a device such as
/// `/dev/zero` behind a symlink, a folder) and any file longer than `limit` bytes, before reading
/// it. The open never blocks (`O_NONBLOCK`: a FIFO without a writer opens at once), and the type
/// and size are those of the file opened, not of a path checked before. A buffer that cannot be
/// allocated is an error too.
pub(crate) fn read_regular(path: &Path, limit: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let (f, len) = open_regular(path, limit)?;
    let mut buf = Vec::new();
    buf.try_reserve_exact(len as usize)
        .map_err(|_| Error::file(path, format!("cannot allocate {len} bytes to read it")))?;
    f.take(limit + 1).read_to_end(&mut buf).map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    if buf.len() as u64 > limit {
        return Err(Error::file(path, format!("grew beyond the {limit} bytes such a file may have while it was read")));
    }
    Ok(buf)
}

/// The regular file `path` opened for reading, and its length: see [`read_regular`].
pub(crate) fn open_regular(path: &Path, limit: u64) -> Result<(std::fs::File, u64)> {
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::fs::OpenOptionsExt;
        opts.custom_flags(libc::O_NONBLOCK);
    }
    let f = opts.open(path).map_err(|e| Error::file(path, format!("cannot open: {e}")))?;
    let meta = f.metadata().map_err(|e| Error::file(path, format!("cannot read: {e}")))?;
    if !meta.is_file() {
        return Err(Error::file(path, format!("is not a regular file (it is {})", kind(&meta))));
    }
    if meta.len() > limit {
        return Err(Error::file(path, format!("is {} bytes, more than the {limit} such a file may have", meta.len())));
    }
    Ok((f, meta.len()))
}

/// [`read_regular`] as UTF-8 text.
pub(crate) fn read_regular_text(path: &Path, limit: u64) -> Result<String> {
    String::from_utf8(read_regular(path, limit)?).map_err(|e| {
        Error::file(path, format!("is not UTF-8 text (invalid byte at offset {})", e.utf8_error().valid_up_to()))
    })
}

/// What a file that is not a regular one is, for messages.
fn kind(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

/// Fails unless `path` (which must exist) lies inside the folder `dir` once symlinks are
/// resolved: a symlink that leaves a sweep folder is never followed into another one.
pub(crate) fn check_inside(dir: &Path, path: &Path) -> Result<()> {
    let (Ok(d), Ok(p)) = (dir.canonicalize(), path.canonicalize()) else { return Ok(()) };
    if p.starts_with(&d) {
        return Ok(());
    }
    Err(Error::file(
        path,
        format!(
            "leads out of {} (to {}); a sweep folder's files must be inside it: replace the symlink",
            dir.display(),
            p.display()
        ),
    ))
}

/// Fails when `path` exists and `force` is not set.
pub(crate) fn refuse_overwrite(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(Error::file(path, "already exists; choose another path or pass --force to replace it"));
    }
    Ok(())
}

/// The temporaries (files or folders) this process has in flight, and the lock files it holds.
static TEMPORARIES: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Records that `path` is a temporary in flight (see [`remove_temporaries`]).
pub(crate) fn track(path: &Path) {
    TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner()).push(path.to_path_buf());
}

/// Records that `path` is no longer in flight (renamed into place, or removed).
pub(crate) fn untrack(path: &Path) {
    let mut t = TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(k) = t.iter().rposition(|p| p == path) {
        t.swap_remove(k);
    }
}

/// Removes every temporary in flight: the process is about to end on a signal. The guard it
/// returns keeps the list locked, so that no thread tracks (and then creates) a new temporary
/// before the process ends: hold it until the exit.
pub(crate) fn remove_temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    let t = TEMPORARIES.lock().unwrap_or_else(|e| e.into_inner());
    for p in t.iter() {
        let _ = if p.is_dir() { std::fs::remove_dir_all(p) } else { std::fs::remove_file(p) };
    }
    t
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// Writes `path` atomically with the bytes `fill` produces.
pub(crate) fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    track(&tmp);
    let res = (|| -> std::io::Result<()> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        fill(&mut f)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    untrack(&tmp);
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::file(path, format!("cannot write: {e}")));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_to_climbs_to_the_common_folder_through_dot_dots_and_symlinks() {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path();
        std::fs::create_dir_all(root.join("bodies/b")).unwrap();
        std::fs::create_dir_all(root.join("sweeps")).unwrap();
        let body = root.join("sweeps/../bodies/b/body.toml");
        // The folder need not exist yet.
        assert_eq!(relative_to(&body, &root.join("results/out")), Path::new("../../bodies/b/body.toml"));
        assert_eq!(relative_to(&body, &root.join("bodies")), Path::new("b/body.toml"));
        std::os::unix::fs::symlink(root.join("bodies"), root.join("link")).unwrap();
        assert_eq!(
            relative_to(&root.join("link/b/body.toml"), &root.join("results")),
            Path::new("../bodies/b/body.toml")
        );
    }
}
