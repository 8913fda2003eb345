//! The one reader of a folder's final tables (a sweep's, a map's, a map round's): each table is
//! read whole as a regular file, checked against `tables.sha256` and decoded from the same bytes,
//! so a damaged or foreign table is an error naming it and the command that repairs it, checked
//! once a read. Only a folder whose manifest says it was written before seals is read unverified.

use super::layout::{MANIFEST, TABLE_SUMS, final_tables};
use super::manifest::{Manifest, read_checked};
use super::parquet::{Table, decode};
use super::seal::{FILE_LIMIT, digest, digest_bytes, read_table_sums};
use crate::error::{Error, Result};
use crate::schema;
use polars::prelude::DataFrame;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The seals of a folder's final tables, read once for any number of its tables.
pub(crate) struct Sealed {
    dir: PathBuf,
    /// File name to SHA-256; `None` in a folder written before seals existed.
    sums: Option<BTreeMap<String, String>>,
}

/// What repairs a damaged final table of `dir`.
fn repair(dir: &Path) -> String {
    format!("`crossanchor sweep SPEC --out {} --resume` repairs it", dir.display())
}

/// Damage to `path`, a file of `dir`: why, and what repairs it.
fn damage(dir: &Path, path: &Path, why: &str) -> Error {
    Error::file(path, format!("{why}; {}", repair(dir)))
}

/// An error about a file of `dir` (from [`crate::fsutil`]) as damage.
fn as_damage(dir: &Path) -> impl Fn(Error) -> Error + '_ {
    move |e| match e {
        Error::File { path, msg } => damage(dir, &path, &msg),
        e => e,
    }
}

impl Sealed {
    /// The seals of the folder `dir`: a folder written with seals (its manifest has its checksum
    /// line) must have a readable `tables.sha256`; one written before may have none.
    pub(crate) fn of(dir: &Path) -> Result<Sealed> {
        let Some((_, sealed)) = read_checked(&dir.join(MANIFEST))? else {
            return Err(Error::file(
                dir,
                "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first",
            ));
        };
        let sums = match read_table_sums(dir) {
            Ok(sums) => Some(sums),
            Err(_) if !sealed && std::fs::symlink_metadata(dir.join(TABLE_SUMS)).is_err() => None,
            Err((p, why)) => return Err(damage(dir, &p, &why)),
        };
        Ok(Sealed { dir: dir.to_path_buf(), sums })
    }

    /// The table file `file`, checked against its seal; `None` when it is missing and no seal
    /// lists it.
    pub(crate) fn read_if_exists(&self, file: &str) -> Result<Option<DataFrame>> {
        let path = self.dir.join(file);
        let want = self.sums.as_ref().map(|s| s.get(file));
        if std::fs::symlink_metadata(&path).is_err() {
            return match want {
                Some(Some(_)) => Err(damage(&self.dir, &path, "missing")),
                _ => Ok(None),
            };
        }
        crate::fsutil::check_inside(&self.dir, &path).map_err(as_damage(&self.dir))?;
        let bytes = crate::fsutil::read_regular(&path, FILE_LIMIT).map_err(as_damage(&self.dir))?;
        match want {
            Some(None) => {
                let why = format!("lists no checksum for {file}");
                return Err(damage(&self.dir, &self.dir.join(TABLE_SUMS), &why));
            }
            Some(Some(want)) if &digest_bytes(&bytes) != want => {
                let why = "checksum mismatch with tables.sha256 (the table was changed, or copied from another sweep)";
                return Err(damage(&self.dir, &path, why));
            }
            _ => {}
        }
        decode(&path, bytes).map(Some).map_err(as_damage(&self.dir))
    }
}

impl Table {
    /// Reads the table `name` of the folder `dir`, if it is there, checked against its seal.
    pub(crate) fn read_if_exists(dir: &Path, name: &str) -> Result<Option<Table>> {
        let file = schema::table_file(name);
        Ok(Sealed::of(dir)?.read_if_exists(&file)?.map(|df| Table { path: dir.join(file), df }))
    }

    /// Reads the table `name` of the folder `dir`, which must be there, checked against its seal.
    pub(crate) fn read(dir: &Path, name: &str) -> Result<Table> {
        Self::read_if_exists(dir, name)?.ok_or_else(|| {
            Error::file(
                dir.join(schema::table_file(name)),
                "missing; run `crossanchor merge DIR` (or finish the sweep) first",
            )
        })
    }
}

