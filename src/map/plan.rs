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

    /// The finest indices of the 2^d corners, in the order of [`Cell::corners`].
    pub(crate) fn corner_indices<'a>(&'a self, grid: &'a Grid) -> impl Iterator<Item = u64> + 'a {
        let d = self.lo.len();
        (0..1u64 << d).map(move |mask| {
            (0..d).fold(0, |acc, k| {
                let hi = mask >> (d - 1 - k) & 1 == 1;
                acc * grid.res + if hi { self.hi[k] } else { self.lo[k] }
            })
        })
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

/// An undecided point whose chance of being decided at `max_replicates` is below this is
/// [`Rule::settled`]. Chosen on a held-out map (results/bench.md, "Maps that decide"): 0.3 left
/// the fewest decidable points undecided at 10% of the dense runs of the values tried (0.05 to
/// 0.6, and the earlier rule of half of `max_replicates`).
pub(crate) const FUTILITY: f64 = 0.3;

/// The prior of a point's chance of a decision ([`Rule::decided_chance`]): Beta(`a`, `b`).
/// Jeffreys' Beta(1/2, 1/2) alone, or shifted towards its neighbours' pooled rate (see
/// [`neighbour_priors`]). It steers where runs go, never a point's class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Prior {
    pub(crate) a: f64,
    pub(crate) b: f64,
}

impl Prior {
    pub(crate) const JEFFREYS: Prior = Prior { a: 0.5, b: 0.5 };

    /// Jeffreys' prior plus `weight` pseudo-runs at the rate of `pooled`'s counts (its
    /// Jeffreys estimate `(k + 1/2) / (n + 1)`).
    pub(crate) fn towards(pooled: Count, weight: f64) -> Prior {
        let p = (pooled.converged as f64 + 0.5) / (pooled.runs as f64 + 1.0);
        Prior { a: 0.5 + weight * p, b: 0.5 + weight * (1.0 - p) }
    }
}

