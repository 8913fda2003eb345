//! The learner's step in 8-lane kernels over [`crate::simd`]: a row's and a column's blocks
//! (whole lines, the blocks the masks mark, each line's window of a support, or each line's
//! list of a support's blocks), the winner's
//! update, the mirrors into the other matrix (or, with one copy, the row gathered from W and
//! written back), and the dispatch to one instruction set.

use super::{Consts, DIVERGENCE_BOUND, Learner, Rule, StepCounts};
use crate::simd::{Simd, WithSimd};
use crate::support::{LineWindows, Support};

/// What a step saw of one row or column.
#[derive(Debug, Clone, Copy, Default)]
struct LineUpdate {
    /// The total change (accumulated per lane k mod 8 in ascending order, then summed as a
    /// fixed tree, so the same on every instruction set and in both kernels).
    change: f64,
    /// Whether a weight left the sane bound.
    bad: bool,
    /// Mismatched weights (see [`Learner::set_watch`]) before and after, the winner not counted.
    before: u32,
    after: u32,
    /// Whether a true pair reached `matched`.
    crossed: bool,
    /// The rate the winner's lane computed (td_i or od_j).
    winner_rate: f64,
}

/// The loser rules of [`update_lines`], as const parameters.
const DECAY: u8 = 0;
const HEBBIAN: u8 = 1;
const DELTA: u8 = 2;

/// The watch levels of a block: a lane is fine when `lo <= w <= hi`; a true pair has
/// `lo = matched`, any other `hi = wrong`.
#[inline(always)]
fn levels<S: Simd>(s: S, truth: S::M, wrong: S::V, matched: S::V) -> (S::V, S::V) {
    (s.select(truth, matched, s.splat(f64::NEG_INFINITY)), s.select(truth, s.splat(f64::INFINITY), wrong))
}

/// What a block of lanes adds to the counts of a [`LineUpdate`]: mismatched lanes of `count`
/// before and after (a lane is fine at `lo <= w <= hi`), and whether a true lane reached `lo`.
#[inline(always)]
fn tally<S: Simd>(s: S, out: &mut LineUpdate, count: S::M, truth: S::M, (lo, hi): (S::V, S::V), old: S::V, new: S::V) {
    let (lo_old, lo_new) = (s.le(lo, old), s.le(lo, new));
    out.before += s.count(s.and_not(count, s.and(lo_old, s.le(old, hi))));
    out.after += s.count(s.and_not(count, s.and(lo_new, s.le(new, hi))));
    out.crossed |= s.count(s.and(truth, s.and_not(lo_new, lo_old))) > 0;
}

/// [`tally`] for the zero-skip regime, where losers only move down (their factor lies in
/// [0, 1]): a lane's status can change only if it drops below its level (`wrong`, or `matched`
/// for a true pair), which is rare, so the exact tally runs only for the blocks where some lane
/// has its level between its new and its old weight (the others add as much before as after,
/// which does not change the difference the counts are for). Two comparisons a block.
#[inline(always)]
fn tally_falling<S: Simd>(
    s: S,
    out: &mut LineUpdate,
    count: S::M,
    bits: u8,
    (wrong, matched): (S::V, S::V),
    old: S::V,
    new: S::V,
) {
    let truth = s.mask(bits);
    let level = s.select(truth, matched, wrong);
    if s.any(s.and(count, s.and(s.le(new, level), s.le(level, old)))) {
        tally(s, out, count, truth, levels(s, truth, wrong, matched), old, new);
    }
}

/// The kernels of a step, chosen before it (see [`Learner::step`]): each line's window of this
/// many blocks, the blocks the masks mark, or the whole lines (any rule).
#[derive(Debug, Clone, Copy)]
pub(super) enum Kernel {
    Windowed(usize),
    Listed,
    Marked(u64, u64),
    Lines,
}

/// [`Kernel`] as const parameters, one copy of the step each; windows of B blocks are
/// `WINDOWED + B - 1`.
const LISTED: u8 = 0;
const MARKED: u8 = 1;
const LINES: u8 = 2;
const WINDOWED: u8 = 3;
const WINDOWED_LAST: u8 = WINDOWED + crate::support::MAX_WINDOW_BLOCKS as u8 - 1;
const _: () = assert!(crate::support::MAX_WINDOW_BLOCKS == 4, "one copy of the step per window width");

/// The lane `k` alone.
#[inline(always)]
fn lane<S: Simd>(s: S, k: usize) -> S::M {
    s.and_not(s.first(k + 1), s.first(k))
}

/// The loser update of eq. 5 (self-decay and Hebbian): w (1 - c (1 - d)).
#[inline(always)]
fn decayed<S: Simd>(s: S, old: S::V, c: S::V, d: S::V) -> S::V {
    let one = s.splat(1.0);
    s.mul(old, s.sub(one, s.mul(c, s.sub(one, d))))
}

/// One row or column in [`update_lines`]: where it is, how its losers move, and what its blocks
/// have added up so far, on the instruction set of `s`.
struct Line<S: Simd> {
    s: S,
    v: *mut f64,
    sums: *mut f64,
    /// One byte of truth bits per block.
    truth: *const u8,
    n: usize,
    winner: usize,
    scale: S::V,
    c: S::V,
    delta: S::V,
    wrong: S::V,
    matched: S::V,
    acc: S::V,
    bad: S::M,
    /// The winner's rate, in its lane (windowed blocks).
    rate: S::V,
    out: LineUpdate,
}

/// A line's place and rule for [`Line::new`].
#[derive(Clone, Copy)]
pub(super) struct LineAt {
    v: *mut f64,
    sums: *mut f64,
    truth: *const u8,
    n: usize,
    winner: usize,
}

