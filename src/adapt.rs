//! Adaptive anchoring (`learner.adapt`, the paper's §6 future work): the anchoring widths
//! sigma_t and sigma_o (and, under `competitive`, the competition coefficients eta_t and eta_o)
//! move during a run, one value per layer, set on the learner every max(N_t, N_o) learning
//! steps. What an adapter reads is only what the robot knows: its
//! weights, how many events each of its own nodes has had, its trial count and plan, and the
//! topology of its own layers (which postures are neighbours, [`crate::body::Layers`]).
//! It never receives the ground truth (no `Truth`, no `Matching`): the runner hands it the
//! learner alone.
//!
//! **Why sigma needs steering.** The rates are exp(-(competing weight sum)/sigma^2) with weights
//! in [0, 1], so sigma sets how strongly a node's existing bonds push a new one away. Too large
//! (sigma = 1 on slide1d, 3 on arm2d) and the competition is too weak: a wrong pair next to two
//! bound ones hovers at exp(-2) = 0.14, and lines keep several strong weights (*ambiguity*).
//! Too small and the first bonds lock in: a wrong early pair pushes the right partner's weight to
//! ~0 for good, so some lines never get a strong weight although they have their share of events
//! (*starvation*), and the mapping of neighbours stops being continuous (*breaks*).
//!
//! **`topographic`** counts the three signs in W, at the level `metrics.wrong_threshold` (a
//! weight above it is "strong": the constant of the definition of a unique association, not the
//! truth): `ambiguous_t`, the t-lines (rows of W) with more strong weights than their expected
//! multiplicity (a t-node expects max(1, N_o/N_t) partners, an o-node max(1, N_t/N_o)), and
//! `ambiguous_o` the same of o-lines (columns); `starved`, the nodes of either layer with at
//! least [`STARVED_EVENTS`] events and fewer strong weights than they expect (none, where they
//! expect one partner; an o-node of 12 x 6 with one of its two is starved too: its missing
//! partner's row is held by a wrong bond that only a wider sigma_t lets go); `breaks`, the neighbour pairs, in both
//! layers' grids, whose partners (the strongest weight of a line that is not ambiguous) are
//! neither equal nor neighbours in the other layer (within the size ratio r = ceil(o_cols /
//! t_cols): a t-step may move 2r - 1 o-columns, as a t-node's r partners lie side by side). A row's extra bonds are what sigma_t's rate suppresses, a
//! column's what sigma_o's does; breaks and starvation ask both widths to grow. Each width moves
//! by a vote of the counts:
//!
//! ```text
//! grow = breaks + starved_t + starved_o
//! ln sigma_x += GAIN_PER_ETA * eta * (grow - ambiguous_x) / (grow + ambiguous_x),   x = t, o
//! ```
//!
//! (0 when both are 0), clamped to [floor, [`SIGMA_MAX`]]. The floor is [`SIGMA_MIN`] for a
//! layer whose nodes expect one partner; where they expect m > 1 (the o-layer of 12 x 6) it is
//! [`width_floor`]: a node's m - 1 other bound partners must not hold its rate below the binding
//! level `metrics.matched_threshold` with a margin (half way to 1), or the m partners could never
//! all bind (sigma_o >= 2.92 for m = 2 at 0.8). The vote, not the counts'
//! size, sets the step: one break left should move sigma as surely as ten. The step is
//! proportional to eta because an evaluation comes every max(N_t, N_o) steps, about one event a
//! node, in which a weight moves by about eta: the width moves on the weights' own time scale
//! (measured: 0.4 a step suits slide1d at eta = 0.2, 0.15-0.2 arm2d at eta = 0.1, and larger steps
//! overshoot into lock-in on arm2d). All counts are 0 once the mapping is one-to-one (to its
//! multiplicity) and continuous, so sigma then stays where it is. An evaluation reads the
//! N_t x N_o weights once every max(N_t, N_o) steps, so a step's amortised cost stays
//! O(N_t + N_o).
//!
//! **`competitive`** is `topographic` that also steers the competition coefficients eta_t and
//! eta_o, and holds what it bound. In eq. 5 a loser decays by eta eta_x (1 - rate): sigma sets
//! the reach of the competition (which bonds count as rivals), eta_x its speed. Ambiguity is a
//! competition too weak, lock-in (starvation, breaks) one too strong, so each rate moves the
//! other way of its layer's width, by the same vote, [`RATE_SHARE`] times as far:
//!
//! ```text
//! ln eta_x -= RATE_SHARE * (step of ln sigma_x)
//! ```
//!
//! within [start / [`RATE_RANGE`], min(start * RATE_RANGE, 1 / eta)] (eta eta_x <= 1 keeps every
//! weight >= 0). Where a loser of a line may be a node's other partner (eta_o on 12 x 6, whose
//! o-nodes have two: a t-node's row losers include its bound weight, whose rate its o-node's
//! other partner holds below 1), that rate does not rise above its start: a faster competition
//! there wears bound weights down (measured while tuning, 12 x 6 at seed 777: 43 of 100 runs
//! left zero error, 6 with the cap). The same signals, never the truth: the rates read nothing that sigma does not.
//!
//! *Holding the binding.* `topographic` stops narrowing when the last rival falls below the
//! strong level, so a run reaches zero error with its rivals just below 0.1 and its widths at
//! the edge of ambiguity, and one connection flickers back (most of the runs that left zero
//! error did so within a few hundred trials). Once nothing else is read, `competitive` counts a
//! line *crowded* when more of its weights than it expects partners lie above [`MARGIN`] times
//! the strong level, and narrows that layer by [`HOLD_SHARE`] of a step (its rate rising by the
//! rule above) until its rivals are clear of the margin too. A one-to-many layer's floor holds
//! its partners' equilibrium [`HOLD_GAP`] of the way from 1 to the binding level
//! ([`hold_floor`]: sigma_o >= 6.96 on 12 x 6, against 2.92), as a bound weight is a loser at
//! each of its row's other events and wears by eta eta_o (1 - rate). Tuned on slide1d 10 x 10
//! and 12 x 6 and arm2d at the paper's parameters with seeds no shipped sweep uses (5001-5003).
//!
//! *Weak and sagging partners.* A line is *weak* while its one expected partner is strong (and
//! alone) but below the hold level, half way from the binding level to 1; a line of several
//! expected partners (an o-node of 12 x 6) *sags* while all of them are strong (and no more) but
//! not all above it. Such a partner sits a hair above the binding level just after it crossed it
//! (on arm2d the bound weights' equilibrium itself lies near 0.8), and one loss takes it back: as
//! a loser of its column at the column's other events, by eta eta_t (1 - td), td = exp(-(its
//! row's rivals) / sigma_t^2), and of its row, by eta eta_o (1 - od). Issue 29 traced every one
//! of the held-out runs that left zero error to such a crossing back (12 x 6: 14 of 600, arm2d
//! from sigma 3: 6 of 586). While a line is weak (and nothing else is read), `competitive`
//! narrows its layer's width as for a crowded line: the rivals that set td and od fall as
//! exp(-w / sigma^2). A sagging column's partners' rows are weak too (sigma_t narrows), but their
//! od is held near 0.98 by the column's other partners whatever sigma_o's floor, so the row
//! losses' rate eta_o falls by a hold's step (a sagging row's: sigma_o narrows, eta_t falls).
//! Once a run is bound its lines stay weak where the equilibrium lies below the hold level
//! (arm2d), so its widths narrow to [`SIGMA_MIN`] and its rates rise to their tops: every rival
//! is then held at exactly 0 and the binding is frozen (measured stable to 300,000 trials).
//!
//! **`anneal`** is the blind baseline: ln sigma falls linearly in the trial from its start value
//! to start / [`ANNEAL_FACTOR`] at [`ANNEAL_FRACTION`] of the planned trials, then stays (as a
//! self-organising map's neighbourhood radius shrinks on a fixed schedule). It reads nothing but
//! its trial count and the plan.