/// The [`Prior`] from its neighbours of each measured point that is undecided below
/// `max_replicates` (the only points whose prior matters): the measured corners of the cells it
/// is a corner of (itself left out), their runs and converged runs pooled, worth
/// `max_replicates` pseudo-runs ([`Prior::towards`]); none (Jeffreys') without a measured
/// neighbour.
///
/// The success rate varies smoothly over the grid, so a point whose neighbours lie on both sides
/// of the level (their pooled rate near it) is likely on the contour, where more runs rarely
/// decide it, and one whose neighbours lie on one side is likely decided by a few more. The
/// prior only orders and curtails a point's replicates (allocation); its class is always its own
/// runs' Wilson interval.
pub(crate) fn neighbour_priors(
    grid: &Grid,
    rule: &Rule,
    cells: &[Cell],
    counts: &BTreeMap<u64, Count>,
) -> BTreeMap<u64, Prior> {
    // (A replay plans every round again, so this runs often: a flag per finest point instead of
    // lookups, each cell's corners without allocating.)
    const MEASURED: u8 = 1;
    const OPEN: u8 = 2;
    let mut flag = vec![0u8; grid.len() as usize];
    for (&f, &c) in counts {
        let open = c.runs < rule.max_replicates && rule.class(c) == Class::Undecided;
        flag[f as usize] = MEASURED | if open { OPEN } else { 0 };
    }
    let mut near: BTreeMap<u64, BTreeSet<u64>> = BTreeMap::new();
    let mut fs: Vec<u64> = Vec::new();
    for cell in cells {
        fs.clear();
        fs.extend(cell.corner_indices(grid).filter(|&f| flag[f as usize] & MEASURED != 0));
        for &f in fs.iter().filter(|&&f| flag[f as usize] & OPEN != 0) {
            near.entry(f).or_default().extend(fs.iter().copied().filter(|&g| g != f));
        }
    }
    near.into_iter()
        .filter(|(_, gs)| !gs.is_empty())
        .map(|(f, gs)| {
            let pooled = gs.iter().fold(Count::default(), |acc, g| Count {
                runs: acc.runs + counts[g].runs,
                converged: acc.converged + counts[g].converged,
            });
            (f, Prior::towards(pooled, rule.max_replicates as f64))
        })
        .collect()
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

    /// Whether an undecided point gets no more replicates in the usual rounds: at
    /// `max_replicates`, or when the chance that its remaining runs up to `max_replicates`
    /// decide it (under `prior`) is below [`FUTILITY`] (futility, a sequential test's
    /// curtailment by predictive probability: the point lies on or near the contour). The
    /// budget's remainder may still take such a point on to `max_replicates` (see
    /// [`next_round`]).
    pub(crate) fn settled(&self, c: Count, prior: Prior) -> bool {
        if c.runs >= self.max_replicates {
            return true;
        }
        if c.runs == 0 {
            return false;
        }
        self.decided_chance(c, prior) < FUTILITY
    }

    /// The chance that the point is decided at `max_replicates`: the beta-binomial predictive
    /// of its remaining runs under the posterior Beta(k + a, n - k + b) of its `k` converged of
    /// `n` runs and the prior Beta(a, b), summed over the outcomes whose class at
    /// `max_replicates` is decided. 1 or 0 for a point at `max_replicates`.
    pub(crate) fn decided_chance(&self, c: Count, prior: Prior) -> f64 {
        // (A planner's round asks this of every cell corner, and a replay of every round:
        // each answer is computed once a thread.)
        thread_local! {
            static CHANCE: std::cell::RefCell<std::collections::HashMap<[u64; 7], f64>> = Default::default();
        }
        let key = [
            self.level.to_bits(),
            self.z.to_bits(),
            self.max_replicates,
            c.runs,
            c.converged,
            prior.a.to_bits(),
            prior.b.to_bits(),
        ];
        CHANCE.with(|m| *m.borrow_mut().entry(key).or_insert_with(|| self.predictive(c, prior)))
    }

    /// [`Rule::decided_chance`], computed.
    fn predictive(&self, c: Count, prior: Prior) -> f64 {
        let m = self.max_replicates.saturating_sub(c.runs);
        let (a, b) = (c.converged as f64 + prior.a, c.runs.saturating_sub(c.converged) as f64 + prior.b);
        let lbeta = |x: f64, y: f64| libm::lgamma(x) + libm::lgamma(y) - libm::lgamma(x + y);
        let lchoose = |n: f64, k: f64| libm::lgamma(n + 1.0) - libm::lgamma(k + 1.0) - libm::lgamma(n - k + 1.0);
        let mf = m as f64;
        (0..=m)
            .filter(|&j| {
                self.class(Count { runs: self.max_replicates, converged: c.converged + j }) != Class::Undecided
            })
            .map(|j| {
                let jf = j as f64;
                (lchoose(mf, jf) + lbeta(jf + a, mf - jf + b) - lbeta(a, b)).exp()
            })
            .sum()
    }

    /// The side of the level a cell corner is on, for the split decision: its class when
    /// decided; for an undecided point that will get more replicates, the side of its rate
    /// (the cell waits for those replicates unless another corner disagrees); `Undecided` once
    /// it is [`Rule::settled`], where the point lies on the contour.
    pub(crate) fn side(&self, c: Count, prior: Prior) -> Class {
        match self.class(c) {
            Class::Undecided if !self.settled(c, prior) => {
                if self.interval(c).0 >= self.level {
                    Class::Above
                } else {
                    Class::Below
                }
            }
            k => k,
        }
    }

    /// How far the rate is from the level (the order of splits: nearest first).
    fn distance(&self, c: Count) -> f64 {
        (self.interval(c).0 - self.level).abs()
    }

    /// How far an undecided point's interval reaches past the level on its nearer side,
    /// `min(level - lo, hi - level)`: how little it must narrow or move to leave the level, so
    /// that more replicates decide it soonest where this is smallest (the priority of the
    /// budget's remainder, see [`next_round`]).
    fn margin(&self, c: Count) -> f64 {
        let (_, lo, hi) = self.interval(c);
        (self.level - lo).min(hi - self.level)
    }
}

