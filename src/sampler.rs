//! Where a run's events come from. From the event table, trials without an event cost nothing:
//! the gap to the next event is geometric in the per-trial event probability, and the event is
//! drawn with it from one alias table over (gap, event) pairs (see [`TableSampler::next_event`]),
//! or, for tables too large for that, the gap as the floor of an exponential and the event from
//! its own alias table. The per-trial path is kept for
//! `no_occlusion = "decay"` (which acts on touches without occlusion) and for direct mode, which
//! evaluates the geometry on every trial.

use crate::body::{Body, EventTable, Truth};
use crate::support::Support;
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::Exp1;
use std::sync::Arc;

/// Walker's alias table (built by Vose's method) drawn with one 64-bit number and no branch:
/// its high part times n picks the bucket, the low 64 bits of that product (uniform within the
/// bucket, up to n / 2^64) decide between the bucket's own outcome and its alias. Each bucket
/// holds its threshold and both outcomes (64-bit payloads: an index, or a packed outcome), so a
/// draw reads one bucket and selects with a mask, not a jump: the coin is random, so a branch on
/// it mispredicts. rand_distr's `WeightedAliasIndex` draws two numbers and branches on the coin.
/// The probabilities are exact up to n / 2^64.
#[derive(Debug, Clone)]
pub(crate) struct AliasTable {
    buckets: Vec<Bucket>,
}

/// One bucket of an [`AliasTable`]: keep `own` when the coin falls below `keep` (out of 2^64),
/// else take `alias`.
#[derive(Debug, Clone, Copy)]
struct Bucket {
    keep: u64,
    own: u64,
    alias: u64,
}

impl AliasTable {
    /// The table of `weights` (finite, >= 0, not all 0) drawing indices, or `None`.
    pub(crate) fn new(weights: &[f64]) -> Option<Self> {
        let payloads: Vec<u64> = (0..weights.len() as u64).collect();
        Self::with_payloads(weights, &payloads)
    }

    /// The table of `weights` drawing `payloads[k]` with weight `weights[k]`, or `None` (see
    /// [`AliasTable::new`]; both of the same length).
    pub(crate) fn with_payloads(weights: &[f64], payloads: &[u64]) -> Option<Self> {
        let n = weights.len();
        let total: f64 = weights.iter().sum();
        if n == 0
            || n != payloads.len()
            || n > u32::MAX as usize
            || !(total > 0.0 && total.is_finite())
            || weights.iter().any(|w| !(*w >= 0.0))
        {
            return None;
        }
        // Vose: scaled weights below 1 are topped up by one above 1, which keeps the rest.
        let mut p: Vec<f64> = weights.iter().map(|w| w * n as f64 / total).collect();
        let mut alias: Vec<usize> = (0..n).collect();
        let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&k| p[k] < 1.0);
        while let (Some(&s), Some(&l)) = (small.last(), large.last()) {
            small.pop();
            alias[s] = l;
            p[l] -= 1.0 - p[s];
            if p[l] < 1.0 {
                large.pop();
                small.push(l);
            }
        }
        // What is left is full (1 up to rounding): it keeps itself.
        for k in small.into_iter().chain(large) {
            p[k] = 1.0;
            alias[k] = k;
        }
        // 2^64 p, saturating: a full bucket keeps itself whatever the coin.
        let bucket = |k: usize| Bucket {
            keep: (p[k] * 18_446_744_073_709_551_616.0) as u64,
            own: payloads[k],
            alias: payloads[alias[k]],
        };
        Some(AliasTable { buckets: (0..n).map(bucket).collect() })
    }

    /// An index drawn with its weight (a table of [`AliasTable::new`]).
    #[inline(always)]
    pub(crate) fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> usize {
        self.draw(rng) as usize
    }

    /// A payload drawn with its weight.
    #[inline(always)]
    pub(crate) fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> u64 {
        let m = rng.next_u64() as u128 * self.buckets.len() as u128;
        // k < n: the high part of u * n for u < 2^64.
        let (k, low) = ((m >> 64) as usize, m as u64);
        let b = self.buckets[k];
        // All ones where the coin takes the alias: a select, not a branch.
        let alias = ((low >= b.keep) as u64).wrapping_neg();
        b.own ^ ((b.own ^ b.alias) & alias)
    }
}

