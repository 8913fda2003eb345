//! Where a run's events come from. From the event table, trials without an event cost nothing:
//! the gap to the next event is geometric in the per-trial event probability, and the event is
//! drawn from an alias table. The per-trial path is kept for `no_occlusion = "decay"` (which
//! acts on touches without occlusion) and for direct mode, which evaluates the geometry on
//! every trial.

use crate::body::{Body, EventTable};
use rand::Rng;
use rand::distr::Distribution;
use rand_distr::Geometric;
use rand_distr::weighted::WeightedAliasIndex;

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
    alias: Option<WeightedAliasIndex<f64>>,
    gap: Option<Geometric>,
    trials: Vec<Trial>,
    trial_alias: WeightedAliasIndex<f64>,
}

impl TableSampler {
    pub fn new(table: &EventTable) -> Self {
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
        let alias = (!events.is_empty()).then(|| WeightedAliasIndex::new(weights).expect("positive event weights"));
        let gap = (p_event > 0.0).then(|| Geometric::new(p_event.min(1.0)).expect("probability in (0, 1]"));
        let trial_alias = WeightedAliasIndex::new(trial_weights).expect("a table with positive mass");
        Self { events, alias, gap, trials, trial_alias }
    }

    /// The number of trials up to and including the next event (at least 1), or `None` when the
    /// table has no events.
    #[inline]
    pub fn next_gap<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<u64> {
        self.gap.as_ref().map(|g| g.sample(rng).saturating_add(1))
    }

    /// An event, given that the trial has one.
    #[inline]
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
