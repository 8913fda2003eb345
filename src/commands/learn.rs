//! `crossanchor learn`: the learner on a real robot's event log.

use crate::body::node_count;
use crate::cli::LearnArgs;
use crate::error::{Error, Result};
use crate::eventlog::{read_events, read_truth};
use crate::fsutil::write_atomic;
use crate::learner::{Learner, LearnerParams, NoOcclusion};
use crate::metrics::{Matching, Thresholds};
use std::io::Write;
use std::path::Path;

/// Fails unless `dir` is missing or an empty folder; creates it.
pub fn prepare_empty_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        let mut entries = std::fs::read_dir(dir).map_err(|e| Error::file(dir, format!("cannot read folder: {e}")))?;
        if entries.next().is_some() {
            return Err(Error::file(dir, "folder is not empty; choose a new or empty --out folder"));
        }
    } else {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, format!("cannot create folder: {e}")))?;
    }
    Ok(())
}

fn write_weights(w: &mut dyn Write, l: &Learner) -> std::io::Result<()> {
    writeln!(w, "i,j,w")?;
    for i in 0..l.nt() {
        for j in 0..l.no() {
            writeln!(w, "{i},{j},{}", l.weight(i, j))?;
        }
    }
    Ok(())
}

pub fn learn(a: &LearnArgs) -> Result<()> {
    let nt = node_count("--nt", a.nt)?;
    let no = node_count("--no", a.no)?;
    let params = a.learner.apply(LearnerParams::default())?;
    if !matches!(params.init, crate::learner::Init::Zero) {
        return Err(Error::config("--init", "learn starts from zero weights; random init is for simulated runs"));
    }
    let events = read_events(&a.events, nt, no)?;
    let truth = a.truth.as_deref().map(|t| read_truth(t, nt, no)).transpose()?;
    if let Some(out) = &a.out {
        prepare_empty_dir(out)?;
    }
    let mut l = Learner::new(nt, no, params);
    let mut m = truth.map(|t| Matching::new(t, Thresholds::default(), &l));
    if let Some(m) = m.as_mut() {
        m.attach(&mut l);
    }
    let mut curve = Vec::new();
    for e in &events {
        match e.o {
            Some(j) => {
                if let Some(m) = m.as_mut() {
                    m.before(&l, e.t, Some(j));
                }
                l.step(e.t, j);
                if !l.is_sane() {
                    return Err(Error::config(
                        "learner.rule",
                        format!("weights diverged at trial {} (winner-delta can diverge; try self-decay)", e.trial),
                    ));
                }
                if let Some(m) = m.as_mut() {
                    m.after(&l, e.t, Some(j), e.trial);
                }
            }
            None if params.no_occlusion == NoOcclusion::Decay => {
                if let Some(m) = m.as_mut() {
                    m.before(&l, e.t, None);
                }
                l.decay(e.t);
                if let Some(m) = m.as_mut() {
                    m.after(&l, e.t, None, e.trial);
                }
            }
            None => {}
        }
        if let Some(m) = &m {
            curve.push((e.trial, m.errors()));
        }
    }
    match &a.out {
        None => {
            let stdout = std::io::stdout();
            let mut lock = stdout.lock();
            write_weights(&mut lock, &l).map_err(|e| Error::file("stdout", e))?;
        }
        Some(out) => {
            write_atomic(&out.join("weights.csv"), |w| write_weights(w, &l))?;
            if m.is_some() {
                write_atomic(&out.join("curve.csv"), |w| {
                    writeln!(w, "trial,errors")?;
                    for (t, e) in &curve {
                        writeln!(w, "{t},{e}")?;
                    }
                    Ok(())
                })?;
            }
            eprintln!("wrote {} ({} events)", out.display(), events.len());
        }
    }
    Ok(())
}
