//! The step over each line's list of support blocks (skin-scale bodies, whose 2-D patches span
//! several grid rows, so that no single window covers a line's support), with W as the only copy
//! of the weights and with both copies, against the whole-lines step and the masked step: the
//! same bits in every weight and sum, and the same counts of the matching error, on streams of
//! 2-D patch events (and decays) over grids of up to 11 x 11 nodes, and once on a network of more
//! than 512 nodes a side (where the masks do not exist).

use crossanchor::body::{EventTable, Truth};
use crossanchor::learner::{Learner, LearnerParams, RESUM_INTERVAL, Rule};
use crossanchor::simd::Isa;
use crossanchor::support::Support;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;

/// `count` events (i, j) of a 2-D patch body on a `side x side` grid for both layers: j lies
/// within `radius` grid steps of i in both directions (so a line's support spans about
/// 2 radius + 1 grid rows), with the true pairs (k, k).
fn patch_stream(side: usize, radius: usize, count: usize, seed: u64) -> (Vec<(usize, usize)>, Truth, EventTable) {
    let n = side * side;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let r = radius as i64;
    let ev: Vec<(usize, usize)> = (0..count)
        .map(|_| {
            let i = rng.random_range(0..n);
            let (y, x) = ((i / side) as i64, (i % side) as i64);
            let dy = rng.random_range(-r..=r);
            let dx = rng.random_range(-r..=r);
            let (y2, x2) = ((y + dy).clamp(0, side as i64 - 1), (x + dx).clamp(0, side as i64 - 1));
            (i, (y2 * side as i64 + x2) as usize)
        })
        .collect();
    let mut p = vec![0.0; n * n];
    for &(i, j) in &ev {
        p[i * n + j] = 1.0;
    }
    let truth = Truth::from_pairs(n, n, (0..n).map(|k| (k, k)));
    (ev, truth, EventTable { nt: n, no: n, p, p_none: vec![0.0; n] })
}

fn bits(l: &Learner) -> Vec<u64> {
    let w = (0..l.nt()).flat_map(|i| l.row(i).to_vec());
    w.chain(l.row_sums().iter().copied()).chain(l.col_sums().iter().copied()).map(f64::to_bits).collect()
}

fn counts(l: &Learner) -> Option<(usize, usize, i64, bool)> {
    l.last_step().map(|s| (s.i, s.j, s.change(), s.crossed))
}

/// Four learners on one stream: block lists with one copy of W (`a`, the default with lists) and
/// with two (`d`), masks (`b`, lists off) and whole lines (`c`, no zero skip); `a` and `d` on
/// `isa` where the processor has it.
fn four(n: usize, p: LearnerParams, support: &Arc<Support>, truth: &Truth, isa: Isa) -> [Learner; 4] {
    let mut a = Learner::new(n, n, p);
    a.set_support(support.clone());
    a.set_watch(0.1, 0.8, truth);
    let mut b = a.clone();
    b.set_block_lists(Some(false));
    a.set_block_lists(Some(true));
    let mut c = a.clone();
    c.set_zero_skip(false);
    if isa.available() {
        a.set_isa(isa).expect("available");
    }
    let mut d = a.clone();
    d.set_one_copy(Some(false));
    // (Where one window holds each line's support, the steps take the windows, with two copies.)
    assert_eq!(a.has_one_copy(), a.lanes_visited() == "block lists");
    assert!(!d.has_one_copy() && !b.has_one_copy() && !c.has_one_copy());
    [a, b, c, d]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Block lists, masks and whole lines give the same bits and counts at every step, past the
    /// re-summation interval (which then sums only the support's entries).
    #[test]
    fn block_lists_change_no_bit(
        side in 4..=11usize,
        radius in 1..=3usize,
        seed in any::<u64>(),
        long in any::<bool>(),
        eta in 0.01..=0.5f64,
        eta_t in 0.0..=2.0f64,
        eta_o in 0.0..=2.0f64,
        sigma in 0.2..=3.0f64,
        isa in prop_oneof![Just(Isa::Baseline), Just(Isa::Avx2), Just(Isa::Avx512)],
        decay_every in prop_oneof![Just(0usize), 5..=40usize],
    ) {
        let count = if long { RESUM_INTERVAL as usize + 300 } else { 200 };
        let (ev, truth, table) = patch_stream(side, radius, count, seed);
        let n = side * side;
        let support = Arc::new(Support::new(&table, &truth));
        let p = LearnerParams { rule: Rule::SelfDecay, eta, eta_t, eta_o, sigma_t: sigma, sigma_o: sigma, ..Default::default() }
            .validate()
            .expect("valid parameters");
        let mut ls = four(n, p, &support, &truth, isa);
        for (k, &(i, j)) in ev.iter().enumerate() {
            // Now and then a touch with no occlusion (`no_occlusion = "decay"`) instead.
            let decays = decay_every > 0 && k % decay_every == decay_every - 1;
            for l in &mut ls {
                if decays { l.decay(i) } else { l.step(i, j) }
            }
            let [a, b, c, d] = &ls;
            for x in [a, b, d] {
                prop_assert_eq!(counts(x), counts(c), "step {} ({}, {}): counts, {}", k + 1, i, j, x.lanes_visited());
            }
            if k % 16 == 0 || k + 1 == ev.len() {
                for (x, what) in [(a, "one copy"), (b, "masks"), (d, "two copies")] {
                    prop_assert_eq!(bits(x), bits(c), "step {}: {} ({}) changed a bit", k + 1, x.lanes_visited(), what);
                }
            }
        }
        prop_assert_eq!(ls[0].has_one_copy(), ls[0].lanes_visited() == "block lists", "the lists keep one copy");
    }
}

