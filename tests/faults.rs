//! The fault harness: a small sweep killed with SIGKILL at points spread over its lifetime (and
//! its merge's), stopped by SIGINT and SIGTERM, its parts and tables damaged byte by byte,
//! truncated, swapped between chunks, and joined by a stray chunk folder; two writers at once; a
//! full disk. In every case `--resume` either ends with the tables of an undisturbed sweep, bit
//! for bit, or stops with a one-line error naming the file: never exit 0 with wrong or missing
//! tables. Every child runs in its own process group, killed whole on a timeout.
//! Linux only, as its `libc` dependency is.
#![cfg(target_os = "linux")]

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const TABLES: [&str; 6] = ["runs", "points", "curves", "curve_summary", "snapshots", "bindings"];
const PARTS: [&str; 5] = ["runs.parquet", "curves.parquet", "snapshots.parquet", "bindings.parquet", "chunk.toml"];
/// No command of these tests takes this long unless it hangs.
const TIMEOUT: Duration = Duration::from_secs(120);

/// slide1d 10x10, 2 x 2 points x 4 replicates of 8,000 trials in 8 chunks of 2 runs, with
/// curves, snapshots of two replicates and bindings: about a second of work.
const SPEC: &str = r#"name = "faults"
seed = 11
replicates = 4

[body]
kind = "slide1d"
nt = 10
no = 10

[learner]
eta = 0.1
eta_t = 2.0
eta_o = 2.0
no_occlusion = "decay"

[run]
trials = 8000
curve_every = 200
snapshots = [0, 4000, 8000]
snapshot_replicates = 2
chunk_runs = 2

[grid]
"learner.sigma" = [0.5, 1.0]
"learner.eta" = [0.1, 0.3]
"#;

fn bin() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_crossanchor"))
}

/// A child in its own process group, its stderr into a file.
struct Proc {
    child: Child,
    stderr: PathBuf,
    started: Instant,
}