/// The most outcomes of a [`JointTable`] (24 bytes each, so that it stays in the L1 cache).
pub(crate) const JOINT_MAX_OUTCOMES: usize = 1024;

/// The gap to the next event and the event in one draw: an alias table over the pairs (g, e)
/// with g = 1..=k, of probability P(gap = g) P(e) = (1 - p)^(g - 1) p_e, and one more outcome,
/// of probability (1 - p)^k, for a gap beyond k. A geometric gap has no memory, so after that
/// outcome the rest of the gap and the event are drawn again the same way. `k` is as large as
/// [`JOINT_MAX_OUTCOMES`] allows, up to the least with (1 - p)^k <= 1/64; the table is only
/// used when (1 - p)^k <= 1/16, so that at most 1 draw in 16 is such a miss. An outcome is packed
/// in 64 bits: the gap in the low 32 (0: beyond k), then i and j in 16 bits each.
#[derive(Debug, Clone)]
struct JointTable {
    alias: AliasTable,
    k: u64,
}

impl JointTable {
    /// The table of events `events` with weights `weights` (their sum p_event in (0, 1]), where
    /// one fits (see [`JointTable`]).
    fn new(events: &[(u32, u32)], weights: &[f64]) -> Option<Self> {
        let p_event: f64 = weights.iter().sum();
        let q = (1.0 - p_event).max(0.0);
        // k and (1 - p)^k by repeated multiplication, with no libm (the same on every machine).
        let most = ((JOINT_MAX_OUTCOMES - 1) / events.len().max(1)) as u64;
        let (mut k, mut miss) = (0u64, 1.0);
        while k < most && miss > 1.0 / 64.0 {
            k += 1;
            miss *= q;
        }
        if k == 0 || miss > 1.0 / 16.0 || events.iter().any(|&(i, j)| i > u16::MAX as u32 || j > u16::MAX as u32) {
            return None;
        }
        let (mut payloads, mut w) = (Vec::new(), Vec::new());
        // (1 - p)^(g - 1), by repeated multiplication (the same bits on every machine).
        let mut none_before = 1.0;
        for gap in 1..=k {
            for (&(i, j), &p) in events.iter().zip(weights) {
                payloads.push(gap | (i as u64) << 32 | (j as u64) << 48);
                w.push(none_before * p);
            }
            none_before *= q;
        }
        payloads.push(0);
        w.push(none_before);
        Some(JointTable { alias: AliasTable::with_payloads(&w, &payloads)?, k })
    }

    #[inline(always)]
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> (u64, (usize, usize)) {
        let mut skipped = 0u64;
        loop {
            let o = self.alias.draw(rng);
            let gap = o & 0xffff_ffff;
            if gap != 0 {
                return (skipped + gap, ((o >> 32) as u16 as usize, (o >> 48) as usize));
            }
            skipped = skipped.saturating_add(self.k);
        }
    }
}

/// One trial's outcome: a touch at `t`, and the detected occlusion, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Trial {
    pub(crate) t: u32,
    pub(crate) o: Option<u32>,
}

