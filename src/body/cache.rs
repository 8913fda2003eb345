//! A body's event table compiled once: cached by a SHA-256 of its kind, node counts, parameter
//! values (resolution included), the engine version and the file format, in a sweep folder's
//! `tables/` and in the user's cache folder. Each entry carries a SHA-256 of its payload; an entry
//! that fails it (or any other check) is rebuilt, and every write is atomic.

use super::{Body, BodySpec, EventTable};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// The version of the entry layout and of the quadrature's results: bump it when either changes.
pub(crate) const FORMAT: u32 = 1;

/// A sweep folder's table cache, beside its manifest.
pub(crate) const SWEEP_TABLES_DIR: &str = "tables";

/// The environment variable naming the user cache folder (`off` disables it).
pub(crate) const CACHE_ENV: &str = "CROSSANCHOR_CACHE";

const MAGIC: &[u8; 8] = b"CATABLE\n";

static USER_CACHE: AtomicBool = AtomicBool::new(false);

/// Lets [`table`] use the user cache folder (the command line turns it on; the library alone,
/// and so its callers' tests, leave the user's folders alone unless asked).
pub fn enable_user_cache(on: bool) {
    USER_CACHE.store(on, Ordering::Relaxed);
}

/// The user cache folder: `$CROSSANCHOR_CACHE` (`off`: none), else
/// `$XDG_CACHE_HOME/crossanchor/tables`, else `~/.cache/crossanchor/tables`.
pub(crate) fn user_dir() -> Option<PathBuf> {
    match std::env::var_os(CACHE_ENV) {
        Some(v) if v == "off" => return None,
        Some(v) if !v.is_empty() => return Some(PathBuf::from(v)),
        _ => {}
    }
    let xdg = std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()).map(PathBuf::from);
    let base = xdg.or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| Path::new(&h).join(".cache")));
    base.map(|b| b.join("crossanchor").join("tables"))
}

/// The cache key of a body's table: a hex SHA-256 of everything the table depends on.
pub(crate) fn key(spec: &BodySpec) -> String {
    let mut h = Sha256::new();
    h.update(format!("crossanchor event table, format {FORMAT}, engine {}\n", env!("CARGO_PKG_VERSION")));
    h.update(format!("kind={}\nnt={}\nno={}\n", spec.kind.name(), spec.nt, spec.no));
    for (name, v) in spec.params.iter() {
        h.update(format!("{name}={:016x}\n", v.to_bits()));
    }
    hex(&h.finalize())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The entry file of `key` in `dir`.
pub(crate) fn entry_path(dir: &Path, key: &str) -> PathBuf {
    dir.join(format!("{key}.table"))
}

/// Values a piece of an entry's payload is read or written in (64 KB).
const PIECE: usize = 8192;

/// Feeds an entry's payload (key, nt, no, p, p_none; little-endian) to `out` piece by piece, so
/// that neither writing nor hashing it holds a copy of the table (at 4,096 nodes a side the
/// table is 134 MB).
fn payload(key: &str, t: &EventTable, mut out: impl FnMut(&[u8]) -> std::io::Result<()>) -> std::io::Result<()> {
    out(key.as_bytes())?;
    out(&(t.nt as u64).to_le_bytes())?;
    out(&(t.no as u64).to_le_bytes())?;
    let mut buf = Vec::with_capacity(8 * PIECE);
    for values in [&t.p, &t.p_none] {
        for piece in values.chunks(PIECE) {
            buf.clear();
            piece.iter().for_each(|v| buf.extend_from_slice(&v.to_le_bytes()));
            out(&buf)?;
        }
    }
    Ok(())
}

/// The table of an entry read from `r` (its `len` bytes), when it is whole, of this key and of
/// this shape: read and hashed piece by piece, so that only the table itself is held.
fn decode(mut r: impl std::io::Read, len: u64, key: &str, nt: usize, no: usize) -> Option<EventTable> {
    let values = nt.checked_mul(no)?.checked_add(nt)?;
    let header = MAGIC.len() + 32 + key.len() + 16;
    if len != (header as u64).checked_add(8 * values as u64)? {
        return None;
    }
    let mut head = vec![0u8; header];
    r.read_exact(&mut head).ok()?;
    let body = head.strip_prefix(MAGIC.as_slice())?;
    let (sum, rest) = body.split_at(32);
    let shape = rest.strip_prefix(key.as_bytes())?;
    let word = |k: usize| u64::from_le_bytes(shape[8 * k..8 * k + 8].try_into().expect("8 bytes"));
    if (word(0), word(1)) != (nt as u64, no as u64) {
        return None;
    }
    let mut h = Sha256::new();
    h.update(rest);
    let mut all: Vec<f64> = Vec::new();
    all.try_reserve_exact(values).ok()?;
    let mut buf = vec![0u8; 8 * PIECE];
    while all.len() < values {
        let n = (values - all.len()).min(PIECE);
        r.read_exact(&mut buf[..8 * n]).ok()?;
        h.update(&buf[..8 * n]);
        all.extend(buf[..8 * n].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))));
    }
    if h.finalize().as_slice() != sum {
        return None;
    }
    let p_none = all.split_off(nt * no);
    Some(EventTable { nt, no, p: all, p_none })
}