impl Proc {
    fn spawn(args: &[&std::ffi::OsStr], stderr: PathBuf) -> Proc {
        let f = std::fs::File::create(&stderr).unwrap();
        let child = Command::new(bin())
            .args(args)
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(Stdio::from(f))
            .spawn()
            .unwrap();
        Proc { child, stderr, started: Instant::now() }
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) takes plain integers and touches no memory of ours; the child leads its
        // own process group (process_group(0)), so -pid signals that group and nothing else.
        unsafe { libc::kill(-(self.child.id() as i32), sig) };
    }

    /// Waits for the exit (killing the whole group after [`TIMEOUT`]): the status code (None
    /// when killed by a signal) and stderr.
    fn wait(mut self) -> (Option<i32>, String) {
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return (st.code(), std::fs::read_to_string(&self.stderr).unwrap_or_default());
            }
            if self.started.elapsed() > TIMEOUT {
                self.signal(libc::SIGKILL);
                let _ = self.child.wait();
                panic!("a crossanchor command hung for {TIMEOUT:?}; killed its process group");
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

struct Harness {
    tmp: tempfile::TempDir,
    spec: PathBuf,
    reference: PathBuf,
    calls: std::cell::Cell<u32>,
}

impl Harness {
    fn new() -> Harness {
        let tmp = tempfile::tempdir().unwrap();
        let spec = tmp.path().join("faults.toml");
        std::fs::write(&spec, SPEC).unwrap();
        let h = Harness { reference: tmp.path().join("reference"), tmp, spec, calls: 0.into() };
        let (code, err) = h.sweep(&h.reference, &[]).wait();
        assert_eq!(code, Some(0), "{err}");
        h
    }

    fn stderr(&self) -> PathBuf {
        self.calls.set(self.calls.get() + 1);
        self.tmp.path().join(format!("stderr-{}", self.calls.get()))
    }

    fn sweep(&self, out: &Path, extra: &[&str]) -> Proc {
        let mut args: Vec<&std::ffi::OsStr> =
            vec!["sweep".as_ref(), self.spec.as_os_str(), "--out".as_ref(), out.as_os_str(), "--quiet".as_ref()];
        args.extend(extra.iter().map(std::ffi::OsStr::new));
        Proc::spawn(&args, self.stderr())
    }

    fn merge(&self, dir: &Path) -> Proc {
        Proc::spawn(&["merge".as_ref(), dir.as_os_str()], self.stderr())
    }

    fn report(&self, dir: &Path) -> Proc {
        Proc::spawn(&["report".as_ref(), dir.as_os_str()], self.stderr())
    }

    /// Whether the final tables of `dir` are the reference's, byte for byte.
    fn tables_right(&self, dir: &Path) -> bool {
        TABLES.iter().all(|t| {
            let name = format!("{t}.parquet");
            read_plain(&dir.join(&name)) == read_plain(&self.reference.join(&name))
        })
    }

    /// A fresh copy of the finished reference folder.
    fn copy(&self, name: &str) -> PathBuf {
        let to = self.tmp.path().join(name);
        copy_dir(&self.reference, &to);
        to
    }

    /// The outcome every fault must have: `--resume` gives the reference tables bit for bit, or
    /// fails with one line naming a file of `dir`. Returns whether it recovered.
    fn resume_recovers(&self, dir: &Path, what: &str) -> bool {
        let (code, err) = self.sweep(dir, &["--resume"]).wait();
        if code == Some(0) {
            for t in TABLES {
                let (a, b) = (self.reference.join(format!("{t}.parquet")), dir.join(format!("{t}.parquet")));
                let (x, y) = (std::fs::read(&a).unwrap(), read_plain(&b).ok_or(()));
                assert!(
                    y.as_ref().is_ok_and(|y| *y == x),
                    "{what}: exit 0 but {t}.parquet differs or is missing\n{err}"
                );
            }
            true
        } else {
            assert_one_line_error(&err, &[&dir.display().to_string()], what);
            false
        }
    }
}

/// The bytes of `path` if it is a regular file (a FIFO a fault put there is never opened: that
/// would block the test itself).
fn read_plain(path: &Path) -> Option<Vec<u8>> {
    std::fs::symlink_metadata(path).ok().filter(|m| m.is_file())?;
    std::fs::read(path).ok()
}

fn assert_one_line_error(err: &str, needles: &[&str], what: &str) {
    // Notes (a lock taken over, a chunk moved aside) may come first; the error is the last line.
    let errors: Vec<&str> = err.lines().filter(|l| !l.starts_with("note: ")).collect();
    assert_eq!(errors.len(), 1, "{what}: expected one error line, got:\n{err}");
    assert!(errors[0].starts_with("error: "), "{what}: {err}");
    for n in needles {
        assert!(errors[0].contains(n), "{what}: the error should name {n:?}: {err}");
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

fn chunk(dir: &Path, c: u32) -> PathBuf {
    dir.join("parts").join(format!("c{c:06}"))
}

/// A small seeded generator (the offsets must be the same on every run).
struct Lcg(u64);
impl Lcg {
    fn below(&mut self, n: u64) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 33) % n
    }
}

/// SIGKILL at 20 points over the sweep's lifetime (from its first milliseconds to its merge),
/// and 4 over a separate merge's; then `--resume` ends with the reference tables.
#[test]
fn kill_at_any_moment_then_resume_gives_the_same_tables() {
    let h = Harness::new();
    // The sweep's own lifetime on this machine.
    let t = Instant::now();
    let (code, err) = h.sweep(&h.tmp.path().join("timed"), &[]).wait();
    assert_eq!(code, Some(0), "{err}");
    let life = t.elapsed().as_secs_f64();
    let mut delays: Vec<f64> = vec![0.0, 0.001, 0.002, 0.003, 0.005, 0.008];
    delays.extend((1..=14).map(|k| life * k as f64 / 14.0));
    let mut killed_mid = 0;
    for (k, &d) in delays.iter().enumerate() {
        let dir = h.tmp.path().join(format!("kill-{k}"));
        let p = h.sweep(&dir, &[]);
        std::thread::sleep(Duration::from_secs_f64(d));
        p.signal(libc::SIGKILL);
        let (code, _) = p.wait();
        killed_mid += usize::from(code.is_none());
        assert!(h.resume_recovers(&dir, &format!("kill -9 after {d:.3} s")), "kill after {d:.3} s: resume failed");
    }
    assert!(killed_mid >= 10, "only {killed_mid} of {} kills landed before the sweep ended", delays.len());
    // Kills during `crossanchor merge` of a folder with every part and no tables.
    for (k, d) in [0.0, 0.002, 0.005, 0.010].into_iter().enumerate() {
        let dir = h.copy(&format!("merge-kill-{k}"));
        for t in TABLES {
            std::fs::remove_file(dir.join(format!("{t}.parquet"))).unwrap();
        }
        std::fs::remove_file(dir.join("tables.sha256")).unwrap();
        let p = h.merge(&dir);
        std::thread::sleep(Duration::from_secs_f64(d));
        p.signal(libc::SIGKILL);
        p.wait();
        assert!(h.resume_recovers(&dir, &format!("kill -9 of merge after {d} s")));
    }
}

/// Waits until the sweep running into `dir` has finished a chunk (fails after [`TIMEOUT`]).
fn wait_for_a_chunk(dir: &Path) {
    let start = Instant::now();
    while std::fs::read_dir(dir.join("parts"))
        .map_or(0, |r| r.flatten().filter(|e| e.file_name().to_string_lossy().starts_with('c')).count())
        == 0
    {
        assert!(start.elapsed() < TIMEOUT, "no chunk finished");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// SIGINT and SIGTERM: exit 130 and 143 with one line saying how to resume, and a second
/// SIGINT exits at once with 130; the resume then gives the reference tables.
#[test]
fn sigint_and_sigterm_stop_cleanly_and_resume() {
    let h = Harness::new();
    // (The last: SIGINT twice, the second of which exits at once.)
    for (k, (sig, status)) in [(libc::SIGINT, 130), (libc::SIGTERM, 143), (libc::SIGINT, 130)].into_iter().enumerate() {
        let dir = h.tmp.path().join(format!("sig-{k}"));
        let p = h.sweep(&dir, &["--threads", "1"]);
        wait_for_a_chunk(&dir);
        p.signal(sig);
        if k == 2 {
            std::thread::sleep(Duration::from_millis(1));
            p.signal(sig);
        }
        let (code, err) = p.wait();
        if code == Some(0) {
            eprintln!("the sweep finished before signal {sig} reached it");
        } else {
            assert_eq!(code, Some(status), "{err}");
            if k < 2 {
                assert_one_line_error(&err, &["--resume", &dir.display().to_string()], "signal");
            }
        }
        assert!(h.resume_recovers(&dir, &format!("signal {sig}")));
    }
}

/// One-byte flips at 50 seeded offsets across every kind of part (the four tables and the
/// seal), the final tables and their checksums; truncations; parts swapped between chunks; a
/// whole chunk copied over another; stray and empty chunk folders; a truncated final table.
#[test]
fn damage_is_repaired_or_named_never_merged() {
    let h = Harness::new();
    let mut rng = Lcg(2024);
    let mut targets: Vec<PathBuf> = (0..8).flat_map(|c| PARTS.map(|p| chunk(&h.reference, c).join(p))).collect();
    targets.extend(TABLES.map(|t| h.reference.join(format!("{t}.parquet"))));
    targets.push(h.reference.join("tables.sha256"));
    let (mut recovered, mut named) = (0, 0);
    for k in 0..50 {
        let dir = h.copy(&format!("flip-{k}"));
        let target = dir.join(targets[rng.below(targets.len() as u64) as usize].strip_prefix(&h.reference).unwrap());
        let mut bytes = std::fs::read(&target).unwrap();
        let at = rng.below(bytes.len() as u64) as usize;
        bytes[at] ^= 1 << rng.below(8);
        std::fs::write(&target, &bytes).unwrap();
        let what = format!("flip at byte {at} of {}", target.display());
        // The merge alone refuses it with one line naming a file, or rebuilds the same tables.
        let (code, err) = h.merge(&dir).wait();
        if code != Some(0) {
            assert_one_line_error(&err, &[&dir.display().to_string()], &what);
        }
        if h.resume_recovers(&dir, &what) {
            recovered += 1
        } else {
            named += 1
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
    eprintln!("50 flips: {recovered} repaired by --resume, {named} refused with the file named");
    // Truncated parts of each kind.
    for (k, p) in PARTS.iter().enumerate() {
        let dir = h.copy(&format!("trunc-{k}"));
        let f = chunk(&dir, k as u32).join(p);
        let len = std::fs::metadata(&f).unwrap().len();
        std::fs::OpenOptions::new().write(true).open(&f).unwrap().set_len(len / 2).unwrap();
        let (code, err) = h.merge(&dir).wait();
        assert_ne!(code, Some(0), "a truncated {p} was merged");
        assert_one_line_error(&err, &[&f.display().to_string()], "truncated part");
        assert!(h.resume_recovers(&dir, &format!("truncated {p}")));
    }
    // Swapped parts: each kind from chunk 1 over chunk 2's; a whole chunk copied over another.
    for (k, p) in PARTS[..4].iter().enumerate() {
        let dir = h.copy(&format!("swap-{k}"));
        std::fs::copy(chunk(&dir, 1).join(p), chunk(&dir, 2).join(p)).unwrap();
        let (code, err) = h.merge(&dir).wait();
        assert_ne!(code, Some(0), "a swapped {p} was merged");
        assert_one_line_error(&err, &["c000002"], "swapped part");
        assert!(h.resume_recovers(&dir, &format!("swapped {p}")));
    }
    let dir = h.copy("swap-chunk");
    std::fs::remove_dir_all(chunk(&dir, 5)).unwrap();
    copy_dir(&chunk(&dir, 4), &chunk(&dir, 5));
    let (code, err) = h.merge(&dir).wait();
    assert_ne!(code, Some(0));
    assert_one_line_error(&err, &["c000005"], "copied chunk");
    assert!(h.resume_recovers(&dir, "copied chunk"));
    assert!(dir.join("damaged/c000005").exists(), "the damaged chunk is kept aside");
    // A stray chunk folder, an empty one in place of a chunk, and leftovers of dead processes.
    let dir = h.copy("stray");
    std::fs::create_dir(chunk(&dir, 999_999)).unwrap();
    std::fs::remove_dir_all(chunk(&dir, 3)).unwrap();
    std::fs::create_dir(chunk(&dir, 3)).unwrap();
    let dead = dead_pid();
    std::fs::create_dir(dir.join(format!("parts/.tmp-c000003-{dead}"))).unwrap();
    std::fs::write(dir.join(format!(".runs.parquet.tmp{dead}")), b"half").unwrap();
    for t in TABLES {
        std::fs::remove_file(dir.join(format!("{t}.parquet"))).unwrap();
    }
    assert!(h.resume_recovers(&dir, "stray and empty chunk folders"));
    assert!(
        !dir.join(format!("parts/.tmp-c000003-{dead}")).exists()
            && !dir.join(format!(".runs.parquet.tmp{dead}")).exists()
    );
    // A truncated final table: not "already complete", and rebuilt from the parts.
    let dir = h.copy("final");
    let f = dir.join("runs.parquet");
    std::fs::OpenOptions::new().write(true).open(&f).unwrap().set_len(100).unwrap();
    let (code, err) = h.sweep(&dir, &[]).wait();
    assert_ne!(code, Some(0), "a truncated runs.parquet was taken as complete: {err}");
    assert_one_line_error(&err, &["runs.parquet", "--resume"], "truncated final table");
    assert!(h.resume_recovers(&dir, "truncated final table"));
}

/// Seals `file` of its chunk folder again, as if the copy had been made with its checksum.
fn reseal(file: &Path) {
    use sha2::Digest;
    let stamp = file.parent().unwrap().join("chunk.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&stamp).unwrap()).unwrap();
    let sum: String = sha2::Sha256::digest(std::fs::read(file).unwrap()).iter().map(|b| format!("{b:02x}")).collect();
    let name = file.file_name().unwrap().to_string_lossy().into_owned();
    t["sha256"].as_table_mut().unwrap().insert(name, toml::Value::String(sum));
    std::fs::write(&stamp, toml::to_string(&t).unwrap()).unwrap();
}

/// A part copied from another chunk with its checksum sealed again passes the seal, and is
/// refused by its rows: the runs, curves, snapshots and bindings of other runs than the chunk's,
/// or snapshots missing.
#[test]
fn a_resealed_foreign_part_is_refused_by_its_rows() {
    let h = Harness::new();
    // Chunk 0 holds replicates 0 and 1 of point 0 (with snapshots), chunk 1 replicates 2 and 3
    // (none), chunk 2 replicates 0 and 1 of point 1.
    for (from, to, p) in [
        (1, 2, "runs.parquet"),
        (1, 2, "curves.parquet"),
        (1, 2, "snapshots.parquet"),
        (0, 2, "snapshots.parquet"),
        (1, 2, "bindings.parquet"),
    ] {
        let dir = h.copy(&format!("reseal-{from}-{p}"));
        let f = chunk(&dir, to).join(p);
        std::fs::copy(chunk(&dir, from).join(p), &f).unwrap();
        reseal(&f);
        let (code, err) = h.merge(&dir).wait();
        assert_ne!(code, Some(0), "chunk {from}'s {p} was merged as chunk {to}'s");
        assert_one_line_error(&err, &[&f.display().to_string(), "another chunk"], "resealed part");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// A PID that no process has: above the kernel's maximum.
fn dead_pid() -> u32 {
    let max: u32 =
        std::fs::read_to_string("/proc/sys/kernel/pid_max").ok().and_then(|s| s.trim().parse().ok()).unwrap_or(1 << 22);
    max + 1
}

/// Two sweeps into one folder at once: the second (and a merge) is refused with one line naming
/// the holder. Then the holder is killed; its stale lock is taken over by the resume.
#[test]
fn one_writer_per_folder_and_stale_locks_are_taken_over() {
    let h = Harness::new();
    // The first sweep is stopped (SIGSTOP) while it holds the lock, so that it still holds it
    // when the others start, however loaded the machine (it took a few hundred milliseconds and
    // could end first); one that ends before it is stopped is tried again in a fresh folder.
    let (dir, first) = (0..5)
        .find_map(|attempt| {
            let dir = h.tmp.path().join(format!("locked-{attempt}"));
            let first = h.sweep(&dir, &["--threads", "1"]);
            let start = Instant::now();
            while !dir.join("lock").exists() && !dir.join("runs.parquet").exists() {
                assert!(start.elapsed() < TIMEOUT, "no lock");
                std::thread::sleep(Duration::from_millis(1));
            }
            first.signal(libc::SIGSTOP);
            if dir.join("lock").exists() && !dir.join("runs.parquet").exists() {
                return Some((dir, first));
            }
            first.signal(libc::SIGCONT);
            first.wait();
            None
        })
        .expect("the first sweep ended before it could be stopped, five times");
    let holder = format!("process {}", first.child.id());
    for extra in [&[][..], &["--resume"][..]] {
        let (code, err) = h.sweep(&dir, extra).wait();
        assert_ne!(code, Some(0), "a second sweep ran beside the first: {err}");
        // (It may also be refused as an unfinished run, which needs --resume: that changes nothing.)
        if !err.contains("pass --resume") {
            assert_one_line_error(&err, &["in use", &holder], "second writer");
        }
    }
    first.signal(libc::SIGKILL);
    first.wait();
    assert!(dir.join("lock").exists(), "the killed sweep's lock is left behind");
    let (code, err) = h.sweep(&dir, &["--resume"]).wait();
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("took over the lock"), "{err}");
    assert!(h.resume_recovers(&dir, "stale lock"));
}

/// A full disk (a small tmpfs, when run as root): a one-line error naming a file, the finished
/// chunks kept, and the reference tables after a resume elsewhere.
#[test]
fn a_full_disk_gives_a_one_line_error_and_resumes() {
    // SAFETY: geteuid(2) has no arguments and cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("SKIPPED: the disk-full test mounts a tmpfs, which needs root");
        return;
    }
    let h = Harness::new();
    let mnt = h.tmp.path().join("small");
    std::fs::create_dir(&mnt).unwrap();
    let size: u64 = walk_size(&h.reference) / 3;
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(&mnt)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("SKIPPED: mount -t tmpfs failed (no mount permission in this container)");
        return;
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let guard = Unmount(mnt.clone());
    let dir = mnt.join("out");
    let (code, err) = h.sweep(&dir, &[]).wait();
    assert_ne!(code, Some(0), "a sweep larger than its disk succeeded");
    assert_one_line_error(&err, &[&mnt.display().to_string()], "disk full");
    let moved = h.tmp.path().join("from-full");
    copy_dir(&dir, &moved);
    drop(guard);
    assert!(h.resume_recovers(&moved, "disk full"));
}

fn walk_size(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| if e.path().is_dir() { walk_size(&e.path()) } else { e.metadata().unwrap().len() })
        .sum()
}

/// The command a stop's error line says to continue with (between the backquotes), as argv
/// with the binary in place of `crossanchor`; the test's paths need no shell quoting.
fn printed_hint(err: &str) -> Vec<String> {
    let line = err.lines().find(|l| l.contains("continue with `")).unwrap_or_else(|| panic!("no hint in:\n{err}"));
    let cmd = line.split('`').nth(1).unwrap();
    let mut argv: Vec<String> = cmd.split_whitespace().map(str::to_string).collect();
    assert_eq!(argv[0], "crossanchor", "{line}");
    argv.remove(0);
    argv
}

/// A sweep started with `--set` and stopped by SIGINT prints a hint that, run as printed,
/// finishes it with the tables of an undisturbed sweep of the same overrides; so does
/// `--resume DIR` alone; the spec file without the overrides is refused, naming the key.
#[test]
fn the_printed_hint_resumes_a_sweep_started_with_overrides() {
    let h = Harness::new();
    let set = ["--set", "run.trials=9000", "--set", "replicates=5"];
    let fresh = h.tmp.path().join("fresh");
    let (code, err) = h.sweep(&fresh, &set).wait();
    assert_eq!(code, Some(0), "{err}");
    let same = |dir: &Path, what: &str| {
        for t in TABLES {
            let (a, b) = (std::fs::read(fresh.join(format!("{t}.parquet"))).unwrap(), dir.join(format!("{t}.parquet")));
            assert!(std::fs::read(&b).is_ok_and(|b| b == a), "{what}: {t}.parquet differs or is missing");
        }
    };
    for k in 0..2 {
        let dir = h.tmp.path().join(format!("set-{k}"));
        let mut extra: Vec<&str> = set.to_vec();
        extra.extend(["--threads", "1"]);
        let p = h.sweep(&dir, &extra);
        wait_for_a_chunk(&dir);
        p.signal(libc::SIGINT);
        let (code, stopped) = p.wait();
        if code == Some(0) {
            eprintln!("the sweep finished before SIGINT reached it");
            continue;
        }
        assert_eq!(code, Some(130), "{stopped}");
        if k == 0 {
            // The spec file alone (the overrides left out) is another sweep: refused, keys named.
            let (code, err) = h.sweep(&dir, &["--resume"]).wait();
            assert_eq!(code, Some(1), "{err}");
            assert_one_line_error(
                &err,
                &["replicates (5 recorded, 4 given)", "run.trials (9000 recorded, 8000 given)"],
                "refused",
            );
            // The hint, exactly as printed.
            let argv = printed_hint(&stopped);
            let (code, err) =
                Proc::spawn(&argv.iter().map(std::ffi::OsStr::new).collect::<Vec<_>>(), h.stderr()).wait();
            assert_eq!(code, Some(0), "{argv:?}: {err}");
        } else {
            let (code, err) = Proc::spawn(&["sweep".as_ref(), "--resume".as_ref(), dir.as_os_str()], h.stderr()).wait();
            assert_eq!(code, Some(0), "{err}");
        }
        same(&dir, &format!("resume {k}"));
    }
}

/// Finding 1: `report` checks the final tables against `tables.sha256` (once, as it reads
/// them): a flipped byte, or a table copied from a sweep of another seed, is a one-line error
/// naming the file and the resume that repairs it; the resume repairs it, then `report` works.
#[test]
fn report_refuses_a_damaged_or_foreign_table() {
    let h = Harness::new();
    let other = h.tmp.path().join("seed-8");
    let spec8 = h.tmp.path().join("seed8.toml");
    std::fs::write(&spec8, SPEC.replace("seed = 11", "seed = 8")).unwrap();
    let (code, err) = Proc::spawn(
        &["sweep".as_ref(), spec8.as_os_str(), "--out".as_ref(), other.as_os_str(), "--quiet".as_ref()],
        h.stderr(),
    )
    .wait();
    assert_eq!(code, Some(0), "{err}");
    for (k, t) in ["points", "runs", "curve_summary", "curves", "snapshots", "bindings"].iter().enumerate() {
        for foreign in [false, true] {
            let dir = h.copy(&format!("report-{k}-{foreign}"));
            let f = dir.join(format!("{t}.parquet"));
            if foreign {
                std::fs::copy(other.join(format!("{t}.parquet")), &f).unwrap();
            } else {
                let mut bytes = std::fs::read(&f).unwrap();
                let at = bytes.len() / 2;
                bytes[at] ^= 0x10;
                std::fs::write(&f, &bytes).unwrap();
            }
            let (code, err) = h.report(&dir).wait();
            assert_ne!(code, Some(0), "report read a {} {t}.parquet", if foreign { "foreign" } else { "flipped" });
            assert_one_line_error(&err, &[&f.display().to_string(), "--resume"], "damaged table in report");
            assert!(!dir.join("REPORT.md").exists(), "report wrote REPORT.md from a damaged table");
            assert!(h.resume_recovers(&dir, "damaged table"));
            let (code, err) = h.report(&dir).wait();
            assert_eq!(code, Some(0), "{err}");
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}

/// Finding 2: a folder written with seals never counts as written before them. (a) A
/// `tables.sha256` deleted or made non-UTF-8 beside a changed table: neither `sweep` nor `report`
/// takes the table; `--resume` rebuilds the reference tables. (b) A `chunk.toml` cut before its
/// `[sha256]` section beside a flipped runs part: `merge` refuses it, `--resume` recomputes it.
#[test]
fn a_missing_seal_is_damage_not_an_old_folder() {
    let h = Harness::new();
    for (k, how) in ["delete", "non-utf8"].iter().enumerate() {
        let dir = h.copy(&format!("sums-{k}"));
        let sums = dir.join("tables.sha256");
        if *how == "delete" {
            std::fs::remove_file(&sums).unwrap();
        } else {
            let mut bytes = std::fs::read(&sums).unwrap();
            bytes[3] = 0xff;
            std::fs::write(&sums, &bytes).unwrap();
        }
        let f = dir.join("points.parquet");
        let mut bytes = std::fs::read(&f).unwrap();
        let at = bytes.len() / 3;
        bytes[at] ^= 2;
        std::fs::write(&f, &bytes).unwrap();
        let (code, err) = h.sweep(&dir, &[]).wait();
        assert_ne!(code, Some(0), "{how} tables.sha256: a changed table passed as complete");
        assert_one_line_error(&err, &["tables.sha256", "--resume"], how);
        let (code, err) = h.report(&dir).wait();
        assert_ne!(code, Some(0), "{how} tables.sha256: report read the tables");
        assert_one_line_error(&err, &["tables.sha256", "--resume"], how);
        assert!(h.resume_recovers(&dir, how));
        assert!(h.tables_right(&dir), "{how}: resume did not rebuild the tables");
    }
    let dir = h.copy("cut-stamp");
    let stamp = chunk(&dir, 3).join("chunk.toml");
    let text = std::fs::read_to_string(&stamp).unwrap();
    std::fs::write(&stamp, &text[..text.find("[sha256]").unwrap()]).unwrap();
    let runs = chunk(&dir, 3).join("runs.parquet");
    let mut bytes = std::fs::read(&runs).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 1;
    std::fs::write(&runs, &bytes).unwrap();
    let (code, err) = h.merge(&dir).wait();
    assert_ne!(code, Some(0), "a chunk.toml without [sha256] was merged");
    assert_one_line_error(&err, &[&stamp.display().to_string(), "[sha256]"], "cut chunk.toml");
    assert!(h.resume_recovers(&dir, "cut chunk.toml"));
    assert!(h.tables_right(&dir));
}

/// Makes a FIFO at `path` (replacing what is there).
fn fifo(path: &Path) {
    let _ = std::fs::remove_file(path);
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) reads the NUL-terminated path only.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo {}", path.display());
}

/// Finding 3: a FIFO or a `/dev/zero` symlink in place of a part, a seal, a table or the
/// manifest is refused at once (never read, never waited on) by `merge`, `report` and
/// `--resume`, which repairs the folder; `sweep /dev/zero` and a FIFO spec fail at once.
#[test]
fn a_fifo_or_device_is_refused_at_once() {
    let h = Harness::new();
    let targets = ["parts/c000002/runs.parquet", "parts/c000004/chunk.toml", "points.parquet", "tables.sha256"];
    for (k, t) in targets.iter().enumerate() {
        for dev in [false, true] {
            let dir = h.copy(&format!("fifo-{k}-{dev}"));
            let f = dir.join(t);
            if dev {
                std::fs::remove_file(&f).unwrap();
                std::os::unix::fs::symlink("/dev/zero", &f).unwrap();
            } else {
                fifo(&f);
            }
            let what = format!("{} in place of {t}", if dev { "/dev/zero" } else { "a FIFO" });
            let started = Instant::now();
            for p in [h.merge(&dir), h.report(&dir)] {
                let (code, err) = p.wait();
                if code != Some(0) {
                    assert_one_line_error(&err, &[&dir.display().to_string()], &what);
                }
            }
            assert!(h.resume_recovers(&dir, &what));
            assert!(h.tables_right(&dir), "{what}");
            assert!(started.elapsed() < Duration::from_secs(60), "{what}: took {:?}", started.elapsed());
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
    let spec_fifo = h.tmp.path().join("spec.fifo");
    fifo(&spec_fifo);
    for spec in [Path::new("/dev/zero"), spec_fifo.as_path()] {
        let started = Instant::now();
        let out = h.tmp.path().join("never");
        let (code, err) =
            Proc::spawn(&["sweep".as_ref(), spec.as_os_str(), "--out".as_ref(), out.as_os_str()], h.stderr()).wait();
        assert_ne!(code, Some(0));
        assert_one_line_error(&err, &[&spec.display().to_string(), "not a regular file"], "special spec");
        assert!(started.elapsed() < Duration::from_secs(5), "sweep {} took {:?}", spec.display(), started.elapsed());
        assert!(!out.exists(), "a refused spec left {}", out.display());
    }
}

/// Every file under `dir` with its bytes (symlinks as their targets' names).
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let t = std::fs::symlink_metadata(&p).unwrap().file_type();
        if t.is_symlink() {
            v.push((p.clone(), std::fs::read_link(&p).unwrap().into_os_string().into_encoded_bytes()));
        } else if t.is_dir() {
            v.extend(snapshot(&p));
        } else if t.is_file() {
            v.push((p.clone(), std::fs::read(&p).unwrap()));
        }
    }
    v.sort();
    v
}

/// Finding 4: a `parts/` that is a symlink to another sweep's is refused by `--resume` and
/// `merge`, and the other sweep is left exactly as it was.
#[test]
fn a_resume_never_touches_another_folder() {
    let h = Harness::new();
    let victim = h.copy("victim");
    let spec8 = h.tmp.path().join("seed8.toml");
    std::fs::write(&spec8, SPEC.replace("seed = 11", "seed = 8")).unwrap();
    let before = snapshot(&victim);
    let dir = h.tmp.path().join("linked");
    let (code, err) = Proc::spawn(
        &["sweep".as_ref(), spec8.as_os_str(), "--out".as_ref(), dir.as_os_str(), "--quiet".as_ref()],
        h.stderr(),
    )
    .wait();
    assert_eq!(code, Some(0), "{err}");
    std::fs::remove_dir_all(dir.join("parts")).unwrap();
    std::os::unix::fs::symlink(victim.join("parts"), dir.join("parts")).unwrap();
    for p in [
        Proc::spawn(
            &["sweep".as_ref(), spec8.as_os_str(), "--out".as_ref(), dir.as_os_str(), "--resume".as_ref()],
            h.stderr(),
        ),
        h.merge(&dir),
    ] {
        let (code, err) = p.wait();
        assert_ne!(code, Some(0), "a resume through a symlinked parts/ succeeded: {err}");
        assert_one_line_error(&err, &["parts", "leads out of"], "symlinked parts/");
    }
    assert!(snapshot(&victim) == before, "the other sweep's folder changed");
}

/// Finding 5: any edit of the manifest (here `eta`, which the merge does not check) is found
/// by `report`, `merge` and `sweep`; `--resume` with the same spec rewrites it (and never says to
/// rerun itself); `--resume` with another spec is refused and changes nothing.
#[test]
fn an_edited_manifest_is_found_and_rewritten() {
    let h = Harness::new();
    for (k, (from, to)) in
        [("eta = 0.1", "eta = 0.2"), ("snapshot_replicates = 2", "snapshot_replicates = 1")].iter().enumerate()
    {
        let dir = h.copy(&format!("manifest-{k}"));
        let m = dir.join("manifest.toml");
        let text = std::fs::read_to_string(&m).unwrap();
        assert!(text.contains(from), "{text}");
        std::fs::write(&m, text.replacen(from, to, 1)).unwrap();
        for p in [h.report(&dir), h.merge(&dir), h.sweep(&dir, &[])] {
            let (code, err) = p.wait();
            assert_ne!(code, Some(0), "an edited manifest ({to}) passed");
            assert_one_line_error(&err, &[&m.display().to_string(), "--resume"], "edited manifest");
        }
        let spec8 = h.tmp.path().join("other.toml");
        std::fs::write(&spec8, SPEC.replace("seed = 11", "seed = 8")).unwrap();
        let before = snapshot(&dir);
        let (code, err) = Proc::spawn(
            &["sweep".as_ref(), spec8.as_os_str(), "--out".as_ref(), dir.as_os_str(), "--resume".as_ref()],
            h.stderr(),
        )
        .wait();
        assert_ne!(code, Some(0), "another spec took over a folder with a damaged manifest");
        assert_one_line_error(&err, &["another sweep"], "resume with another spec");
        assert!(!err.contains("rerun"), "{err}");
        assert!(snapshot(&dir) == before, "a refused resume changed the folder");
        let (code, err) = h.sweep(&dir, &["--resume"]).wait();
        assert_eq!(code, Some(0), "{err}");
        assert!(err.contains("rewrote it"), "{err}");
        assert!(h.tables_right(&dir));
        assert_eq!(std::fs::read(&m).unwrap(), std::fs::read(h.reference.join("manifest.toml")).unwrap());
        let (code, err) = h.report(&dir).wait();
        assert_eq!(code, Some(0), "{err}");
    }
    // A deleted manifest: `--resume` with the same spec writes it again.
    let dir = h.copy("manifest-deleted");
    std::fs::remove_file(dir.join("manifest.toml")).unwrap();
    let (code, err) = h.sweep(&dir, &["--resume"]).wait();
    assert_eq!(code, Some(0), "{err}");
    assert!(h.tables_right(&dir));
    assert_eq!(
        std::fs::read(dir.join("manifest.toml")).unwrap(),
        std::fs::read(h.reference.join("manifest.toml")).unwrap()
    );
}

/// The faults of the property test below.
const FAULTS: [&str; 5] = ["flip", "cut", "delete", "swap", "fifo"];

/// Every regular file of `dir` (recursively), sorted.
fn files_of(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = snapshot(dir).into_iter().map(|(p, _)| p).filter(|p| p.is_file()).collect();
    v.sort();
    v
}

/// Applies fault `kind` to a file of `dir` that `rng` picks; returns what it did.
fn apply_fault(dir: &Path, kind: &str, rng: &mut Lcg) -> String {
    let files = files_of(dir);
    if files.is_empty() {
        return format!("{kind}: no file left");
    }
    let f = &files[rng.below(files.len() as u64) as usize];
    let rel = f.strip_prefix(dir).unwrap().display().to_string();
    let mut bytes = std::fs::read(f).unwrap();
    match kind {
        "flip" if !bytes.is_empty() => {
            let at = rng.below(bytes.len() as u64) as usize;
            let bit = rng.below(8);
            bytes[at] ^= 1 << bit;
            std::fs::write(f, &bytes).unwrap();
            format!("flip bit {bit} of byte {at} of {rel}")
        }
        "cut" => {
            let at = rng.below(bytes.len().max(1) as u64) as usize;
            std::fs::write(f, &bytes[..at.min(bytes.len())]).unwrap();
            format!("cut {rel} to {at} bytes")
        }
        "delete" => {
            std::fs::remove_file(f).unwrap();
            format!("delete {rel}")
        }
        "swap" => {
            // With a file of the same name elsewhere when there is one (a part of another chunk),
            // else with any other file.
            let name = f.file_name().unwrap();
            let same: Vec<&PathBuf> = files.iter().filter(|g| *g != f && g.file_name() == Some(name)).collect();
            let pool: Vec<&PathBuf> = if same.is_empty() { files.iter().filter(|g| *g != f).collect() } else { same };
            let Some(g) = pool.get(rng.below(pool.len().max(1) as u64) as usize) else {
                return format!("swap: no other file than {rel}");
            };
            let other = std::fs::read(g).unwrap();
            std::fs::write(f, &other).unwrap();
            std::fs::write(g, &bytes).unwrap();
            format!("swap {rel} with {}", g.strip_prefix(dir).unwrap().display())
        }
        "fifo" => {
            fifo(f);
            format!("FIFO in place of {rel}")
        }
        _ => format!("{kind}: {rel} is empty"),
    }
}

/// Item 7 of issue 28: two random faults at once (flip, cut, delete, swap, FIFO; seeded) on a
/// finished small folder, then `report`, `merge`, `sweep` and `sweep --resume` in turn: each
/// either gives the reference tables (and, for `report`, reads an intact manifest) or refuses
/// with one line; none hangs, and nothing outside the folder changes. `FAULT_CASES=N` runs N
/// cases (24 by default) and prints the counts by fault and outcome.
#[test]
fn two_faults_at_once_give_the_right_tables_or_one_line() {
    let cases: u64 = std::env::var("FAULT_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(24);
    let seed: u64 = std::env::var("FAULT_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(28);
    let h = Harness::new();
    let outside = snapshot(&h.reference);
    let mut rng = Lcg(seed);
    // By fault kind (each fault of a case counts once): [right, refused] over all commands.
    let mut by_fault: std::collections::BTreeMap<&str, [u64; 2]> = Default::default();
    let (mut right, mut refused, mut wrong, mut bad_errors, mut repaired) = (0u64, 0u64, Vec::new(), Vec::new(), 0u64);
    let started = Instant::now();
    for k in 0..cases {
        let dir = h.copy(&format!("two-{k}"));
        let kinds = [FAULTS[rng.below(5) as usize], FAULTS[rng.below(5) as usize]];
        let did: Vec<String> = kinds.iter().map(|kind| apply_fault(&dir, kind, &mut rng)).collect();
        let what = format!("case {k}: {}", did.join("; "));
        let good_manifest = std::fs::read(h.reference.join("manifest.toml")).unwrap();
        for (cmd, p) in [("report", 0), ("merge", 1), ("sweep", 2), ("resume", 3)] {
            let proc = match p {
                0 => h.report(&dir),
                1 => h.merge(&dir),
                2 => h.sweep(&dir, &[]),
                _ => h.sweep(&dir, &["--resume"]),
            };
            let (code, err) = proc.wait();
            let ok_manifest = read_plain(&dir.join("manifest.toml")) == Some(good_manifest.clone());
            if code == Some(0) {
                if h.tables_right(&dir) && (cmd != "report" || ok_manifest) {
                    right += 1;
                    repaired += u64::from(cmd == "resume");
                    for kind in kinds {
                        by_fault.entry(kind).or_default()[0] += 1;
                    }
                } else {
                    wrong.push(format!("{what}: `{cmd}` exit 0 with wrong tables\n{err}"));
                }
            } else {
                let errors: Vec<&str> = err.lines().filter(|l| !l.starts_with("note: ")).collect();
                if errors.len() == 1 && errors[0].starts_with("error: ") {
                    refused += 1;
                    for kind in kinds {
                        by_fault.entry(kind).or_default()[1] += 1;
                    }
                } else {
                    bad_errors.push(format!("{what}: `{cmd}` exit {code:?} without one error line:\n{err}"));
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
    let changed_outside = snapshot(&h.reference) != outside;
    eprintln!(
        "{cases} cases of two faults (seed {seed}), 4 commands each, {:.0} s: {right} right tables, {refused} refused with one line, {} wrong, {} errors not one line, 0 hangs (a hang fails the test), {} changes outside the folder; --resume repaired {repaired} of {cases}",
        started.elapsed().as_secs_f64(),
        wrong.len(),
        bad_errors.len(),
        u8::from(changed_outside)
    );
    for (kind, [r, f]) in &by_fault {
        eprintln!("  {kind:>6}: {r} right, {f} refused");
    }
    assert!(wrong.is_empty(), "silent wrong answers:\n{}", wrong.join("\n"));
    assert!(bad_errors.is_empty(), "errors that are not one line:\n{}", bad_errors.join("\n"));
    assert!(!changed_outside, "a command changed the reference folder beside the damaged one");
}

/// The entries of `dir` and `dir/parts` a process leaves only while it runs: temporaries
/// (`.NAME.tmpPID`, `.tmp-cNNNNNN-PID`) and the lock.
fn leftovers(dir: &Path) -> Vec<String> {
    [dir.to_path_buf(), dir.join("parts")]
        .iter()
        .flat_map(|d| std::fs::read_dir(d).into_iter().flatten().flatten())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n == "lock")
        .collect()
}

/// Finding 6: SIGHUP and SIGQUIT end a sweep as SIGINT and SIGTERM do (129, 131, one line
/// saying how to resume); a first SIGINT during the event-table build ends it within a second;
/// `merge` stopped by SIGINT or SIGTERM exits 130 or 143 with one line. No temporary nor lock is
/// left, and the resume gives the reference tables.
#[test]
fn every_signal_ends_every_command_with_its_code_and_a_line() {
    let h = Harness::new();
    for (k, (sig, status)) in [(libc::SIGHUP, 129), (libc::SIGQUIT, 131)].into_iter().enumerate() {
        let dir = h.tmp.path().join(format!("hup-{k}"));
        let p = h.sweep(&dir, &["--threads", "1"]);
        wait_for_a_chunk(&dir);
        p.signal(sig);
        let (code, err) = p.wait();
        if code != Some(0) {
            assert_eq!(code, Some(status), "{err}");
            assert_one_line_error(&err, &["--resume", &dir.display().to_string()], "SIGHUP/SIGQUIT");
        }
        assert!(leftovers(&dir).is_empty(), "left {:?}", leftovers(&dir));
        assert!(h.resume_recovers(&dir, &format!("signal {sig}")));
    }
    // The table build of a body with 10^8 quadrature points a node takes many seconds.
    let dir = h.tmp.path().join("table-build");
    let p = h.sweep(&dir, &["--set", "body.resolution=100000000"]);
    std::thread::sleep(Duration::from_millis(700));
    let sent = Instant::now();
    p.signal(libc::SIGINT);
    let (code, err) = p.wait();
    let took = sent.elapsed();
    assert_eq!(code, Some(130), "{err}");
    assert!(took < Duration::from_secs(1), "the table build went on for {took:?} after SIGINT");
    assert_one_line_error(&err, &["SIGINT", "--resume"], "table build");
    assert!(leftovers(&dir).is_empty(), "left {:?}", leftovers(&dir));
    for (k, (sig, status)) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)].into_iter().enumerate() {
        let mut stopped = 0;
        for (j, delay) in [0.02, 0.05, 0.1].into_iter().enumerate() {
            let dir = h.copy(&format!("merge-sig-{k}-{j}"));
            for t in TABLES {
                std::fs::remove_file(dir.join(format!("{t}.parquet"))).unwrap();
            }
            let p = h.merge(&dir);
            std::thread::sleep(Duration::from_secs_f64(delay));
            p.signal(sig);
            let (code, err) = p.wait();
            if code != Some(0) {
                stopped += 1;
                assert_eq!(code, Some(status), "{err}");
                assert_one_line_error(&err, &["stopped by", &dir.display().to_string()], "merge signal");
            }
            assert!(leftovers(&dir).is_empty(), "left {:?}", leftovers(&dir));
            assert!(h.resume_recovers(&dir, "merge stopped"));
        }
        eprintln!("signal {sig}: {stopped} of 3 merges stopped before they finished");
    }
}
