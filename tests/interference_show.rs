//! `body show` with interference: it prints how much of the events and of each node's
//! co-occurrence is interference, in the numbers the model gives, and prints nothing of it for a
//! clean body.

use assert_cmd::Command;

fn show(args: &[&str]) -> String {
    let out = Command::cargo_bin("crossanchor")
        .unwrap()
        .env("CROSSANCHOR_CACHE", "off")
        .args(["body", "show"])
        .args(args)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    String::from_utf8(out).unwrap()
}

/// The shares `layer` (`t` or `o`) printed as `t3=0.123`.
fn shares(text: &str, layer: char) -> Vec<f64> {
    text.split_whitespace()
        .filter_map(|w| w.strip_prefix(layer).and_then(|r| r.split_once('=')))
        .filter(|(k, _)| k.parse::<usize>().is_ok())
        .map(|(_, v)| v.parse().unwrap())
        .collect()
}

#[test]
fn body_show_prints_each_nodes_interference_share() {
    assert!(!show(&["slide1d"]).contains("interference"), "a clean body prints interference shares");
    // A false touch moves half of every o-node's events to other t-nodes: each o-node's share is
    // the rate, and half of the events are interference.
    for (body, n) in [("slide1d", 10), ("arm2d", 25)] {
        let text = show(&[body, "--set", "false_touch_rate=0.5"]);
        assert!(text.contains("(50.0%)"), "{body}: {text}");
        let (t, o) = (shares(&text, 't'), shares(&text, 'o'));
        assert_eq!((t.len(), o.len()), (n, n), "{body}: one share per node");
        assert!(o.iter().all(|&s| s == 0.5), "{body}: o-node shares {o:?}");
        assert!(t.iter().all(|&s| s > 0.3 && s < 0.7), "{body}: t-node shares {t:?}");
        // A missed occlusion removes events and adds none.
        let text = show(&[body, "--set", "missed_occlusion_rate=0.3"]);
        assert!(shares(&text, 'o').iter().chain(&shares(&text, 't')).all(|&s| s == 0.0), "{body}: {text}");
        // Another agent's hand adds occlusions everywhere.
        let text = show(&[body, "--set", "external_occluder_rate=0.5"]);
        assert!(shares(&text, 'o').iter().all(|&s| s > 0.0), "{body}: {text}");
    }
}