/// The state of `dir`'s final tables: intact against `tables.sha256`; or, in a folder written
/// before seals existed (see [`Manifest::sealed`]) that has none, every table decodes and `runs`
/// has every run; otherwise the first file that is missing or damaged, and why.
pub(crate) fn final_tables_state(dir: &Path, m: &Manifest) -> std::result::Result<(), (PathBuf, String)> {
    let names = final_tables();
    let sums = match read_table_sums(dir) {
        Ok(sums) => sums,
        Err(_) if !m.sealed && std::fs::symlink_metadata(dir.join(TABLE_SUMS)).is_err() => {
            return unsealed_state(dir, m, &names);
        }
        Err(e) => return Err(e),
    };
    for name in &names {
        let f = dir.join(name);
        let Some(want) = sums.get(name) else {
            return Err((dir.join(TABLE_SUMS), format!("lists no checksum for {name}")));
        };
        crate::fsutil::check_inside(dir, &f).map_err(|e| (f.clone(), e.to_string()))?;
        match digest(&f) {
            Err(_) if std::fs::symlink_metadata(&f).is_err() => return Err((f, "missing".into())),
            Err(Error::File { msg, .. }) => return Err((f, msg)),
            Err(e) => return Err((f, e.to_string())),
            Ok(got) if &got != want => return Err((f, "checksum mismatch with tables.sha256".into())),
            Ok(_) => {}
        }
    }
    Ok(())
}

/// [`final_tables_state`] of a folder merged before seals existed: its tables decode, and `runs`
/// has every run.
fn unsealed_state(dir: &Path, m: &Manifest, names: &[String]) -> std::result::Result<(), (PathBuf, String)> {
    let sealed = Sealed { dir: dir.to_path_buf(), sums: None };
    for n in names {
        let p = dir.join(n);
        let Some(df) = sealed.read_if_exists(n).map_err(|e| (p.clone(), e.to_string()))? else {
            return Err((p, "missing".into()));
        };
        if n == &schema::table_file(schema::RUNS) && df.height() as u64 != m.plan.runs {
            return Err((p, format!("has {} runs, not {}", df.height(), m.plan.runs)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::manifest::with_checksum;
    use crate::store::seal::write_table_sums;

    fn folder(sealed: bool) -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        let body = "name = \"x\"\n";
        std::fs::write(d.path().join(MANIFEST), if sealed { with_checksum(body) } else { body.to_string() }).unwrap();
        let mut df =
            DataFrame::new(2, vec![polars::prelude::Column::new(schema::col::SEED.into(), &[1u64, 2])]).unwrap();
        crate::store::parquet::write_final(&d.path().join("runs.parquet"), &mut df, "h", None).unwrap();
        d
    }

    /// A sealed folder's table reads back; a changed byte, a missing or unreadable
    /// `tables.sha256`, a FIFO in the table's place are each an error naming the file and the
    /// command that repairs it. Only a folder written before seals reads without sums.
    #[test]
    #[cfg(target_os = "linux")]
    fn every_read_is_checked_against_the_seal() {
        let d = folder(true);
        let dir = d.path();
        let e = Table::read(dir, schema::RUNS).err().unwrap().to_string();
        assert!(e.contains("tables.sha256") && e.contains("--resume"), "{e}");
        write_table_sums(dir, &["runs.parquet".to_string()]).unwrap();
        assert_eq!(Table::read(dir, schema::RUNS).unwrap().height(), 2);
        let f = dir.join("runs.parquet");
        let mut bytes = std::fs::read(&f).unwrap();
        bytes[20] ^= 4;
        std::fs::write(&f, &bytes).unwrap();
        let e = Table::read(dir, schema::RUNS).err().unwrap().to_string();
        assert!(e.starts_with(&f.display().to_string()) && e.contains("checksum mismatch") && e.contains("--resume"));
        std::fs::remove_file(&f).unwrap();
        let fifo = std::ffi::CString::new(f.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo(3) reads the NUL-terminated path only.
        assert_eq!(unsafe { libc::mkfifo(fifo.as_ptr(), 0o600) }, 0);
        let e = Table::read(dir, schema::RUNS).err().unwrap().to_string();
        assert!(e.contains("not a regular file") && e.contains("--resume"), "{e}");
        std::fs::write(dir.join(TABLE_SUMS), b"\xff\xfe").unwrap();
        let e = Table::read(dir, schema::RUNS).err().unwrap().to_string();
        assert!(e.contains("tables.sha256") && e.contains("UTF-8"), "{e}");

        let old = folder(false);
        assert_eq!(Table::read(old.path(), schema::RUNS).unwrap().height(), 2);
        std::fs::write(old.path().join(TABLE_SUMS), b"").unwrap();
        assert!(Table::read(old.path(), schema::RUNS).is_err(), "sums, once there, are checked");
    }
}