/// Events drawn from an event table.
#[derive(Debug, Clone)]
pub struct TableSampler {
    events: Vec<(u32, u32)>,
    alias: Option<AliasTable>,
    /// Gap and event in one draw, where the table is small enough.
    joint: Option<JointTable>,
    /// 1 / -ln(1 - p_event): a unit exponential times this, rounded down, is the geometric
    /// number of trials without an event before the next one. `None`: no events; `Some(0)`: every
    /// trial has one.
    gap_scale: Option<f64>,
    trials: Vec<Trial>,
    trial_alias: AliasTable,
    /// The touches of trials without an event, by their weights `p_none` (`None`: every trial
    /// has an event); only a written log of a run draws them (see [`TableSampler::idle_trial`]).
    idle: Option<(Vec<u32>, AliasTable)>,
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
        let joint = if events.is_empty() { None } else { JointTable::new(&events, &weights) };
        let trial_alias = AliasTable::new(&trial_weights).expect("a table with positive mass");
        let (idle_nodes, idle_weights): (Vec<u32>, Vec<f64>) =
            (0..table.nt).filter(|&i| table.p_none[i] > 0.0).map(|i| (i as u32, table.p_none[i])).unzip();
        let idle = AliasTable::new(&idle_weights).map(|a| (idle_nodes, a));
        let support = Arc::new(Support::new(table, truth));
        Self { events, alias, joint, gap_scale, trials, trial_alias, idle, support }
    }

    /// A trial without an event (a touch, no occlusion detected), its touch drawn given that
    /// the trial has no event. The gaps between events skip these trials; a written log of a
    /// run fills them in with this (a learner does nothing on them unless it decays, which
    /// draws every trial whole). `None` when every trial has an event.
    pub(crate) fn idle_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<Trial> {
        self.idle.as_ref().map(|(nodes, alias)| Trial { t: nodes[alias.sample(rng)], o: None })
    }

    /// Whether [`TableSampler::next_event`] draws the gap and the event together (see
    /// [`JOINT_MAX_OUTCOMES`]).
    #[cfg(test)]
    pub(crate) fn draws_jointly(&self) -> bool {
        self.joint.is_some()
    }

    /// The number of trials up to and including the next event (at least 1), and that event;
    /// `None` when the table has no events. One draw from the joint table of (gap, event) where
    /// there is one, else [`TableSampler::next_gap`] and then [`TableSampler::event`].
    #[inline(always)]
    pub fn next_event<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<(u64, (usize, usize))> {
        match &self.joint {
            Some(joint) => Some(joint.sample(rng)),
            None => self.next_gap(rng).map(|g| (g, self.event(rng))),
        }
    }

    /// The pairs that can be events, laid out for the learner's step.
    pub(crate) fn support(&self) -> &Arc<Support> {
        &self.support
    }

    /// The number of trials up to and including the next event (at least 1), or `None` when the
    /// table has no events.
    #[inline(always)]
    pub(crate) fn next_gap<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<u64> {
        self.gap_scale.map(|s| {
            let e: f64 = Exp1.sample(rng);
            // e * s >= 0, so `as` (truncation) is the floor; it saturates, so a gap beyond u64
            // (p_event ~ 0) is simply "never".
            ((e * s) as u64).saturating_add(1)
        })
    }

    /// An event, given that the trial has one.
    #[inline(always)]
    pub(crate) fn event<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, usize) {
        let (i, j) = self.events[self.alias.as_ref().expect("table has events").sample(rng)];
        (i as usize, j as usize)
    }

    /// One whole trial, with or without an occlusion.
    #[inline]
    pub(crate) fn trial<R: Rng + ?Sized>(&self, rng: &mut R) -> Trial {
        self.trials[self.trial_alias.sample(rng)]
    }
}

/// A run's source of trials.
#[derive(Debug, Clone)]
pub enum EventSource {
    Table(TableSampler),
    /// Continuous postures sampled and evaluated on the geometry on every trial, with the
    /// body's interference drawn on top (see [`crate::body::interference`]).
    Direct(Body),
    /// Recorded trials (a robot's event log), one per trial of the run: its trial `k` is the
    /// log's `k`-th entry. A run longer than the log has no events after it.
    Log(Vec<Trial>),
}

impl EventSource {
    /// Trial `index` (0-based) of a run, taken trial by trial (the slow path): drawn, or read
    /// from the log (`None` past its end).
    #[inline]
    pub(crate) fn trial<R: Rng + ?Sized>(&self, index: u64, rng: &mut R) -> Option<Trial> {
        match self {
            EventSource::Table(s) => Some(s.trial(rng)),
            EventSource::Direct(b) => {
                let (i, j) = b.sample_trial(rng);
                Some(Trial { t: i as u32, o: j.map(|j| j as u32) })
            }
            EventSource::Log(trials) => usize::try_from(index).ok().and_then(|k| trials.get(k)).copied(),
        }
    }

