//! `success_map.png` and `settle_map.png`: heatmaps over the two swept numeric axes. Cells are
//! laid out by grid index, which on a log-spaced axis is a log axis; the 50% success boundary is
//! outlined along cell edges, and the paper's parameter values are marked when inside the grid.
//! A swept string axis facets the map: one panel per value, side by side, on one colour scale.

use super::curves::axis_short;
use super::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Success,
    Settle,
}

impl Kind {
    const fn title(self) -> &'static str {
        match self {
            Kind::Success => "Success rate",
            Kind::Settle => "Median settle trial",
        }
    }
}

/// `success_map.png`.
pub(crate) const SUCCESS_MAP: FnPlot =
    FnPlot { file: "success_map.png", title: Kind::Success.title(), draw: |s, path| draw(s, path, Kind::Success) };

/// `settle_map.png`.
pub(crate) const SETTLE_MAP: FnPlot =
    FnPlot { file: "settle_map.png", title: Kind::Settle.title(), draw: |s, path| draw(s, path, Kind::Settle) };

fn draw(s: &Sweep, path: &Path, kind: Kind) -> Result<Drawn> {
    let (ax, ay) = match map_axes(s) {
        Ok(axes) => axes,
        Err(why) => return Ok(Drawn::Skipped(why)),
    };
    let facet = match facet_axis(s) {
        Ok(f) => f,
        Err(why) => return Ok(Drawn::Skipped(why)),
    };
    let panels = Panel::all(s, kind, (&ax, &ay), facet.as_ref())?;
    let body = if facet.is_some() { facet_size(panels.len()) } else { (MAP.0, MAP.1 - 90) };
    let paper = paper_point(s, &ax, &ay);
    let boundary = panels.iter().any(|p| !p.cells.boundary().is_empty());
    let mut entries = Vec::new();
    if boundary {
        entries.push((frame::Swatch::Outline, "50% success boundary".to_string()));
    }
    let mut notes = Vec::new();
    match &paper {
        Paper::At(label, _) => {
            entries.push((frame::Swatch::Ring(PAPER_RED), label.clone()));
            notes.push(format!("The circle marks the paper's values ({label})."));
        }
        Paper::Differs(why) => {
            entries.push((frame::Swatch::Thin(WHITE, 1), why.clone()));
            notes.push(format!("{why}."));
        }
        Paper::Outside => {}
    }
    let legend = frame::Legend::new(entries, body.0);
    let body = (body.0, body.1 + legend.height());
    let (root, area) = frame::framed(path, body, &s.title(kind.title()), &s.params(None))?;
    let main = legend.below(&area, path)?;
    let (w, _) = main.dim_in_pixel();
    let (plot, bar) = main.split_horizontally(w - 160);
    let (lo, hi, bar_label) = colour_range(kind, &panels);
    let (cols, rows) = facet_grid(panels.len());
    let at = match &paper {
        Paper::At(_, at) => Some(*at),
        _ => None,
    };
    for (p, a) in panels.iter().zip(plot.split_evenly((rows, cols)).iter()) {
        draw_panel(a, p, (&ax, &ay), (lo, hi), at, path)?;
    }
    colour_bar(&bar, lo, hi, bar_label, path)?;
    root.present().map_err(de(path))?;
    let mut d = frame::Data::new(&["panel", &ax.path, &ay.path, "value", "success_rate"]);
    for p in &panels {
        for (i, col) in p.cells.value.iter().enumerate() {
            for (j, v) in col.iter().enumerate() {
                let (x, y) = (Some(ax.values[i]), Some(ay.values[j]));
                let caption = p.caption.clone().unwrap_or_default();
                d.row(vec![caption, frame::cell(x), frame::cell(y), frame::cell(*v), frame::cell(p.cells.rate[i][j])]);
            }
        }
    }
    d.write(path)?;
    if kind == Kind::Success && facet.is_some() {
        notes.extend(panels.iter().map(Panel::note));
    }
    if kind == Kind::Settle && panels.iter().any(|p| p.cells.value.iter().flatten().any(|v| v.is_none())) {
        notes.push("Grey cells: no run converged, so no settle trial.".into());
    }
    Ok(Drawn::Figure(notes))
}

const PAPER_RED: RGBColor = RGBColor(228, 26, 28);

/// The size of one panel of a faceted map (the colour bar and title come on top).
const PANEL: (u32, u32) = (600, 620);

