//! The house's shape: no import cycle between the files of `src/`, and the layers' direction
//! (`commands` -> `spec`/`config` -> engine -> `learner` -> `simd`; `body`, `schema`, `store`
//! below). Every `use crate::…`, `super::…` and `crate::…` path outside `#[cfg(test)]` modules
//! is an edge from its file to the file that defines the item (re-exports followed).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use syn::visit::Visit;

/// A file of `src/` by its module path (`["sweep", "merge"]`; `[]` for lib.rs).
type ModPath = Vec<String>;

struct Crate {
    /// Module path -> file (relative to src/).
    files: BTreeMap<ModPath, PathBuf>,
    /// Module path -> names its file defines (items and inline modules).
    defines: BTreeMap<ModPath, BTreeSet<String>>,
    /// Module path -> re-exported name -> the absolute path it names.
    reexports: BTreeMap<ModPath, BTreeMap<String, Vec<String>>>,
    /// Module path -> the absolute paths its code names.
    uses: BTreeMap<ModPath, Vec<Vec<String>>>,
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn mod_path(rel: &Path) -> ModPath {
    let mut parts: Vec<String> = rel.with_extension("").iter().map(|s| s.to_string_lossy().into_owned()).collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

fn is_cfg_test(attrs: &[syn::Attribute]) -> bool {
    attrs
        .iter()
        .any(|a| a.path().is_ident("cfg") && a.meta.require_list().is_ok_and(|l| l.tokens.to_string() == "test"))
}

/// Turns a path as written in module `here` into an absolute one (`None` for paths that do
/// not start at this crate: std, other crates, local names).
fn absolute(here: &ModPath, segs: &[String]) -> Option<Vec<String>> {
    let (first, rest) = segs.split_first()?;
    match first.as_str() {
        "crate" => Some(rest.to_vec()),
        "self" => Some(here.iter().cloned().chain(rest.iter().cloned()).collect()),
        "super" => {
            let mut base = here.clone();
            let mut rest = segs;
            while let Some((s, r)) = rest.split_first() {
                if s != "super" {
                    break;
                }
                base.pop();
                rest = r;
            }
            Some(base.into_iter().chain(rest.iter().cloned()).collect())
        }
        _ => None,
    }
}

/// Every leaf of a use tree: the path and the name it is bound to (`None` for a glob).
fn flatten(tree: &syn::UseTree, prefix: &mut Vec<String>, out: &mut Vec<(Vec<String>, Option<String>)>) {
    match tree {
        syn::UseTree::Path(p) => {
            prefix.push(p.ident.to_string());
            flatten(&p.tree, prefix, out);
            prefix.pop();
        }
        syn::UseTree::Name(n) => {
            let name = n.ident.to_string();
            let mut path = prefix.clone();
            if name != "self" {
                path.push(name.clone());
            }
            let bound = if name == "self" { prefix.last().cloned() } else { Some(name) };
            out.push((path, bound));
        }
        syn::UseTree::Rename(r) => {
            let mut path = prefix.clone();
            path.push(r.ident.to_string());
            out.push((path, Some(r.rename.to_string())));
        }
        syn::UseTree::Glob(_) => out.push((prefix.clone(), None)),
        syn::UseTree::Group(g) => g.items.iter().for_each(|t| flatten(t, prefix, out)),
    }
}

struct FileVisitor<'a> {
    here: ModPath,
    /// Depth of inline (non-test) modules: items inside them are not the file's own.
    depth: usize,
    defines: &'a mut BTreeSet<String>,
    reexports: &'a mut BTreeMap<String, Vec<String>>,
    uses: &'a mut Vec<Vec<String>>,
    /// Names that `use` binds in this file, and the absolute paths they stand for.
    bound: BTreeMap<String, Vec<String>>,
    /// Modules this file declares (`mod x;`), which its paths may name bare (`x::f`).
    children: BTreeSet<String>,
}

impl<'ast> Visit<'ast> for FileVisitor<'_> {
    fn visit_item(&mut self, item: &'ast syn::Item) {
        let name = match item {
            syn::Item::Fn(i) => Some(i.sig.ident.to_string()),
            syn::Item::Struct(i) => Some(i.ident.to_string()),
            syn::Item::Enum(i) => Some(i.ident.to_string()),
            syn::Item::Trait(i) => Some(i.ident.to_string()),
            syn::Item::Const(i) => Some(i.ident.to_string()),
            syn::Item::Static(i) => Some(i.ident.to_string()),
            syn::Item::Type(i) => Some(i.ident.to_string()),
            syn::Item::Macro(i) => i.ident.as_ref().map(|i| i.to_string()),
            _ => None,
        };
        if let (Some(n), 0) = (name, self.depth) {
            self.defines.insert(n);
        }
        syn::visit::visit_item(self, item);
    }

    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        if is_cfg_test(&m.attrs) {
            return;
        }
        if self.depth == 0 && m.content.is_some() {
            self.defines.insert(m.ident.to_string());
        }
        self.depth += 1;
        syn::visit::visit_item_mod(self, m);
        self.depth -= 1;
    }

    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        if !is_cfg_test(&f.attrs) {
            syn::visit::visit_item_fn(self, f);
        }
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        if is_cfg_test(&u.attrs) {
            return;
        }
        let mut leaves = Vec::new();
        flatten(&u.tree, &mut Vec::new(), &mut leaves);
        let public = !matches!(u.vis, syn::Visibility::Inherited);
        for (path, bound) in leaves {
            let child = |p: &[String]| {
                let first = p.first().filter(|f| self.children.contains(*f))?;
                Some(self.here.iter().chain([first]).chain(&p[1..]).cloned().collect())
            };
            let Some(abs) = absolute(&self.here, &path).or_else(|| child(&path)) else { continue };
            if let Some(b) = bound {
                if public && self.depth == 0 {
                    self.reexports.insert(b.clone(), abs.clone());
                }
                self.bound.insert(b, abs.clone());
            }
            self.uses.push(abs);
        }
    }

    fn visit_path(&mut self, p: &'ast syn::Path) {
        let segs: Vec<String> = p.segments.iter().map(|s| s.ident.to_string()).collect();
        if segs.len() > 1 {
            let abs = absolute(&self.here, &segs).or_else(|| {
                // A path through a name that `use` bound (`report::lines::f` after `use
                // crate::report`) or through a child module (`peers::f`).
                let base = self.bound.get(&segs[0]).cloned().or_else(|| {
                    self.children
                        .contains(&segs[0])
                        .then(|| self.here.iter().cloned().chain([segs[0].clone()]).collect())
                })?;
                Some(base.into_iter().chain(segs[1..].iter().cloned()).collect())
            });
            if let Some(abs) = abs {
                self.uses.push(abs);
            }
        }
        syn::visit::visit_path(self, p);
    }
}

