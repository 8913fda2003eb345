//! The planner of a map's rounds, pure and deterministic: the finest grid and its cells, the
//! class of a measured point (its Wilson interval above, below or around the level), and the
//! next round computed from the cells and the points' counts so far.

use std::collections::{BTreeMap, BTreeSet};

pub(crate) use crate::spec::map::{Grid, product};

impl Grid {
    /// The coarse grid's cells (the map's cells before any refinement).
    pub(crate) fn coarse_cells(&self) -> Vec<Cell> {
        let lows: Vec<Vec<u64>> =
            (0..self.dims()).map(|d| (0..self.steps[d] - 1).map(|k| k * self.stride(d)).collect()).collect();
        let mut cells: Vec<Cell> = product(&lows)
            .into_iter()
            .map(|lo| {
                let hi = lo.iter().enumerate().map(|(d, &l)| l + self.stride(d)).collect();
                Cell { lo, hi }
            })
            .collect();
        cells.sort();
        cells
    }
}

/// A box of the finest grid between measured corners `lo` and `hi` (coordinates per axis).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Cell {
    pub(crate) lo: Vec<u64>,
    pub(crate) hi: Vec<u64>,
}

impl Cell {
    /// Whether finest coordinates `c` lie in the closed box.
    #[cfg(test)]
    pub(crate) fn contains(&self, c: &[u64]) -> bool {
        c.iter().zip(self.lo.iter().zip(&self.hi)).all(|(&x, (&l, &h))| l <= x && x <= h)
    }

    /// The 2^d corners.
    pub(crate) fn corners(&self) -> Vec<Vec<u64>> {
        product(&self.lo.iter().zip(&self.hi).map(|(&l, &h)| vec![l, h]).collect::<Vec<_>>())
    }

    /// Whether any axis spans more than one finest step.
    pub(crate) fn splittable(&self) -> bool {
        self.lo.iter().zip(&self.hi).any(|(&l, &h)| h - l > 1)
    }

    /// Each axis's cuts after a split: `lo, mid, hi` where it spans more than one step.
    fn cuts(&self) -> Vec<Vec<u64>> {
        self.lo
            .iter()
            .zip(&self.hi)
            .map(|(&l, &h)| if h - l > 1 { vec![l, (l + h) / 2, h] } else { vec![l, h] })
            .collect()
    }

    /// The lattice points of the split (corners included).
    pub(crate) fn split_points(&self) -> Vec<Vec<u64>> {
        product(&self.cuts())
    }

    /// The sub-cells of the split.
    pub(crate) fn children(&self) -> Vec<Cell> {
        let cuts = self.cuts();
        let lows: Vec<Vec<u64>> = cuts.iter().map(|c| (0..c.len() as u64 - 1).collect()).collect();
        product(&lows)
            .into_iter()
            .map(|k| Cell {
                lo: k.iter().zip(&cuts).map(|(&i, c)| c[i as usize]).collect(),
                hi: k.iter().zip(&cuts).map(|(&i, c)| c[i as usize + 1]).collect(),
            })
            .collect()
    }
}

/// A point's runs and converged runs so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Count {
    pub(crate) runs: u64,
    pub(crate) converged: u64,
}

/// Where a point's success rate lies against the level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Class {
    Above,
    Below,
    Undecided,
}

impl Class {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Class::Above => "above",
            Class::Below => "below",
            Class::Undecided => "undecided",
        }
    }
}

/// The decision rule of a map: the level, the interval's z, and the replicates per round / cap.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Rule {
    pub(crate) level: f64,
    pub(crate) z: f64,
    pub(crate) min_replicates: u64,
    pub(crate) max_replicates: u64,
}

impl Rule {
    /// The rate and Wilson interval of a count.
    pub(crate) fn interval(&self, c: Count) -> (f64, f64, f64) {
        crate::sweep::aggregate::wilson_z(c.converged as u32, c.runs as u32, self.z)
    }

    /// Above when the interval lies above the level, below when below, else undecided.
    pub(crate) fn class(&self, c: Count) -> Class {
        let (_, lo, hi) = self.interval(c);
        if lo > self.level {
            Class::Above
        } else if hi < self.level {
            Class::Below
        } else {
            Class::Undecided
        }
    }