/// Columns and rows of a figure of `n` panels: rows of up to 3, as even as they go.
pub(crate) fn facet_grid(n: usize) -> (usize, usize) {
    let rows = n.div_ceil(3).max(1);
    (n.div_ceil(rows).max(1), rows)
}

/// The size of the panels and colour bar of a map faceted into `n` panels (the title and the
/// legend come on top and under them).
pub fn facet_size(n: usize) -> (u32, u32) {
    let (cols, rows) = facet_grid(n);
    (cols as u32 * PANEL.0 + 160, rows as u32 * PANEL.1 + 10)
}

/// The swept string axis a map is faceted by: one panel per value, in the spec's order.
pub(crate) struct Facet {
    pub(crate) path: String,
    /// The grid dimension the axis is.
    dim: usize,
    pub(crate) values: Vec<String>,
}

/// The swept string axis the maps are faceted by (`None` when there is none, or it takes one
/// value), or why the sweep has no map.
pub(crate) fn facet_axis(s: &Sweep) -> std::result::Result<Option<Facet>, String> {
    let is_str = |a: &spec::Axis| a.values.iter().any(|v| matches!(v, spec::Value::Str(_)));
    let dims: Vec<(usize, &spec::Dim)> =
        s.spec.dims.iter().enumerate().filter(|(_, d)| d.axes().iter().any(is_str)).collect();
    match dims.as_slice() {
        [] => Ok(None),
        [(_, spec::Dim::Single(a))] if a.values.len() < 2 => Ok(None),
        [(d, spec::Dim::Single(a))] => Ok(Some(Facet {
            path: a.path.clone(),
            dim: *d,
            values: a.values.iter().map(ToString::to_string).collect(),
        })),
        [(_, spec::Dim::Zip(_))] => {
            Err("its string axis is zipped with others; a map is faceted by a string axis of its own".into())
        }
        _ => Err(format!("a map is faceted by at most one swept string axis (this sweep has {})", dims.len())),
    }
}

/// One panel of a map: its cells, and its title when the map is faceted.
struct Panel {
    caption: Option<String>,
    cells: Cells,
}

impl Panel {
    /// The map's panels: one of every cell, or one per value of the facet axis.
    fn all(s: &Sweep, kind: Kind, (ax, ay): (&MapAxis, &MapAxis), facet: Option<&Facet>) -> Result<Vec<Panel>> {
        let Some(f) = facet else {
            return Ok(vec![Panel { caption: None, cells: Cells::of(s, kind, ax, ay, None)? }]);
        };
        let short = axis_short(&f.path);
        f.values
            .iter()
            .enumerate()
            .map(|(k, v)| {
                Ok(Panel {
                    caption: Some(format!("{short} = {v}")),
                    cells: Cells::of(s, kind, ax, ay, Some((f.dim, k)))?,
                })
            })
            .collect()
    }

    /// REPORT.md's line for the panel: how many cells bind in at least half the runs.
    fn note(&self) -> String {
        let rates: Vec<f64> = self.cells.rate.iter().flatten().flatten().copied().collect();
        let good = rates.iter().filter(|&&r| r >= 0.5).count();
        let best = rates.iter().copied().fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.max(r))));
        format!(
            "{}: {good} of {} cells bind in at least half the runs; best cell {}.",
            self.caption.as_deref().unwrap_or("map"),
            self.cells.rate.iter().flatten().count(),
            Style::Percent.or_dash(best)
        )
    }
}

/// The colour bar's range and label, shared by every panel.
fn colour_range(kind: Kind, panels: &[Panel]) -> (f64, f64, &'static str) {
    match kind {
        Kind::Success => (0.0, 1.0, "success rate"),
        Kind::Settle => {
            let vals: Vec<f64> =
                panels.iter().flat_map(|p| p.cells.value.iter().flatten().flatten().copied()).collect();
            let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let label = "median settle trial (trials)";
            // At least 10 trials wide, so that the colour bar's whole-trial labels differ.
            if vals.is_empty() { (0.0, 1.0, label) } else { (lo.min(hi), hi.max(lo + 10.0), label) }
        }
    }
}