impl<S: Simd> Line<S> {
    /// A line at `at.v` with its sums at `at.sums`; [`Line::block`] needs both to be valid for
    /// `n.next_multiple_of(8)` values and not to overlap, and `at.truth` for `n.div_ceil(8)`.
    #[inline(always)]
    fn new(s: S, at: LineAt, scale: f64, c: f64, delta: f64, (wrong, matched): (f64, f64)) -> Self {
        Line {
            s,
            v: at.v,
            sums: at.sums,
            truth: at.truth,
            n: at.n,
            winner: at.winner,
            scale: s.splat(scale),
            c: s.splat(c),
            delta: s.splat(delta),
            wrong: s.splat(wrong),
            matched: s.splat(matched),
            acc: s.splat(0.0),
            bad: s.first(0),
            rate: s.splat(0.0),
            out: LineUpdate::default(),
        }
    }

    /// The block of lanes `b..b + 8`.
    ///
    /// # Safety
    /// As for [`Line::new`], and `b < n`.
    #[inline(always)]
    unsafe fn block<const RULE: u8, const FALLING: bool>(&mut self, b: usize) {
        let s = self.s;
        let one = s.splat(1.0);
        let live = s.first(self.n - b);
        // SAFETY: the block is within the n.next_multiple_of(8) values the caller guarantees.
        let (old, sums, bits) = unsafe { (s.load(self.v.add(b)), s.load(self.sums.add(b)), *self.truth.add(b / 8)) };
        let has_winner = (b..b + 8).contains(&self.winner);
        let mut d = if RULE == HEBBIAN { one } else { s.exp(s.mul(s.sub(old, sums), self.scale)) };
        let mut count = live;
        if has_winner {
            // The winner's own rate, for its update (eq. 3); 1 for the loop.
            self.out.winner_rate = s.lane(d, self.winner - b);
            let w = lane(s, self.winner - b);
            d = s.select(w, one, d);
            count = s.and_not(live, w);
        }
        let new = if RULE == DELTA {
            s.sub(old, s.mul(s.mul(self.c, s.sub(one, d)), self.delta))
        } else {
            decayed(s, old, self.c, d)
        };
        // SAFETY: as above.
        unsafe { self.commit::<FALLING>(b, (old, sums, new), live, count, bits) };
    }

    /// Stores a block's new weights and sums, adds its changes, checks the bound for the `live`
    /// lanes and counts the mismatched lanes of `count` (`bits`: the true ones), exactly
    /// (`FALLING` false) or with [`tally_falling`]'s quick check.
    ///
    /// # Safety
    /// As for the block that calls it.
    #[inline(always)]
    unsafe fn commit<const FALLING: bool>(
        &mut self,
        b: usize,
        (old, sums, new): (S::V, S::V, S::V),
        live: S::M,
        count: S::M,
        bits: u8,
    ) {
        let s = self.s;
        let change = s.sub(new, old);
        // SAFETY: as the caller guarantees.
        unsafe {
            s.store(self.v.add(b), new);
            s.store(self.sums.add(b), s.add(sums, change));
        }
        self.acc = s.add(self.acc, change);
        self.bad = s.or(self.bad, s.and_not(live, s.le(s.abs(new), s.splat(DIVERGENCE_BOUND))));
        if FALLING {
            tally_falling(s, &mut self.out, count, bits, (self.wrong, self.matched), old, new);
        } else {
            let truth = s.mask(bits);
            tally(s, &mut self.out, count, truth, levels(s, truth, self.wrong, self.matched), old, new);
        }
    }

    /// The self-decay block of lanes `b..b + 8` of a window, which need not start at a multiple
    /// of 8 (see [`update_windowed`]), with the block's bits of the window's lanes: the
    /// support's but the winner (`count`), the true pairs, and the winner. Lanes outside the
    /// support (padding included) are zero and stay zero, so they need no mask.
    ///
    /// # Safety
    /// As for [`Line::block`], with `b + 8` within the padded line.
    #[inline(always)]
    unsafe fn window_block(&mut self, b: usize, count: u8, truth: u8, winner: u8) {
        // SAFETY: as the caller guarantees.
        let (old, sums, x) = unsafe { self.window_inputs(b) };
        // SAFETY: as above.
        unsafe { self.window_apply(b, (old, sums, self.s.exp(x)), count, truth, winner) };
    }

    /// A window block's weights, sums and rate arguments (w - sum) / sigma^2.
    ///
    /// # Safety
    /// As for [`Line::window_block`].
    #[inline(always)]
    unsafe fn window_inputs(&self, b: usize) -> (S::V, S::V, S::V) {
        let s = self.s;
        // SAFETY: the block is within the padded line.
        let (old, sums) = unsafe { (s.load(self.v.add(b)), s.load(self.sums.add(b))) };
        (old, sums, s.mul(s.sub(old, sums), self.scale))
    }

    /// [`Line::window_block`] with the block's rates `d` computed.
    ///
    /// # Safety
    /// As for [`Line::window_block`].
    #[inline(always)]
    unsafe fn window_apply(&mut self, b: usize, (old, sums, d): (S::V, S::V, S::V), count: u8, truth: u8, winner: u8) {
        let s = self.s;
        let w = s.mask(winner);
        self.rate = s.select(w, d, self.rate);
        let new = decayed(s, old, self.c, s.select(w, s.splat(1.0), d));
        // SAFETY: as the caller guarantees.
        unsafe { self.commit::<true>(b, (old, sums, new), s.first(8), s.mask(count), truth) };
    }

