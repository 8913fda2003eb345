//! README.md and results/README.md cannot drift from the tables: every number there that comes
//! from a table of results/ is a generated part (`<!-- gen:NAME -->` ... `<!-- /gen -->`), and
//! this recomputes each from the committed tables (no sweep runs) and fails naming the part and
//! the number that differs. `crossanchor reproduce` rewrites them; so does this test with
//! `CROSSANCHOR_BLESS=1`, from the committed tables alone.

use crossanchor::commands::reproduce::docs;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn documents() -> [PathBuf; 2] {
    [root().join("README.md"), root().join("results").join("README.md")]
}

#[test]
fn the_readmes_match_the_tables() {
    let results = root().join("results");
    let mut drift = Vec::new();
    for doc in documents() {
        let text = std::fs::read_to_string(&doc).unwrap();
        if std::env::var_os("CROSSANCHOR_BLESS").is_some() {
            let new = docs::refresh(&text, &doc, &results).unwrap_or_else(|e| panic!("{e}"));
            std::fs::write(&doc, new).unwrap();
            continue;
        }
        let parts = text.matches("<!-- gen:").count();
        assert!(parts >= 20, "{} has only {parts} generated parts", doc.display());
        for d in docs::check(&text, &doc, &results).unwrap_or_else(|e| panic!("{e}")) {
            drift.push(format!("{}: {d}", doc.display()));
        }
    }
    assert!(
        drift.is_empty(),
        "{} generated numbers differ from the tables in results/ (run `cargo run --release -- reproduce` and commit the READMEs):\n{}",
        drift.len(),
        drift.join("\n")
    );
}

/// The check can fail: a number changed in a copy of README.md is found, with its part's name,
/// its line and both values; a part left unclosed is an error naming the file and line.
#[test]
fn a_changed_number_is_found() {
    let results = root().join("results");
    let readme = root().join("README.md");
    let text = std::fs::read_to_string(&readme).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("README.md");
    // The first inline part: `<!-- gen:NAME -->TEXT<!-- /gen -->` on one line.
    let open = text.find("<!-- gen:").unwrap();
    let start = open + text[open..].find(" -->").unwrap() + 4;
    let end = start + text[start..].find("<!-- /gen -->").unwrap();
    let name = text[open + 9..start - 4].to_string();
    let old = &text[start..end];
    assert!(!old.contains('\n') && !old.is_empty(), "the first part is inline: {old:?}");
    let new = if old == "7" { "8".to_string() } else { "7".to_string() };
    let edited = format!("{}{new}{}", &text[..start], &text[end..]);
    std::fs::write(&copy, &edited).unwrap();
    let drift = docs::check(&edited, &copy, &results).unwrap();
    let line = text[..open].matches('\n').count() + 1;
    assert_eq!(drift.len(), 1, "{drift:?}");
    assert_eq!(
        (drift[0].line, drift[0].name.as_str(), drift[0].written.as_str(), drift[0].tables.as_str()),
        (line, name.as_str(), new.as_str(), old.split_whitespace().next().unwrap())
    );
    let msg = drift[0].to_string();
    assert!(msg.contains(&name) && msg.contains(&new) && msg.contains(&format!("line {line}")), "{msg}");
    // refresh puts the number back.
    assert_eq!(docs::refresh(&edited, &copy, &results).unwrap(), text);

    let cut = &text[..end];
    let e = docs::check(cut, &copy, &results).unwrap_err().to_string();
    assert!(e.contains("README.md") && e.contains(&format!("line {line}")) && e.contains("no closing"), "{e}");
    let e = docs::check("<!-- gen:paper-1d.no_such -->1<!-- /gen -->", &copy, &results).unwrap_err().to_string();
    assert!(e.contains("no_such") && e.contains("line 1") && !e.contains('\n'), "{e}");
}