/// Draws one panel into `area`: its cells, the 50% boundary and, at `paper`, the paper's point.
fn draw_panel(
    area: &Area,
    panel: &Panel,
    (ax, ay): (&MapAxis, &MapAxis),
    (lo, hi): (f64, f64),
    paper: Option<(f64, f64)>,
    path: &Path,
) -> Result<()> {
    let mut b = ChartBuilder::on(area);
    let wide = frame::widest(ax.values.iter().map(|v| num(*v)));
    b.margin(14).margin_right(frame::right_margin(wide).min(40)).x_label_area_size(76).y_label_area_size(100);
    if let Some(c) = &panel.caption {
        b.caption(c, font(frame::fit_px(c, LABEL_PX, area.dim_in_pixel().0)));
    }
    let mut chart =
        b.build_cartesian_2d(-0.5f64..ax.len() as f64 - 0.5, -0.5f64..ay.len() as f64 - 0.5).map_err(de(path))?;
    draw_mesh(&mut chart, ax, ay, path)?;
    panel.cells.draw(&mut chart, lo, hi, path)?;
    panel.cells.draw_boundary(&mut chart, path)?;
    if let Some(at) = paper {
        chart.draw_series(std::iter::once(Circle::new(at, 13, WHITE.stroke_width(6)))).map_err(de(path))?;
        chart.draw_series(std::iter::once(Circle::new(at, 13, PAPER_RED.stroke_width(3)))).map_err(de(path))?;
    }
    Ok(())
}

/// One axis of a map: a swept numeric axis of the spec, its values in ascending order.
pub(crate) struct MapAxis {
    pub(crate) path: String,
    /// The grid dimension the axis belongs to.
    dim: usize,
    /// The axis' values, ascending.
    pub(crate) values: Vec<f64>,
    /// The column of each grid index (the spec's order) in `values`.
    column: Vec<usize>,
    log: bool,
}

impl MapAxis {
    fn new(dim: usize, a: &spec::Axis) -> Option<MapAxis> {
        let vals = nums(a)?;
        let mut order: Vec<usize> = (0..vals.len()).collect();
        order.sort_by(|&p, &q| vals[p].total_cmp(&vals[q]));
        let mut column = vec![0; vals.len()];
        for (c, &k) in order.iter().enumerate() {
            column[k] = c;
        }
        let values = order.iter().map(|&k| vals[k]).collect();
        Some(MapAxis { path: a.path.clone(), dim, values, column, log: a.scale == Scale::Log })
    }

    pub(crate) fn len(&self) -> usize {
        self.values.len()
    }

    fn name(&self) -> String {
        axis_title(&self.path, self.log)
    }

