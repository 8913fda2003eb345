//! Where a run's events come from. From the event table, trials without an event cost nothing:
//! the gap to the next event is geometric in the per-trial event probability (the floor of an
//! exponential), and the event is drawn from an alias table. The per-trial path is kept for
//! `no_occlusion = "decay"` (which acts on touches without occlusion) and for direct mode, which
//! evaluates the geometry on every trial.

use crate::body::{Body, EventTable, Truth};
use crate::support::Support;
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::Exp1;
use std::sync::Arc;

/// Walker's alias table (built by Vose's method) drawn with one 64-bit number: its high part
/// times n picks the bucket, the low 64 bits of that product (uniform within the bucket, up to
/// n / 2^64) decide between the bucket and its alias, with no branch. rand_distr's
/// `WeightedAliasIndex` draws two numbers and branches on the coin, which made it 40% of the
/// sampling time of a slide1d event; the probabilities here are exact up to n / 2^64.
#[derive(Debug, Clone)]
pub struct AliasTable {
    /// Per bucket: keep it when the low bits fall below this (out of 2^64).
    keep: Vec<u64>,
    alias: Vec<u32>,
}

impl AliasTable {
    /// The table of `weights` (finite, >= 0, not all 0), or `None`.
    pub fn new(weights: &[f64]) -> Option<Self> {
        let n = weights.len();
        let total: f64 = weights.iter().sum();
        if n == 0
            || n > u32::MAX as usize
            || !(total > 0.0 && total.is_finite())
            || weights.iter().any(|w| !(*w >= 0.0))
        {
            return None;
        }
        // Vose: scaled weights below 1 are topped up by one above 1, which keeps the rest.
        let mut p: Vec<f64> = weights.iter().map(|w| w * n as f64 / total).collect();
        let mut alias: Vec<u32> = (0..n as u32).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&k| p[k] < 1.0);
        while let (Some(&s), Some(&l)) = (small.last(), large.last()) {
            small.pop();
            alias[s] = l as u32;
            p[l] -= 1.0 - p[s];
            if p[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // What is left is full (1 up to rounding): it keeps itself.
        for k in small.into_iter().chain(large) {
            p[k] = 1.0;
            alias[k] = k as u32;
        }
        // 2^64 p, saturating: a full bucket keeps itself whatever the coin.
        let keep = p.iter().map(|&q| (q * 18_446_744_073_709_551_616.0) as u64).collect();
        Some(AliasTable { keep, alias })
    }

    #[inline(always)]
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        let m = rng.next_u64() as u128 * self.keep.len() as u128;
        let (k, low) = ((m >> 64) as usize, m as u64);
        // k < n: the high part of u * n for u < 2^64.
        if low < self.keep[k] { k } else { self.alias[k] as usize }
    }
}

/// One trial's outcome: a touch at `t`, and the detected occlusion, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trial {
    pub t: u32,
    pub o: Option<u32>,
}

/// Events drawn from an event table.
#[derive(Debug, Clone)]
pub struct TableSampler {
    events: Vec<(u32, u32)>,
    alias: Option<AliasTable>,
    /// 1 / -ln(1 - p_event): a unit exponential times this, rounded down, is the geometric
    /// number of trials without an event before the next one. `None`: no events; `Some(0)`: every
    /// trial has one.
    gap_scale: Option<f64>,
    trials: Vec<Trial>,
    trial_alias: AliasTable,
    support: Arc<Support>,
}

impl TableSampler {
    /// The sampler of `table`, with its [`Support`] (whose lanes know `truth`, for the matching
    /// error the learner counts as it steps).
    pub fn new(table: &EventTable, truth: &Truth) -> Self {
        let mut events = Vec::new();
        let mut weights = Vec::new();
        let mut trials = Vec::new();
        let mut trial_weights = Vec::new();
        for i in 0..table.nt {
            for j in 0..table.no {
                let p = table.get(i, j);
                if p > 0.0 {
                    events.push((i as u32, j as u32));
                    weights.push(p);
                    trials.push(Trial { t: i as u32, o: Some(j as u32) });
                    trial_weights.push(p);
                }
            }
            if table.p_none[i] > 0.0 {
                trials.push(Trial { t: i as u32, o: None });
                trial_weights.push(table.p_none[i]);
            }
        }
        let p_event: f64 = weights.iter().sum();
        let alias = (!events.is_empty()).then(|| AliasTable::new(&weights).expect("positive event weights"));
        let gap_scale = (p_event > 0.0).then(|| if p_event >= 1.0 { 0.0 } else { -1.0 / (-p_event).ln_1p() });
        let trial_alias = AliasTable::new(&trial_weights).expect("a table with positive mass");
        Self { events, alias, gap_scale, trials, trial_alias, support: Arc::new(Support::new(table, truth)) }
    }