    /// [`Line::finish`] of a window starting at `start`: lane k of the accumulator holds the
    /// indices congruent to `start + k` mod 8, so it is put back in index order before the sum.
    #[inline(always)]
    fn finish_window(mut self, start: usize) -> LineUpdate {
        self.out.winner_rate = self.s.lane(self.rate, self.winner.wrapping_sub(start) % 8);
        self.acc = self.s.rotate(self.acc, start % 8);
        self.finish()
    }

    /// A packed block of a [`crate::support::LineBlocks`] list: its first lane, and the bits of
    /// its lanes for [`Line::window_block`] (the support's but the winner, the true pairs of the
    /// line's truth bytes, the winner).
    ///
    /// # Safety
    /// The block lies within the line (its truth byte is read).
    #[inline(always)]
    unsafe fn listed(&self, packed: u32) -> (usize, u8, u8, u8) {
        let b = (packed >> 8) as usize;
        let winner = if self.winner / 8 == b { 1u8 << (self.winner % 8) } else { 0 };
        // SAFETY: block b lies within the line, whose truth holds a byte per block.
        let truth = unsafe { *self.truth.add(b) };
        (8 * b, packed as u8 & !winner, truth, winner)
    }

    #[inline(always)]
    fn finish(mut self) -> LineUpdate {
        self.out.bad = self.s.count(self.bad) > 0;
        self.out.change = self.s.tree(self.acc);
        self.out
    }
}

/// Moves the losers of a column and a row (in each, the lane `winner` keeps its weight: its rate
/// is taken as 1) and adds each change to the matching sum, 8 lanes at a time, the two lines'
/// blocks interleaved so that their independent work overlaps. `RULE`: DECAY
/// w (1 - c (1 - d)), HEBBIAN the same with d = 1, DELTA w - c (1 - d) delta, with the rates
/// d = exp((w - sum) * scale) computed in registers. The lanes past `n` of the last block are
/// padding: zero weights with zero sums, which move by exactly +0 (so they stay zero and add
/// nothing), and they are counted for nothing.
///
/// # Safety
/// As for [`Line::new`], for both lines, which must not overlap each other.
#[inline(always)]
unsafe fn update_lines<S: Simd, const RULE: u8>(mut a: Line<S>, mut b: Line<S>) -> (LineUpdate, LineUpdate) {
    for k in (0..a.n.max(b.n)).step_by(8) {
        // SAFETY: k < n for each line it is applied to.
        unsafe {
            if k < a.n {
                a.block::<RULE, false>(k);
            }
            if k < b.n {
                b.block::<RULE, false>(k);
            }
        }
    }
    (a.finish(), b.finish())
}

/// [`update_lines`] over only the blocks that `a_blocks` and `b_blocks` mark (bit k: lanes
/// 8k..8k + 8), which must include every block holding a non-zero weight and the winner's: the
/// others are zero losers, which stay exactly zero (see [`Learner::set_support`]).
///
/// # Safety
/// As for [`update_lines`].
#[inline(always)]
unsafe fn update_marked<S: Simd>(
    mut a: Line<S>,
    a_blocks: u64,
    mut b: Line<S>,
    b_blocks: u64,
) -> (LineUpdate, LineUpdate) {
    // Two plain loops (not one over both lines), so that each line's state stays in registers.
    let (mut ma, mut mb) = (a_blocks, b_blocks);
    while ma != 0 {
        let k = ma.trailing_zeros() as usize * 8;
        ma &= ma - 1;
        // SAFETY: a marked block lies below n.
        unsafe { a.block::<DECAY, true>(k) };
    }
    while mb != 0 {
        let k = mb.trailing_zeros() as usize * 8;
        mb &= mb - 1;
        // SAFETY: as above.
        unsafe { b.block::<DECAY, true>(k) };
    }
    (a.finish(), b.finish())
}

/// The self-decay step of [`update_lines`] over only each line's list of support blocks (see
/// [`crate::support::LineBlocks`]: aligned, ascending, holding every non-zero weight of the
/// line), the two lines' blocks side by side with their exps in lockstep where both have one.
/// The blocks are aligned, so each accumulator lane sums its indices in ascending order as in
/// [`update_lines`] (a skipped zero adds +0), and both give the same bits.
///
/// # Safety
/// As for [`update_lines`], and every block inside its padded line.
#[inline(always)]
unsafe fn update_listed<S: Simd>(mut a: Line<S>, ab: &[u32], mut b: Line<S>, bb: &[u32]) -> (LineUpdate, LineUpdate) {
    let both = ab.len().min(bb.len());
    // SAFETY: as the caller guarantees, for every block of both lists.
    unsafe {
        for m in 0..both {
            let ((pa, ca, ta, wa), (pb, cb, tb, wb)) = (a.listed(ab[m]), b.listed(bb[m]));
            let ((oa, sa, xa), (ob, sb, xb)) = (a.window_inputs(pa), b.window_inputs(pb));
            let (da, db) = a.s.exp2(xa, xb);
            a.window_apply(pa, (oa, sa, da), ca, ta, wa);
            b.window_apply(pb, (ob, sb, db), cb, tb, wb);
        }
        for &p in &ab[both..] {
            let (pa, ca, ta, wa) = a.listed(p);
            a.window_block(pa, ca, ta, wa);
        }
        for &p in &bb[both..] {
            let (pb, cb, tb, wb) = b.listed(p);
            b.window_block(pb, cb, tb, wb);
        }
    }
    (a.finish_window(0), b.finish_window(0))
}

/// A line's window for [`update_windowed`]: where it starts, and the bits of its lanes (see
/// [`Line::window_block`]).
#[derive(Debug, Clone, Copy)]
struct WindowAt {
    start: usize,
    /// Blocks of the window (1 to the kernel's B).
    blocks: usize,
    count: u32,
    truth: u32,
    winner: u32,
}

