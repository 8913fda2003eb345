//! What one run is asked to do, before any run exists: its length, stopping rule and thresholds
//! ([`RunPlan`]), the trials its curve records ([`CurveSchedule`], the one definition the runner
//! and the merge's checks share), and its seed from the sweep's, the point's swept values and
//! the replicate ([`point_key`], [`run_seed`]).

use crate::metrics::Thresholds;

/// What a run does: its length and its stopping rule.
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    pub trials: u64,
    /// Stop once the error has stayed 0 for this many trials.
    pub early_stop: Option<u64>,
    pub thresholds: Thresholds,
}

/// The run's sweepable keys, by spec path (also their grid axes and Parquet columns; the
/// table schema owns the names).
pub(crate) const TRIALS: &str = crate::schema::col::RUN_TRIALS;
pub(crate) const EARLY_STOP: &str = crate::schema::col::RUN_EARLY_STOP;

/// The trials of `crossanchor run` without a spec.
pub(crate) const DEFAULT_TRIALS: u64 = 4000;

/// The curve spacing of a spec without `run.curve_every`: a hundredth of the run, at least 1.
pub(crate) fn default_curve_every(trials: u64) -> u64 {
    (trials / 100).max(1)
}

/// The trials at which a run of `trials` trials records its curve: `0, every, 2 every, ...` and
/// the last trial, each once. A run that stops early records a prefix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CurveSchedule {
    every: u64,
    last: u64,
}

impl CurveSchedule {
    /// The schedule of a run of `trials` trials with a curve point every `every` (0 counts as 1).
    pub(crate) fn new(every: u64, trials: u64) -> Self {
        Self { every: every.max(1), last: trials }
    }

    /// Curve trial `n` (from 0), `None` past the last.
    pub(crate) fn nth(&self, n: u64) -> Option<u64> {
        match n.checked_sub(1) {
            None => Some(0),
            Some(m) if m.saturating_mul(self.every) >= self.last => None,
            Some(_) => Some(n.saturating_mul(self.every).min(self.last)),
        }
    }

    /// How many curve trials the whole run records.
    pub(crate) fn points(&self) -> u64 {
        self.last.div_ceil(self.every) + 1
    }
}

/// The documented seed hash: SplitMix64's finaliser, applied as
/// `seed = mix(mix(mix(spec_seed) ^ point_key) ^ replicate)`.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A run's seed from the spec seed, its point's [`point_key`] and the replicate:
/// `mix(mix(mix(spec_seed) ^ point_key) ^ replicate)`.
pub fn run_seed(spec_seed: u64, point_key: u64, replicate: u64) -> u64 {
    mix(mix(mix(spec_seed) ^ point_key) ^ replicate)
}

/// One swept value of a grid point, as [`point_key`] encodes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Swept<'a> {
    Num(f64),
    Str(&'a str),
}

/// A grid point's identity for its seeds, from its swept values alone, so that a point keeps its
/// runs when an axis grows (new values, at either end or between) or replicates are added: the
/// point's `(path, value)` pairs sorted by path, each encoded as the line `path=f64:HHHHHHHHHHHHHHHH`
/// (a number: its IEEE 754 bits, 16 lowercase hex digits) or `path=str:TEXT` (a string), every
/// line ending in `\n`; the key is the first 8 bytes of the SHA-256 of that text, little-endian.
/// A sweep without axes has one point, whose text is empty.
pub fn point_key<'a>(values: impl IntoIterator<Item = (&'a str, Swept<'a>)>) -> u64 {
    use sha2::{Digest, Sha256};
    let mut pairs: Vec<(&str, Swept)> = values.into_iter().collect();
    pairs.sort_by(|a, b| a.0.cmp(b.0));
    let mut text = String::new();
    for (path, v) in pairs {
        match v {
            Swept::Num(x) => text.push_str(&format!("{path}=f64:{:016x}\n", x.to_bits())),
            Swept::Str(s) => text.push_str(&format!("{path}=str:{s}\n")),
        }
    }
    let digest = Sha256::digest(text.as_bytes());
    u64::from_le_bytes(digest[..8].try_into().expect("SHA-256 has 32 bytes"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The schedule is 0, every, 2 every, ..., then the last trial once, and `points` counts them.
    #[test]
    fn the_curve_schedule_ends_at_the_last_trial() {
        let all = |s: CurveSchedule| (0..).map_while(|n| s.nth(n)).collect::<Vec<_>>();
        assert_eq!(all(CurveSchedule::new(40, 100)), [0, 40, 80, 100]);
        assert_eq!(all(CurveSchedule::new(50, 100)), [0, 50, 100]);
        assert_eq!(all(CurveSchedule::new(0, 3)), [0, 1, 2, 3]);
        assert_eq!(all(CurveSchedule::new(7, 0)), [0]);
        for (every, trials) in [(40, 100), (50, 100), (1, 3), (7, 0), (1000, 1), (3, u64::MAX / 2)] {
            let s = CurveSchedule::new(every, trials);
            let n = s.points();
            assert_eq!(s.nth(n - 1), Some(trials), "{every} {trials}");
            assert_eq!(s.nth(n), None, "{every} {trials}");
        }
    }

    /// The seed hash is the documented one (results/ depend on it).
    #[test]
    fn run_seeds_are_the_documented_hash() {
        assert_eq!(run_seed(1, 2, 3), mix(mix(mix(1) ^ 2) ^ 3));
        assert_ne!(run_seed(1, 0, 1), run_seed(1, 1, 0));
    }

    /// A point's key is the documented SHA-256 of its sorted, encoded values: independent of the
    /// order the values come in, and different for any changed value or path.
    #[test]
    fn point_keys_are_the_documented_hash_of_the_values() {
        use sha2::{Digest, Sha256};
        let key = point_key([("learner.sigma", Swept::Num(0.5)), ("learner.adapt", Swept::Str("none"))]);
        let text = format!("learner.adapt=str:none\nlearner.sigma=f64:{:016x}\n", 0.5f64.to_bits());
        let d = Sha256::digest(text.as_bytes());
        assert_eq!(key, u64::from_le_bytes(d[..8].try_into().unwrap()));
        assert_eq!(key, point_key([("learner.adapt", Swept::Str("none")), ("learner.sigma", Swept::Num(0.5))]));
        assert_ne!(key, point_key([("learner.sigma", Swept::Num(0.25)), ("learner.adapt", Swept::Str("none"))]));
        assert_ne!(key, point_key([("learner.eta", Swept::Num(0.5)), ("learner.adapt", Swept::Str("none"))]));
        let empty = Sha256::digest(b"");
        assert_eq!(point_key([]), u64::from_le_bytes(empty[..8].try_into().unwrap()));
    }
}
