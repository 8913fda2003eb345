//! The 2-D robot of §5.2 (Fig. 8): a planar trunk patch at z = 0, a pan-tilt camera head in
//! front of it, and an arm with two rotating DoF at a shoulder outside the patch whose link, a
//! capsule, reaches the plane at the contact point. Occlusion is a line of sight from the camera
//! to the focus that passes through the capsule.

use super::interference::{self as interf, Interference, Parts};
use super::params::{ParamDef, ParamValues, param as p};
use super::table::{EventTable, Truth, bin, grid_dims, spans_beyond};
use crate::error::{Error, Result};
use rand::{Rng, RngExt};
use rayon::prelude::*;

pub(crate) const PARAMS: &[ParamDef] = &[
    p("patch_width", 0.4, "m", "width of the trunk patch, x in [0, patch_width]", 0.0, false),
    p("patch_height", 0.4, "m", "height of the trunk patch, y in [0, patch_height]", 0.0, false),
    p("camera_x", 0.2, "m", "camera head position, x", f64::NEG_INFINITY, true),
    p("camera_y", 0.2, "m", "camera head position, y", f64::NEG_INFINITY, true),
    p("camera_distance", 0.5, "m", "camera head distance in front of the patch (z)", 0.0, false),
    p("shoulder_x", -0.4, "m", "shoulder position, x (outside the patch)", f64::NEG_INFINITY, true),
    p("shoulder_y", 0.2, "m", "shoulder position, y", f64::NEG_INFINITY, true),
    p("shoulder_z", 0.06, "m", "shoulder distance in front of the patch (z)", 0.0, false),
    p(
        "link_reach",
        0.04,
        "m",
        "length of the link in view, from the contact toward the shoulder; beyond it the arm rises out of the line of sight",
        0.0,
        true,
    ),
    p("link_radius", 0.03, "m", "radius of the capsule link; its end cap rests on the patch", 0.0, false),
    p("resolution", 8.0, "points", "quadrature points per node and axis for the event table", 2.0, true),
    interf::EXTERNAL_OCCLUDER_RATE,
    interf::occluder_radius(
        0.03,
        "radius of the other agent's hand on the patch (a disc centred uniformly on it); its default is the link's default radius and does not follow link_radius",
    ),
    interf::FALSE_TOUCH_RATE,
    interf::MISSED_OCCLUSION_RATE,
    interf::FALSE_OCCLUSION_RATE,
];

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Squared distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection,
/// §5.1.9).
fn seg_seg_dist2(p1: V3, q1: V3, p2: V3, q2: V3) -> f64 {
    let d1 = sub(q1, p1);
    let d2 = sub(q2, p2);
    let r = sub(p1, p2);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    let (s, t);
    let c = dot(d1, r);
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut ss = if denom > 1e-300 { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
    let mut tt = (b * ss + f) / e;
    if tt < 0.0 {
        tt = 0.0;
        ss = (-c / a).clamp(0.0, 1.0);
    } else if tt > 1.0 {
        tt = 1.0;
        ss = ((b - c) / a).clamp(0.0, 1.0);
    }
    s = ss;
    t = tt;
    let c1 = [p1[0] + d1[0] * s, p1[1] + d1[1] * s, p1[2] + d1[2] * s];
    let c2 = [p2[0] + d2[0] * t, p2[1] + d2[1] * t, p2[2] + d2[2] * t];
    let d = sub(c1, c2);
    dot(d, d)
}

/// A pan-tilt pointing device at `origin` whose axis meets the plane z = `plane_z`: pan turns
/// about the device's vertical axis, tilt about the panned horizontal axis.
#[derive(Debug, Clone, Copy)]
struct PanTilt {
    origin: V3,
    hz: f64,
}

impl PanTilt {
    fn new(origin: V3, plane_z: f64) -> Self {
        Self { origin, hz: origin[2] - plane_z }
    }

    fn point(&self, pan: f64, tilt: f64) -> (f64, f64) {
        let dx = self.hz * pan.tan();
        let dy = (self.hz * self.hz + dx * dx).sqrt() * tilt.tan();
        (self.origin[0] + dx, self.origin[1] + dy)
    }

    /// Density of the axis' hit point on the plane under a uniform (pan, tilt): the Jacobian
    /// |d(pan, tilt) / d(x, y)|.
    fn density(&self, x: f64, y: f64) -> f64 {
        let dx = x - self.origin[0];
        let dy = y - self.origin[1];
        let h2 = self.hz * self.hz + dx * dx;
        self.hz / (h2.sqrt() * (h2 + dy * dy))
    }

    /// Bounding box of the (pan, tilt) postures whose hit point lies in `[0,w] x [0,h]`.
    fn bounds(&self, w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
        let (ox, oy, hz) = (self.origin[0], self.origin[1], self.hz);
        let pan = (((0.0 - ox) / hz).atan(), ((w - ox) / hz).atan());
        let dx_min = if (0.0..=w).contains(&ox) { 0.0 } else { ox.abs().min((w - ox).abs()) };
        let dx_max = ox.abs().max((w - ox).abs());
        let r_min = (hz * hz + dx_min * dx_min).sqrt();
        let r_max = (hz * hz + dx_max * dx_max).sqrt();
        let (lo, hi) = (0.0 - oy, h - oy);
        let t_lo = if lo < 0.0 { (lo / r_min).atan() } else { (lo / r_max).atan() };
        let t_hi = if hi > 0.0 { (hi / r_min).atan() } else { (hi / r_max).atan() };
        (pan, (t_lo, t_hi))
    }
}

/// A validated arm2d geometry with its quantisation into grids of cells.
#[derive(Debug, Clone)]
pub struct Arm2d {
    nt: usize,
    no: usize,
    t_grid: (usize, usize),
    o_grid: (usize, usize),
    w: f64,
    h: f64,
    camera: V3,
    shoulder: V3,
    radius: f64,
    reach: f64,
    resolution: usize,
    cam: PanTilt,
    arm: PanTilt,
    interference: Interference,
}

impl Arm2d {
    pub(crate) fn new(nt: usize, no: usize, v: &ParamValues) -> Result<Self> {
        let (w, h) = (v.get("patch_width")?, v.get("patch_height")?);
        let camera = [v.get("camera_x")?, v.get("camera_y")?, v.get("camera_distance")?];
        let shoulder = [v.get("shoulder_x")?, v.get("shoulder_y")?, v.get("shoulder_z")?];
        let radius = v.get("link_radius")?;
        if (0.0..=w).contains(&shoulder[0]) && (0.0..=h).contains(&shoulder[1]) {
            return Err(Error::config(
                "body.shoulder_x",
                "the shoulder must lie outside the patch: move shoulder_x or shoulder_y outside [0, patch_width] x [0, patch_height]",
            ));
        }
        if shoulder[2] <= radius {
            return Err(Error::config(
                "body.shoulder_z",
                "the shoulder must be in front of the patch: shoulder_z > link_radius",
            ));
        }
        if camera[2] <= shoulder[2] + radius {
            return Err(Error::config(
                "body.camera_distance",
                "the camera must be in front of the arm: camera_distance > shoulder_z + link_radius",
            ));
        }
        Ok(Self {
            nt,
            no,
            t_grid: grid_dims(nt),
            o_grid: grid_dims(no),
            w,
            h,
            camera,
            shoulder,
            radius,
            reach: v.get("link_reach")?,
            resolution: v.get("resolution")?.round() as usize,
            cam: PanTilt::new(camera, 0.0),
            arm: PanTilt::new(shoulder, radius),
            interference: Interference::from_params(v)?,
        })
    }

    pub(crate) fn nodes(&self) -> (usize, usize) {
        (self.nt, self.no)
    }

    /// Grid shapes `(cols, rows)` of the double-touching and self-occlusion layers.
    pub(crate) fn grids(&self) -> ((usize, usize), (usize, usize)) {
        (self.t_grid, self.o_grid)
    }

    fn cell(&self, grid: (usize, usize), x: f64, y: f64) -> usize {
        bin(y, 0.0, self.h, grid.1) * grid.0 + bin(x, 0.0, self.w, grid.0)
    }

    /// The cell's quadrature points `(x, y)`: `n x n` midpoints.
    fn cell_points(&self, grid: (usize, usize), k: usize, n: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
        let (cw, ch) = (self.w / grid.0 as f64, self.h / grid.1 as f64);
        let (x0, y0) = ((k % grid.0) as f64 * cw, (k / grid.0) as f64 * ch);
        (0..n * n).map(move |m| {
            let (a, b) = ((m % n) as f64 + 0.5, (m / n) as f64 + 0.5);
            (x0 + a * cw / n as f64, y0 + b * ch / n as f64)
        })
    }

    /// Whether the line of sight from the camera to the focus `(fx, fy)` passes through the arm
    /// touching at `(px, py)`.
    pub(crate) fn occluded(&self, contact: (f64, f64), focus: (f64, f64)) -> bool {
        self.occludes(self.link(contact), focus)
    }

    /// The axis `(end, tip)` of the capsule in view for a touch at `(px, py)`.
    fn link(&self, (px, py): (f64, f64)) -> (V3, V3) {
        let tip = [px, py, self.radius];
        let back = sub(self.shoulder, tip);
        let len = dot(back, back).sqrt();
        let k = if len > 0.0 { (self.reach / len).min(1.0) } else { 0.0 };
        ([tip[0] + k * back[0], tip[1] + k * back[1], tip[2] + k * back[2]], tip)
    }

    /// Whether the line of sight to `(fx, fy)` passes through the capsule of axis `(end, tip)`.
    fn occludes(&self, (end, tip): (V3, V3), (fx, fy): (f64, f64)) -> bool {
        let d2 = seg_seg_dist2(self.camera, [fx, fy, 0.0], end, tip);
        d2 <= self.radius * self.radius
    }

    /// A box `(x0, x1, y0, y1)` on the patch plane that holds the capsule's shadow cast from the
    /// camera (with a margin far above rounding): the capsule lies in its axis-aligned bounding
    /// box, which lies below the camera, so its shadow lies in the hull of the box's 8 corners'
    /// projections. No focus outside it is occluded, so the quadrature skips those.
    fn shadow_box(&self, (end, tip): (V3, V3)) -> (f64, f64, f64, f64) {
        let pad = self.radius * (1.0 + 1e-6) + 1e-12;
        let lo = |k: usize| end[k].min(tip[k]) - pad;
        let hi = |k: usize| end[k].max(tip[k]) + pad;
        let c = self.camera;
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for m in 0..8 {
            let x = if m & 1 == 0 { lo(0) } else { hi(0) };
            let y = if m & 2 == 0 { lo(1) } else { hi(1) };
            let z = if m & 4 == 0 { lo(2) } else { hi(2) };
            let s = c[2] / (c[2] - z);
            let (u, v) = (c[0] + (x - c[0]) * s, c[1] + (y - c[1]) * s);
            (x0, x1, y0, y1) = (x0.min(u), x1.max(u), y0.min(v), y1.max(v));
        }
        let m = 1e-9 * (self.w + self.h);
        (x0 - m, x1 + m, y0 - m, y1 + m)
    }

    /// The o-cells `[first, last]` along one axis of `cells` cells of `size` that meet `[a, b]`
    /// (empty when `last < first`).
    fn cell_span(a: f64, b: f64, size: f64, cells: usize) -> (usize, usize) {
        let top = cells as f64 - 1.0;
        let first = (a / size).floor().clamp(0.0, top) as usize;
        let last = (b / size).floor().clamp(-1.0, top);
        if b < 0.0 || a > cells as f64 * size || last < 0.0 { (1, 0) } else { (first, last as usize) }
    }

    /// The event table by midpoint quadrature, `points x points` per cell in both layers,
    /// weighted by the posture densities of arm and camera; with interference, composed from
    /// [`Arm2d::parts_at`] (see [`interference`](super::interference)).
    pub(crate) fn table_at(&self, points: usize) -> EventTable {
        self.interference.table(|hand| self.parts_at(points, hand))
    }

    /// The quadrature of [`Arm2d::table_at`] in the terms of the interference model, the hand
    /// terms (the same quadrature weighted by the closed-form cover probability) only when `hand`.
    pub(crate) fn parts_at(&self, points: usize, hand: bool) -> Parts {
        let (nt, no) = (self.nt, self.no);
        let foci = self.foci(points);
        let r = self.interference.radius;
        let cover: Vec<f64> = if hand {
            foci.iter().map(|&(_, x, y, _)| interf::disc_cover(x, y, r, self.w, self.h)).collect()
        } else {
            Vec::new()
        };
        let z_cam: f64 = foci.iter().map(|f| f.3).sum();
        let rows: Vec<(Vec<f64>, f64, Vec<f64>)> =
            (0..nt).into_par_iter().map(|i| self.row(i, points, &foci, &cover)).collect();
        let z_arm: f64 = rows.iter().map(|r| r.1).sum();
        let mut p = vec![0.0; nt * no];
        let mut p_none = vec![0.0; nt];
        for (i, (row, mass, _)) in rows.iter().enumerate() {
            for j in 0..no {
                p[i * no + j] = row[j] / (z_arm * z_cam);
            }
            p_none[i] = mass / z_arm - p[i * no..(i + 1) * no].iter().sum::<f64>();
        }
        let (mut g, mut h) = (vec![0.0; no], vec![0.0; if hand { no } else { 0 }]);
        for (k, &(j, _, _, wc)) in foci.iter().enumerate() {
            g[j] += wc / z_cam;
            if hand {
                h[j] += wc * cover[k] / z_cam;
            }
        }
        Parts {
            clean: EventTable { nt, no, p, p_none },
            m: rows.iter().map(|r| r.1 / z_arm).collect(),
            g,
            h,
            b: rows.iter().flat_map(|r| r.2.iter().map(|b| b / (z_arm * z_cam))).collect(),
        }
    }

    /// Every o-cell's quadrature points `(j, x, y, camera density)`, in increasing j.
    fn foci(&self, points: usize) -> Vec<(usize, f64, f64, f64)> {
        (0..self.no)
            .flat_map(|j| self.cell_points(self.o_grid, j, points).map(move |(x, y)| (j, x, y)))
            .map(|(j, x, y)| (j, x, y, self.cam.density(x, y)))
            .collect()
    }

    /// Whether a row of the clean table (a t-cell's o-cells of non-zero probability) spans more
    /// than `lanes` o-nodes, judged from five rows (the t-cells at the patch's centre and quarter
    /// points) of the table's own quadrature: `true` is certain, `false` only says that none of
    /// them does (and so does interference, which changes the table). A few milliseconds at
    /// 4,096 nodes a layer, against half a minute for the table.
    pub(crate) fn a_row_spans_beyond(&self, lanes: usize) -> bool {
        if !self.interference.is_off() {
            return false;
        }
        let foci = self.foci(self.resolution);
        let (cols, rows) = self.t_grid;
        [(2, 2), (1, 1), (3, 1), (1, 3), (3, 3)].into_iter().any(|(a, b)| {
            let i = (rows * b / 4).min(rows - 1) * cols + (cols * a / 4).min(cols - 1);
            let row = self.row(i, self.resolution, &foci, &[]).0;
            spans_beyond(&row, lanes)
        })
    }

    /// T-cell `i`'s unnormalised row of [`Arm2d::parts_at`]: the occluded mass per o-cell, the
    /// cell's arm mass and (when `cover` is given, one per focus) the occluded mass weighted by
    /// the cover probability.
    fn row(
        &self,
        i: usize,
        points: usize,
        foci: &[(usize, f64, f64, f64)],
        cover: &[f64],
    ) -> (Vec<f64>, f64, Vec<f64>) {
        let no = self.no;
        let hand = !cover.is_empty();
        let per_cell = points * points;
        let mut row = vec![0.0; no];
        let mut b_row = if hand { vec![0.0; no] } else { Vec::new() };
        let mut mass = 0.0;
        for (px, py) in self.cell_points(self.t_grid, i, points) {
            let wa = self.arm.density(px, py);
            mass += wa;
            let link = self.link((px, py));
            let (x0, x1, y0, y1) = self.shadow_box(link);
            let (cols, rows) = self.o_grid;
            let (cw, ch) = (self.w / cols as f64, self.h / rows as f64);
            let (c0, c1) = Self::cell_span(x0, x1, cw, cols);
            let (r0, r1) = Self::cell_span(y0, y1, ch, rows);
            // Every focus of a cell lies within `half` of its centre, so its line of sight lies
            // within `half` of the centre's (both start at the camera), and its distance to the
            // link differs from the centre's by at most `half`: a cell whose centre's line passes
            // farther than radius + half from the link has no occluded focus, one nearer than
            // radius - half only occluded ones (margins far above rounding). The others are
            // tested focus by focus. Skipping a cell adds nothing, so no sum changes a bit.
            let half = 0.5 * (cw * cw + ch * ch).sqrt();
            let slack = 1e-9 * (self.radius + half) + 1e-12;
            let (near, far) = (self.radius - half - slack, self.radius + half + slack);
            // The cells in the box in increasing j, as the full loop visits them: each
            // entry's sum keeps its order.
            for r in (r0..=r1).filter(|_| c0 <= c1) {
                for c in c0..=c1 {
                    let centre = [(c as f64 + 0.5) * cw, (r as f64 + 0.5) * ch, 0.0];
                    let d = seg_seg_dist2(self.camera, centre, link.0, link.1).sqrt();
                    if d > far {
                        continue;
                    }
                    let all = d < near;
                    let start = (r * cols + c) * per_cell;
                    for (k, &(j, fx, fy, wc)) in foci[start..start + per_cell].iter().enumerate() {
                        if (x0..=x1).contains(&fx) && (y0..=y1).contains(&fy) && (all || self.occludes(link, (fx, fy)))
                        {
                            row[j] += wa * wc;
                            if hand {
                                b_row[j] += wa * wc * cover[start + k];
                            }
                        }
                    }
                }
            }
        }
        (row, mass, b_row)
    }

    /// About how many occlusion tests [`Arm2d::table_at`] makes at `points` quadrature points a
    /// node and axis: for each t-cell, the posture at its centre casts a shadow box; its o-cells,
    /// one more along each axis for the cell's other postures, each take a centre test and at most
    /// `points^2` focus tests, for each of the cell's `points^2` postures. (Every focus against
    /// every o-node, the bound before the shadow box, is 20x this at 4,096 nodes a layer.)
    pub(crate) fn quadrature_evaluations(&self, points: f64) -> f64 {
        let ((tc, tr), (cols, rows)) = (self.t_grid, self.o_grid);
        let (cw, ch) = (self.w / cols as f64, self.h / rows as f64);
        let pp = points * points;
        let cells = |(a, b): (usize, usize), top: usize| if b < a { 0 } else { (b - a + 2).min(top) };
        (0..self.nt)
            .map(|i| {
                let centre =
                    (((i % tc) as f64 + 0.5) * self.w / tc as f64, ((i / tc) as f64 + 0.5) * self.h / tr as f64);
                let (x0, x1, y0, y1) = self.shadow_box(self.link(centre));
                let n = cells(Self::cell_span(x0, x1, cw, cols), cols) * cells(Self::cell_span(y0, y1, ch, rows), rows);
                n as f64 * (1.0 + pp) * pp
            })
            .sum()
    }

    /// Quadrature points per node and axis for [`Arm2d::table_at`] (see [`Body::table`](super::Body::table)).
    pub(crate) fn resolution(&self) -> usize {
        self.resolution
    }

    /// Ground truth: the o-cell containing the centre of each t-cell.
    pub(crate) fn truth(&self) -> Truth {
        let pairs = (0..self.nt).map(|i| {
            let (cols, rows) = self.t_grid;
            let x = self.w * ((i % cols) as f64 + 0.5) / cols as f64;
            let y = self.h * ((i / cols) as f64 + 0.5) / rows as f64;
            (i, self.cell(self.o_grid, x, y))
        });
        Truth::from_pairs(self.nt, self.no, pairs)
    }

    fn sample_point<R: Rng + ?Sized>(&self, dev: &PanTilt, rng: &mut R) -> (f64, f64) {
        let ((p0, p1), (t0, t1)) = dev.bounds(self.w, self.h);
        loop {
            let (x, y) = dev.point(rng.random_range(p0..p1), rng.random_range(t0..t1));
            if (0.0..=self.w).contains(&x) && (0.0..=self.h).contains(&y) {
                return (x, y);
            }
        }
    }

    /// One trial in direct mode: uniformly random (pan, tilt) postures of arm and camera
    /// (restricted to those that reach the patch), evaluated on the geometry, then the
    /// interference of [`interference`](super::interference).
    pub(crate) fn sample_trial<R: Rng + ?Sized>(&self, rng: &mut R) -> (usize, Option<usize>) {
        let contact = self.sample_point(&self.arm, rng);
        let focus = self.sample_point(&self.cam, rng);
        let i = self.cell(self.t_grid, contact.0, contact.1);
        if self.interference.is_off() {
            let j = self.occluded(contact, focus).then(|| self.cell(self.o_grid, focus.0, focus.1));
            return (i, j);
        }
        let clean = (i, self.cell(self.o_grid, focus.0, focus.1), self.occluded(contact, focus));
        let r = self.interference.radius;
        let covers = |rng: &mut R| {
            let (x, y) = (rng.random_range(0.0..self.w), rng.random_range(0.0..self.h));
            (x - focus.0).powi(2) + (y - focus.1).powi(2) <= r * r
        };
        let posture = |rng: &mut R| {
            let (x, y) = self.sample_point(&self.arm, rng);
            self.cell(self.t_grid, x, y)
        };
        self.interference.trial(rng, clean, covers, posture)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quadrature without the shadow box (every focus of every cell, one row at a time),
    /// normalised as [`Arm2d::table_at`] does.
    fn brute_table(a: &Arm2d, points: usize) -> EventTable {
        let foci: Vec<(usize, f64, f64, f64)> = (0..a.no)
            .flat_map(|j| a.cell_points(a.o_grid, j, points).map(move |(x, y)| (j, x, y)))
            .map(|(j, x, y)| (j, x, y, a.cam.density(x, y)))
            .collect();
        let z_cam: f64 = foci.iter().map(|f| f.3).sum();
        let (mut sums, mut masses) = (vec![0.0; a.nt * a.no], vec![0.0; a.nt]);
        for i in 0..a.nt {
            for (px, py) in a.cell_points(a.t_grid, i, points) {
                let wa = a.arm.density(px, py);
                masses[i] += wa;
                for &(j, fx, fy, wc) in &foci {
                    if a.occluded((px, py), (fx, fy)) {
                        sums[i * a.no + j] += wa * wc;
                    }
                }
            }
        }
        let z_arm: f64 = masses.iter().sum();
        let p: Vec<f64> = sums.iter().map(|s| s / (z_arm * z_cam)).collect();
        let p_none = (0..a.nt).map(|i| masses[i] / z_arm - p[i * a.no..(i + 1) * a.no].iter().sum::<f64>()).collect();
        EventTable { nt: a.nt, no: a.no, p, p_none }
    }

    #[test]
    fn the_shadow_box_and_the_cell_test_skip_only_foci_that_are_not_occluded() {
        let sets: [&[(&str, f64)]; 3] = [
            &[],
            &[("camera_x", 0.05), ("shoulder_y", -0.1), ("link_reach", 0.2)],
            &[("camera_distance", 0.2), ("link_radius", 0.05), ("shoulder_z", 0.1), ("camera_y", 0.5)],
        ];
        for (set, (nt, no, points)) in
            sets.iter().zip([(25, 25, 4), (12, 30, 4), (9, 4, 4)]).chain([(&sets[0], (400, 400, 2))])
        {
            let mut v = ParamValues::defaults(PARAMS);
            for &(k, x) in *set {
                v.set("arm2d", k, x).unwrap();
            }
            let a = Arm2d::new(nt, no, &v).unwrap();
            let (fast, brute) = (a.table_at(points), brute_table(&a, points));
            let bits = |t: &EventTable| t.p.iter().chain(&t.p_none).map(|x| x.to_bits()).collect::<Vec<_>>();
            assert!(fast.event_probability() > 0.0, "{set:?}: no events to compare");
            assert_eq!(bits(&fast), bits(&brute), "{set:?}: the culled quadrature differs");
        }
    }
}