    /// The pairs that can be events, laid out for the learner's step.
    pub fn support(&self) -> &Arc<Support> {
        &self.support
    }

    /// The number of trials up to and including the next event (at least 1), or `None` when the
    /// table has no events.
    #[inline(always)]
    pub fn next_gap<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<u64> {
        self.gap_scale.map(|s| {
            let e: f64 = Exp1.sample(rng);
            // e * s >= 0, so `as` (truncation) is the floor; it saturates, so a gap beyond u64
            // (p_event ~ 0) is simply "never".
            ((e * s) as u64).saturating_add(1)
        })
    }

    /// An event, given that the trial has one.
    #[inline(always)]
    pub fn event<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, usize) {
        let (i, j) = self.events[self.alias.as_ref().expect("table has events").sample(rng)];
        (i as usize, j as usize)
    }

    /// One whole trial, with or without an occlusion.
    #[inline]
    pub fn trial<R: Rng + ?Sized>(&self, rng: &mut R) -> Trial {
        self.trials[self.trial_alias.sample(rng)]
    }
}

/// A run's source of trials.
#[derive(Debug, Clone)]
pub enum EventSource {
    Table(TableSampler),
    /// Continuous postures sampled and evaluated on the geometry on every trial.
    Direct(Body),
}

impl EventSource {
    /// One trial drawn per trial (the slow path).
    pub fn trial<R: Rng + ?Sized>(&self, rng: &mut R) -> Trial {
        match self {
            EventSource::Table(s) => s.trial(rng),
            EventSource::Direct(b) => {
                let (i, j) = b.sample_trial(rng);
                Trial { t: i as u32, o: j.map(|j| j as u32) }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::EventTable;

    /// The alias table draws each index with its weight's share (within 5 standard errors over
    /// 10^6 draws), never one of weight 0, and refuses tables without mass.
    #[test]
    fn alias_table_draws_each_index_with_its_weight() {
        let w = [0.5, 0.0, 3.0, 1.25, 0.01, 2.24, 0.0, 1.0];
        let t = AliasTable::new(&w).unwrap();
        let mut rng = crate::run::event_rng(3);
        let n = 1_000_000;
        let mut hits = [0u64; 8];
        for _ in 0..n {
            hits[t.sample(&mut rng)] += 1;
        }
        let total: f64 = w.iter().sum();
        for (k, (&h, &wk)) in hits.iter().zip(&w).enumerate() {
            let p = wk / total;
            let sd = (p * (1.0 - p) / n as f64).sqrt();
            assert!((h as f64 / n as f64 - p).abs() <= 5.0 * sd.max(1e-9), "index {k}: {h} of {n}, p = {p}");
            if wk == 0.0 {
                assert_eq!(h, 0, "index {k} has weight 0");
            }
        }
        assert!(AliasTable::new(&[]).is_none());
        assert!(AliasTable::new(&[0.0, 0.0]).is_none());
        assert!(AliasTable::new(&[1.0, f64::NAN]).is_none());
        assert_eq!(AliasTable::new(&[0.0, 2.0, 0.0]).unwrap().sample(&mut rng), 1);
    }

    /// The gap is geometric: P(gap = k) = (1 - p)^(k - 1) p, with mean 1 / p.
    #[test]
    fn gaps_are_geometric_in_the_event_probability() {
        for p in [0.03, 0.3, 0.9] {
            let table = EventTable { nt: 1, no: 1, p: vec![p], p_none: vec![1.0 - p] };
            let s = TableSampler::new(&table, &Truth::from_pairs(1, 1, [(0, 0)]));
            let mut rng = crate::run::event_rng(9);
            let n = 400_000;
            let gaps: Vec<u64> = (0..n).map(|_| s.next_gap(&mut rng).unwrap()).collect();
            let mean = gaps.iter().sum::<u64>() as f64 / n as f64;
            let sd_mean = ((1.0 - p) / (p * p) / n as f64).sqrt();
            assert!((mean - 1.0 / p).abs() < 5.0 * sd_mean, "p = {p}: mean gap {mean}, expected {}", 1.0 / p);
            let ones = gaps.iter().filter(|&&g| g == 1).count() as f64 / n as f64;
            let sd_one = (p * (1.0 - p) / n as f64).sqrt();
            assert!((ones - p).abs() < 5.0 * sd_one, "p = {p}: P(gap = 1) = {ones}");
            let twos = gaps.iter().filter(|&&g| g == 2).count() as f64 / n as f64;
            let q = p * (1.0 - p);
            assert!((twos - q).abs() < 5.0 * (q * (1.0 - q) / n as f64).sqrt(), "p = {p}: P(gap = 2) = {twos}");
        }
    }
}