/// The self-decay step of [`update_lines`] over only the `B` blocks of each line's window
/// (see [`crate::support::LineWindows`]), which hold every non-zero weight of the line: the
/// others are zero losers, which stay exactly zero. Each lane's changes are summed in ascending
/// index order as in [`update_lines`] (a skipped zero adds +0, which changes no sum), so both
/// give the same bits.
///
/// # Safety
/// As for [`update_lines`], and the windows inside the padded lines.
#[inline(always)]
unsafe fn update_windowed<S: Simd, const B: usize>(
    mut a: Line<S>,
    aw: WindowAt,
    mut b: Line<S>,
    bw: WindowAt,
) -> (LineUpdate, LineUpdate) {
    for m in 0..B {
        // SAFETY: as the caller guarantees.
        unsafe { window_blocks(&mut a, &aw, &mut b, &bw, m) };
    }
    (a.finish_window(aw.start), b.finish_window(bw.start))
}

/// Block `m` of two lines' windows (see [`update_windowed`]). Every window has a first block;
/// the others only where the line needs them. Where both lines have the block, their exps run
/// in lockstep (`exp2`).
///
/// # Safety
/// As for [`update_windowed`].
#[inline(always)]
unsafe fn window_blocks<S: Simd>(a: &mut Line<S>, aw: &WindowAt, b: &mut Line<S>, bw: &WindowAt, m: usize) {
    let byte = |x: u32| (x >> (8 * m)) as u8;
    let (pa, pb) = (aw.start + 8 * m, bw.start + 8 * m);
    let (ha, hb) = (m == 0 || m < aw.blocks, m == 0 || m < bw.blocks);
    // SAFETY: as the caller guarantees.
    unsafe {
        if ha && hb {
            let ((oa, sa, xa), (ob, sb, xb)) = (a.window_inputs(pa), b.window_inputs(pb));
            let (da, db) = a.s.exp2(xa, xb);
            a.window_apply(pa, (oa, sa, da), byte(aw.count), byte(aw.truth), byte(aw.winner));
            b.window_apply(pb, (ob, sb, db), byte(bw.count), byte(bw.truth), byte(bw.winner));
        } else if ha {
            a.window_block(pa, byte(aw.count), byte(aw.truth), byte(aw.winner));
        } else if hb {
            b.window_block(pb, byte(bw.count), byte(bw.truth), byte(bw.winner));
        }
    }
}

/// Where a step at (i, j) reads and writes: its two lines (column j of W and row i, column i of
/// Wt), both matrices with their column strides, and the winner's weight before the step.
#[derive(Clone, Copy)]
struct StepAt {
    i: usize,
    j: usize,
    col_at: LineAt,
    row_at: LineAt,
    wp: *mut f64,
    tp: *mut f64,
    cs_w: usize,
    cs_t: usize,
    wij: f64,
}

/// What a step's mirrors copy into the other matrix: each line's window's support lanes, or the
/// blocks the masks mark (the whole lines with `None`).
#[derive(Clone, Copy)]
enum Mirror {
    /// The two lines' windows, and their lanes (see [`LineWindows::lanes`]) in the learner's
    /// support, which the step does not change.
    Windows(crate::support::Window, crate::support::Window, (*const [u8; 32], *const [u8; 32], usize)),
    Blocks(Option<(u64, u64)>),
    /// Mirrored by the kernel already.
    Done,
}

/// The mirror of a windowed step at (i, j) (see [`Mirror::Windows`]).
#[inline(always)]
fn mirror_of(w: &LineWindows, i: usize, j: usize) -> Mirror {
    Mirror::Windows(w.col[j], w.row[i], (&w.col_lanes[j], &w.row_lanes[i], w.lanes))
}

/// [`update_windowed`] for two steps' columns and rows at once, block by block, so that the two
/// steps' blocks follow each other closely: each line's result is the same as alone.
///
/// # Safety
/// As for [`update_windowed`], for each pair of lines.
#[inline(always)]
unsafe fn update_windowed_four<S: Simd, const B: usize>(lines: [(Line<S>, WindowAt); 4]) -> [LineUpdate; 4] {
    let [(mut a, aw), (mut b, bw), (mut c, cw), (mut d, dw)] = lines;
    for m in 0..B {
        let has = |w: &WindowAt| m == 0 || m < w.blocks;
        // SAFETY: as the caller guarantees.
        unsafe {
            if has(&aw) && has(&bw) && has(&cw) && has(&dw) {
                // All four inputs, then all four exps, then the updates: the two steps' chains
                // as close together as they go. (No closure touches a vector here: out of line, a
                // closure would lack the kernel's target features.)
                let (pa, pb, pc, pd) = (aw.start + 8 * m, bw.start + 8 * m, cw.start + 8 * m, dw.start + 8 * m);
                let (ia, ib) = (a.window_inputs(pa), b.window_inputs(pb));
                let (ic, id) = (c.window_inputs(pc), d.window_inputs(pd));
                let (ea, eb) = a.s.exp2(ia.2, ib.2);
                let (ec, ed) = a.s.exp2(ic.2, id.2);
                let byte = |bits: u32| (bits >> (8 * m)) as u8;
                a.window_apply(pa, (ia.0, ia.1, ea), byte(aw.count), byte(aw.truth), byte(aw.winner));
                b.window_apply(pb, (ib.0, ib.1, eb), byte(bw.count), byte(bw.truth), byte(bw.winner));
                c.window_apply(pc, (ic.0, ic.1, ec), byte(cw.count), byte(cw.truth), byte(cw.winner));
                d.window_apply(pd, (id.0, id.1, ed), byte(dw.count), byte(dw.truth), byte(dw.winner));
            } else {
                window_blocks(&mut a, &aw, &mut b, &bw, m);
                window_blocks(&mut c, &cw, &mut d, &dw, m);
            }
        }
    }
    [a.finish_window(aw.start), b.finish_window(bw.start), c.finish_window(cw.start), d.finish_window(dw.start)]
}