    /// Whether the source gives its trials one at a time (a log, or direct mode), rather than
    /// the gaps between events.
    pub(crate) fn per_trial(&self) -> bool {
        !matches!(self, EventSource::Table(_))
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

    /// The gap is geometric: P(gap = k) = (1 - p)^(k - 1) p, with mean 1 / p, drawn alone
    /// ([`TableSampler::next_gap`]) or with its event from the joint table.
    #[test]
    fn gaps_are_geometric_in_the_event_probability() {
        for (p, joint) in [0.03, 0.3, 0.9].into_iter().flat_map(|p| [(p, false), (p, true)]) {
            let table = EventTable { nt: 1, no: 1, p: vec![p], p_none: vec![1.0 - p] };
            let s = TableSampler::new(&table, &Truth::from_pairs(1, 1, [(0, 0)]));
            assert!(s.draws_jointly(), "a one-event table fits a joint table");
            let mut rng = crate::run::event_rng(9);
            let n = 400_000;
            let gap = |rng: &mut _| if joint { s.next_event(rng).unwrap().0 } else { s.next_gap(rng).unwrap() };
            let gaps: Vec<u64> = (0..n).map(|_| gap(&mut rng)).collect();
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

    /// The joint table draws the event independently of the gap, with its share of the event
    /// probability, both within the table's gaps and beyond them (after a miss); a table too
    /// large for one draws the gap and the event apart.
    #[test]
    fn joint_draws_give_each_event_its_share_at_any_gap() {
        let w = [0.02, 0.13, 0.05];
        let p: f64 = w.iter().sum();
        let table = EventTable { nt: 3, no: 1, p: w.to_vec(), p_none: vec![(1.0 - p) / 3.0; 3] };
        let s = TableSampler::new(&table, &Truth::from_pairs(3, 1, [(0, 0)]));
        assert!(s.draws_jointly());
        let k = s.joint.as_ref().unwrap().k;
        let mut rng = crate::run::event_rng(5);
        let n = 1_000_000;
        // Per event: draws at gap 1, and beyond the table's gaps.
        let (mut first, mut beyond) = ([0u64; 3], [0u64; 3]);
        for _ in 0..n {
            let (gap, (i, j)) = s.next_event(&mut rng).unwrap();
            assert_eq!(j, 0);
            if gap == 1 {
                first[i] += 1;
            } else if gap > k {
                beyond[i] += 1;
            }
        }
        let within = |hits: &[u64; 3], what: &str| {
            let total = hits.iter().sum::<u64>() as f64;
            for (e, &h) in hits.iter().enumerate() {
                let q = w[e] / p;
                let sd = (q * (1.0 - q) / total).sqrt();
                assert!((h as f64 / total - q).abs() < 5.0 * sd, "{what}: event {e} drawn {h} of {total}, share {q}");
            }
            total
        };
        let at_one = within(&first, "gap 1");
        assert!((at_one / n as f64 - p).abs() < 5.0 * (p * (1.0 - p) / n as f64).sqrt(), "P(gap = 1) = {at_one}");
        let miss = (1.0 - p).powi(k as i32);
        let past = within(&beyond, "beyond the table's gaps");
        assert!(
            (past / n as f64 - miss).abs() < 5.0 * (miss * (1.0 - miss) / n as f64).sqrt(),
            "P(gap > {k}) = {past}"
        );
        // 400 events of p = 1e-4 each: the gaps would need a table of 400 x 1,000 outcomes.
        let sparse = EventTable { nt: 20, no: 20, p: vec![1e-4; 400], p_none: vec![(1.0 - 0.04) / 20.0; 20] };
        let s = TableSampler::new(&sparse, &Truth::from_pairs(20, 20, [(0, 0)]));
        assert!(!s.draws_jointly());
        let mean = (0..20_000).map(|_| s.next_event(&mut rng).unwrap().0).sum::<u64>() as f64 / 20_000.0;
        assert!((mean - 25.0).abs() < 5.0 * (0.96f64 / 0.0016 / 20_000.0).sqrt(), "mean gap {mean}, expected 25");
    }
}
