//! The robot bodies: their event tables (a probability distribution over trial outcomes, and the
//! same distribution that direct mode samples), cue nodes, ground truth and geometry validation.

use crossanchor::Error;
use crossanchor::body::{Body, BodyKind, BodySpec, CUE_THRESHOLD, EventTable};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

fn body(kind: BodyKind, nt: usize, no: usize) -> Body {
    let mut s = BodySpec::new(kind);
    s.set("nt", nt as f64).unwrap();
    s.set("no", no as f64).unwrap();
    s.build().unwrap_or_else(|e| panic!("{kind} {nt}x{no} with default geometry: {e}"))
}

/// The bodies and sizes of the paper: slide1d 10x10 and 12x6 (§5.1), arm2d 25x25 (§5.2).
fn paper_bodies() -> Vec<(&'static str, Body)> {
    vec![
        ("slide1d 10x10", body(BodyKind::Slide1d, 10, 10)),
        ("slide1d 12x6", body(BodyKind::Slide1d, 12, 6)),
        ("arm2d 25x25", body(BodyKind::Arm2d, 25, 25)),
    ]
}

#[test]
fn tables_are_probability_distributions() {
    for (name, b) in paper_bodies() {
        let t = b.table();
        let (nt, no) = b.nodes();
        assert_eq!((t.nt, t.no), (nt, no), "{name}");
        assert_eq!(t.p.len(), nt * no, "{name}");
        assert_eq!(t.p_none.len(), nt, "{name}");
        for (k, &p) in t.p.iter().enumerate() {
            assert!(p.is_finite() && p >= 0.0, "{name}: p[{}, {}] = {p:e}", k / no, k % no);
        }
        for (i, &p) in t.p_none.iter().enumerate() {
            assert!(p.is_finite() && p >= 0.0, "{name}: p_none[{i}] = {p:e}");
        }
        let total: f64 = t.p.iter().chain(&t.p_none).sum();
        assert!((total - 1.0).abs() <= 1e-9, "{name}: p + p_none sums to {total}");
        let pe = t.event_probability();
        assert!(pe > 0.0 && pe < 1.0, "{name}: event probability {pe}");
        // Every t-node is touched and every o-node is occluded by some posture.
        for i in 0..nt {
            assert!((0..no).any(|j| t.get(i, j) > 0.0), "{name}: t-node {i} never co-occurs with an occlusion");
        }
        for j in 0..no {
            assert!((0..nt).any(|i| t.get(i, j) > 0.0), "{name}: o-node {j} is never occluded");
        }
        // The table is deterministic.
        assert_eq!(t, b.table(), "{name}: the table differs between two compilations");
    }
}

