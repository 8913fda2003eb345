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
                let (x, y) = (std::fs::read(&a).unwrap(), std::fs::read(&b));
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

/// SIGINT and SIGTERM: exit 130 and 143 with one line saying how to resume, and a second
/// SIGINT exits at once with 130; the resume then gives the reference tables.
#[test]
fn sigint_and_sigterm_stop_cleanly_and_resume() {
    let h = Harness::new();
    // (The last: SIGINT twice, the second of which exits at once.)
    for (k, (sig, status)) in [(libc::SIGINT, 130), (libc::SIGTERM, 143), (libc::SIGINT, 130)].into_iter().enumerate() {
        let dir = h.tmp.path().join(format!("sig-{k}"));
        let p = h.sweep(&dir, &["--threads", "1"]);
        let start = Instant::now();
        while std::fs::read_dir(dir.join("parts"))
            .map_or(0, |r| r.flatten().filter(|e| e.file_name().to_string_lossy().starts_with('c')).count())
            == 0
        {
            assert!(start.elapsed() < TIMEOUT, "no chunk finished");
            std::thread::sleep(Duration::from_millis(2));
        }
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
    let dir = h.tmp.path().join("locked");
    let first = h.sweep(&dir, &["--threads", "1"]);
    let start = Instant::now();
    while !dir.join("lock").exists() {
        assert!(start.elapsed() < TIMEOUT, "no lock");
        std::thread::sleep(Duration::from_millis(1));
    }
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
        let start = Instant::now();
        while std::fs::read_dir(dir.join("parts"))
            .map_or(0, |r| r.flatten().filter(|e| e.file_name().to_string_lossy().starts_with('c')).count())
            == 0
        {
            assert!(start.elapsed() < TIMEOUT, "no chunk finished");
            std::thread::sleep(Duration::from_millis(2));
        }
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
