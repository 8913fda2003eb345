//! The 1-D robot of §5.1 (Fig. 4 and 6), in a side view: a flat trunk on the x axis, a camera
//! head with one rotating DoF at height `camera_distance`, and an arm with one sliding DoF whose
//! round end-effector touches the trunk and whose link runs at `link_depth` to a shoulder beyond
//! the left end of the trunk, between camera and trunk.

use super::interference::{self as interf, Interference, Parts};
use super::params::{ParamDef, ParamValues, param as p};
use super::table::{EventTable, Truth, bin, spans_beyond};
use crate::error::{Error, Result};
use rand::{Rng, RngExt};
use rayon::prelude::*;

pub(crate) const PARAMS: &[ParamDef] = &[
    p("trunk_length", 0.5, "m", "length of the trunk segment, x in [0, trunk_length]", 0.0, false),
    p("camera_distance", 0.5, "m", "height of the camera's rotation axis above the trunk", 0.0, false),
    p("camera_x", 0.25, "m", "position of the camera along the trunk", f64::NEG_INFINITY, true),
    p("link_depth", 0.01, "m", "height of the link's centre line above the trunk", 0.0, true),
    p("link_thickness", 0.01, "m", "thickness of the link", 0.0, true),
    p("effector_radius", 0.015, "m", "radius of the round end-effector resting on the trunk", 0.0, true),
    p(
        "link_reach",
        0.03,
        "m",
        "length of the link in view, from the end-effector toward the shoulder; beyond it the arm rises out of the line of sight",
        0.0,
        true,
    ),
    p(
        "shoulder_x",
        -0.1,
        "m",
        "shoulder position along the trunk axis (beyond the left end: < 0)",
        f64::NEG_INFINITY,
        true,
    ),
    p("resolution", 512.0, "points", "quadrature points per double-touching node for the event table", 2.0, true),
    interf::EXTERNAL_OCCLUDER_RATE,
    interf::occluder_radius(
        0.015,
        "half-width of the other agent's hand on the trunk (an interval centred uniformly on it); its default is the end-effector's default radius and does not follow it",
    ),
    interf::FALSE_TOUCH_RATE,
    interf::MISSED_OCCLUSION_RATE,
    interf::FALSE_OCCLUSION_RATE,
];

/// A validated slide1d geometry with its quantisation.
#[derive(Debug, Clone)]
pub struct Slide1d {
    nt: usize,
    no: usize,
    len: f64,
    cam_d: f64,
    cam_x: f64,
    link_lo: f64,
    link_hi: f64,
    radius: f64,
    shoulder: f64,
    reach: f64,
    resolution: usize,
    interference: Interference,
}

impl Slide1d {
    pub(crate) fn new(nt: usize, no: usize, v: &ParamValues) -> Result<Self> {
        let s = Self {
            nt,
            no,
            len: v.get("trunk_length")?,
            cam_d: v.get("camera_distance")?,
            cam_x: v.get("camera_x")?,
            link_lo: v.get("link_depth")? - v.get("link_thickness")? / 2.0,
            link_hi: v.get("link_depth")? + v.get("link_thickness")? / 2.0,
            radius: v.get("effector_radius")?,
            shoulder: v.get("shoulder_x")?,
            reach: v.get("link_reach")?,
            resolution: v.get("resolution")?.round() as usize,
            interference: Interference::from_params(v)?,
        };
        if s.link_lo < 0.0 {
            return Err(Error::config(
                "body.link_depth",
                "the link would cut into the trunk: link_depth must be >= link_thickness / 2",
            ));
        }
        if s.cam_d <= s.link_hi.max(2.0 * s.radius) {
            return Err(Error::config(
                "body.camera_distance",
                "the camera must be in front of the arm: camera_distance > link_depth + link_thickness/2 and > 2*effector_radius",
            ));
        }
        if s.shoulder >= 0.0 {
            return Err(Error::config(
                "body.shoulder_x",
                "the shoulder must lie beyond the left end of the trunk (< 0)",
            ));
        }
        Ok(s)
    }

    pub(crate) fn nodes(&self) -> (usize, usize) {
        (self.nt, self.no)
    }

    /// Camera pan angle whose optical axis meets the trunk at `f`.
    fn angle_of(&self, f: f64) -> f64 {
        ((f - self.cam_x) / self.cam_d).atan()
    }

    fn focus_of(&self, phi: f64) -> f64 {
        self.cam_x + self.cam_d * phi.tan()
    }

