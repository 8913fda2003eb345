//! Safe file output: write to a temporary file beside the target, fsync, then rename, and never
//! replace an existing file unless asked to.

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

/// Fails when `path` exists and `force` is not set.
pub(crate) fn refuse_overwrite(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(Error::file(path, "already exists; choose another path or pass --force to replace it"));
    }
    Ok(())
}

fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// Writes `path` atomically with the bytes `fill` produces.
pub(crate) fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    let res = (|| -> std::io::Result<()> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
        fill(&mut f)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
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