    /// Whether an undecided point gets no more replicates: at `max_replicates`, or, from half
    /// of them on, when its interval at `max_replicates` with the rate it has now would still
    /// hold the level (futility: the point lies on the contour, and more runs would not decide
    /// it; a sequential test's curtailment).
    pub(crate) fn settled(&self, c: Count) -> bool {
        if c.runs >= self.max_replicates {
            return true;
        }
        if c.runs == 0 || 2 * c.runs < self.max_replicates {
            return false;
        }
        let (p, _, _) = self.interval(c);
        let at_max = Count { runs: self.max_replicates, converged: (p * self.max_replicates as f64).round() as u64 };
        self.class(at_max) == Class::Undecided
    }

    /// The side of the level a cell corner is on, for the split decision: its class when
    /// decided; for an undecided point that will get more replicates, the side of its rate
    /// (the cell waits for those replicates unless another corner disagrees); `Undecided` once
    /// it is [`Rule::settled`], where the point lies on the contour.
    pub(crate) fn side(&self, c: Count) -> Class {
        match self.class(c) {
            Class::Undecided if !self.settled(c) => {
                if self.interval(c).0 >= self.level {
                    Class::Above
                } else {
                    Class::Below
                }
            }
            k => k,
        }
    }

    /// How far the rate is from the level (the trimming priority: nearest first).
    fn distance(&self, c: Count) -> f64 {
        (self.interval(c).0 - self.level).abs()
    }
}

/// What a round runs (per point: finest index and first replicate) and the cells after it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Planned {
    pub(crate) points: Vec<(u64, u64)>,
    pub(crate) cells: Vec<Cell>,
}

/// One candidate of the next round.
enum Item {
    /// More replicates for a measured, undecided point.
    More(u64),
    /// A split of cell `k`.
    Split(usize),
}

/// The next round from the current cells and counts, within `budget` runs; `None` when nothing
/// is left to do (or nothing fits).
///
/// Candidates: (a) every undecided point not yet [`Rule::settled`] gets `min_replicates` more runs;
/// (b) every splittable cell whose corners are not all on one side of the level is split at its
/// midpoints, its new points measured at `min_replicates` (see [`Rule::side`]: a corner still
/// getting replicates counts on the side of its rate, a settled undecided one on neither). When they exceed the budget, they
/// are taken nearest-to-the-level first (a split by its nearest corner; ties: replicates
/// first, then by index), skipping those that no longer fit.
pub(crate) fn next_round(
    grid: &Grid,
    rule: &Rule,
    cells: &[Cell],
    counts: &BTreeMap<u64, Count>,
    budget: u64,
) -> Option<Planned> {
    let mut items: Vec<(f64, u8, u64, Item)> = Vec::new();
    for (&f, &c) in counts {
        if rule.class(c) == Class::Undecided && !rule.settled(c) {
            items.push((rule.distance(c), 0, f, Item::More(f)));
        }
    }
    for (k, cell) in cells.iter().enumerate() {
        if !cell.splittable() {
            continue;
        }
        let corners: Vec<Count> =
            cell.corners().iter().map(|c| counts.get(&grid.index(c)).copied().unwrap_or_default()).collect();
        let sides: BTreeSet<Class> = corners.iter().map(|&c| rule.side(c)).collect();
        if sides.len() == 1 && !sides.contains(&Class::Undecided) {
            continue;
        }
        let near = corners.iter().map(|&c| rule.distance(c)).fold(f64::INFINITY, f64::min);
        items.push((near, 1, k as u64, Item::Split(k)));
    }
    items.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    take_within(grid, rule, cells, counts, items, budget)
}

/// Takes the sorted candidates that fit the budget into a round.
fn take_within(
    grid: &Grid,
    rule: &Rule,
    cells: &[Cell],
    counts: &BTreeMap<u64, Count>,
    items: Vec<(f64, u8, u64, Item)>,
    budget: u64,
) -> Option<Planned> {
    let mut points: BTreeMap<u64, u64> = BTreeMap::new();
    let mut split = vec![false; cells.len()];
    let mut spent = 0u64;
    for (_, _, _, item) in items {
        let new: Vec<(u64, u64)> = match item {
            Item::More(f) => vec![(f, counts[&f].runs)],
            Item::Split(k) => cells[k]
                .split_points()
                .iter()
                .map(|c| grid.index(c))
                .filter(|f| !counts.contains_key(f) && !points.contains_key(f))
                .map(|f| (f, 0))
                .collect(),
        };
        let cost = new.len() as u64 * rule.min_replicates;
        if spent + cost > budget {
            continue;
        }
        spent += cost;
        points.extend(new);
        if let Item::Split(k) = item {
            split[k] = true;
        }
    }
    if points.is_empty() {
        return None;
    }
    let mut next: Vec<Cell> = Vec::new();
    for (cell, s) in cells.iter().zip(&split) {
        if *s {
            next.extend(cell.children());
        } else {
            next.push(cell.clone());
        }
    }
    next.sort();
    Some(Planned { points: points.into_iter().collect(), cells: next })
}