/// Upper tail of the chi-square distribution, Q(k/2, x/2), by the series or the continued
/// fraction of the regularised incomplete gamma function (Numerical Recipes §6.2).
fn chi2_sf(x: f64, k: f64) -> f64 {
    let a = k / 2.0;
    let x = x / 2.0;
    if x <= 0.0 {
        return 1.0;
    }
    let ln_gamma_a = ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut n) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            n += 1.0;
            term *= x / n;
            sum += term;
            if term.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - ln_gamma_a).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - ln_gamma_a).exp() * h
    }
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s = G[0] + (1..9).map(|k| G[k] / (x + k as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

#[test]
fn chi2_tail_matches_known_values() {
    // Known quantiles: P(chi2_1 > 3.841459) = 0.05, P(chi2_10 > 18.307038) = 0.05,
    // P(chi2_100 > 124.342113) = 0.05, P(chi2_4 > 13.276704) = 0.01.
    for (x, k, p) in [(3.841459, 1.0, 0.05), (18.307038, 10.0, 0.05), (124.342113, 100.0, 0.05), (13.276704, 4.0, 0.01)]
    {
        let q = chi2_sf(x, k);
        assert!((q - p).abs() < 1e-5, "Q({x}, {k}) = {q}, want {p}");
    }
    assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-12);
}

/// Draws `n` direct-mode trials and compares the outcome frequencies with the table: a per-cell
/// z-test (|z| < 5) for cells expecting at least 20 trials, cells the table calls impossible must
/// stay (almost) empty, and a chi-square over all cells (the rare ones pooled) must have p > 1e-4.
/// Returns a summary line, or what disagreed.
fn direct_vs_table(name: &str, b: &Body, t: &EventTable, n: u64, seed: u64) -> Result<String, String> {
    compare_counts(name, &direct_counts(name, b, n, seed), t, n)
}

/// The outcome counts of `n` direct-mode trials: `(i, j)` at `i * (no + 1) + j`, `(i, none)` at
/// `i * (no + 1) + no`.
fn direct_counts(name: &str, b: &Body, n: u64, seed: u64) -> Vec<u64> {
    let (nt, no) = b.nodes();
    let w = no + 1;
    let mut counts = vec![0u64; nt * w];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    for _ in 0..n {
        let (i, j) = b.sample_trial(&mut rng);
        assert!(i < nt && j.is_none_or(|j| j < no), "{name}: trial outcome ({i}, {j:?}) out of range");
        counts[i * w + j.unwrap_or(no)] += 1;
    }
    counts
}

/// The comparison of [`direct_vs_table`] on counts of [`direct_counts`].
fn compare_counts(name: &str, counts: &[u64], t: &EventTable, n: u64) -> Result<String, String> {
    let no = t.no;
    let w = no + 1;
    let p = |c: usize| if c % w == no { t.p_none[c / w] } else { t.get(c / w, c % w) };
    let label = |c: usize| {
        if c % w == no { format!("({}, none)", c / w) } else { format!("({}, {})", c / w, c % w) }
    };
    let nf = n as f64;
    let (mut chi2, mut dof) = (0.0, 0usize);
    let (mut pooled_exp, mut pooled_obs) = (0.0, 0.0);
    let mut impossible = 0u64;
    let mut worst = (0.0f64, String::new());
    for (c, &count) in counts.iter().enumerate() {
        let (e, o) = (p(c) * nf, count as f64);
        if p(c) == 0.0 {
            impossible += count;
        }
        if e >= 20.0 {
            // Binomial standard deviation.
            let z = (o - e) / (e * (1.0 - p(c))).sqrt();
            if z.is_nan() || z.abs() >= 5.0 {
                return Err(format!(
                    "{name}: cell {} observed {o} times in {n} trials, the table expects {e:.1} (z = {z:.2})",
                    label(c)
                ));
            }
            if z.abs() > worst.0.abs() {
                worst = (z, label(c));
            }
            chi2 += (o - e) * (o - e) / e;
            dof += 1;
        } else {
            pooled_exp += e;
            pooled_obs += o;
        }
    }
    if pooled_exp >= 5.0 {
        chi2 += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
        dof += 1;
    }
    // Outcomes the table gives probability 0: at most a handful (posture regions thinner than
    // the quadrature grid).
    if (impossible as f64) > 1e-4 * nf {
        return Err(format!("{name}: {impossible} of {n} direct trials fell in cells the table calls impossible"));
    }
    let dof = dof - 1; // the counts sum to n
    let pval = chi2_sf(chi2, dof as f64);
    let summary =
        format!("{name}: chi2 = {chi2:.1} on {dof} dof, p = {pval:.3}; worst cell {} z = {:.2}", worst.1, worst.0);
    if pval.is_nan() || pval <= 1e-4 {
        return Err(format!("direct mode and the table disagree: {summary}"));
    }
    Ok(summary)
}

#[test]
fn slide1d_direct_mode_matches_table() {
    for (nt, no, seed) in [(10, 10, 1), (12, 6, 2)] {
        let b = body(BodyKind::Slide1d, nt, no);
        let t = b.table();
        let summary = direct_vs_table(&format!("slide1d {nt}x{no}"), &b, &t, 400_000, seed).unwrap();
        eprintln!("{summary}");
    }
}

#[test]
fn arm2d_direct_mode_matches_table() {
    let b = body(BodyKind::Arm2d, 25, 25);
    let t = b.table();
    let summary = direct_vs_table("arm2d 25x25", &b, &t, 400_000, 3).unwrap();
    eprintln!("{summary}");
}

/// The interference cases of the table-against-direct test: each kind alone, and all together.
const INTERFERENCE: [&[(&str, f64)]; 5] = [
    &[("external_occluder_rate", 0.5), ("external_occluder_radius", 0.04)],
    &[("false_touch_rate", 0.3)],
    &[("missed_occlusion_rate", 0.3)],
    &[("false_occlusion_rate", 0.05)],
    &[
        ("external_occluder_rate", 0.3),
        ("false_touch_rate", 0.2),
        ("missed_occlusion_rate", 0.2),
        ("false_occlusion_rate", 0.02),
    ],
];

fn interfered(kind: BodyKind, n: usize, sets: &[(&str, f64)]) -> Body {
    let mut s = BodySpec::new(kind);
    s.set("nt", n as f64).unwrap();
    s.set("no", n as f64).unwrap();
    for &(k, v) in sets {
        s.set(k, v).unwrap();
    }
    s.build().unwrap()
}

/// With each kind of interference, and all together, on both bodies: the table is a probability
/// distribution, direct mode samples it, and the clean table (the one that ignores the rates) is
/// rejected by the same comparison.
#[test]
fn direct_mode_matches_the_table_with_interference() {
    for (kind, n, seed) in [(BodyKind::Slide1d, 10, 11), (BodyKind::Arm2d, 25, 12)] {
        let clean = body(kind, n, n).table();
        for (k, sets) in INTERFERENCE.iter().enumerate() {
            let name = format!("{kind} {n}x{n} {sets:?}");
            let b = interfered(kind, n, sets);
            let t = b.table();
            let total: f64 = t.p.iter().chain(&t.p_none).sum();
            assert!((total - 1.0).abs() <= 1e-9, "{name}: the table sums to {total}");
            assert!(t.p.iter().chain(&t.p_none).all(|p| p.is_finite() && *p >= 0.0), "{name}: a negative entry");
            let trials = 400_000;
            let counts = direct_counts(&name, &b, trials, seed + 100 * k as u64);
            eprintln!("{}", compare_counts(&name, &counts, &t, trials).unwrap());
            let ignored = compare_counts(&format!("{name} against the clean table"), &counts, &clean, trials);
            assert!(
                ignored.is_err(),
                "{name}: direct trials with interference passed against the clean table: {ignored:?}"
            );
        }
    }
}

/// Rates of 0 set explicitly are the clean body: the same table, bit for bit, and the same
/// direct trials.
#[test]
fn zero_rates_are_the_clean_body() {
    for kind in BodyKind::ALL {
        let (n, _) = kind.default_nodes();
        let zero = interfered(kind, n, &INTERFERENCE[4].iter().map(|&(k, _)| (k, 0.0)).collect::<Vec<_>>());
        let clean = body(kind, n, n);
        let bits = |t: &EventTable| t.p.iter().chain(&t.p_none).map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&zero.table_at(4)), bits(&clean.table_at(4)), "{kind}");
        assert_eq!(direct_counts("zero", &zero, 2000, 5), direct_counts("clean", &clean, 2000, 5), "{kind}");
    }
}