/// What a round runs (per point: finest index and first replicate) and the cells after it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Planned {
    pub(crate) points: Vec<(u64, u64)>,
    pub(crate) cells: Vec<Cell>,
}

/// One candidate of the next round.
#[derive(Clone, Copy)]
enum Item {
    /// More replicates for a measured, undecided point.
    More(u64),
    /// A split of cell `k`.
    Split(usize),
}

/// The next round from the current cells and counts, within `budget` runs; `None` when nothing
/// is left to do (or nothing fits).
///
/// Each measured point's chance of a decision is taken under its [`neighbour_priors`].
/// Candidates: (a) every undecided point not yet [`Rule::settled`] gets `min_replicates` more runs;
/// (b) every splittable cell whose corners are not all on one side of the level is split at its
/// midpoints, its new points measured at `min_replicates` (see [`Rule::side`]: a corner still
/// getting replicates counts on the side of its rate, a settled undecided one on neither). When
/// they exceed the budget, the replicates (a) are taken first, the most likely to be decided at
/// `max_replicates` first ([`Rule::decided_chance`]: the most decisions per run), then the splits
/// (b), nearest-to-the-level first (by its nearest corner); ties by index; skipping those that
/// no longer fit.
///
/// The remainder decides: when these candidates are none, or do not all fit (the map's last
/// round), what is left of the budget goes to (c) the undecided points below `max_replicates`
/// that (a) left out (settled by futility), `min_replicates` more each, smallest
/// [`Rule::margin`] first (the points nearest to being decided; ties by index), while they fit.
/// So a map stops only with its budget spent or every undecided point at `max_replicates`.
pub(crate) fn next_round(
    grid: &Grid,
    rule: &Rule,
    cells: &[Cell],
    counts: &BTreeMap<u64, Count>,
    budget: u64,
) -> Option<Planned> {
    let priors = neighbour_priors(grid, rule, cells, counts);
    let prior = |f: u64| priors.get(&f).copied().unwrap_or(Prior::JEFFREYS);
    // (Sorted by group, then key, then index: replicates by falling chance, splits by distance.)
    let mut items: Vec<(u8, f64, u64, Item)> = Vec::new();
    for (&f, &c) in counts {
        if rule.class(c) == Class::Undecided && !rule.settled(c, prior(f)) {
            items.push((0, -rule.decided_chance(c, prior(f)), f, Item::More(f)));
        }
    }
    for (k, cell) in cells.iter().enumerate() {
        if !cell.splittable() {
            continue;
        }
        let corners: Vec<(u64, Count)> =
            cell.corner_indices(grid).map(|f| (f, counts.get(&f).copied().unwrap_or_default())).collect();
        let sides: BTreeSet<Class> = corners.iter().map(|&(f, c)| rule.side(c, prior(f))).collect();
        if sides.len() == 1 && !sides.contains(&Class::Undecided) {
            continue;
        }
        let near = corners.iter().map(|&(_, c)| rule.distance(c)).fold(f64::INFINITY, f64::min);
        items.push((1, near, k as u64, Item::Split(k)));
    }
    items.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    let usual = items.len();
    if let Some((planned, taken)) = take_within(grid, rule, cells, counts, &items, budget)
        && taken == usual
    {
        return Some(planned);
    }
    let mut rest: Vec<(u8, f64, u64, Item)> = counts
        .iter()
        .filter(|&(&f, &c)| {
            rule.class(c) == Class::Undecided && rule.settled(c, prior(f)) && c.runs < rule.max_replicates
        })
        .map(|(&f, &c)| (2, rule.margin(c), f, Item::More(f)))
        .collect();
    rest.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
    items.extend(rest);
    take_within(grid, rule, cells, counts, &items, budget).map(|(planned, _)| planned)
}

