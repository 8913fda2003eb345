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
    let root = canvas(path, if facet.is_some() { facet_size(panels.len()) } else { MAP })?;
    let area = root.titled(&s.title(kind.title()), font(TITLE_PX)).map_err(de(path))?;
    let (w, h) = area.dim_in_pixel();
    let (main, strip) = area.split_vertically(h - 40);
    let (plot, bar) = main.split_horizontally(w - 160);
    let (lo, hi, bar_label) = colour_range(kind, &panels);
    let (cols, rows) = facet_grid(panels.len());
    let (mut boundary, mut paper) = (false, None);
    for (p, a) in panels.iter().zip(plot.split_evenly((rows, cols)).iter()) {
        let (b, label) = draw_panel(a, p, s, (&ax, &ay), (lo, hi), path)?;
        boundary |= b;
        paper = paper.or(label);
    }
    let mut notes = Vec::new();
    let mut legend = Legend { strip: &strip, x: 110, path };
    if boundary {
        legend.boundary()?;
    }
    if let Some(label) = paper {
        legend.paper(&label, PAPER_RED)?;
        notes.push(format!("The circle marks the paper's values ({label})."));
    }
    colour_bar(&bar, lo, hi, bar_label, path)?;
    root.present().map_err(de(path))?;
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

/// The size of a map faceted into `n` panels.
pub fn facet_size(n: usize) -> (u32, u32) {
    let (cols, rows) = facet_grid(n);
    (cols as u32 * PANEL.0 + 160, rows as u32 * PANEL.1 + 100)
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

/// Draws one panel into `area`: its cells, the 50% boundary and the paper's point. Returns
/// whether it drew a boundary edge, and the paper point's label when it marked one.
fn draw_panel(
    area: &Area,
    panel: &Panel,
    s: &Sweep,
    (ax, ay): (&MapAxis, &MapAxis),
    (lo, hi): (f64, f64),
    path: &Path,
) -> Result<(bool, Option<String>)> {
    let mut b = ChartBuilder::on(area);
    b.margin(14).margin_right(20).x_label_area_size(76).y_label_area_size(100);
    if let Some(c) = &panel.caption {
        b.caption(c, font(LABEL_PX));
    }
    let mut chart =
        b.build_cartesian_2d(-0.5f64..ax.len() as f64 - 0.5, -0.5f64..ay.len() as f64 - 0.5).map_err(de(path))?;
    draw_mesh(&mut chart, ax, ay, path)?;
    panel.cells.draw(&mut chart, lo, hi, path)?;
    let boundary = panel.cells.draw_boundary(&mut chart, path)?;
    let Some(p) = paper_point(s, ax, ay) else { return Ok((boundary, None)) };
    let label = format!("paper: {}={}, {}={}", axis_short(&ax.path), num(p.0), axis_short(&ay.path), num(p.1));
    chart.draw_series(std::iter::once(Circle::new(p.2, 13, WHITE.stroke_width(6)))).map_err(de(path))?;
    chart.draw_series(std::iter::once(Circle::new(p.2, 13, PAPER_RED.stroke_width(3)))).map_err(de(path))?;
    Ok((boundary, Some(label)))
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
    let Ok([mut ax, mut ay]) = <[MapAxis; 2]>::try_from(num) else {
        return Err(format!("needs exactly two swept numeric axes (this sweep has {})", s.axes.len()));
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

/// The paper's (sigma, eta) for this body.
fn paper_values(body: BodyKind) -> Option<(f64, f64)> {
    match body {
        BodyKind::Slide1d => Some((1.0, 0.1)),
        BodyKind::Arm2d => Some((3.0, 0.1)),
        // A body the paper did not have.
        BodyKind::Table => None,
    }
}

/// The paper's values of the two axes and their cell position, when both are σ and η and the
/// point lies inside the grid.
fn paper_point(s: &Sweep, ax: &MapAxis, ay: &MapAxis) -> Option<(f64, f64, (f64, f64))> {
    let (sig, eta) = paper_values(s.body)?;
    let at = |a: &str| match a {
        col::LEARNER_SIGMA => Some(sig),
        col::LEARNER_ETA => Some(eta),
        _ => None,
    };
    let (vx, vy) = (at(&ax.path)?, at(&ay.path)?);
    Some((vx, vy, (ax.frac_index(vx)?, ay.frac_index(vy)?)))
}

/// Labels both axes at their grid values (at most about 10 labels an axis).
fn draw_mesh(chart: &mut Chart, ax: &MapAxis, ay: &MapAxis, path: &Path) -> Result<()> {
    let (ex, ey) = (ax.len().div_ceil(10), ay.len().div_ceil(10));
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

/// The legend strip under the map, so it never hides cells: entries from left to right.
struct Legend<'s, 'a, 'p> {
    strip: &'s Area<'a>,
    x: i32,
    path: &'p Path,
}

impl Legend<'_, '_, '_> {
    const Y: i32 = 18;

    fn boundary(&mut self) -> Result<()> {
        let (lx, ly, path) = (self.x, Self::Y, self.path);
        for (colour, width) in [(BLACK, 6), (WHITE, 3)] {
            let line = PathElement::new(vec![(lx, ly), (lx + 30, ly)], colour.stroke_width(width));
            self.strip.draw(&line).map_err(de(path))?;
        }
        let t = "50% success boundary";
        self.strip.draw(&Text::new(t, (lx + 40, ly - 10), font(LEGEND_PX))).map_err(de(path))?;
        self.x += 40 + self.strip.estimate_text_size(t, &font(LEGEND_PX)).map(|s| s.0 as i32).unwrap_or(200) + 40;
        Ok(())
    }

    fn paper(&mut self, label: &str, red: RGBColor) -> Result<()> {
        let (lx, ly, path) = (self.x, Self::Y, self.path);
        self.strip.draw(&Circle::new((lx + 12, ly), 10, red.stroke_width(3))).map_err(de(path))?;
        self.strip.draw(&Text::new(label.to_string(), (lx + 32, ly - 10), font(LEGEND_PX))).map_err(de(path))
    }
}