/// The interference terms in numbers that follow from the model alone: a false touch keeps each
/// o-node's column and each t-node's touch mass, moves a `false_touch_rate` share of every row
/// to the column average; a missed occlusion scales every event down; a false occlusion adds its
/// rate times the no-occlusion mass.
#[test]
fn interference_terms_follow_the_model() {
    for kind in BodyKind::ALL {
        let n = kind.default_nodes().0;
        let clean = body(kind, n, n).table_at(4);
        let pe = clean.event_probability();
        let missed = interfered(kind, n, &[("missed_occlusion_rate", 0.25)]).table_at(4);
        assert!((missed.event_probability() - 0.75 * pe).abs() < 1e-12, "{kind}: missed");
        let false_occ = interfered(kind, n, &[("false_occlusion_rate", 0.1)]).table_at(4);
        assert!((false_occ.event_probability() - (pe + 0.1 * (1.0 - pe))).abs() < 1e-12, "{kind}: false occlusion");
        let ft = interfered(kind, n, &[("false_touch_rate", 0.4)]).table_at(4);
        assert!((ft.event_probability() - pe).abs() < 1e-12, "{kind}: a false touch changes the event probability");
        for j in 0..n {
            let col = |t: &EventTable| (0..n).map(|i| t.get(i, j)).sum::<f64>();
            assert!((col(&ft) - col(&clean)).abs() < 1e-12, "{kind}: o-node {j}'s column moved");
        }
        for i in 0..n {
            let mass = |t: &EventTable| t.p_none[i] + (0..n).map(|j| t.get(i, j)).sum::<f64>();
            assert!((mass(&ft) - mass(&clean)).abs() < 1e-12, "{kind}: t-node {i}'s touch mass moved");
        }
        let hand = interfered(kind, n, &[("external_occluder_rate", 0.5)]).table_at(4);
        assert!(hand.event_probability() > pe, "{kind}: another agent's hand adds no occlusion");
    }
}