    /// The tick label at the cell centre `x`, every `every`-th cell.
    fn tick(&self, x: f64, every: usize) -> String {
        let r = x.round();
        if (x - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < self.len() && (r as usize).is_multiple_of(every) {
            num(self.values[r as usize])
        } else {
            String::new()
        }
    }

    /// The fractional cell position of `v` (interpolated in log or linear space), when it lies
    /// within the outer cell edges.
    fn frac_index(&self, v: f64) -> Option<f64> {
        let vals = &self.values;
        let t = |x: f64| if self.log { x.ln() } else { x };
        if vals.len() == 1 {
            return ((vals[0] - v).abs() <= 1e-9 * v.abs().max(1.0)).then_some(0.0);
        }
        let n = vals.len();
        let k = if v <= vals[0] {
            0
        } else if v >= vals[n - 1] {
            n - 2
        } else {
            (0..n - 1).find(|&k| v >= vals[k] && v <= vals[k + 1])?
        };
        let f = k as f64 + (t(v) - t(vals[k])) / (t(vals[k + 1]) - t(vals[k]));
        (f.is_finite() && f > -0.5 && f < n as f64 - 0.5).then_some(f)
    }
}

/// The axis' values when they are all numbers.
pub(crate) fn nums(a: &spec::Axis) -> Option<Vec<f64>> {
    a.values
        .iter()
        .map(|v| match v {
            spec::Value::Num(x) => Some(*x),
            spec::Value::Str(_) => None,
        })
        .collect()
}

/// An axis title: short name, path, and the spacing when logarithmic.
pub(crate) fn axis_title(path: &str, log: bool) -> String {
    let short = axis_short(path);
    let base = if short != path { format!("{short} ({path})") } else { path.to_string() };
    if log { format!("{base}, log scale") } else { base }
}

/// The two swept numeric axes (σ on x when it is one of them), or why the sweep has no map.
pub(crate) fn map_axes(s: &Sweep) -> std::result::Result<(MapAxis, MapAxis), String> {
    let num: Vec<MapAxis> = s
        .spec
        .dims
        .iter()
        .enumerate()
        .flat_map(|(d, dim)| dim.axes().iter().filter_map(move |a| MapAxis::new(d, a)))
        .collect();
    let count = num.len();
    let Ok([mut ax, mut ay]) = <[MapAxis; 2]>::try_from(num) else {
        let strings = s.axes.len() - count;
        let of = if strings > 0 { format!(" and {strings} string") } else { String::new() };
        return Err(match (count, strings) {
            (0, 0) => "needs exactly two swept numeric axes (this sweep sweeps none)".to_string(),
            _ => format!("needs exactly two swept numeric axes (this sweep has {count} numeric{of})"),
        });
    };
    // σ reads best on x when it is one of the two.
    if ay.path == col::LEARNER_SIGMA {
        std::mem::swap(&mut ax, &mut ay);
    }
    if ax.len() < 2 || ay.len() < 2 {
        return Err("the two axes need at least two values each".into());
    }
    if ax.dim == ay.dim {
        return Err("its two numeric axes are zipped together, so they span no map".into());
    }
    Ok((ax, ay))
}

/// The paper's learner values for this body (§5.1: σ, η, η_t, η_o), by parameter path.
fn paper_values(body: BodyKind) -> Option<[(&'static str, f64); 4]> {
    use crate::learner::params as P;
    let (sigma, comp) = match body {
        BodyKind::Slide1d => (1.0, 0.5),
        BodyKind::Arm2d => (3.0, 2.0),
        // A body the paper did not have.
        BodyKind::Table => return None,
    };
    Some([(P::SIGMA.path, sigma), (P::ETA.path, 0.1), (P::ETA_T.path, comp), (P::ETA_O.path, comp)])
}

/// Where a map stands to the paper's values.
enum Paper {
    /// The map's axes are two of the paper's parameters, its other parameters are the paper's,
    /// and the paper's point lies inside the grid: its label and cell position.
    At(String, (f64, f64)),
    /// The axes are the paper's and its point is inside, but other parameters differ: what.
    Differs(String),
    /// The map does not span the paper's point.
    Outside,
}

/// The paper's values of the two axes and their cell position, marked only where the map's
/// other parameters are the paper's too.
fn paper_point(s: &Sweep, ax: &MapAxis, ay: &MapAxis) -> Paper {
    use crate::learner::params as P;
    let Some(vals) = paper_values(s.body) else { return Paper::Outside };
    let at = |a: &str| vals.iter().find(|v| v.0 == a).map(|v| v.1);
    let (Some(vx), Some(vy)) = (at(&ax.path), at(&ay.path)) else { return Paper::Outside };
    let (Some(fx), Some(fy)) = (ax.frac_index(vx), ay.frac_index(vy)) else { return Paper::Outside };
    let label = format!("paper: {}={}, {}={}", axis_short(&ax.path), num(vx), axis_short(&ay.path), num(vy));
    let Some(cfg) = s.spec.points.first() else { return Paper::Outside };
    let l = &cfg.learner;
    let mut differ = Vec::new();
    for &(path, v) in vals.iter().filter(|v| v.0 != ax.path && v.0 != ay.path) {
        let mine: Vec<(&str, f64)> = if path == P::SIGMA.path {
            vec![(P::SIGMA_T.label, l.sigma_t), (P::SIGMA_O.label, l.sigma_o)]
        } else {
            let Some(p) = P::by_path(path) else { continue };
            match p.get(l) {
                Some(P::Value::Num(x)) => vec![(p.label, x)],
                _ => continue,
            }
        };
        for (name, x) in mine {
            if (x - v).abs() > 1e-12 * v.abs().max(1.0) {
                differ.push(format!("{name}={} (paper {})", num(x), num(v)));
            }
        }
    }
    if differ.is_empty() {
        Paper::At(label, (fx, fy))
    } else {
        Paper::Differs(format!(
            "the paper's {}={}, {}={} is not marked: this map runs at {}",
            axis_short(&ax.path),
            num(vx),
            axis_short(&ay.path),
            num(vy),
            differ.join(", ")
        ))
    }
}

/// Labels both axes at their grid values, as many as fit without touching.
fn draw_mesh(chart: &mut Chart, ax: &MapAxis, ay: &MapAxis, path: &Path) -> Result<()> {
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let ex = frame::tick_every(ax.len(), frame::widest(ax.values.iter().map(|v| num(*v))), pw);
    let ey = frame::tick_every(ay.len(), frame::text_size("0", TICK_PX).1, ph);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(ax.len() + 1)
        .y_labels(ay.len() + 1)
        .x_label_formatter(&|x| ax.tick(*x, ex))
        .y_label_formatter(&|y| ay.tick(*y, ey))
        .x_desc(ax.name())
        .y_desc(ay.name())
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(path))
}

/// The map's cells, `[x][y]`: the value shown and the success rate (for the boundary).
struct Cells {
    kind: Kind,
    value: Vec<Vec<Option<f64>>>,
    rate: Vec<Vec<Option<f64>>>,
}

impl Cells {
    /// Places each row of `points` in its cell by the point's grid index; with `facet` =
    /// (dimension, index), only the rows at that index of that dimension.
    fn of(s: &Sweep, kind: Kind, ax: &MapAxis, ay: &MapAxis, facet: Option<(usize, usize)>) -> Result<Cells> {
        let ids = s.points.u64s(col::POINT)?;
        let rate = s.points.f64s(col::SUCCESS_RATE)?;
        let value = match kind {
            Kind::Success => rate.clone(),
            Kind::Settle => s.points.f64s(&col::summary(col::SETTLE_TRIAL, col::P50))?,
        };
        let mut c =
            Cells { kind, value: vec![vec![None; ay.len()]; ax.len()], rate: vec![vec![None; ay.len()]; ax.len()] };
        for (k, id) in ids.iter().enumerate() {
            let Some(picks) = id.and_then(|id| grid_index(&s.spec, id)) else { continue };
            if facet.is_some_and(|(d, k)| picks[d] != k) {
                continue;
            }
            let (i, j) = (ax.column[picks[ax.dim]], ay.column[picks[ay.dim]]);
            c.value[i][j] = value[k].filter(|v| v.is_finite());
            c.rate[i][j] = rate[k].filter(|v| v.is_finite());
        }
        Ok(c)
    }