/// The state of a map after its rounds: the cells, the counts, the runs spent, and what each
/// round should have run.
#[derive(Debug, Clone)]
pub(crate) struct State {
    pub(crate) cells: Vec<Cell>,
    pub(crate) counts: BTreeMap<u64, Count>,
    pub(crate) spent: u64,
}

impl State {
    /// The state before any round: the coarse cells, nothing measured.
    pub(crate) fn start(grid: &Grid) -> State {
        State { cells: grid.coarse_cells(), counts: BTreeMap::new(), spent: 0 }
    }

    /// Adds a round's counts per finest index.
    pub(crate) fn add(&mut self, round: &BTreeMap<u64, Count>) {
        for (&f, &c) in round {
            let e = self.counts.entry(f).or_default();
            e.runs += c.runs;
            e.converged += c.converged;
            self.spent += c.runs;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coarse_grid_nests_and_splits_cover_the_cell() {
        let g = Grid { res: 9, steps: vec![3, 5] };
        assert_eq!(g.coarse_points().len(), 15);
        assert_eq!(g.coarse_cells().len(), 8);
        let c = &g.coarse_cells()[0];
        assert_eq!((c.lo.clone(), c.hi.clone()), (vec![0, 0], vec![4, 2]));
        assert_eq!(c.split_points().len(), 9);
        let kids = c.children();
        assert_eq!(kids.len(), 4);
        for x in 0..=4 {
            for y in 0..=2 {
                assert!(kids.iter().any(|k| k.contains(&[x, y])));
            }
        }
        assert_eq!(g.coords(g.index(&[7, 3])), vec![7, 3]);
    }

    /// An undecided point stops getting replicates at max_replicates, or from half of them on
    /// when its present rate could not be decided at max_replicates; never before half.
    #[test]
    fn futile_points_settle_from_half_the_replicates_on() {
        let rule = Rule { level: 0.5, z: 1.96, min_replicates: 5, max_replicates: 50 };
        let c = |runs, converged| Count { runs, converged };
        assert!(rule.settled(c(50, 25)), "at max_replicates");
        assert!(rule.settled(c(25, 12)), "rate 0.48: undecided at 50 runs too");
        assert!(!rule.settled(c(20, 10)), "below half of max_replicates");
        assert!(!rule.settled(c(25, 8)), "rate 0.32: decided below at 50 runs");
        assert!(!rule.settled(c(0, 0)));
        // A settled undecided corner is on neither side, so its cell is split.
        assert_eq!(rule.side(c(25, 12)), Class::Undecided);
        assert_eq!(rule.side(c(20, 9)), Class::Below);
    }

    #[test]
    fn decided_agreeing_cells_are_left_and_disagreeing_ones_split() {
        let g = Grid { res: 5, steps: vec![2, 2] };
        let rule = Rule { level: 0.5, z: 1.96, min_replicates: 10, max_replicates: 20 };
        let mut s = State::start(&g);
        let mut r = BTreeMap::new();
        for (k, f) in g.coarse_points().into_iter().enumerate() {
            r.insert(f, Count { runs: 10, converged: if k == 0 { 0 } else { 10 } });
        }
        s.add(&r);
        let p = next_round(&g, &rule, &s.cells, &s.counts, 1000).unwrap();
        assert_eq!(p.points.len(), 5, "the four edge midpoints and the centre");
        assert_eq!(p.cells.len(), 4);
        assert!(next_round(&g, &rule, &s.cells, &s.counts, 40).is_none(), "no split fits in 40 runs");
        let all = BTreeMap::from_iter(g.coarse_points().into_iter().map(|f| (f, Count { runs: 10, converged: 10 })));
        assert!(next_round(&g, &rule, &g.coarse_cells(), &all, 1000).is_none());
    }
}