/// Copies lanes `0..n` of `src` to `dst + k * stride`, only within the blocks of 8 that
/// `blocks` marks (all of them when `None`).
///
/// # Safety
/// `src` valid for reading `n` values, `dst + k * stride` for writing for every `k < n`.
#[inline(always)]
unsafe fn copy_strided(src: *const f64, n: usize, blocks: Option<u64>, dst: *mut f64, stride: usize) {
    match blocks {
        None => (0..n).for_each(|k| {
            // SAFETY: k < n, as the caller guarantees.
            unsafe { *dst.add(k * stride) = *src.add(k) }
        }),
        Some(mut m) => {
            while m != 0 {
                let b = m.trailing_zeros() as usize * 8;
                m &= m - 1;
                (b..n.min(b + 8)).for_each(|k| {
                    // SAFETY: k < n, as the caller guarantees.
                    unsafe { *dst.add(k * stride) = *src.add(k) }
                });
            }
        }
    }
}

/// Copies lane `e` of `src` to `dst + e * stride` for each set bit `e` of `bits`.
///
/// # Safety
/// `src` valid for reading, and `dst + e * stride` for writing, at every such `e`.
#[inline(always)]
unsafe fn copy_lanes(src: *const f64, mut bits: u32, dst: *mut f64, stride: usize) {
    while bits != 0 {
        let e = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        // SAFETY: as the caller guarantees.
        unsafe { *dst.add(e * stride) = *src.add(e) };
    }
}

/// Copies lane `e` of `src` to `dst + e * stride` for the first `n` offsets `e` of `lanes`.
///
/// # Safety
/// `src` valid for reading, and `dst + e * stride` for writing, at every such `e`.
#[inline(always)]
unsafe fn copy_listed(src: *const f64, lanes: &[u8; 32], n: usize, dst: *mut f64, stride: usize) {
    for &e in &lanes[..n.min(32)] {
        let e = e as usize;
        // SAFETY: as the caller guarantees.
        unsafe { *dst.add(e * stride) = *src.add(e) };
    }
}

/// Loads lanes `0..8` of `dst`: lane e from `src + e * stride` for each set bit e of `bits`,
/// +0 for the others.
///
/// # Safety
/// `dst` valid for writing 8 values, and `src + e * stride` for reading at every such `e`.
#[inline(always)]
unsafe fn gather_lanes(src: *const f64, bits: u32, stride: usize, dst: *mut f64) {
    for e in 0..8 {
        // SAFETY: as the caller guarantees.
        unsafe { *dst.add(e) = if bits >> e & 1 == 1 { *src.add(e * stride) } else { 0.0 } };
    }
}

/// A step on the kernel `K` (see [`Learner::step_with`]), for [`crate::simd::Arch::vectorize`]:
/// one function for each kernel and instruction set, compiled with its target features.
struct StepOn<'a, const K: u8> {
    learner: &'a mut Learner,
    i: usize,
    j: usize,
    kernel: Kernel,
}

impl<const K: u8> WithSimd for StepOn<'_, K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, s: S) {
        self.learner.step_lanes::<S, K>(s, self.i, self.j, self.kernel)
    }
}

/// Two learners' steps on windows of `B` blocks (see [`Learner::pair_with`]), for
/// [`crate::simd::Arch::vectorize`].
struct PairOn<'a, const B: usize> {
    a: &'a mut Learner,
    ea: (usize, usize),
    b: &'a mut Learner,
    eb: (usize, usize),
}

impl<const B: usize> WithSimd for PairOn<'_, B> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, s: S) {
        Learner::pair_lanes::<S, B>(s, self.a, self.ea, self.b, self.eb)
    }
}

impl Learner {
    /// [`Learner::step`] with its kernel chosen, on the learner's instruction set. Each kernel on
    /// each instruction set is its own function (one function holding them all spilled most of
    /// its registers).
    #[inline(always)]
    pub(super) fn step_with(&mut self, i: usize, j: usize, kernel: Kernel) {
        let arch = self.arch;
        macro_rules! on {
            ($k:expr) => {
                arch.vectorize(StepOn::<{ $k }> { learner: self, i, j, kernel })
            };
        }
        match kernel {
            Kernel::Windowed(1) => on!(WINDOWED),
            Kernel::Windowed(2) => on!(WINDOWED + 1),
            Kernel::Windowed(3) => on!(WINDOWED + 2),
            Kernel::Windowed(_) => on!(WINDOWED + 3),
            Kernel::Listed => on!(LISTED),
            Kernel::Marked(..) => on!(MARKED),
            Kernel::Lines => on!(LINES),
        }
    }

    /// [`Learner::step_pair`] with both kernels chosen: side by side where both take windows of
    /// the same width on the same instruction set, else one after the other.
    pub(super) fn pair_with(
        a: &mut Learner,
        ea: (usize, usize),
        ka: Kernel,
        b: &mut Learner,
        eb: (usize, usize),
        kb: Kernel,
    ) {
        let blocks = match (ka, kb) {
            (Kernel::Windowed(x), Kernel::Windowed(y)) if x == y && a.arch == b.arch => x,
            _ => {
                a.step_with(ea.0, ea.1, ka);
                b.step_with(eb.0, eb.1, kb);
                return;
            }
        };
        let arch = a.arch;
        match blocks {
            1 => arch.vectorize(PairOn::<1> { a, ea, b, eb }),
            2 => arch.vectorize(PairOn::<2> { a, ea, b, eb }),
            3 => arch.vectorize(PairOn::<3> { a, ea, b, eb }),
            _ => arch.vectorize(PairOn::<4> { a, ea, b, eb }),
        }
    }