use crate::learner::{Adapt, Learner, LearnerParams};
use crate::metrics::Thresholds;

/// The adapted widths stay within [SIGMA_MIN, SIGMA_MAX] (their squares are normal floats).
pub(crate) const SIGMA_MIN: f64 = 1e-3;
pub(crate) const SIGMA_MAX: f64 = 1e3;
/// `topographic`: the largest step of ln sigma at an evaluation, per unit of eta.
pub(crate) const GAIN_PER_ETA: f64 = 2.0;
/// `topographic`: a node with at least this many events and fewer strong weights than it
/// expects is starved.
pub(crate) const STARVED_EVENTS: u32 = 8;
/// The least width of a layer whose nodes expect `m` partners each, for binding at `matched`:
/// a node's `m - 1` other bound partners (weights w) must leave its rate at least w for a w half
/// way from `matched` to 1, exp(-(m - 1) w / sigma^2) >= w, so that the partners' equilibrium
/// lies clear of the binding level. [`SIGMA_MIN`] for one partner.
pub(crate) fn width_floor(m: usize, matched: f64) -> f64 {
    if m <= 1 || !(matched > 0.0 && matched < 1.0) {
        return SIGMA_MIN;
    }
    // Half way from the binding level to 1: a floor at `matched` itself (before issue 29) left
    // bound partners at their equilibrium exp(-w / sigma^2) = w = matched, just below it after
    // any loser decay (12 x 6: 46 of 100 runs with every t-node's strongest weight right ended
    // unbound at 40,000 trials).
    let target = (1.0 + matched) / 2.0;
    floor_at(m, target)
}

/// `competitive`'s floor: [`width_floor`]'s, with the partners' equilibrium [`HOLD_GAP`] of the
/// way from 1 to `matched` rather than half (a bound weight is a loser at each of its row's
/// other events, and wears by eta eta_x (1 - rate): so the rate its siblings leave it must be
/// near 1 for the weight to stay clear of `matched`).
pub(crate) fn hold_floor(m: usize, matched: f64) -> f64 {
    if !(matched > 0.0 && matched < 1.0) {
        return SIGMA_MIN;
    }
    floor_at(m, 1.0 - HOLD_GAP * (1.0 - matched))
}

/// The least width at which a node's `m - 1` other partners at `target` leave its rate at
/// `target` (see [`width_floor`]).
fn floor_at(m: usize, target: f64) -> f64 {
    if m <= 1 {
        return SIGMA_MIN;
    }
    ((m - 1) as f64 * target / -target.ln()).sqrt().clamp(SIGMA_MIN, SIGMA_MAX)
}