fn read_crate() -> Crate {
    let root = src();
    let mut krate =
        Crate { files: BTreeMap::new(), defines: BTreeMap::new(), reexports: BTreeMap::new(), uses: BTreeMap::new() };
    let mut stack = vec![root.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let rel = path.strip_prefix(&root).unwrap().to_path_buf();
            if path.extension().is_none_or(|e| e != "rs") || rel == Path::new("main.rs") {
                continue;
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let file = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", rel.display()));
            let here = mod_path(&rel);
            let children = file
                .items
                .iter()
                .filter_map(|i| match i {
                    syn::Item::Mod(m) if m.content.is_none() => Some(m.ident.to_string()),
                    _ => None,
                })
                .collect();
            let (mut defines, mut reexports, mut uses) = Default::default();
            FileVisitor {
                here: here.clone(),
                depth: 0,
                defines: &mut defines,
                reexports: &mut reexports,
                uses: &mut uses,
                bound: BTreeMap::new(),
                children,
            }
            .visit_file(&file);
            krate.defines.insert(here.clone(), defines);
            krate.reexports.insert(here.clone(), reexports);
            krate.uses.insert(here.clone(), uses);
            krate.files.insert(here, rel);
        }
    }
    krate
}

impl Crate {
    /// The file that defines what `path` names: its longest prefix that is a file, followed
    /// through re-exports.
    fn resolve(&self, path: &[String], hops: usize) -> Option<ModPath> {
        let k = (0..=path.len()).rev().find(|&k| self.files.contains_key(&path[..k]))?;
        let module = path[..k].to_vec();
        let Some(name) = path.get(k) else { return Some(module) };
        if hops < 16
            && !self.defines[&module].contains(name)
            && let Some(target) = self.reexports[&module].get(name)
        {
            let mut full = target.clone();
            full.extend(path[k + 1..].iter().cloned());
            return self.resolve(&full, hops + 1);
        }
        Some(module)
    }

    /// File -> files it imports.
    fn edges(&self) -> BTreeMap<ModPath, BTreeSet<ModPath>> {
        let mut edges: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
        for (from, paths) in &self.uses {
            let set = edges.entry(from.clone()).or_default();
            for p in paths {
                if let Some(to) = self.resolve(p, 0)
                    && &to != from
                    && !to.is_empty()
                {
                    set.insert(to);
                }
            }
        }
        edges
    }
}

fn name(m: &ModPath) -> String {
    if m.is_empty() { "lib".into() } else { m.join("::") }
}