    /// [`Learner::step_pair`] where both steps take windows of `B` blocks (checked by the caller).
    #[inline(always)]
    fn pair_lanes<S: Simd, const B: usize>(
        s: S,
        a: &mut Learner,
        (i, j): (usize, usize),
        b: &mut Learner,
        (k, l): (usize, usize),
    ) {
        let (ata, atb) = (a.step_at(i, j), b.step_at(k, l));
        fn windows(x: &Learner) -> &LineWindows {
            x.support.as_deref().and_then(Support::windows).expect("windowed kernel")
        }
        let (wa, wb) = (windows(a), windows(b));
        let (ma, mb) = (mirror_of(wa, i, j), mirror_of(wb, k, l));
        let (ca, ra) = a.window_lines(s, &ata, wa);
        let (cb, rb) = b.window_lines(s, &atb, wb);
        // SAFETY: as for the windowed kernel of `step_lanes`, for each learner.
        let [ca, ra, cb, rb] = unsafe { update_windowed_four::<S, B>([ca, ra, cb, rb]) };
        let da = a.p.eta * (ca.winner_rate * ra.winner_rate - ata.wij);
        let db = b.p.eta * (cb.winner_rate * rb.winner_rate - atb.wij);
        a.finish_step(ata, (ca, ra), da, ma);
        b.finish_step(atb, (cb, rb), db, mb);
    }

    /// Which kernel the step at (i, j) takes (see [`Kernel`]).
    #[inline(always)]
    pub(super) fn kernel(&mut self, i: usize, j: usize) -> Kernel {
        if self.windowed != 0 {
            if let Some(s) = &self.support
                && s.contains(i, j)
            {
                return if self.windowed == super::LISTED {
                    Kernel::Listed
                } else {
                    Kernel::Windowed(self.windowed as usize)
                };
            }
            self.within_support = false;
            self.refresh_windowed();
        }
        // Every kernel but the lists reads row i from Wt (a learner may start with one copy).
        if !self.transposed() {
            self.fit_copies();
        }
        if !self.skips_zeros() || self.col_blocks.is_empty() {
            return Kernel::Lines;
        }
        // (A support without windows only needs its `within_support` kept.)
        if self.uses_support() && !self.support.as_deref().expect("uses_support").contains(i, j) {
            self.within_support = false;
        }
        // The blocks that may hold a non-zero weight, the winner's included.
        Kernel::Marked(self.col_blocks[j] | 1 << (i / 8), self.row_blocks[i] | 1 << (j / 8))
    }

    /// Where a step at (i, j) reads and writes (see [`StepAt`]).
    #[inline(always)]
    fn step_at(&mut self, i: usize, j: usize) -> StepAt {
        let (nt, no) = (self.nt(), self.no());
        // Checked in `step` and `step_pair`; again here, as the unsafe code below relies on it.
        assert!(i < nt && j < no);
        let (cs_w, cs_t) = (self.w.col_stride() as usize, self.wt.col_stride() as usize);
        let (ntb, nob) = (nt.div_ceil(8), no.div_ceil(8));
        // Fixed at construction (`padded_zeros`, `new`, `Watch`); checked in debug builds.
        debug_assert!(cs_w >= 8 * ntb, "faer columns padded to whole 8-lane blocks");
        debug_assert!(if self.transposed() { cs_t >= 8 * nob } else { self.scratch.len() >= 8 * nob });
        debug_assert!(self.rows.len() >= 8 * ntb && self.cols.len() >= 8 * nob, "sums padded to whole blocks");
        debug_assert!(self.watch.col.len() >= no * ntb && self.watch.row.len() >= nt * nob, "a truth byte per block");
        let (wp, tp) = (self.w.as_ptr_mut(), self.wt.as_ptr_mut());
        // SAFETY: column j of W and column i of Wt hold whole blocks (i < nt, j < no, and the
        // padding above), and so does the scratch row where W is the only copy (`fit_copies`);
        // they are in distinct allocations, apart from the sums.
        let (col, row) = unsafe {
            let row = if self.transposed() { tp.add(i * cs_t) } else { self.scratch.as_mut_ptr() };
            (wp.add(j * cs_w), row)
        };
        let (rows, cols) = (self.rows.as_mut_ptr(), self.cols.as_mut_ptr());
        let (ct, rt) = (self.watch.col.as_ptr(), self.watch.row.as_ptr());
        // SAFETY: j < no and i < nt (asserted above), and the truth holds ntb bytes a column and
        // nob a row (`Watch`), so both offsets lie within their arrays.
        let (col_truth, row_truth) = unsafe { (ct.add(j * ntb), rt.add(i * nob)) };
        StepAt {
            i,
            j,
            col_at: LineAt { v: col, sums: rows, truth: col_truth, n: nt, winner: i },
            row_at: LineAt { v: row, sums: cols, truth: row_truth, n: no, winner: j },
            wp,
            tp,
            cs_w,
            cs_t,
            // SAFETY: i < nt.
            wij: unsafe { *col.add(i) },
        }
    }