/// `competitive`: the margin level, as a share of the strong level: once nothing else is read,
/// a line with more weights above it than it expects partners is crowded.
pub(crate) const MARGIN: f64 = 0.3;
/// `competitive`: the step of a crowded layer's width, as a share of the largest step.
pub(crate) const HOLD_SHARE: f64 = 0.5;
/// `competitive`: a rate's step, as a multiple of its width's (the other way).
pub(crate) const RATE_SHARE: f64 = 2.0;
/// `competitive`: a rate moves within [start / RATE_RANGE, start * RATE_RANGE], and at most
/// to 1 / eta (eta eta_x <= 1: a loser's factor 1 - eta eta_x (1 - rate) stays >= 0).
pub(crate) const RATE_RANGE: f64 = 20.0;
/// `competitive`: a one-to-many layer's floor keeps its partners' equilibrium this share of the
/// way from 1 down to the binding level (`topographic`'s: half; 0.98 at 0.8).
pub(crate) const HOLD_GAP: f64 = 0.1;

/// `competitive`'s hold level: half way from the binding level `matched` to 1; a line whose
/// expected partners are strong but not all above it is weak (one partner) or sagging (several).
fn hold_level(matched: f64) -> f64 {
    (1.0 + matched) / 2.0
}

/// The bounds of a competition coefficient that starts at `start` under learning rate `eta`,
/// whose losers' lines expect `siblings` partners each: it does not rise above its start where
/// a loser may be a sibling partner (it would wear the bound weights down), nor move where
/// eta * start > 1 already (the zero losers' skip depends on that side of 1).
fn rate_bounds(eta: f64, start: f64, siblings: usize) -> (f64, f64) {
    if eta * start > 1.0 {
        return (start, start);
    }
    let top = if siblings > 1 { start } else { (1.0 / eta).min(start * RATE_RANGE) };
    (start / RATE_RANGE, top)
}

/// `anneal`: sigma ends at its start value divided by this ...
pub(crate) const ANNEAL_FACTOR: f64 = 2.0;
/// ... at this fraction of the planned trials (slide1d: 1,500 of 4,000, the issue's probe).
pub(crate) const ANNEAL_FRACTION: f64 = 0.375;

/// A layer's grid shape `(cols, rows)`.
/// A layer's grid of nodes, `(cols, rows)`: which nodes are neighbours.
pub(crate) type Grid = (usize, usize);
/// The grids of the double-touching and the self-occlusion layer (the run has them from its
/// body: [`crate::body::layer_grids`]).
pub(crate) type Layers = (Grid, Grid);

/// What `topographic` reads from W: counts of lines and neighbour pairs (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Signals {
    pub(crate) ambiguous_t: usize,
    pub(crate) ambiguous_o: usize,
    pub(crate) starved_t: usize,
    pub(crate) starved_o: usize,
    pub(crate) breaks: usize,
    /// Lines with no more strong weights than they expect but more above the margin level
    /// (`competitive`'s hold: a rival not yet clear of the wrong level).
    pub(crate) crowded_t: usize,
    pub(crate) crowded_o: usize,
    /// Lines of a layer whose nodes expect several partners, with all of them strong and no
    /// more, but not all above the hold level (`competitive`: a bound partner wearing down).
    pub(crate) sagging_t: usize,
    pub(crate) sagging_o: usize,
    /// The same of lines of one expected partner: it is strong and alone, but below the hold
    /// level.
    pub(crate) weak_t: usize,
    pub(crate) weak_o: usize,
}

impl Signals {
    /// The change of (ln sigma_t, ln sigma_o) these signals ask for: `gain` times the vote of
    /// the signs of a too small width against those of a too large one, in [-1, 1].
    pub(crate) fn steps(&self, gain: f64) -> (f64, f64) {
        let grow = (self.breaks + self.starved_t + self.starved_o) as f64;
        let vote = |shrink: usize| {
            let shrink = shrink as f64;
            if grow + shrink == 0.0 { 0.0 } else { gain * (grow - shrink) / (grow + shrink) }
        };
        (vote(self.ambiguous_t), vote(self.ambiguous_o))
    }

    /// Whether `topographic` reads nothing: one-to-one (to the multiplicity) and continuous.
    fn quiet(&self) -> bool {
        self.ambiguous_t + self.ambiguous_o + self.starved_t + self.starved_o + self.breaks == 0
    }