/// The chi-square comparison has power: a table of another geometry is rejected.
#[test]
fn direct_mode_comparison_detects_a_wrong_table() {
    let b = body(BodyKind::Slide1d, 10, 10);
    let mut other = BodySpec::new(BodyKind::Slide1d);
    other.set("effector_radius", 0.02).unwrap();
    let wrong = other.build().unwrap().table();
    let r = direct_vs_table("slide1d vs a wider effector", &b, &wrong, 400_000, 4);
    assert!(r.is_err(), "a table of another geometry passed the comparison: {r:?}");
}

fn cues(b: &Body) -> (Vec<usize>, Vec<usize>) {
    let c = b.table().cues(CUE_THRESHOLD);
    (c.t, c.o)
}

/// A cue's single candidate is its true partner: that is what makes it an anchor.
fn assert_cues_point_at_truth(name: &str, b: &Body) {
    let t = b.table();
    let truth = b.truth();
    let c = t.cues(CUE_THRESHOLD);
    for &i in &c.t {
        let cand = t.t_candidates(i, CUE_THRESHOLD);
        assert_eq!(cand.len(), 1, "{name}: t-cue {i}");
        assert!(truth.is_true(i, cand[0]), "{name}: t-cue {i}'s only candidate o{} is not its true partner", cand[0]);
    }
    for &j in &c.o {
        let cand = t.o_candidates(j, CUE_THRESHOLD);
        assert_eq!(cand.len(), 1, "{name}: o-cue {j}");
        assert!(truth.is_true(cand[0], j), "{name}: o-cue {j}'s only candidate t{} is not its true partner", cand[0]);
    }
}

#[test]
fn slide1d_10x10_cues_at_both_ends() {
    let b = body(BodyKind::Slide1d, 10, 10);
    let (t, o) = cues(&b);
    assert!(t.contains(&0), "t-node 0 (the shoulder end) should be a cue; t-cues {t:?}");
    assert!(o.contains(&9), "o-node 9 (the far end) should be a cue; o-cues {o:?}");
    assert_cues_point_at_truth("slide1d 10x10", &b);
}

#[test]
fn slide1d_12x6_has_double_touching_cues() {
    let b = body(BodyKind::Slide1d, 12, 6);
    let (t, _) = cues(&b);
    assert!(t.contains(&0), "slide1d 12x6: t-node 0 (the shoulder end) should be a cue; t-cues {t:?}");
    assert_cues_point_at_truth("slide1d 12x6", &b);
}

#[test]
fn slide1d_12x6_far_o_node_is_unique_to_its_true_partners() {
    // With two true t-partners per o-node no o-node can have exactly one candidate; the
    // one-to-many form of the cue is an o-node whose candidates are only its true partners, and
    // the far end (away from the shoulder) has it.
    let b = body(BodyKind::Slide1d, 12, 6);
    let t = b.table();
    let truth = b.truth();
    let last = t.o_candidates(5, CUE_THRESHOLD);
    let want: Vec<usize> = truth.of_o(5).collect();
    assert_eq!(last, want, "slide1d 12x6: the far o-node's candidates are not exactly its true partners");
}

#[test]
fn arm2d_25x25_cues_at_shoulder_and_far_columns() {
    let b = body(BodyKind::Arm2d, 25, 25);
    let ((tc, _), (oc, _)) = b.grids().expect("arm2d lays its nodes on grids");
    assert_eq!((tc, oc), (5, 5));
    let (t, o) = cues(&b);
    assert!(!t.is_empty(), "arm2d: no cue in the double-touching layer");
    assert!(!o.is_empty(), "arm2d: no cue in the self-occlusion layer");
    for &i in &t {
        assert_eq!(i % tc, 0, "arm2d: t-cue {i} is not in the column nearest the shoulder (x index 0); t-cues {t:?}");
    }
    for &j in &o {
        assert_eq!(j % oc, oc - 1, "arm2d: o-cue {j} is not in the far column (x index {}); o-cues {o:?}", oc - 1);
    }
    assert_cues_point_at_truth("arm2d 25x25", &b);
}

