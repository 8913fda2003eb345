//! `success_lines.png`: the success rate against one swept numeric axis, a line per value of a
//! swept string axis, with the Wilson 95% band. A zipped group of numeric axes that moves one
//! axis at a time (every row has at most one non-zero value) gets a panel per axis, each starting
//! from the all-zero row at x = 0: how the interference sweeps are shown. [`panels`] also feeds
//! REPORT.md's table of the largest value at which 90% of the runs still bind.

use super::curves::axis_short;
use super::maps::{axis_title, facet_grid, nums};
use super::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// `success_lines.png`.
pub(crate) const SUCCESS_LINES: FnPlot =
    FnPlot { file: "success_lines.png", title: "Success rate against a swept value", draw };

/// The success rate at which a value "still binds": the dashed level of the figure and the
/// threshold of REPORT.md's table.
pub const BINDS: f64 = 0.9;

/// One grid point on a line: the swept value and the point's success rate with its interval.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Pt {
    pub(crate) point: u64,
    pub(crate) x: f64,
    pub(crate) rate: Option<f64>,
    pub(crate) lo: Option<f64>,
    pub(crate) hi: Option<f64>,
}

/// One line: the points of one value of the string axis, ascending in x.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Series {
    /// The string axis' value ("" when the sweep has no string axis).
    pub(crate) value: String,
    pub(crate) pts: Vec<Pt>,
}

impl Series {
    /// The point of largest x whose success rate is at least `level`.
    pub(crate) fn largest_at_least(&self, level: f64) -> Option<&Pt> {
        self.pts.iter().filter(|p| p.rate.is_some_and(|r| r >= level)).max_by(|a, b| a.x.total_cmp(&b.x))
    }
}

/// One panel: the numeric axis on x and a line per value of the string axis.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Panel {
    /// The numeric axis' path.
    pub(crate) path: String,
    pub(crate) log: bool,
    pub(crate) series: Vec<Series>,
}

/// What a sweep's grid gives the figure.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Fit {
    /// The panels of a sweep of the figure's shape, and the string axis' path if it has one.
    Lines { group: Option<String>, panels: Vec<Panel> },
    /// The sweep has the figure's shape but not its data: why.
    Skipped(String),
    /// The sweep is of another shape.
    NotApplicable,
}

/// Which grid rows of the numeric dimension make up a panel, and their x values.
#[derive(Debug)]
struct Rows {
    path: String,
    log: bool,
    /// (index along the numeric dimension, x), ascending in x.
    rows: Vec<(usize, f64)>,
}

/// The sweep's grid as the figure reads it: the numeric dimension's panels and the string axis.
#[derive(Debug)]
struct Shape {
    num_dim: usize,
    panels: Vec<Rows>,
    group: Option<(usize, String, Vec<String>)>,
}

/// The panels of a zipped group: one per axis, over the rows where it alone is non-zero and the
/// first all-zero row (x = 0).
fn zip_panels(axes: &[spec::Axis]) -> std::result::Result<Vec<Rows>, String> {
    let vals: Vec<Vec<f64>> = axes.iter().map(|a| nums(a).unwrap_or_default()).collect();
    let n = axes[0].values.len();
    let nonzero = |k: usize| (0..axes.len()).filter(|&a| vals[a][k] != 0.0).collect::<Vec<_>>();
    if let Some(k) = (0..n).find(|&k| nonzero(k).len() > 1) {
        return Err(format!(
            "row {k} of its zipped axes sets more than one of them non-zero; a panel per axis needs at most one a row"
        ));
    }
    let zero = (0..n).find(|&k| nonzero(k).is_empty());
    let mut panels = Vec::new();
    for (a, axis) in axes.iter().enumerate() {
        let mut rows: Vec<(usize, f64)> = zero.iter().map(|&k| (k, 0.0)).collect();
        rows.extend((0..n).filter(|&k| vals[a][k] != 0.0).map(|k| (k, vals[a][k])));
        if rows.len() >= 2 {
            rows.sort_by(|p, q| p.1.total_cmp(&q.1));
            panels.push(Rows { path: axis.path.clone(), log: axis.scale == Scale::Log && zero.is_none(), rows });
        }
    }
    if panels.is_empty() {
        return Err("none of its zipped axes takes two values".into());
    }
    Ok(panels)
}