/// Reads the entry of `key` in `dir`: `None` when it is missing or fails its checks.
pub(crate) fn load(dir: &Path, key: &str, nt: usize, no: usize) -> Option<EventTable> {
    // An entry of this key and shape has exactly this length: a longer file is not one.
    let values = (nt as u64).saturating_mul(no as u64 + 1).saturating_mul(8);
    let limit = values.saturating_add((MAGIC.len() + 32 + key.len() + 16) as u64);
    let (f, len) = crate::fsutil::open_regular(&entry_path(dir, key), limit).ok()?;
    decode(std::io::BufReader::with_capacity(1 << 16, f), len, key, nt, no)
}

/// Writes the entry of `key` into `dir` atomically (creating `dir`): a temporary file renamed
/// into place. Not fsynced: an entry a crash leaves torn fails its checksum and is rebuilt.
pub(crate) fn store(dir: &Path, key: &str, t: &EventTable) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let path = entry_path(dir, key);
    let tmp = dir.join(format!(".{key}.tmp{}", std::process::id()));
    let mut h = Sha256::new();
    payload(key, t, |b| {
        h.update(b);
        Ok(())
    })?;
    let write = || {
        use std::io::Write;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, std::fs::File::create(&tmp)?);
        w.write_all(MAGIC)?;
        w.write_all(&h.finalize())?;
        payload(key, t, |b| w.write_all(b))?;
        w.flush()
    };
    let res = write().and_then(|()| std::fs::rename(&tmp, &path));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

/// The event table of `spec` (built as `body`): from the first of `dirs` that holds a good
/// entry, else by quadrature; then stored into every folder that lacked a good one. The cache
/// only saves time, so a folder that cannot be written is passed over. A table body's table is
/// its own (read from its files, not cached).
pub fn table_in(spec: &BodySpec, body: &Body, dirs: &[PathBuf]) -> EventTable {
    if let Body::Table(b) = body {
        return b.table.clone();
    }
    let key = key(spec);
    let (nt, no) = body.nodes();
    let mut missing = Vec::new();
    let mut found = None;
    for d in dirs {
        match load(d, &key, nt, no) {
            Some(t) => {
                found = Some(t);
                break;
            }
            None => missing.push(d),
        }
    }
    let t = found.unwrap_or_else(|| body.table());
    for d in missing {
        let _ = store(d, &key, &t);
    }
    t
}

/// [`table_in`] the sweep folder's `tables/` (where given) and the user cache folder (when
/// enabled and not `off`).
pub(crate) fn table(spec: &BodySpec, body: &Body, sweep_dir: Option<&Path>) -> EventTable {
    let mut dirs: Vec<PathBuf> = sweep_dir.map(|d| d.join(SWEEP_TABLES_DIR)).into_iter().collect();
    if USER_CACHE.load(Ordering::Relaxed) {
        dirs.extend(user_dir());
    }
    table_in(spec, body, &dirs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::BodyKind;

    fn spec() -> BodySpec {
        let mut s = BodySpec::new(BodyKind::Arm2d);
        s.set("nt", 9.0).unwrap();
        s.set("no", 16.0).unwrap();
        s.set("resolution", 4.0).unwrap();
        s
    }

    #[test]
    fn a_cached_table_is_the_fresh_one_bit_for_bit() {
        let tmp = tempfile::tempdir().unwrap();
        let (s, dirs) = (spec(), vec![tmp.path().join("a"), tmp.path().join("b")]);
        let body = s.build().unwrap();
        let fresh = body.table();
        let first = table_in(&s, &body, &dirs);
        for d in &dirs {
            assert!(entry_path(d, &key(&s)).exists(), "no entry in {}", d.display());
        }
        let again = load(&dirs[0], &key(&s), 9, 16).expect("a good entry");
        for t in [&first, &again] {
            assert_eq!((t.nt, t.no), (fresh.nt, fresh.no));
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&t.p), bits(&fresh.p));
            assert_eq!(bits(&t.p_none), bits(&fresh.p_none));
        }
    }

    #[test]
    fn a_corrupted_entry_is_detected_and_rebuilt() {
        let tmp = tempfile::tempdir().unwrap();
        let (s, dirs) = (spec(), vec![tmp.path().to_path_buf()]);
        let body = s.build().unwrap();
        let fresh = table_in(&s, &body, &dirs);
        let path = entry_path(&dirs[0], &key(&s));
        let good = std::fs::read(&path).unwrap();
        let mut bad = good.clone();
        let last = bad.len() - 3;
        bad[last] ^= 0x40;
        std::fs::write(&path, &bad).unwrap();
        assert!(load(&dirs[0], &key(&s), 9, 16).is_none(), "a flipped bit passed the check");
        assert_eq!(table_in(&s, &body, &dirs), fresh);
        assert_eq!(std::fs::read(&path).unwrap(), good, "the bad entry was not rebuilt");
        std::fs::write(&path, &good[..good.len() / 2]).unwrap();
        assert!(load(&dirs[0], &key(&s), 9, 16).is_none(), "a truncated entry passed the check");
    }

    #[test]
    fn the_key_follows_every_parameter() {
        let mut other = spec();
        other.set("resolution", 6.0).unwrap();
        assert_ne!(key(&spec()), key(&other));
        let mut other = spec();
        other.set("link_radius", 0.031).unwrap();
        assert_ne!(key(&spec()), key(&other));
        assert_ne!(key(&BodySpec::new(BodyKind::Slide1d)), key(&BodySpec::new(BodyKind::Arm2d)));
        for name in [
            "external_occluder_rate",
            "external_occluder_radius",
            "false_touch_rate",
            "missed_occlusion_rate",
            "false_occlusion_rate",
        ] {
            let mut other = spec();
            other.set(name, 0.25).unwrap();
            assert_ne!(key(&spec()), key(&other), "{name}");
        }
    }
}
