//! Interference (issue 16, section 2): other agents' hands and an imperfect occlusion detector,
//! as four probabilities that every body takes (default 0: the clean table, bit for bit), and
//! their exact composition with a body's clean quadrature into the event table.
//!
//! **The model, per trial.** The arm takes a posture `s` (as without interference) and the camera
//! a focus `f`. Then, independently:
//! - *false touch*, with probability `false_touch_rate`: the robot's hand touches another agent's
//!   hand while that agent touches the trunk, so the detected t-node is that of a second arm
//!   posture `s'` drawn from the same (uniform) posture distribution, independent of `s`. The arm
//!   the camera sees is still at `s`.
//! - *external occluder*, with probability `external_occluder_rate`: another agent's hand lies flat
//!   on the trunk, centred uniformly on it (slide1d: an interval of half-width
//!   `external_occluder_radius` centred uniformly on the trunk; arm2d: a disc of that radius
//!   centred uniformly on the patch). Lying on the surface, it covers exactly its footprint (the
//!   part of it on the trunk): the focus is hidden by it when `f` is within the radius of its
//!   centre. Its thickness, and so its shadow beyond the footprint, is neglected.
//! - occlusion is there when the line of sight to `f` hits the arm at `s` or the focus is under
//!   that hand; the detector misses one that is there with probability `missed_occlusion_rate`
//!   and reports one at `f` when there is none with probability `false_occlusion_rate`.
//!
//! The trial's outcome is `(t-node, o-node of f)` when an occlusion is detected, else
//! `(t-node, none)`.
//!
//! **The table.** With `m_i` the arm's mass of t-node `i`, `g_j` the camera's mass of o-node `j`,
//! `A_ij` the clean table (arm occludes), `c(f)` the probability that a present hand covers `f`,
//! `H_j = E[1{f in j} c(f)]` and `B_ij = E[1{s in i, f in j, arm occludes} c(f)]` (all from the
//! body's own quadrature, `c` in closed form), the probability of an occlusion with the arm in `i`
//! and the focus in `j` is `O_ij = A_ij + q_h (m_i H_j - B_ij)`, of a detection
//! `D_ij = (1 - q_miss) O_ij + q_false (m_i g_j - O_ij)`, and the event table is
//! `P(i, j) = (1 - q_ft) D_ij + q_ft m_i sum_k D_kj`, `P(i, none) = m_i - sum_j P(i, j)`.
//!
//! **Interference share** (`body show`): the clean part of `P(i, j)` is `(1 - q_ft)(1 - q_miss)
//! A_ij`, the events of a true self-touch whose arm occlusion is detected; the rest of `P(i, j)`
//! (hand occlusions, false occlusions, false touches) is interference. A node's share is the
//! interference summed over its row (t-node) or column (o-node), over its event probability.

use super::params::{ParamDef, ParamValues, param, rate};
use super::table::EventTable;
use crate::error::Result;
use rand::{Rng, RngExt};
use rayon::prelude::*;

pub(crate) const EXTERNAL_OCCLUDER_RATE: ParamDef = rate(
    "external_occluder_rate",
    "probability per trial that another agent's hand lies on the trunk at a uniformly random place (covering its footprint)",
);
pub(crate) const FALSE_TOUCH_RATE: ParamDef = rate(
    "false_touch_rate",
    "probability that a double-touch is the hand touching another agent's hand: its t-node is that of an independent uniform posture",
);
pub(crate) const MISSED_OCCLUSION_RATE: ParamDef =
    rate("missed_occlusion_rate", "probability that an occlusion that is there is reported as none");
pub(crate) const FALSE_OCCLUSION_RATE: ParamDef =
    rate("false_occlusion_rate", "probability that, with no occlusion, one is reported at the current focus");

/// The name of the other agent's hand's radius (its default and meaning are the body's).
pub(crate) const EXTERNAL_OCCLUDER_RADIUS: &str = "external_occluder_radius";
/// The names of the interference parameters, which every built-in body takes.
pub(crate) const PARAM_NAMES: [&str; 5] = [
    EXTERNAL_OCCLUDER_RATE.name,
    "external_occluder_radius",
    FALSE_TOUCH_RATE.name,
    MISSED_OCCLUSION_RATE.name,
    FALSE_OCCLUSION_RATE.name,
];

/// The parameter `external_occluder_radius` with its body's default (a length in the body's
/// units, metres).
pub(crate) const fn occluder_radius(default: f64, doc: &'static str) -> ParamDef {
    param(EXTERNAL_OCCLUDER_RADIUS, default, "m", doc, 0.0, false)
}