/// The figure's shape: exactly one numeric dimension (an axis, or a zipped group of numeric
/// axes) of two or more values, crossed with at most one string axis and nothing else.
fn shape(spec: &spec::Sweep) -> std::result::Result<Option<Shape>, String> {
    let (mut numeric, mut strings) = (Vec::new(), Vec::new());
    for (d, dim) in spec.dims.iter().enumerate() {
        match dim {
            spec::Dim::Single(a) if nums(a).is_some() => numeric.push(d),
            spec::Dim::Single(a) => {
                strings.push((d, a.path.clone(), a.values.iter().map(ToString::to_string).collect()))
            }
            spec::Dim::Zip(axes) if axes.iter().all(|a| nums(a).is_some()) => numeric.push(d),
            spec::Dim::Zip(_) => return Ok(None),
        }
    }
    let ([num_dim], true) = (numeric.as_slice(), strings.len() <= 1) else { return Ok(None) };
    let panels = match &spec.dims[*num_dim] {
        _ if spec.dims[*num_dim].len() < 2 => return Ok(None),
        spec::Dim::Single(a) => {
            let mut rows: Vec<(usize, f64)> = nums(a).unwrap_or_default().into_iter().enumerate().collect();
            rows.sort_by(|p, q| p.1.total_cmp(&q.1));
            vec![Rows { path: a.path.clone(), log: a.scale == Scale::Log, rows }]
        }
        spec::Dim::Zip(axes) => zip_panels(axes)?,
    };
    Ok(Some(Shape { num_dim: *num_dim, panels, group: strings.pop() }))
}

/// The panels of a sweep of the figure's shape, read from `points.parquet`.
pub(crate) fn panels(s: &Sweep) -> Result<Fit> {
    let shape = match shape(&s.spec) {
        Ok(Some(shape)) => shape,
        Ok(None) => return Ok(Fit::NotApplicable),
        Err(why) => return Ok(Fit::Skipped(why)),
    };
    let p = &s.points;
    let ids = p.u64s(col::POINT)?;
    let (rate, lo, hi) = (p.f64s(col::SUCCESS_RATE)?, p.f64s(col::SUCCESS_LO)?, p.f64s(col::SUCCESS_HI)?);
    let finite = |v: Option<f64>| v.filter(|v| v.is_finite());
    let values = shape.group.as_ref().map_or_else(|| vec![String::new()], |g| g.2.clone());
    let mut panels: Vec<Panel> = shape
        .panels
        .iter()
        .map(|r| Panel {
            path: r.path.clone(),
            log: r.log,
            series: values.iter().map(|v| Series { value: v.clone(), pts: Vec::new() }).collect(),
        })
        .collect();
    for (k, id) in ids.iter().enumerate() {
        let Some((id, picks)) = id.and_then(|id| Some((id, grid_index(&s.spec, id)?))) else { continue };
        let line = shape.group.as_ref().map_or(0, |g| picks[g.0]);
        for (panel, rows) in panels.iter_mut().zip(&shape.panels) {
            for &(_, x) in rows.rows.iter().filter(|r| r.0 == picks[shape.num_dim]) {
                let pt = Pt { point: id, x, rate: finite(rate[k]), lo: finite(lo[k]), hi: finite(hi[k]) };
                panel.series[line].pts.push(pt);
            }
        }
    }
    for series in panels.iter_mut().flat_map(|p| p.series.iter_mut()) {
        series.pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.point.cmp(&b.point)));
    }
    Ok(Fit::Lines { group: shape.group.map(|g| g.1), panels })
}

/// The size of the figure's panels and legend (under its title) with `panels` panels and
/// `lines` lines in each.
pub fn size(panels: usize, lines: usize) -> (u32, u32) {
    let (cols, rows) = facet_grid(panels);
    let width = if panels <= 1 { WIDE.0 } else { cols as u32 * 640 };
    let strip = frame::Legend::new(entries(None, &vec![String::new(); lines]), width).height();
    if panels <= 1 { (width, WIDE.1 + strip) } else { (width, rows as u32 * 480 + strip) }
}

/// The legend: a line per value of the string axis `group` (one line without), the band, the level.
fn entries(group: Option<&str>, values: &[String]) -> Vec<frame::Entry> {
    let mut e: Vec<frame::Entry> = values
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let text = group.map_or_else(|| "success rate".to_string(), |g| format!("{} = {v}", axis_short(g)));
            (frame::Swatch::Line(frame::look(k)), text)
        })
        .collect();
    let band = if values.len() > 1 { "Wilson 95% band (in each line's colour)" } else { "Wilson 95% band" };
    e.push((frame::Swatch::Band(frame::look(0).colour, 0.25), band.to_string()));
    e.push((frame::Swatch::Thin(RGBColor(120, 120, 120), 2), format!("{} success", Style::Percent.of(BINDS))));
    e
}