    /// The coloured cells, with their values written in when the cells are large enough.
    #[allow(clippy::needless_range_loop)]
    fn draw(&self, chart: &mut Chart, lo: f64, hi: f64, path: &Path) -> Result<()> {
        let grey = RGBColor(200, 200, 200);
        let (nx, ny) = (self.value.len(), self.value[0].len());
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let cell_px = (pw / nx as u32).min(ph / ny as u32);
        for i in 0..nx {
            for j in 0..ny {
                let (x, y) = (i as f64, j as f64);
                let v = self.value[i][j];
                let colour = v.map(|v| viridis((v - lo) / (hi - lo))).unwrap_or(grey);
                let cell = Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], colour.filled());
                chart.draw_series(std::iter::once(cell)).map_err(de(path))?;
                if cell_px >= 40 {
                    let txt = match (self.kind, v) {
                        (Kind::Success, Some(v)) => Style::Percent.of(v),
                        (Kind::Settle, Some(v)) => num(v),
                        (_, None) => "none".into(),
                    };
                    let px = if cell_px >= 90 { LABEL_PX } else { 18.0 };
                    let tc = text_on(colour);
                    let style = font(px).color(&tc).pos(Pos::new(HPos::Center, VPos::Center));
                    chart.draw_series(std::iter::once(Text::new(txt, (x, y), style))).map_err(de(path))?;
                }
            }
        }
        Ok(())
    }

    /// The 50% success boundary: the cell edges between cells on either side of 0.5.
    fn boundary(&self) -> Vec<[(f64, f64); 2]> {
        let (nx, ny) = (self.rate.len(), self.rate[0].len());
        let above = |i: usize, j: usize| self.rate[i][j].map(|r| r >= 0.5).unwrap_or(false);
        let mut edges = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                if i + 1 < nx && above(i, j) != above(i + 1, j) {
                    let x = i as f64 + 0.5;
                    edges.push([(x, j as f64 - 0.5), (x, j as f64 + 0.5)]);
                }
                if j + 1 < ny && above(i, j) != above(i, j + 1) {
                    let y = j as f64 + 0.5;
                    edges.push([(i as f64 - 0.5, y), (i as f64 + 0.5, y)]);
                }
            }
        }
        edges
    }

    /// Outlines the boundary (white on black); whether it has any edge.
    fn draw_boundary(&self, chart: &mut Chart, path: &Path) -> Result<bool> {
        let edges = self.boundary();
        for e in &edges {
            for (colour, width) in [(BLACK, 6), (WHITE, 3)] {
                let line = PathElement::new(e.to_vec(), colour.stroke_width(width));
                chart.draw_series(std::iter::once(line)).map_err(de(path))?;
            }
        }
        Ok(!edges.is_empty())
    }
}
