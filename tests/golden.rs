//! The learner against the golden trace (tests/data/rule-trace.csv, copied from the project's
//! shared material): 60 fixed events under all three rules, weights after every step, to 1e-12.

use crossanchor::learner::{Learner, LearnerParams, Rule};

#[test]
fn learner_matches_golden_trace_for_all_rules() {
    let text = include_str!("data/rule-trace.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], &["rule", "step", "i", "j"]);
    let mut learners: Vec<(Rule, Learner)> = Rule::ALL
        .iter()
        .map(|&rule| {
            let p = LearnerParams {
                rule,
                eta: 0.1,
                eta_t: 0.5,
                eta_o: 0.25,
                sigma_t: 0.7,
                sigma_o: 1.3,
                ..Default::default()
            };
            (rule, Learner::new(4, 3, p.validate().unwrap()))
        })
        .collect();
    let mut checked = [0usize; 3];
    let mut max_err: f64 = 0.0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let k = Rule::ALL.iter().position(|r| r.name() == f[0]).expect("known rule");
        let (i, j): (usize, usize) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        let l = &mut learners[k].1;
        l.step(i, j);
        for a in 0..4 {
            for b in 0..3 {
                let want: f64 = f[4 + a * 3 + b].parse().unwrap();
                let got = l.weight(a, b);
                max_err = max_err.max((got - want).abs());
                assert!((got - want).abs() <= 1e-12, "{} step {}: w[{a},{b}] = {got}, golden {want}", f[0], f[1]);
            }
        }
        checked[k] += 1;
    }
    assert_eq!(checked, [60, 60, 60], "every rule's 60 steps are in the trace");
    eprintln!("golden trace: max |error| = {max_err:e}");
}