/// A body's interference rates (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Interference {
    pub(crate) occluder: f64,
    pub(crate) radius: f64,
    pub(crate) false_touch: f64,
    pub(crate) missed: f64,
    pub(crate) false_occlusion: f64,
}

impl Interference {
    pub(crate) fn from_params(v: &ParamValues) -> Result<Self> {
        Ok(Self {
            occluder: v.get(EXTERNAL_OCCLUDER_RATE.name)?,
            radius: v.get(EXTERNAL_OCCLUDER_RADIUS)?,
            false_touch: v.get(FALSE_TOUCH_RATE.name)?,
            missed: v.get(MISSED_OCCLUSION_RATE.name)?,
            false_occlusion: v.get(FALSE_OCCLUSION_RATE.name)?,
        })
    }

    /// Whether every rate is 0 (the clean body: its table and its direct trials are today's).
    pub(crate) fn is_off(&self) -> bool {
        self.occluder == 0.0 && self.false_touch == 0.0 && self.missed == 0.0 && self.false_occlusion == 0.0
    }

    /// The event table from a body's quadrature `parts` (called with whether the hand terms are
    /// needed): the clean table itself when every rate is 0, else the composition.
    pub(crate) fn table(&self, parts: impl FnOnce(bool) -> Parts) -> EventTable {
        if self.is_off() { parts(false).clean } else { parts(true).compose(self) }
    }

    /// One direct-mode trial's outcome from its clean parts: the arm's t-node `i`, the focus'
    /// o-node `j`, whether the arm occludes, `covers` (given the generator, whether a hand placed
    /// uniformly covers the focus) and `posture` (a t-node drawn from the arm's posture
    /// distribution). Each kind draws only when its rate is non-zero.
    pub(crate) fn trial<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        (i, j, arm): (usize, usize, bool),
        covers: impl FnOnce(&mut R) -> bool,
        posture: impl FnOnce(&mut R) -> usize,
    ) -> (usize, Option<usize>) {
        let i = if self.false_touch > 0.0 && rng.random::<f64>() < self.false_touch { posture(rng) } else { i };
        let hand = self.occluder > 0.0 && rng.random::<f64>() < self.occluder && covers(rng);
        let detected = if arm || hand {
            !(self.missed > 0.0 && rng.random::<f64>() < self.missed)
        } else {
            self.false_occlusion > 0.0 && rng.random::<f64>() < self.false_occlusion
        };
        (i, detected.then_some(j))
    }
}

/// A body's quadrature in the terms of the module docs: the clean table `A`, the masses `m` and
/// `g`, and (when computed) the hand terms `H` and `B` (row-major like `A`; empty when not).
#[derive(Debug, Clone)]
pub(crate) struct Parts {
    pub(crate) clean: EventTable,
    pub(crate) m: Vec<f64>,
    pub(crate) g: Vec<f64>,
    pub(crate) h: Vec<f64>,
    pub(crate) b: Vec<f64>,
}

impl Parts {
    /// The event table with interference `q` (module docs); needs `h` and `b`.
    pub(crate) fn compose(&self, q: &Interference) -> EventTable {
        let (nt, no) = (self.clean.nt, self.clean.no);
        assert_eq!((self.h.len(), self.b.len()), (no, nt * no), "the hand terms were not computed");
        let mut d = vec![0.0; nt * no];
        d.par_chunks_mut(no).enumerate().for_each(|(i, row)| {
            for (j, dij) in row.iter_mut().enumerate() {
                let both = self.m[i] * self.g[j];
                let a = self.clean.get(i, j);
                let occ = (a + q.occluder * (self.m[i] * self.h[j] - self.b[i * no + j]).max(0.0)).min(both);
                *dij = (1.0 - q.missed) * occ + q.false_occlusion * (both - occ).max(0.0);
            }
        });
        let mut col = vec![0.0; no];
        for row in d.chunks(no) {
            for (c, v) in col.iter_mut().zip(row) {
                *c += v;
            }
        }
        let mut p = vec![0.0; nt * no];
        let mut p_none = vec![0.0; nt];
        p.par_chunks_mut(no).zip(p_none.par_iter_mut()).enumerate().for_each(|(i, (row, none))| {
            for (j, pij) in row.iter_mut().enumerate() {
                *pij = (1.0 - q.false_touch) * d[i * no + j] + q.false_touch * self.m[i] * col[j];
            }
            *none = (self.m[i] - row.iter().sum::<f64>()).max(0.0);
        });
        EventTable { nt, no, p, p_none }
    }