    /// The self-decay lines of a windowed step at `at`, with their windows (see
    /// [`update_windowed`]): a line's window, its lanes' bits, and its winner (inside the window).
    #[inline(always)]
    fn window_lines<S: Simd>(&self, s: S, at: &StepAt, w: &LineWindows) -> ((Line<S>, WindowAt), (Line<S>, WindowAt)) {
        let on = self.watch.set as u32;
        let window = |w: &crate::support::Window, winner: usize| {
            let (start, blocks) = (w.start as usize, w.blocks as usize);
            let bit = 1u32 << (winner - start);
            WindowAt { start, blocks, count: w.bits & !bit, truth: w.truth * on, winner: bit }
        };
        let Consts { ist, iso, ct, co, .. } = self.k;
        let levels = (self.watch.wrong, self.watch.matched);
        (
            (Line::new(s, at.col_at, ist, ct, 0.0, levels), window(&w.col[at.j], at.i)),
            (Line::new(s, at.row_at, iso, co, 0.0, levels), window(&w.row[at.i], at.j)),
        )
    }

    /// The step, written once over 8-lane vectors: the same IEEE operations in the same order on
    /// every instruction set. Whole blocks of 8 are read past the end of a row or column: faer
    /// pads every column to a multiple of 8, and the sums are padded too.
    #[inline(always)]
    fn step_lanes<S: Simd, const K: u8>(&mut self, s: S, i: usize, j: usize, kernel: Kernel) {
        let p = self.p;
        let at = self.step_at(i, j);
        let (col_at, row_at, wij) = (at.col_at, at.row_at, at.wij);
        // Anchoring rates (eq. 4): td_k = exp(-(R_k - W[k,j]) / sigma_t^2) and
        // od_l = exp(-(C_l - W[i,l]) / sigma_o^2); 1 under the Hebbian baseline.
        let Consts { ist, iso, ct, co, .. } = self.k;
        let levels = (self.watch.wrong, self.watch.matched);
        // K says which kernel this copy of the step holds; `kernel` carries its data.
        let marked = match (K, kernel) {
            (MARKED, Kernel::Marked(cb, rb)) => Some((cb, rb)),
            (LINES, Kernel::Lines) | (LISTED, Kernel::Listed) => None,
            (WINDOWED..=WINDOWED_LAST, Kernel::Windowed(b)) if b == (K - WINDOWED + 1) as usize => None,
            _ => unreachable!("the kernel of step_lanes::<K> is K"),
        };
        if K == LISTED {
            return self.listed_step(s, at);
        }
        let windows = if K >= WINDOWED { self.support.as_deref().and_then(Support::windows) } else { None };
        // Losers (eq. 5) of column j (k != i) and of row i (l != j), their rates computed block by
        // block in registers. Self-decay and Hebbian losers do not depend on the winner's delta,
        // so the winner's own rates come out of the same pass; winner-delta needs them first.
        // Only the whole-lines copy (K = LINES) serves other rules than self-decay.
        let rule = if K == LINES { p.rule } else { Rule::SelfDecay };
        let (c, r, delta) = match rule {
            Rule::SelfDecay | Rule::Hebbian => {
                let lines =
                    move || (Line::new(s, col_at, ist, ct, 0.0, levels), Line::new(s, row_at, iso, co, 0.0, levels));
                let (c, r) = match (rule, windows) {
                    // (Only one of these arms is reachable in each copy of the step.)
                    // SAFETY: column j of W and rows hold ntp values, row i of Wt and cols nop values
                    // (`step_at`); the column is not the row (different matrices), and neither overlaps
                    // the sums; the truth bytes were checked in `step_at`.
                    (Rule::Hebbian, _) => unsafe {
                        let (cl, rl) = lines();
                        update_lines::<S, HEBBIAN>(cl, rl)
                    },
                    (_, Some(w)) => {
                        let ((cl, ca), (rl, ra)) = self.window_lines(s, &at, w);
                        // SAFETY: as for the Hebbian lines; the windows lie inside the padded lines and
                        // hold every non-zero weight of theirs (`Support`, and `uses_support`).
                        unsafe {
                            match K - WINDOWED {
                                0 => update_windowed::<S, 1>(cl, ca, rl, ra),
                                1 => update_windowed::<S, 2>(cl, ca, rl, ra),
                                2 => update_windowed::<S, 3>(cl, ca, rl, ra),
                                _ => update_windowed::<S, 4>(cl, ca, rl, ra),
                            }
                        }
                    }
                    (_, None) if let Some((cb, rb)) = marked => {
                        let (cl, rl) = lines();
                        // SAFETY: as for the Hebbian lines; the marked blocks hold every non-zero weight
                        // (`Learner::kernel` chose them from the block marks).
                        unsafe { update_marked::<S>(cl, cb, rl, rb) }
                    }
                    (_, None) => {
                        let (cl, rl) = lines();
                        // SAFETY: as for the Hebbian lines.
                        unsafe { update_lines::<S, DECAY>(cl, rl) }
                    }
                };
                (c, r, p.eta * (c.winner_rate * r.winner_rate - wij))
            }
            Rule::WinnerDelta => self.winner_delta_lines(s, &at),
        };
        let mirror = match windows {
            Some(w) => mirror_of(w, i, j),
            None => Mirror::Blocks(marked),
        };
        self.finish_step(at, (c, r), delta, mirror);
    }