    /// `competitive`'s change of (ln sigma_t, ln sigma_o) and of (ln eta_t, ln eta_o): the
    /// widths as [`Signals::steps`], and once those are quiet [`HOLD_SHARE`] of `gain`
    /// narrowing each layer whose lines are crowded or weak (or whose other layer's lines sag); each
    /// rate the other way of its width, [`RATE_SHARE`] times its step, and a rate whose losers
    /// include a sagging line's partners [`RATE_SHARE`] times a hold's step lower.
    pub(crate) fn competitive_steps(&self, gain: f64) -> ((f64, f64), (f64, f64)) {
        if !self.quiet() {
            let (dt, d_o) = self.steps(gain);
            return ((dt, d_o), (-RATE_SHARE * dt, -RATE_SHARE * d_o));
        }
        // A bound weight wears as a loser of its column at the column's other events, by
        // eta eta_t (1 - td) with td = exp(-(its row's rivals) / sigma_t^2), and of its row, by
        // eta eta_o (1 - od): narrowing a width holds those rivals down (they fall as
        // exp(-w / sigma^2)). A weak row narrows sigma_t, a weak column sigma_o; a sagging
        // column's partners' rows are weak (narrow sigma_t), and their od is held below 1 by
        // the column's other partners, so eta_o falls (a sagging row's: sigma_o, eta_t).
        let hold = HOLD_SHARE * gain;
        let narrow = |on: usize| if on > 0 { -hold } else { 0.0 };
        let dt = narrow(self.crowded_t + self.weak_t + self.sagging_o);
        let d_o = narrow(self.crowded_o + self.weak_o + self.sagging_t);
        let slow = |sagging: usize| if sagging > 0 { -RATE_SHARE * hold } else { 0.0 };
        let (et, eo) = (-RATE_SHARE * dt + slow(self.sagging_t), -RATE_SHARE * d_o + slow(self.sagging_o));
        ((dt, d_o), (et, eo))
    }
}

/// No partner (a line with no strong weight, or an ambiguous one).
const NONE: u32 = u32::MAX;

/// One layer's lines (rows or columns of W) as `topographic` reads them (their partners aside).
struct Lines {
    ambiguous: usize,
    starved: usize,
    crowded: usize,
    sagging: usize,
    weak: usize,
}

/// The levels a line is read at: strong weights, `competitive`'s margin below, and its hold
/// level above (half way from the binding level to 1).
#[derive(Debug, Clone, Copy)]
struct Levels {
    strong: f64,
    margin: f64,
    hold: f64,
}

/// Reads each line `line(k)` (its weights with their nodes, in ascending order) for `k` in
/// `partner`'s range: its count of weights above `strong` (and above `margin`), and into
/// `partner[k]` its strongest weight's node if that count is 1..=`multiplicity` (else [`NONE`]).
/// A line may leave out weights of +0: they count for nothing, and the partner is only read
/// where some weight is above `strong` >= 0, so the strongest is one of those given.
fn read_lines<I: Iterator<Item = (usize, f64)>>(
    partner: &mut [u32],
    line: impl Fn(usize) -> I,
    Levels { strong, margin, hold }: Levels,
    multiplicity: usize,
    events: &[u32],
) -> Lines {
    let mut out = Lines { ambiguous: 0, starved: 0, crowded: 0, sagging: 0, weak: 0 };
    for (k, p) in partner.iter_mut().enumerate() {
        *p = NONE;
        let (mut count, mut near, mut held, mut best, mut at) = (0usize, 0usize, 0usize, f64::NEG_INFINITY, 0usize);
        for (m, w) in line(k) {
            count += (w > strong) as usize;
            near += (w > margin) as usize;
            held += (w > hold) as usize;
            if w > best {
                (best, at) = (w, m);
            }
        }
        // Starved: fewer strong weights than the line expects (none, for one partner), after
        // events enough to have found them.
        if count < multiplicity {
            out.starved += (events[k] >= STARVED_EVENTS) as usize;
        }
        if count > multiplicity {
            out.ambiguous += 1;
        } else if count > 0 {
            *p = at as u32;
        }
        out.crowded += (count <= multiplicity && near > multiplicity) as usize;
        // Every expected partner strong, and no more, but not all of them held.
        let faint = (count == multiplicity && held < multiplicity) as usize;
        if multiplicity > 1 {
            out.sagging += faint;
        } else {
            out.weak += faint;
        }
    }
    out
}

/// How many neighbour pairs of `grid` (right and down) have partners that are neither equal nor
/// neighbours in `other` (within `tol` columns and rows).
fn breaks_in(grid: Grid, partner: &[u32], other: Grid, tol: (usize, usize)) -> usize {
    let (cols, rows) = grid;
    let apart = |a: u32, b: u32| {
        if a == NONE || b == NONE {
            return false;
        }
        let (a, b) = (a as usize, b as usize);
        let (ax, ay, bx, by) = (a % other.0, a / other.0, b % other.0, b / other.0);
        ax.abs_diff(bx) > tol.0 || ay.abs_diff(by) > tol.1
    };
    let mut broken = 0;
    for y in 0..rows {
        for x in 0..cols {
            let k = y * cols + x;
            if x + 1 < cols {
                broken += apart(partner[k], partner[k + 1]) as usize;
            }
            if y + 1 < rows {
                broken += apart(partner[k], partner[k + cols]) as usize;
            }
        }
    }
    broken
}

/// How far `a`'s neighbours' partners may lie apart in `b`: where `b` is r times finer along an
/// axis, a node of `a` has r partners side by side and its strongest one is any of them, so
/// two neighbours' strongest partners lie 1 to 2r - 1 apart in a continuous mapping (r = 1: 1).
/// (The tolerance was r until issue 29: on 12 x 6 an o-node whose strongest partner flipped
/// between its two t-nodes read as a break, grew both widths in a bound run and unbound it.)
fn tolerance(a: Grid, b: Grid) -> (usize, usize) {
    let span = |fine: usize, coarse: usize| 2 * fine.div_ceil(coarse).max(1) - 1;
    (span(b.0, a.0), span(b.1, a.1))
}