    /// The interference share of each t-node's and each o-node's event probability in `full`
    /// (the table of `q`; module docs): `(t shares, o shares)`, 0 for a node without events.
    pub(crate) fn shares(&self, full: &EventTable, q: &Interference) -> (Vec<f64>, Vec<f64>) {
        let (nt, no) = (full.nt, full.no);
        let keep = (1.0 - q.false_touch) * (1.0 - q.missed);
        let (mut t, mut o) = ((vec![0.0; nt], vec![0.0; nt]), (vec![0.0; no], vec![0.0; no]));
        for i in 0..nt {
            for j in 0..no {
                let (p, extra) = (full.get(i, j), (full.get(i, j) - keep * self.clean.get(i, j)).max(0.0));
                (t.0[i], t.1[i], o.0[j], o.1[j]) = (t.0[i] + extra, t.1[i] + p, o.0[j] + extra, o.1[j] + p);
            }
        }
        let share =
            |(x, n): (Vec<f64>, Vec<f64>)| x.iter().zip(&n).map(|(x, n)| if *n > 0.0 { x / n } else { 0.0 }).collect();
        (share(t), share(o))
    }
}

/// The probability that a disc of radius `r` centred uniformly on `[0, w] x [0, h]` covers
/// `(x, y)`: the area of the disc of radius `r` around `(x, y)` within the rectangle, over its
/// area (closed form).
pub(crate) fn disc_cover(x: f64, y: f64, r: f64, w: f64, h: f64) -> f64 {
    let g = |a: f64, b: f64| quadrant_area(a - x, b - y, r);
    ((g(w, h) - g(0.0, h) - g(w, 0.0) + g(0.0, 0.0)) / (w * h)).clamp(0.0, 1.0)
}

/// The area of the disc of radius `r` at the origin within `{X <= x, Y <= y}`.
fn quadrant_area(x: f64, y: f64, r: f64) -> f64 {
    if x <= -r || y <= -r {
        return 0.0;
    }
    let x = x.min(r);
    // The primitive of the half chord sqrt(r^2 - t^2).
    let prim = |t: f64| {
        let t = t.clamp(-r, r);
        (t * (r * r - t * t).max(0.0).sqrt() + r * r * (t / r).asin()) / 2.0
    };
    // Full chords (length 2 sqrt(r^2 - t^2)) over [a, b] when `full`, else nothing.
    let outer = |a: f64, b: f64| if y >= 0.0 && b > a { 2.0 * (prim(b) - prim(a)) } else { 0.0 };
    if y >= r {
        return outer(-r, x);
    }
    // Where |t| < ty the line Y = y cuts the chord: its part below y has length y + half chord.
    let ty = (r * r - y * y).max(0.0).sqrt();
    let (lo, hi) = (-ty, x.clamp(-ty, ty));
    let inner = if hi > lo { y * (hi - lo) + prim(hi) - prim(lo) } else { 0.0 };
    outer(-r, x.min(-ty)) + inner + outer(ty, x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disc_cover_is_the_area_within_the_rectangle() {
        let pi = std::f64::consts::PI;
        // Well inside: the whole disc.
        assert!((disc_cover(0.5, 0.5, 0.1, 1.0, 1.0) - pi * 0.01).abs() < 1e-15);
        // On an edge: half; in a corner: a quarter.
        assert!((disc_cover(0.0, 0.5, 0.1, 1.0, 1.0) - pi * 0.01 / 2.0).abs() < 1e-15);
        assert!((disc_cover(1.0, 1.0, 0.1, 1.0, 1.0) - pi * 0.01 / 4.0).abs() < 1e-15);
        // Larger than the rectangle: all of it.
        assert!((disc_cover(0.3, 0.2, 5.0, 1.0, 0.5) - 1.0).abs() < 1e-12);
        // Against a fine grid count at an awkward place.
        let (x, y, r, w, h) = (0.05, 0.37, 0.12, 0.4, 0.4);
        let n = 2000;
        let mut inside = 0u64;
        for a in 0..n {
            for b in 0..n {
                let (u, v) = (w * (a as f64 + 0.5) / n as f64, h * (b as f64 + 0.5) / n as f64);
                inside += u64::from((u - x).powi(2) + (v - y).powi(2) <= r * r);
            }
        }
        let grid = inside as f64 / (n * n) as f64;
        assert!((disc_cover(x, y, r, w, h) - grid).abs() < 1e-4, "{} vs {grid}", disc_cover(x, y, r, w, h));
    }
}