fn draw(s: &Sweep, path: &Path) -> Result<Drawn> {
    let (group, panels) = match panels(s)? {
        Fit::Lines { group, panels } => (group, panels),
        Fit::Skipped(why) => return Ok(Drawn::Skipped(why)),
        Fit::NotApplicable => return Ok(Drawn::NotApplicable),
    };
    let lines = panels[0].series.len();
    let what = group.as_deref().map_or(String::new(), |g| format!(", per {}", axis_short(g)));
    let title = s.title(&format!("Success rate{what}"));
    let (root, area) = frame::framed(path, size(panels.len(), lines), &title, &s.params(None))?;
    let values: Vec<String> = panels[0].series.iter().map(|v| v.value.clone()).collect();
    let legend = frame::Legend::new(entries(group.as_deref(), &values), area.dim_in_pixel().0);
    let main = legend.below(&area, path)?;
    let (cols, rows) = facet_grid(panels.len());
    for (p, a) in panels.iter().zip(main.split_evenly((rows, cols)).iter()) {
        draw_panel(a, p, panels.len() > 1, path)?;
    }
    root.present().map_err(de(path))?;
    let mut d = frame::Data::new(&["panel", "series", "point", "x", "success_rate", "success_lo", "success_hi"]);
    for p in &panels {
        for series in &p.series {
            for q in &series.pts {
                let (x, r, lo, hi) = (Some(q.x), q.rate, q.lo, q.hi);
                let row = [frame::cell(x), frame::cell(r), frame::cell(lo), frame::cell(hi)];
                let mut cells = vec![p.path.clone(), series.value.clone(), q.point.to_string()];
                cells.extend(row);
                d.row(cells);
            }
        }
    }
    d.write(path)?;
    let mut notes = vec![
        "Each line joins a value's grid points; the shaded band is the Wilson 95% interval of the success rate."
            .to_string(),
    ];
    if panels.len() > 1 {
        notes.push("One panel per zipped axis: the rows where that axis alone is non-zero, and x = 0 from the row where all of them are 0.".into());
    }
    Ok(Drawn::Figure(notes))
}

/// The x coordinate of `v` on a panel (log axes are drawn in ln space).
fn xc(p: &Panel, v: f64) -> f64 {
    if p.log { v.ln() } else { v }
}

/// The panel's x range in drawing coordinates, padded by 4% each side.
fn x_range(p: &Panel) -> (f64, f64) {
    let xs = p.series.iter().flat_map(|s| s.pts.iter().map(|q| xc(p, q.x))).filter(|x| x.is_finite());
    let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    if !(lo.is_finite() && hi > lo) {
        let c = if lo.is_finite() { lo } else { 0.0 };
        return (c - 1.0, c + 1.0);
    }
    let pad = 0.04 * (hi - lo);
    (lo - pad, hi + pad)
}

fn draw_panel(area: &Area, p: &Panel, caption: bool, path: &Path) -> Result<()> {
    let (x0, x1) = x_range(p);
    let labels: Vec<String> = p.series.iter().flat_map(|s| s.pts.iter().map(|q| num(q.x))).collect();
    let wide = frame::widest(labels);
    let mut b = ChartBuilder::on(area);
    b.margin(14).margin_right(frame::right_margin(wide)).x_label_area_size(70).y_label_area_size(90);
    // Side by side, the panel's title names the parameter and the x axis its short name, so
    // that a long path fits the panel's width.
    if caption {
        b.caption(&p.path, font(LABEL_PX));
    }
    let mut chart = b.build_cartesian_2d(x0..x1, -0.02f64..1.02).map_err(de(path))?;
    let log = p.log;
    let xticks = frame::tick_count(chart.plotting_area().dim_in_pixel().0, wide);
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(if log { 0 } else { xticks })
        .y_labels(6)
        .x_desc(if caption { axis_title(&axis_short(&p.path), p.log) } else { axis_title(&p.path, p.log) })
        .y_desc("success rate")
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .x_label_formatter(&|v| num(if log { v.exp() } else { *v }))
        .y_label_formatter(&|v| Style::Percent.of(*v))
        .draw()
        .map_err(de(path))?;
    if log {
        log_ticks(&mut chart, area, p, path)?;
    }
    let level = PathElement::new(vec![(x0, BINDS), (x1, BINDS)], RGBColor(120, 120, 120).stroke_width(2));
    chart.draw_series(std::iter::once(level)).map_err(de(path))?;
    for (k, series) in p.series.iter().enumerate() {
        let look = frame::look(k);
        let c = look.colour;
        let pts: Vec<(f64, f64, f64, f64)> =
            series.pts.iter().filter_map(|q| Some((xc(p, q.x), q.rate?, q.lo.or(q.rate)?, q.hi.or(q.rate)?))).collect();
        if pts.is_empty() {
            continue;
        }
        let mut band: Vec<(f64, f64)> = pts.iter().map(|q| (q.0, q.3)).collect();
        band.extend(pts.iter().rev().map(|q| (q.0, q.2)));
        chart.draw_series(std::iter::once(Polygon::new(band, c.mix(0.12).filled()))).map_err(de(path))?;
        chart.draw_series(LineSeries::new(pts.iter().map(|q| (q.0, q.1)), c.stroke_width(3))).map_err(de(path))?;
        for q in &pts {
            chart.plotting_area().draw(&look.marker((q.0, q.1), 5)).map_err(de(path))?;
        }
    }
    Ok(())
}