/// Takes the sorted candidates that fit the budget into a round, and counts those taken.
fn take_within(
    grid: &Grid,
    rule: &Rule,
    cells: &[Cell],
    counts: &BTreeMap<u64, Count>,
    items: &[(u8, f64, u64, Item)],
    budget: u64,
) -> Option<(Planned, usize)> {
    let mut points: BTreeMap<u64, u64> = BTreeMap::new();
    let mut split = vec![false; cells.len()];
    let (mut spent, mut taken) = (0u64, 0usize);
    for &(_, _, _, item) in items {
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
        taken += 1;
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
    Some((Planned { points: points.into_iter().collect(), cells: next }, taken))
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

    const J: Prior = Prior::JEFFREYS;

    #[test]
    fn coarse_grid_nests_and_splits_cover_the_cell() {
        let g = Grid { res: 9, steps: vec![3, 5] };
        assert_eq!(g.coarse_points().len(), 15);
        assert_eq!(g.coarse_cells().len(), 8);
        let c = &g.coarse_cells()[0];
        assert_eq!((c.lo.clone(), c.hi.clone()), (vec![0, 0], vec![4, 2]));
        assert_eq!(c.split_points().len(), 9);
        let g3 = Grid { res: 9, steps: vec![3, 5, 2] };
        for cell in g3.coarse_cells().iter().flat_map(|c| c.children()) {
            let want: Vec<u64> = cell.corners().iter().map(|c| g3.index(c)).collect();
            assert_eq!(cell.corner_indices(&g3).collect::<Vec<_>>(), want);
        }
        let kids = c.children();
        assert_eq!(kids.len(), 4);
        for x in 0..=4 {
            for y in 0..=2 {
                assert!(kids.iter().any(|k| k.contains(&[x, y])));
            }
        }
        assert_eq!(g.coords(g.index(&[7, 3])), vec![7, 3]);
    }

    /// An undecided point stops getting replicates at max_replicates, or once its remaining
    /// runs would decide it with a chance below FUTILITY (values from the beta-binomial by hand).
    #[test]
    fn futile_points_settle_by_their_chance_of_a_decision() {
        let rule = Rule { level: 0.5, z: 1.96, min_replicates: 5, max_replicates: 50 };
        let c = |runs, converged| Count { runs, converged };
        assert!(rule.settled(c(50, 25), J), "at max_replicates");
        assert!(rule.settled(c(25, 12), J), "rate 0.48 at 25 runs: chance 0.07");
        assert!(rule.settled(c(20, 10), J), "rate 0.5 at 20 runs: chance 0.12");
        assert!(!rule.settled(c(25, 8), J), "rate 0.32 at 25 runs: chance 0.77");
        assert!(!rule.settled(c(5, 2), J), "rate 0.4 at 5 runs: chance 0.56");
        assert!(!rule.settled(c(0, 0), J));
        assert_eq!(rule.decided_chance(c(50, 10), J), 1.0);
        assert_eq!(rule.decided_chance(c(50, 25), J), 0.0);
        for k in 0..=20 {
            let p = rule.decided_chance(c(20, k), J);
            assert!((0.0..=1.0 + 1e-9).contains(&p), "{k}: {p}");
        }
        // A settled undecided corner is on neither side, so its cell is split.
        assert_eq!(rule.side(c(25, 12), J), Class::Undecided);
        assert_eq!(rule.side(c(10, 3), J), Class::Below);
    }

    /// A point's neighbours steer its replicates: with neighbours on both sides of the level
    /// (pooled rate 0.5) a point at rate 0.4 after 10 runs settles, with neighbours below it
    /// gets more runs; its class is its own interval's either way.
    #[test]
    fn neighbours_on_both_sides_settle_a_point_sooner() {
        let g = Grid { res: 3, steps: vec![2, 2] };
        let rule = Rule { level: 0.5, z: 1.96, min_replicates: 10, max_replicates: 40 };
        let c = |runs, converged| Count { runs, converged };
        let cells: Vec<Cell> = g.coarse_cells().iter().flat_map(|c| c.children()).collect();
        // The centre (index 4) at 4 of 10, its eight neighbours half at 0 of 10, half at 10 of 10.
        let mut mixed: BTreeMap<u64, Count> = (0..9).map(|f| (f, c(10, if f % 2 == 0 { 0 } else { 10 }))).collect();
        mixed.insert(4, c(10, 4));
        let mut below: BTreeMap<u64, Count> = (0..9).map(|f| (f, c(10, 1))).collect();
        below.insert(4, c(10, 4));
        let (pm, pb) =
            (neighbour_priors(&g, &rule, &cells, &mixed)[&4], neighbour_priors(&g, &rule, &cells, &below)[&4]);
        assert!((pm.a - pm.b).abs() < 1e-12 && pb.a < pb.b, "{pm:?} {pb:?}");
        assert!(rule.decided_chance(c(10, 4), pm) < FUTILITY, "{}", rule.decided_chance(c(10, 4), pm));
        assert!(rule.decided_chance(c(10, 4), pb) > rule.decided_chance(c(10, 4), J));
        assert!(!rule.settled(c(10, 4), J) && rule.settled(c(10, 4), pm) && !rule.settled(c(10, 4), pb));
        assert_eq!(rule.class(mixed[&4]), Class::Undecided);
        let more = |counts: &BTreeMap<u64, Count>| {
            next_round(&g, &rule, &cells, counts, 10).map(|p| p.points).unwrap_or_default()
        };
        assert_eq!(more(&below), vec![(4, 10)]);
        assert_eq!(more(&mixed), vec![(4, 10)], "the remainder still takes it on");
    }

    /// At max_replicates a point is undecided exactly when its rate lies within the score
    /// test's acceptance interval of the level, level +- z sqrt(level (1 - level) / n): the
    /// Wilson interval is that test inverted.
    #[test]
    fn at_max_replicates_undecided_only_within_the_interval_of_the_level() {
        for (level, n) in [(0.5, 48u64), (0.3, 40), (0.8, 25)] {
            let rule = Rule { level, z: 1.959963984540054, min_replicates: 1, max_replicates: n };
            let half = rule.z * (level * (1.0 - level) / n as f64).sqrt();
            for k in 0..=n {
                let c = Count { runs: n, converged: k };
                let p = k as f64 / n as f64;
                let want = if (p - level).abs() <= half {
                    Class::Undecided
                } else if p > level {
                    Class::Above
                } else {
                    Class::Below
                };
                assert_eq!(rule.class(c), want, "level {level}, {k} of {n}");
            }
        }
    }

    /// With nothing else to do, the budget's remainder goes to the settled undecided points
    /// below max_replicates, the one whose interval reaches least past the level first.
    #[test]
    fn the_remainder_goes_to_the_undecided_points_nearest_a_decision() {
        let g = Grid { res: 3, steps: vec![2, 2] };
        let rule = Rule { level: 0.5, z: 1.96, min_replicates: 10, max_replicates: 40 };
        let c = |runs, converged| Count { runs, converged };
        // All nine points measured (no split left): two settled undecided, the rest decided.
        let mut counts: BTreeMap<u64, Count> = (0..9).map(|f| (f, c(10, 0))).collect();
        counts.insert(4, c(20, 10)); // rate 0.5: interval reaches 0.20 past the level
        counts.insert(7, c(20, 8)); // rate 0.4: reaches 0.11 past it
        assert!(rule.settled(counts[&4], J) && rule.settled(counts[&7], J));
        let cells: Vec<Cell> = g.coarse_cells().iter().flat_map(|c| c.children()).collect();
        let p = next_round(&g, &rule, &cells, &counts, 10).expect("a round");
        assert_eq!(p.points, vec![(7, 20)], "the nearer to a decision first");
        let p = next_round(&g, &rule, &cells, &counts, 100).expect("a round");
        assert_eq!(p.points, vec![(4, 20), (7, 20)]);
        assert!(next_round(&g, &rule, &cells, &counts, 9).is_none(), "no round of 10 fits in 9 runs");
        counts.insert(4, c(40, 20));
        counts.insert(7, c(40, 16));
        assert!(next_round(&g, &rule, &cells, &counts, 100).is_none(), "at max_replicates: done");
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