/// The streams above do reach the block lists (a patch of radius 2 on an 8 x 8 grid spans
/// 5 grid rows: 33 lanes, more than one window holds), and leave them for good after a step
/// outside the support. Where the masks exist, the engine takes them unless told otherwise.
#[test]
fn patch_streams_take_the_block_lists() {
    let (ev, truth, table) = patch_stream(8, 2, 400, 7);
    let support = Arc::new(Support::new(&table, &truth));
    let mut l = Learner::new(
        64,
        64,
        LearnerParams { eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() },
    );
    l.set_support(support.clone());
    assert_eq!(l.lanes_visited(), "masks");
    l.set_block_lists(Some(true));
    assert_eq!(l.lanes_visited(), "block lists");
    assert!(l.has_one_copy(), "the lists take one copy of W");
    for &(i, j) in &ev {
        l.step(i, j);
    }
    assert_eq!(l.lanes_visited(), "block lists");
    let mut twin = l.clone();
    twin.set_one_copy(Some(false));
    let outside =
        (0..64 * 64).map(|k| (k / 64, k % 64)).find(|&(i, j)| !support.contains(i, j)).expect("a pair outside");
    l.step(outside.0, outside.1);
    twin.step(outside.0, outside.1);
    assert_eq!(l.lanes_visited(), "masks", "a step outside the support turns the lists off");
    assert!(!l.has_one_copy(), "and rebuilds the second copy");
    for &(i, j) in &ev[..50] {
        l.step(i, j);
        twin.step(i, j);
    }
    assert!(bits(&l) == bits(&twin), "the rebuilt copy holds W's transpose");
}

/// More than 512 nodes a side: no masks, so the alternative is the whole lines; the block lists
/// give the same bits at the end and the same counts at every step, past a re-summation.
#[test]
fn block_lists_beyond_the_masks() {
    let (ev, truth, table) = patch_stream(24, 3, RESUM_INTERVAL as usize + 200, 11);
    let n = 576;
    let support = Arc::new(Support::new(&table, &truth));
    let p = LearnerParams { eta: 0.1, eta_t: 2.0, eta_o: 2.0, sigma_t: 0.5, sigma_o: 0.5, ..Default::default() };
    let mut a = Learner::new(n, n, p);
    a.set_support(support.clone());
    a.set_watch(0.1, 0.8, &truth);
    let mut b = a.clone();
    b.set_zero_skip(false);
    // With no support at all: it starts with one copy, and builds Wt at its first step.
    let mut e = Learner::new(n, n, p);
    e.set_watch(0.1, 0.8, &truth);
    assert!(e.has_one_copy(), "a learner this large starts with one copy");
    assert_eq!(
        (a.lanes_visited(), b.lanes_visited()),
        ("block lists", "lines"),
        "the engine's choice beyond the masks"
    );
    assert!(a.has_one_copy() && !b.has_one_copy(), "one copy of W with the lists");
    for (k, &(i, j)) in ev.iter().enumerate() {
        a.step(i, j);
        b.step(i, j);
        e.step(i, j);
        assert_eq!(counts(&a), counts(&b), "step {}", k + 1);
        assert_eq!(counts(&e), counts(&b), "step {}, no support", k + 1);
    }
    assert!(!e.has_one_copy(), "whole lines need Wt");
    assert!(bits(&a) == bits(&b), "the block lists changed a bit of a {n}-node network");
    assert!(bits(&e) == bits(&b), "a learner that built Wt late changed a bit");
}