    /// The self-decay step at `at` over each line's list of support blocks (see
    /// [`update_listed`]), its mirrors included: only the support's lanes of those blocks can
    /// have changed, and they are copied into the other matrix here, the winner excepted (its two
    /// copies are stored by [`Learner::finish_step`]).
    #[inline(always)]
    fn listed_step<S: Simd>(&mut self, s: S, at: StepAt) {
        let Consts { ist, iso, ct, co, .. } = self.k;
        let levels = (self.watch.wrong, self.watch.matched);
        let (cl, rl) = (Line::new(s, at.col_at, ist, ct, 0.0, levels), Line::new(s, at.row_at, iso, co, 0.0, levels));
        let (i, j) = (at.i, at.j);
        let blocks = self.support.as_deref().expect("listed kernel").blocks();
        let (cb, rb) = (blocks.col(j), blocks.row(i));
        if !self.transposed() {
            // W is the only copy: the row's blocks are gathered into the scratch row (its
            // support lanes from W, the others +0, as they are in W), and scattered back below.
            for &p in rb {
                let b = (p >> 8) as usize * 8;
                // SAFETY: a block's lanes lie below the padded no, within the scratch row, and
                // its support lanes below no, so W's entries (i, l) are within W.
                unsafe { gather_lanes(at.wp.add(b * at.cs_w + i), p & 0xff, at.cs_w, at.row_at.v.add(b)) };
            }
        }
        // SAFETY: as for the lines of `step_lanes`; the blocks of the support's lists lie inside
        // the lines (`LineBlocks`) and hold every non-zero weight of theirs (`uses_support`).
        let (c, r) = unsafe { update_listed::<S>(cl, cb, rl, rb) };
        // SAFETY: a block's lanes lie below nt (column) and no (row), so the mirrors stay within
        // Wt (no x nt) and W (nt x no); the winner's lanes are left out. With one copy only the
        // row goes back (from the scratch row into W).
        unsafe {
            if self.transposed() {
                for &p in cb {
                    let b = (p >> 8) as usize * 8;
                    let bits = (p & 0xff) & !(((i / 8 == b / 8) as u32) << (i % 8));
                    copy_lanes(at.col_at.v.add(b), bits, at.tp.add(b * at.cs_t + j), at.cs_t);
                }
            }
            for &p in rb {
                let b = (p >> 8) as usize * 8;
                let bits = (p & 0xff) & !(((j / 8 == b / 8) as u32) << (j % 8));
                copy_lanes(at.row_at.v.add(b), bits, at.wp.add(b * at.cs_w + i), at.cs_w);
            }
        }
        let delta = self.p.eta * (c.winner_rate * r.winner_rate - at.wij);
        self.finish_step(at, (c, r), delta, Mirror::Done);
    }

    /// The losers of a winner-delta step at `at` (whole lines), and the winner's delta, which
    /// they need first.
    #[inline(always)]
    fn winner_delta_lines<S: Simd>(&self, s: S, at: &StepAt) -> (LineUpdate, LineUpdate, f64) {
        let (p, wij, Consts { ist, iso, .. }) = (self.p, at.wij, self.k);
        let tdi = crate::fastexp::exp((wij - self.rows[at.i]) * ist);
        let odj = crate::fastexp::exp((wij - self.cols[at.j]) * iso);
        let delta = p.eta * (tdi * odj - wij);
        let levels = (self.watch.wrong, self.watch.matched);
        let (cl, rl) = (
            Line::new(s, at.col_at, ist, p.eta_t, delta, levels),
            Line::new(s, at.row_at, iso, p.eta_o, delta, levels),
        );
        // SAFETY: as for the lines of `step_lanes`.
        let (c, r) = unsafe { update_lines::<S, DELTA>(cl, rl) };
        (c, r, delta)
    }

    /// The rest of a step after its lines: the winner's own update by `delta`, the step's counts
    /// (the lines did not count the winner), the mirrors of what changed, the sums, the block
    /// marks and the divergence check.
    #[inline(always)]
    fn finish_step(&mut self, at: StepAt, (c, r): (LineUpdate, LineUpdate), delta: f64, mirror: Mirror) {
        let StepAt { i, j, wij, wp, tp, cs_w, cs_t, .. } = at;
        let (col, row, nt, no) = (at.col_at.v, at.row_at.v, at.col_at.n, at.row_at.n);
        let new = wij + delta;
        let bad = c.bad | r.bad | !(new.abs() <= DIVERGENCE_BOUND);
        // The lines did not count the winner; it is counted here, at its own update.
        let is_true = self.watch.is_true(i, j);
        let mism = |w: f64| self.watch.mismatched(is_true, w) as u32;
        self.last = Some(StepCounts {
            i,
            j,
            before: c.before + r.before + mism(wij),
            after: c.after + r.after + mism(new),
            crossed: c.crossed | r.crossed | (is_true && new >= self.watch.matched && !(wij >= self.watch.matched)),
        });
        // SAFETY: i < nt, j < no; then the mirrors stay within W (nt x no) and Wt (no x nt).
        unsafe {
            *col.add(i) = new;
            *row.add(j) = new;
            // The mirrors of what the step may have changed: column j into row j of Wt, and row
            // i into row i of W.
            match mirror {
                // Only the support's lanes of the two windows can have changed; the winner's
                // two copies are stored above.
                // (The winner's lanes among them copy its new weight, stored in both lines above.)
                Mirror::Windows(cw, rw, (cl, rl, n)) => {
                    let (cs, rs) = (cw.start as usize, rw.start as usize);
                    // (The lane lists are the support's, alive as long as the learner.)
                    copy_listed(col.add(cs), &*cl, n, tp.add(cs * cs_t + j), cs_t);
                    copy_listed(row.add(rs), &*rl, n, wp.add(rs * cs_w + i), cs_w);
                }
                Mirror::Blocks(marked) => {
                    copy_strided(col, nt, marked.map(|m| m.0), tp.add(j), cs_t);
                    copy_strided(row, no, marked.map(|m| m.1), wp.add(i), cs_w);
                }
                Mirror::Done => {}
            }
        }
        self.cols[j] += c.change + delta;
        self.rows[i] += r.change + delta;
        if self.col_blocks.len() == no {
            // The winner may have become non-zero.
            self.col_blocks[j] |= 1 << (i / 8);
            self.row_blocks[i] |= 1 << (j / 8);
        }
        if bad {
            self.sane = false;
        }
        self.after_update();
    }
}