/// The ticks of a log axis, at the swept values (about 8 labels at most), with their grid lines.
fn log_ticks(chart: &mut Chart, area: &Area, p: &Panel, path: &Path) -> Result<()> {
    let mut xs: Vec<f64> = p.series.iter().flat_map(|s| s.pts.iter().map(|q| q.x)).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let avail = chart.plotting_area().dim_in_pixel().0;
    let every = frame::tick_every(xs.len(), frame::widest(xs.iter().map(|&x| num(x))), avail);
    let grid = RGBColor(225, 225, 225);
    let lines = xs.iter().map(|&x| PathElement::new(vec![(x.ln(), -0.02), (x.ln(), 1.02)], grid.stroke_width(1)));
    chart.draw_series(lines).map_err(de(path))?;
    let (bx, by) = area.get_base_pixel();
    let style = font(TICK_PX).pos(Pos::new(HPos::Center, VPos::Top));
    for &x in xs.iter().step_by(every) {
        let (px, py) = chart.backend_coord(&(x.ln(), -0.02));
        let (tx, ty) = (px - bx, py - by);
        area.draw(&PathElement::new(vec![(tx, ty), (tx, ty + 5)], BLACK.stroke_width(1))).map_err(de(path))?;
        area.draw(&Text::new(num(x), (tx, ty + 8), style.clone())).map_err(de(path))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(grid: &str) -> spec::Sweep {
        let text = format!(
            "name = \"t\"\nseed = 1\nreplicates = 1\n[body]\nkind = \"slide1d\"\nnt = 10\nno = 10\n[run]\ntrials = 100\n{grid}"
        );
        spec::parse(&text, Path::new("t.toml"), &[], u64::MAX).unwrap()
    }

    /// A zip that moves one axis at a time gives a panel per axis, each from the all-zero row.
    #[test]
    fn zip_panels_start_at_the_all_zero_row() {
        let s = sweep(
            "[grid]\n\"learner.rule\" = [\"self-decay\", \"hebbian\"]\n[[grid.zip]]\n\"learner.eta_t\" = [0, 1, 2, 0]\n\"learner.eta_o\" = [0, 0, 0, 0.5]\n",
        );
        let sh = shape(&s).unwrap().unwrap();
        assert_eq!(sh.group.as_ref().map(|g| g.2.len()), Some(2));
        let rows: Vec<(String, Vec<(usize, f64)>)> =
            sh.panels.iter().map(|r| (r.path.clone(), r.rows.clone())).collect();
        assert_eq!(
            rows,
            vec![
                ("learner.eta_o".to_string(), vec![(0, 0.0), (3, 0.5)]),
                ("learner.eta_t".to_string(), vec![(0, 0.0), (1, 1.0), (2, 2.0)]),
            ]
        );
    }

    /// Rows that set two zipped axes at once are refused; other shapes are not this figure's.
    #[test]
    fn other_shapes() {
        let both = sweep("[[grid.zip]]\n\"learner.eta_t\" = [0, 1]\n\"learner.eta_o\" = [0, 1]\n");
        assert!(shape(&both).unwrap_err().contains("row 1"));
        let two = sweep("[grid]\n\"learner.eta\" = [0.1, 0.2]\n\"learner.sigma\" = [0.4, 0.8]\n");
        assert!(shape(&two).unwrap().is_none());
        let none = sweep("[grid]\n\"learner.rule\" = [\"self-decay\", \"hebbian\"]\n");
        assert!(shape(&none).unwrap().is_none());
        let one = sweep("[grid]\n\"learner.eta\" = [0.1, 0.2, 0.3]\n");
        assert_eq!(shape(&one).unwrap().unwrap().panels[0].rows.len(), 3);
    }

    #[test]
    fn largest_at_least() {
        let pt = |x: f64, r: f64| Pt { point: 0, x, rate: Some(r), lo: None, hi: None };
        let s = Series { value: String::new(), pts: vec![pt(0.0, 1.0), pt(0.1, 0.95), pt(0.2, 0.5), pt(0.3, 0.9)] };
        assert_eq!(s.largest_at_least(0.9).map(|p| p.x), Some(0.3));
        assert_eq!(s.largest_at_least(1.01), None);
    }
}