/// Strongly connected components with more than one file (Tarjan's algorithm).
fn cycles(edges: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> Vec<Vec<String>> {
    struct State<'a> {
        edges: &'a BTreeMap<ModPath, BTreeSet<ModPath>>,
        index: BTreeMap<&'a ModPath, usize>,
        low: BTreeMap<&'a ModPath, usize>,
        stack: Vec<&'a ModPath>,
        on_stack: BTreeSet<&'a ModPath>,
        out: Vec<Vec<String>>,
    }
    fn connect<'a>(s: &mut State<'a>, v: &'a ModPath) {
        let i = s.index.len();
        s.index.insert(v, i);
        s.low.insert(v, i);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in s.edges.get(v).into_iter().flatten() {
            if !s.index.contains_key(w) {
                connect(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).unwrap();
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                comp.push(name(w));
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = State {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !s.index.contains_key(v) {
            connect(&mut s, v);
        }
    }
    s.out
}

/// The file graph, one line a file, for the record (`cargo test --release --test house --
/// --nocapture graph`).
#[test]
fn graph() {
    let edges = read_crate().edges();
    for (from, to) in &edges {
        let to: Vec<String> = to.iter().map(name).collect();
        println!("{} -> {}", name(from), to.join(", "));
    }
}

#[test]
fn no_import_cycle_between_files() {
    let found = cycles(&read_crate().edges());
    let text: Vec<String> = found.iter().map(|c| c.join(" <-> ")).collect();
    assert!(found.is_empty(), "import cycles between files of src/:\n{}", text.join("\n"));
}

/// The checker itself: a cycle in a made-up graph is found, a chain is not.
#[test]
fn checker_finds_a_cycle() {
    let m = |s: &str| vec![s.to_string()];
    let mut edges: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
    edges.entry(m("a")).or_default().insert(m("b"));
    edges.entry(m("b")).or_default().insert(m("c"));
    assert!(cycles(&edges).is_empty());
    edges.entry(m("c")).or_default().insert(m("a"));
    assert_eq!(cycles(&edges), vec![vec!["a".to_string(), "b".into(), "c".into()]]);
}

/// Whether `file` (a module path such as `sweep::merge`) is in the group `prefix` (`sweep`
/// holds `sweep` and `sweep::*`).
fn within(file: &str, prefix: &str) -> bool {
    file == prefix || file.starts_with(&format!("{prefix}::"))
}

fn above<'a>(groups: &[&[&'a str]]) -> Vec<&'a str> {
    groups.concat()
}

/// The layers point down: `commands`/`cli` on top, then the engine (`sweep`, `map`, `slurm`,
/// `report`), `spec`, the run (`run`, `plan`, `adapt`, `metrics`, `sampler`), the learner
/// (`learner`, `support`) and its kernels (`simd`, `fastexp`); `body`, `schema`, `store` and
/// the leaves below. Each rule: files of the first groups import none of the second.
#[test]
fn layers_point_down() {
    const TOP: &[&str] = &["commands", "cli"];
    const ENGINE: &[&str] = &["sweep", "map", "slurm", "report", "compare"];
    const RUN: &[&str] = &["run", "plan", "adapt", "metrics", "sampler"];
    const LEARNER: &[&str] = &["learner", "support"];
    const BELOW: &[&str] = &["body", "schema", "store", "error", "fsutil", "machine", "stats", "eventlog", "sweeps"];
    let rules: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            "only commands reach commands and cli",
            above(&[ENGINE, &["spec"], RUN, LEARNER, BELOW, &["simd", "fastexp"]]),
            TOP.to_vec(),
        ),
        (
            "the engine's callers, not the engine, reach the report",
            above(&[&["sweep", "map", "slurm", "spec"], RUN, LEARNER, BELOW]),
            vec!["report"],
        ),
        ("spec is below the engine", vec!["spec"], ENGINE.to_vec()),
        ("the run is below spec and the engine", RUN.to_vec(), above(&[ENGINE, &["spec"]])),
        (
            "the learner is below the run and knows no body kind",
            LEARNER.to_vec(),
            above(&[ENGINE, &["spec"], RUN, &["body", "store"]]),
        ),
        (
            "the kernels import nothing of the crate but errors",
            vec!["simd", "fastexp"],
            above(&[ENGINE, &["spec"], RUN, LEARNER, BELOW]).into_iter().filter(|g| *g != "error").collect(),
        ),
        (
            "body, schema and store are below the learner and the engine",
            vec!["body", "schema", "store"],
            above(&[ENGINE, &["spec"], RUN, &["learner", "support"]]),
        ),
    ];
    let edges = read_crate().edges();
    let mut wrong = Vec::new();
    for (from, to) in &edges {
        let (from, to): (String, Vec<String>) = (name(from), to.iter().map(name).collect());
        for (why, lower, upper) in &rules {
            if !lower.iter().any(|g| within(&from, g)) {
                continue;
            }
            for t in &to {
                // The learner's parameter registry and the body's event table are leaves.
                let leaf = t == "learner::params" || t == "body::table";
                if !leaf && upper.iter().any(|g| within(t, g)) {
                    wrong.push(format!("{from} -> {t} ({why})"));
                }
            }
        }
    }
    assert!(wrong.is_empty(), "imports against the layers:\n{}", wrong.join("\n"));
}