#[test]
fn ground_truth_one_to_one_and_two_to_one() {
    for (kind, n) in [(BodyKind::Slide1d, 10), (BodyKind::Arm2d, 25)] {
        let truth = body(kind, n, n).truth();
        assert_eq!(truth.pairs(), (0..n).map(|i| (i, i)).collect::<Vec<_>>(), "{kind} {n}x{n}");
    }
    let truth = body(BodyKind::Slide1d, 12, 6).truth();
    assert_eq!(truth.pairs(), (0..12).map(|i| (i, i / 2)).collect::<Vec<_>>(), "slide1d 12x6");
    for k in 0..6 {
        assert_eq!(truth.of_o(k).collect::<Vec<_>>(), vec![2 * k, 2 * k + 1], "o-node {k}");
    }
    for i in 0..12 {
        assert_eq!(truth.of_t(i).collect::<Vec<_>>(), vec![i / 2], "t-node {i}");
    }
}

/// Applies `sets` to a default body and builds it; returns the Config error's key.
fn config_error(kind: BodyKind, sets: &[(&str, f64)]) -> String {
    let mut s = BodySpec::new(kind);
    let r = sets.iter().try_for_each(|&(k, v)| s.set(k, v)).and_then(|_| s.build().map(|_| ()));
    match r {
        Err(e @ Error::Config { .. }) => {
            let Error::Config { key, msg } = &e else { unreachable!() };
            let line = e.to_string();
            assert!(line.starts_with(key.as_str()), "the message names the key first: {line:?}");
            assert!(!line.contains('\n') && !msg.is_empty(), "one line with a reason: {line:?}");
            key.clone()
        }
        Err(e) => panic!("{kind} {sets:?}: expected a Config error, got {e}"),
        Ok(()) => panic!("{kind} {sets:?}: accepted"),
    }
}

#[test]
fn bad_geometry_names_the_key() {
    use BodyKind::{Arm2d, Slide1d};
    // (body, assignments, the key the error must name)
    type Case = (BodyKind, &'static [(&'static str, f64)], &'static str);
    let cases: &[Case] = &[
        // The shoulder inside the trunk / patch.
        (Slide1d, &[("shoulder_x", 0.1)], "body.shoulder_x"),
        (Arm2d, &[("shoulder_x", 0.1), ("shoulder_y", 0.2)], "body.shoulder_x"),
        // The camera behind (or inside) the arm.
        (Slide1d, &[("camera_distance", 0.005)], "body.camera_distance"),
        (Arm2d, &[("camera_distance", 0.05)], "body.camera_distance"),
        (Arm2d, &[("shoulder_z", 0.01)], "body.shoulder_z"),
        (Slide1d, &[("link_depth", 0.001)], "body.link_depth"),
        // Negative or zero lengths.
        (Slide1d, &[("trunk_length", -0.5)], "body.trunk_length"),
        (Slide1d, &[("trunk_length", 0.0)], "body.trunk_length"),
        (Slide1d, &[("effector_radius", -0.01)], "body.effector_radius"),
        (Arm2d, &[("link_radius", -0.01)], "body.link_radius"),
        (Arm2d, &[("patch_width", -1.0)], "body.patch_width"),
        (Arm2d, &[("camera_distance", f64::NAN)], "body.camera_distance"),
        (Slide1d, &[("resolution", 1.0)], "body.resolution"),
        // Unknown keys, and a key of the other body.
        (Slide1d, &[("foo", 1.0)], "body.foo"),
        (Slide1d, &[("patch_width", 0.4)], "body.patch_width"),
        (Arm2d, &[("trunk_length", 0.5)], "body.trunk_length"),
        // Node counts.
        (Slide1d, &[("nt", 0.0)], "body.nt"),
        (Slide1d, &[("no", 2.5)], "body.no"),
        (Arm2d, &[("nt", -3.0)], "body.nt"),
        (Arm2d, &[("no", 1e9)], "body.no"),
    ];
    for &(kind, sets, key) in cases {
        assert_eq!(config_error(kind, sets), key, "{kind} {sets:?}");
    }
}

#[test]
fn defaults_build_and_kinds_parse() {
    for kind in BodyKind::ALL {
        let b = BodySpec::new(kind).build().unwrap();
        assert_eq!(b.kind(), kind);
        assert_eq!(b.nodes(), kind.default_nodes());
        assert_eq!(kind.name().parse::<BodyKind>().unwrap(), kind);
    }
    match "slide2d".parse::<BodyKind>() {
        Err(Error::Config { key, .. }) => assert_eq!(key, "body"),
        other => panic!("unknown body parsed: {other:?}"),
    }
}