/// How many partners a node of each layer expects: (t-node, o-node), at least 1 each.
fn multiplicity(nt: usize, no: usize) -> (usize, usize) {
    ((no / nt).max(1), (nt / no).max(1))
}

/// The signals of `learner`'s weights (see the module docs): `strong` is the level of a strong
/// weight, `t_events`/`o_events` each node's event count, `grids` the layers' shapes.
#[cfg(test)]
fn signals(learner: &Learner, strong: f64, t_events: &[u32], o_events: &[u32], grids: Layers) -> Signals {
    let mut partners = (vec![NONE; learner.nt()], vec![NONE; learner.no()]);
    let levels = Levels { strong, margin: strong * MARGIN, hold: hold_level(Thresholds::default().matched) };
    signals_in(learner, levels, (t_events, o_events), grids, &mut partners)
}

/// The signals of `learner`'s weights (see the module docs; `strong`, the events and `grids` as
/// for the tests' `signals`, with the margin level beside `strong`), with each line's partner
/// written into `partners` (N_t and N_o long), so that an evaluation allocates nothing.
fn signals_in(
    learner: &Learner,
    strong: Levels,
    (t_events, o_events): (&[u32], &[u32]),
    grids: Layers,
    partners: &mut (Vec<u32>, Vec<u32>),
) -> Signals {
    let (nt, no) = (learner.nt(), learner.no());
    let (tg, og) = grids;
    let (pt, po) = partners;
    let (mt, mo) = multiplicity(nt, no);
    // Where every weight outside the support is +0, a line's support entries give the same
    // counts and partners as the whole line (see `read_lines`), and spare gathering the rows
    // where W is the only copy.
    let (rows, cols) = match learner.support_in_use() {
        Some(s) => (
            read_lines(
                pt,
                |i| s.row_entries(i).iter().map(move |&l| (l as usize, learner.weight(i, l as usize))),
                strong,
                mt,
                t_events,
            ),
            read_lines(
                po,
                |j| s.col_entries(j).iter().map(move |&k| (k as usize, learner.weight(k as usize, j))),
                strong,
                mo,
                o_events,
            ),
        ),
        None => (
            // (A row is borrowed from Wt, or gathered where W is the only copy.)
            read_lines(
                pt,
                |i| {
                    let row = learner.row(i);
                    (0..row.len()).map(move |l| (l, row[l]))
                },
                strong,
                mt,
                t_events,
            ),
            read_lines(po, |j| learner.col(j).iter().copied().enumerate(), strong, mo, o_events),
        ),
    };
    let bt = breaks_in(tg, pt, og, tolerance(tg, og));
    let bo = breaks_in(og, po, tg, tolerance(og, tg));
    Signals {
        ambiguous_t: rows.ambiguous,
        ambiguous_o: cols.ambiguous,
        starved_t: rows.starved,
        starved_o: cols.starved,
        breaks: bt + bo,
        crowded_t: rows.crowded,
        crowded_o: cols.crowded,
        sagging_t: rows.sagging,
        sagging_o: cols.sagging,
        weak_t: rows.weak,
        weak_o: cols.weak,
    }
}

/// A run's adapter: counts the robot's own events and, every max(N_t, N_o) steps, sets
/// new widths from what it may know (see the module docs).
#[derive(Debug, Clone)]
pub(crate) struct Adapter {
    mode: Adapt,
    every: u32,
    since: u32,
    t_events: Vec<u32>,
    o_events: Vec<u32>,
    start: (f64, f64),
    anneal_until: f64,
    /// The levels a line is read at (strong: the thresholds' `wrong`).
    levels: Levels,
    grids: Layers,
    /// Each line's partner at the last evaluation (scratch, N_t and N_o long).
    partners: (Vec<u32>, Vec<u32>),
    /// `topographic`, `competitive`: each layer's [`width_floor`].
    floor: (f64, f64),
    /// `competitive`: each rate's bounds, (eta_t, eta_o) each.
    rates: ((f64, f64), (f64, f64)),
}

/// What an evaluation sets: the widths, and the competition coefficients where the mode moves
/// them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Steer {
    pub(crate) sigma: (f64, f64),
    pub(crate) eta: Option<(f64, f64)>,
}

impl Adapter {
    /// The adapter of a run of `p` on a learner of the layers `grids` and `trials` planned
    /// trials, whose strong weights lie above `th.wrong` (and bind at `th.matched`); `None` for
    /// `adapt = "none"`.
    pub(crate) fn new(p: &LearnerParams, grids: Layers, trials: u64, th: Thresholds) -> Option<Self> {
        if p.adapt == Adapt::None {
            return None;
        }
        let (nt, no) = (grids.0.0 * grids.0.1, grids.1.0 * grids.1.1);
        let (mt, mo) = multiplicity(nt, no);
        Some(Adapter {
            mode: p.adapt,
            every: nt.max(no) as u32,
            since: 0,
            t_events: vec![0; nt],
            o_events: vec![0; no],
            start: (p.sigma_t, p.sigma_o),
            anneal_until: (ANNEAL_FRACTION * trials as f64).max(1.0),
            levels: Levels { strong: th.wrong, margin: th.wrong * MARGIN, hold: hold_level(th.matched) },
            grids,
            partners: (vec![NONE; nt], vec![NONE; no]),
            floor: match p.adapt {
                Adapt::Competitive => (hold_floor(mt, th.matched), hold_floor(mo, th.matched)),
                _ => (width_floor(mt, th.matched), width_floor(mo, th.matched)),
            },
            rates: (rate_bounds(p.eta, p.eta_t, mt), rate_bounds(p.eta, p.eta_o, mo)),
        })
    }