    /// Whether the line of sight from the camera to the focus `f` hits the arm touching at `s`
    /// before it reaches the trunk (evaluated directly on the segment).
    pub(crate) fn occluded(&self, s: f64, f: f64) -> bool {
        let (cx, cy) = (self.cam_x, self.cam_d);
        let (dx, dy) = (f - cx, -cy);
        // End-effector disc centred at (s, r).
        let (px, py) = (s - cx, self.radius - cy);
        let t = ((px * dx + py * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        let (ex, ey) = (cx + t * dx - s, cy + t * dy - self.radius);
        if ex * ex + ey * ey <= self.radius * self.radius {
            return true;
        }
        // Link rectangle x in [shoulder, s], y in [link_lo, link_hi]: the sight line's x range
        // across that height band.
        if self.link_hi <= self.link_lo {
            return false;
        }
        let x_at = |y: f64| cx + (1.0 - y / cy) * dx;
        let (a, b) = (x_at(self.link_lo), x_at(self.link_hi));
        a.min(b) <= s && a.max(b) >= self.link_end(s)
    }

    /// Where the visible part of the link ends, towards the shoulder, for a touch at `s`.
    fn link_end(&self, s: f64) -> f64 {
        self.shoulder.max(s - self.reach)
    }

    /// The occluded foci of a touch at `s` as (at most two) intervals on the trunk line: the
    /// shadows, cast from the camera, of the end-effector disc and of the link rectangle.
    fn shadows(&self, s: f64) -> [(f64, f64); 2] {
        let (cx, cy) = (self.cam_x, self.cam_d);
        // Disc: the two tangent rays from the camera.
        let (vx, vy) = (s - cx, self.radius - cy);
        let d = (vx * vx + vy * vy).sqrt();
        let base = vy.atan2(vx);
        let half = (self.radius / d).asin();
        let hit = |theta: f64| cx - cy * theta.cos() / theta.sin();
        let (a, b) = (hit(base - half), hit(base + half));
        let disc = (a.min(b), a.max(b));
        // Link: projections of the rectangle's corners.
        let link = if self.link_hi > self.link_lo {
            let proj = |x: f64, y: f64| cx + (x - cx) * cy / (cy - y);
            let xs = [
                proj(self.link_end(s), self.link_lo),
                proj(self.link_end(s), self.link_hi),
                proj(s, self.link_lo),
                proj(s, self.link_hi),
            ];
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        } else {
            (0.0, 0.0)
        };
        [disc, link]
    }

    /// The event table by midpoint quadrature over the arm posture (`points` per t-node) and
    /// the exact camera-angle measure of each shadow interval; with interference, composed from
    /// [`Slide1d::parts_at`] (see [`interference`](super::interference)).
    pub(crate) fn table_at(&self, points: usize) -> EventTable {
        self.interference.table(|hand| self.parts_at(points, hand))
    }

    /// The quadrature of [`Slide1d::table_at`] in the terms of the interference model, the hand
    /// terms (exact camera-angle integrals of the cover probability) only when `hand`.
    pub(crate) fn parts_at(&self, points: usize, hand: bool) -> Parts {
        let (nt, no) = (self.nt, self.no);
        let (edges, w, total) = self.quadrature(points);
        let mut p = vec![0.0; nt * no];
        let mut p_none = vec![0.0; nt];
        // Each t-node's row on its own (a row's sums keep their order).
        let b_rows: Vec<Vec<f64>> = p
            .par_chunks_mut(no)
            .zip(p_none.par_iter_mut())
            .enumerate()
            .map(|(i, (row, none))| {
                let b_row = self.row(i, points, (&edges, w), hand, row);
                *none = 1.0 / nt as f64 - row.iter().sum::<f64>();
                b_row
            })
            .collect();
        let h = if hand {
            (0..no).map(|j| self.cover_angle(self.focus(j).0, self.focus(j).1) / total).collect()
        } else {
            vec![]
        };
        Parts {
            clean: EventTable { nt, no, p, p_none },
            m: vec![1.0 / nt as f64; nt],
            g: (0..no).map(|j| (edges[j + 1] - edges[j]) / total).collect(),
            h,
            b: b_rows.concat(),
        }
    }

    /// The quadrature of a table of `points` postures a t-node: the o-nodes' camera-angle edges,
    /// the weight of a posture's angle, and the whole camera angle.
    fn quadrature(&self, points: usize) -> (Vec<f64>, f64, f64) {
        let (nt, no, len) = (self.nt, self.no, self.len);
        let total = self.angle_of(len) - self.angle_of(0.0);
        let edges = (0..=no).map(|j| self.angle_of(len * j as f64 / no as f64)).collect();
        (edges, 1.0 / (nt as f64 * points as f64 * total), total)
    }

    /// O-node `j`'s stretch of the trunk.
    fn focus(&self, j: usize) -> (f64, f64) {
        let (no, len) = (self.no, self.len);
        (len * j as f64 / no as f64, len * (j + 1) as f64 / no as f64)
    }

    /// T-node `i`'s row of [`Slide1d::parts_at`], added into `row` (the o-nodes' camera-angle
    /// `edges`, `w` the quadrature weight), and its hand terms when `hand` (else empty).
    fn row(&self, i: usize, points: usize, (edges, w): (&[f64], f64), hand: bool, row: &mut [f64]) -> Vec<f64> {
        let (nt, no, len) = (self.nt, self.no, self.len);
        let mut b_row = if hand { vec![0.0; no] } else { Vec::new() };
        for m in 0..points {
            let s = len * (i as f64 + (m as f64 + 0.5) / points as f64) / nt as f64;
            let [a, b] = self.shadows(s);
            // Union of the two intervals, clipped to the trunk.
            let mut ivs = vec![a, b];
            ivs.sort_by(|x, y| x.0.total_cmp(&y.0));
            let merged = if ivs[1].0 <= ivs[0].1 { vec![(ivs[0].0, ivs[0].1.max(ivs[1].1))] } else { ivs };
            for (lo, hi) in merged {
                let (lo, hi) = (lo.max(0.0), hi.min(len));
                if hi <= lo {
                    continue;
                }
                let (alo, ahi) = (self.angle_of(lo), self.angle_of(hi));
                for j in bin(lo, 0.0, len, no)..=bin(hi, 0.0, len, no) {
                    let overlap = ahi.min(edges[j + 1]) - alo.max(edges[j]);
                    if overlap > 0.0 {
                        row[j] += overlap * w;
                        if hand {
                            let (f0, f1) = self.focus(j);
                            b_row[j] += self.cover_angle(lo.max(f0), hi.min(f1)) * w;
                        }
                    }
                }
            }
        }
        b_row
    }

    /// Whether a row of the clean table (a t-node's o-nodes of non-zero probability) spans more
    /// than `lanes` o-nodes, judged from the rows of the t-nodes at a quarter, half and three
    /// quarters of the trunk, computed with the table's own quadrature: `true` is certain,
    /// `false` only says that none of them does (and so does interference, which changes the
    /// table).
    pub(crate) fn a_row_spans_beyond(&self, lanes: usize) -> bool {
        if !self.interference.is_off() {
            return false;
        }
        let (nt, no, points) = (self.nt, self.no, self.resolution);
        let (edges, w, _) = self.quadrature(points);
        [1, 2, 3].into_iter().any(|q| {
            let mut row = vec![0.0; no];
            self.row((nt * q / 4).min(nt - 1), points, (&edges, w), false, &mut row);
            spans_beyond(&row, lanes)
        })
    }

    /// The integral over the camera angle of the probability that the other agent's hand covers
    /// the focus, for foci in `[a, b]`: exact, the cover probability being linear in the focus
    /// between its kinks at `R` and `len - R` and the angle's density `d / (d^2 + (f - x_c)^2)`.
    fn cover_angle(&self, a: f64, b: f64) -> f64 {
        let (len, r, d, cx) = (self.len, self.interference.radius, self.cam_d, self.cam_x);
        // [a, b] and the kinks inside it, on the stack (this runs for every shadow piece).
        let (mut buf, mut n) = ([a, b, 0.0, 0.0], 2);
        for k in [r, len - r].into_iter().filter(|&k| k > a && k < b) {
            buf[n] = k;
            n += 1;
        }
        let cuts = &mut buf[..n];
        cuts.sort_by(f64::total_cmp);
        // The primitive of (alpha + beta f) d / (d^2 + (f - cx)^2).
        let prim = |alpha: f64, beta: f64, f: f64| {
            let u = f - cx;
            (alpha + beta * cx) * (u / d).atan() + beta * d / 2.0 * (d * d + u * u).ln()
        };
        let mut sum = 0.0;
        for k in cuts.windows(2).filter(|k| k[1] > k[0]) {
            let mid = (k[0] + k[1]) / 2.0;
            // Cover length min(f + r, len) - max(f - r, 0) = alpha + beta f on this piece.
            let (mut alpha, mut beta) = if mid + r < len { (r, 1.0) } else { (len, 0.0) };
            if mid - r > 0.0 {
                (alpha, beta) = (alpha + r, beta - 1.0);
            }
            sum += prim(alpha, beta, k[1]) - prim(alpha, beta, k[0]);
        }
        sum / len
    }

    /// Quadrature points per double-touching node for [`Slide1d::table_at`] (see [`Body::table`](super::Body::table)).
    pub(crate) fn resolution(&self) -> usize {
        self.resolution
    }

    /// Ground truth: the o-node whose focus region contains the centre of the t-node's touches.
    pub(crate) fn truth(&self) -> Truth {
        let pairs = (0..self.nt).map(|i| {
            let centre = self.len * (i as f64 + 0.5) / self.nt as f64;
            (i, bin(centre, 0.0, self.len, self.no))
        });
        Truth::from_pairs(self.nt, self.no, pairs)
    }

    /// One trial in direct mode: a uniformly random arm posture and camera posture, evaluated on
    /// the geometry, then the interference of [`interference`](super::interference).
    pub(crate) fn sample_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, Option<usize>) {
        let s = rng.random_range(0.0..self.len);
        let phi = rng.random_range(self.angle_of(0.0)..self.angle_of(self.len));
        let f = self.focus_of(phi).clamp(0.0, self.len);
        let i = bin(s, 0.0, self.len, self.nt);
        if self.interference.is_off() {
            let j = self.occluded(s, f).then(|| bin(f, 0.0, self.len, self.no));
            return (i, j);
        }
        let (len, r) = (self.len, self.interference.radius);
        let clean = (i, bin(f, 0.0, len, self.no), self.occluded(s, f));
        let covers = |rng: &mut R| (rng.random_range(0.0..len) - f).abs() <= r;
        let posture = |rng: &mut R| bin(rng.random_range(0.0..len), 0.0, len, self.nt);
        self.interference.trial(rng, clean, covers, posture)
    }
}