    /// Counts a learning step at (i, j); true when an evaluation is due.
    #[inline]
    pub(crate) fn event(&mut self, i: usize, j: usize) -> bool {
        self.t_events[i] += 1;
        self.o_events[j] += 1;
        self.since += 1;
        self.since >= self.every
    }

    /// The widths for the steps after `trial`, from `learner` as it stands (and the counts),
    /// within [`SIGMA_MAX`] and the mode's floor.
    pub(crate) fn update(&mut self, trial: u64, learner: &Learner) -> Steer {
        self.since = 0;
        let p = learner.params();
        let events = (&self.t_events[..], &self.o_events[..]);
        let ((st, so), (ft, fo)) = match self.mode {
            // (No adapter is made for `none`.)
            Adapt::None => return Steer { sigma: (p.sigma_t, p.sigma_o), eta: None },
            Adapt::Anneal => {
                let f = ANNEAL_FACTOR.powf(-(trial as f64 / self.anneal_until).min(1.0));
                ((self.start.0 * f, self.start.1 * f), (SIGMA_MIN, SIGMA_MIN))
            }
            Adapt::Topographic => {
                let sg = signals_in(learner, self.levels, events, self.grids, &mut self.partners);
                let (dt, d_o) = sg.steps(GAIN_PER_ETA * p.eta);
                ((p.sigma_t * dt.exp(), p.sigma_o * d_o.exp()), self.floor)
            }
            Adapt::Competitive => {
                let sg = signals_in(learner, self.levels, events, self.grids, &mut self.partners);
                let ((dt, d_o), (et, eo)) = sg.competitive_steps(GAIN_PER_ETA * p.eta);
                let ((lt, ht), (lo, ho)) = self.rates;
                let eta = ((p.eta_t * et.exp()).clamp(lt, ht), (p.eta_o * eo.exp()).clamp(lo, ho));
                let sigma = (p.sigma_t * dt.exp(), p.sigma_o * d_o.exp());
                let (ft, fo) = self.floor;
                return Steer { sigma: (sigma.0.clamp(ft, SIGMA_MAX), sigma.1.clamp(fo, SIGMA_MAX)), eta: Some(eta) };
            }
        };
        Steer { sigma: (st.clamp(ft, SIGMA_MAX), so.clamp(fo, SIGMA_MAX)), eta: None }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::{BodyKind, BodySpec, layer_grids};

    /// A learner whose weights are 1 at `pairs` and 0 elsewhere (by direct steps of eta = 1 from
    /// zero under the hebbian rule: each winner moves to 1, nothing else moves).
    fn with_pairs(nt: usize, no: usize, pairs: &[(usize, usize)]) -> Learner {
        stepped(nt, no, 1.0, pairs, 1)
    }

    /// A learner stepped `rounds` times over `pairs` by the hebbian rule at `eta` from zero: a
    /// pair's weight is 1 - (1 - eta)^(its steps), and nothing else moves.
    fn stepped(nt: usize, no: usize, eta: f64, pairs: &[(usize, usize)], rounds: usize) -> Learner {
        let p = LearnerParams { rule: crate::learner::Rule::Hebbian, eta, ..Default::default() };
        let mut l = Learner::new(nt, no, p);
        for _ in 0..rounds {
            for &(i, j) in pairs {
                l.step(i, j);
            }
        }
        l
    }

    /// The true mapping of both bodies (and of a one-to-many slide1d) reads as one-to-one and
    /// continuous: no signal, so sigma stays.
    #[test]
    fn the_true_mapping_gives_no_signal() {
        for (kind, nt, no) in [(BodyKind::Slide1d, 10, 10), (BodyKind::Slide1d, 12, 6), (BodyKind::Arm2d, 25, 25)] {
            let mut spec = BodySpec::new(kind);
            spec.set("nt", nt as f64).unwrap();
            spec.set("no", no as f64).unwrap();
            let truth = spec.build().unwrap().truth();
            let l = with_pairs(nt, no, truth.pairs());
            let ev = (vec![100; nt], vec![100; no]);
            let s = signals(&l, 0.1, &ev.0, &ev.1, layer_grids(kind, nt, no));
            assert_eq!(s, Signals::default(), "{kind} {nt}x{no}");
        }
    }

    /// Extra bonds read as ambiguity of their layer, a swapped pair as breaks, a line with
    /// events and no bond as starved; lines without events are not starved.
    #[test]
    fn each_failure_has_its_signal() {
        let grids = layer_grids(BodyKind::Slide1d, 10, 10);
        let id: Vec<(usize, usize)> = (0..10).map(|i| (i, i)).collect();
        let ev = vec![100u32; 10];
        // Row 3 bonds to o-nodes 3 and 4: a t-line ambiguous, column 4 too (rows 3 and 4).
        let mut pairs = id.clone();
        pairs.push((3, 4));
        let s = signals(&with_pairs(10, 10, &pairs), 0.1, &ev, &ev, grids);
        assert_eq!((s.ambiguous_t, s.ambiguous_o, s.breaks), (1, 1, 0));
        assert!(s.steps(0.4).0 < 0.0 && s.steps(0.4).1 < 0.0, "{s:?}: shrink");
        // t-nodes 2 and 7 swapped: their neighbours' partners lie apart.
        let mut pairs = id.clone();
        (pairs[2].1, pairs[7].1) = (7, 2);
        let s = signals(&with_pairs(10, 10, &pairs), 0.1, &ev, &ev, grids);
        assert!(s.breaks > 0 && s.ambiguous_t == 0 && s.starved_t == 0, "{s:?}");
        assert!(s.steps(0.4).0 > 0.0, "{s:?}: grow");
        // t-node 5 has no bond: starved with its events, not without.
        let pairs: Vec<_> = id.iter().copied().filter(|&(i, _)| i != 5).collect();
        let s = signals(&with_pairs(10, 10, &pairs), 0.1, &ev, &ev, grids);
        assert_eq!((s.starved_t, s.starved_o), (1, 1));
        let s = signals(&with_pairs(10, 10, &pairs), 0.1, &[0; 10], &[0; 10], grids);
        assert_eq!(s, Signals::default());
    }

    /// On 12 x 6 (an o-node has two t-partners side by side): neighbouring o-nodes whose
    /// strongest partners lie 3 apart (t-nodes 0 and 3, each strongest of its pair) are no
    /// break, and an o-node with one of its two partners is starved (issue 29).
    #[test]
    fn one_to_many_reads_its_partners_as_a_pair() {
        let grids = layer_grids(BodyKind::Slide1d, 12, 6);
        let mut pairs: Vec<(usize, usize)> = (0..12).map(|i| (i, i / 2)).collect();
        let (ev_t, ev_o) = (vec![100u32; 12], vec![100u32; 6]);
        assert_eq!(signals(&with_pairs(12, 6, &pairs), 0.1, &ev_t, &ev_o, grids), Signals::default());
        // Hebbian steps of eta = 0.5 from zero: 0.5 after one, 0.75 after two. o-node 0's
        // strongest partner t0, o-node 1's t3: 3 apart, still continuous.
        let p = LearnerParams { rule: crate::learner::Rule::Hebbian, eta: 0.5, ..Default::default() };
        let mut l = Learner::new(12, 6, p);
        for &(i, j) in &pairs {
            l.step(i, j);
        }
        l.step(0, 0);
        l.step(3, 1);
        assert_eq!(signals(&l, 0.1, &ev_t, &ev_o, grids).breaks, 0);
        // t2 bound to o0 instead of o1: o0 ambiguous (three partners), o1 starved (one).
        pairs[2].1 = 0;
        let s = signals(&with_pairs(12, 6, &pairs), 0.1, &ev_t, &ev_o, grids);
        assert_eq!((s.ambiguous_o, s.starved_o, s.starved_t), (1, 1, 0), "{s:?}");
    }

    /// The floor of a one-to-many layer: its m - 1 other partners at w = 0.9 (half way from
    /// `matched` = 0.8 to 1) leave the rate at exactly w, above the binding level.
    #[test]
    fn the_floor_lets_every_partner_bind() {
        assert_eq!(width_floor(1, 0.8), SIGMA_MIN);
        let f = width_floor(2, 0.8);
        assert!(((-0.9 / (f * f)).exp() - 0.9).abs() < 1e-12, "{f}");
        assert!(width_floor(3, 0.8) > f);
    }

    /// `competitive`'s hold: a one-to-one mapping with a rival between the margin and the strong
    /// level reads as quiet to `topographic` but crowded, and narrows that layer's width while
    /// its rate rises; the clean mapping asks for nothing.
    #[test]
    fn a_rival_near_the_strong_level_is_crowded() {
        let grids = layer_grids(BodyKind::Slide1d, 10, 10);
        let id: Vec<(usize, usize)> = (0..10).map(|i| (i, i)).collect();
        let mut l = stepped(10, 10, 0.05, &id, 100);
        let ev = vec![100u32; 10];
        let clean = signals(&l, 0.1, &ev, &ev, grids);
        assert_eq!(clean, Signals::default());
        assert_eq!(clean.competitive_steps(0.4), ((0.0, 0.0), (0.0, 0.0)));
        // One step of eta = 0.05 from zero: the rival at 0.05, below 0.1 and above 0.3 * 0.1.
        l.step(3, 4);
        let s = signals(&l, 0.1, &ev, &ev, grids);
        assert!(s.quiet() && (s.crowded_t, s.crowded_o) == (1, 1), "{s:?}");
        assert_eq!(s.steps(0.4), (0.0, 0.0), "topographic reads nothing");
        let ((dt, d_o), (et, eo)) = s.competitive_steps(0.4);
        assert!(dt < 0.0 && d_o < 0.0 && et > 0.0 && eo > 0.0, "{s:?}");
        // Outside the quiet phase the rates move against their widths, RATE_SHARE times as far.
        let lock = Signals { breaks: 2, ..Default::default() };
        let ((dt, _), (et, _)) = lock.competitive_steps(0.4);
        assert!(dt > 0.0 && (et + RATE_SHARE * dt).abs() < 1e-15);
    }

    /// `competitive`'s hold of a one-to-one mapping: a pair strong but below the hold level
    /// makes its row and its column weak (and nothing else), and both widths narrow as for a
    /// crowded line, their rates rising; above the hold level it is quiet.
    #[test]
    fn a_pair_below_the_hold_level_is_weak() {
        let grids = layer_grids(BodyKind::Slide1d, 10, 10);
        let but_4: Vec<(usize, usize)> = (0..10).filter(|&i| i != 4).map(|i| (i, i)).collect();
        let mut l = stepped(10, 10, 0.5, &but_4, 60);
        l.step(4, 4);
        let ev = vec![100u32; 10];
        let s = signals(&l, 0.1, &ev, &ev, grids);
        assert_eq!(s, Signals { weak_t: 1, weak_o: 1, ..Default::default() });
        let ((dt, d_o), (et, eo)) = s.competitive_steps(0.4);
        assert!(dt < 0.0 && d_o < 0.0 && (et + RATE_SHARE * dt).abs() < 1e-15 && eo > 0.0, "{s:?}");
        for _ in 0..60 {
            l.step(4, 4);
        }
        assert_eq!(signals(&l, 0.1, &ev, &ev, grids), Signals::default());
    }

    /// `competitive`'s hold of a one-to-many layer: an o-node of 12 x 6 whose second partner is
    /// strong but below the hold level reads as sagging (and nothing else), and its column's
    /// wear slows: sigma_t narrows, eta_o falls; both partners above it read as quiet.
    #[test]
    fn a_weak_second_partner_is_sagging() {
        let grids = layer_grids(BodyKind::Slide1d, 12, 6);
        let but_7: Vec<(usize, usize)> = (0..12).filter(|&i| i != 7).map(|i| (i, i / 2)).collect();
        let mut l = stepped(12, 6, 0.5, &but_7, 60);
        let ev = (vec![100u32; 12], vec![100u32; 6]);
        // One step of eta = 0.5 from zero: node 7's weight to o-node 3 at 0.5.
        l.step(7, 3);
        let s = signals(&l, 0.1, &ev.0, &ev.1, grids);
        // (Node 7's own row, of one partner, is weak.)
        assert_eq!(s, Signals { sagging_o: 1, weak_t: 1, ..Default::default() });
        let ((dt, d_o), (et, eo)) = s.competitive_steps(0.4);
        assert!(dt < 0.0 && d_o == 0.0 && et > 0.0 && eo < 0.0, "{s:?}");
        assert_eq!(s.steps(0.4), (0.0, 0.0), "topographic reads nothing");
        for _ in 0..60 {
            l.step(7, 3);
        }
        assert_eq!(signals(&l, 0.1, &ev.0, &ev.1, grids), Signals::default());
    }

    /// A rate stays within its range and 1 / eta, does not rise where its losers may be a
    /// node's other partners, and does not move where eta * start > 1.
    #[test]
    fn rates_keep_their_bounds() {
        assert_eq!(rate_bounds(0.1, 0.5, 1), (0.5 / RATE_RANGE, 10.0));
        assert_eq!(rate_bounds(0.1, 0.2, 1), (0.2 / RATE_RANGE, 0.2 * RATE_RANGE));
        assert_eq!(rate_bounds(0.1, 0.25, 2), (0.25 / RATE_RANGE, 0.25));
        assert_eq!(rate_bounds(0.5, 4.0, 1), (4.0, 4.0));
        // 12 x 6: eta_t (column losers; a t-node has one partner) may rise, eta_o may not.
        let p = LearnerParams { adapt: Adapt::Competitive, eta_t: 0.5, eta_o: 0.25, ..Default::default() };
        let a = Adapter::new(&p, layer_grids(BodyKind::Slide1d, 12, 6), 4000, Thresholds::default()).unwrap();
        assert_eq!(a.rates, ((0.5 / RATE_RANGE, 10.0), (0.25 / RATE_RANGE, 0.25)));
        assert_eq!(a.floor.0, SIGMA_MIN);
        assert!(((-0.98 / (a.floor.1 * a.floor.1)).exp() - 0.98).abs() < 1e-12, "{:?}", a.floor);
    }

    /// The anneal schedule: the start value at trial 0, start / ANNEAL_FACTOR from
    /// ANNEAL_FRACTION of the plan on, geometric in between.
    #[test]
    fn anneal_follows_its_schedule() {
        let p = LearnerParams { adapt: Adapt::Anneal, sigma_t: 1.0, sigma_o: 2.0, ..Default::default() };
        let l = Learner::new(10, 10, p);
        let mut a = Adapter::new(&p, ((10, 1), (10, 1)), 4000, Thresholds::default()).unwrap();
        assert_eq!(a.update(0, &l), Steer { sigma: (1.0, 2.0), eta: None });
        let (st, so) = a.update(750, &l).sigma;
        assert!((st - 0.5f64.sqrt()).abs() < 1e-12 && (so - 2.0 * 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(a.update(1500, &l).sigma, (0.5, 1.0));
        assert_eq!(a.update(4000, &l).sigma, (0.5, 1.0));
        assert!(Adapter::new(&LearnerParams::default(), ((10, 1), (10, 1)), 4000, Thresholds::default()).is_none());
    }
}
