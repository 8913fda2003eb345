//! Figures of a sweep folder, drawn with plotters into PNGs: weight evolution, error curves,
//! binding order, success and settle maps (faceted by a string axis), rule comparisons, and
//! success against one swept value. Each figure is drawn only when the folder's tables hold the
//! data it needs. Text uses the embedded DejaVu Sans, so no system font library is needed.

pub mod adaptive_map;
pub(crate) mod bindings;
pub(crate) mod curves;
pub mod document;
pub(crate) mod format;
pub(crate) mod frame;
pub mod lines;
pub mod maps;
pub(crate) mod scaling;
pub(crate) mod sigma;
pub mod weights;
pub(crate) mod zero_share;

pub(crate) use crate::store::parquet::Table;
pub use format::{Style, num};

use crate::body::BodyKind;
use crate::error::{Error, Result};
use crate::schema::{self, col};
use crate::spec::{self, Scale};
use crate::store::manifest::Manifest;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Size of the wide figures (error curves, binding order, rules) under their title.
pub const WIDE: (u32, u32) = (1200, 500);
/// Size of the two-axis maps (success, settle) before their title's and legend's height are
/// fitted: the panel and colour bar take the width and the height less 90 pixels.
pub const MAP: (u32, u32) = (1000, 760);
/// The folder of a sweep folder the figures go into.
pub(crate) const FIGURES_DIR: &str = "figures";

pub(crate) const FONT: &str = "sans-serif";
// plotters' ab_glyph backend draws a font of size s at s / 1.24 pixels per em.
pub(crate) const TITLE_PX: f64 = 30.0;
pub(crate) const LABEL_PX: f64 = 25.0;
pub(crate) const TICK_PX: f64 = 21.0;
pub(crate) const LEGEND_PX: f64 = 21.0;

static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// A drawing area of a figure.
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A chart with two numeric axes.
pub(crate) type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Registers the embedded font as plotters' `sans-serif` (once per process).
pub(crate) fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_err() {
            panic!("the embedded DejaVuSans.ttf is not a valid font");
        }
    });
}

/// The tables and manifest of a sweep folder, and the manifest's spec parsed into its sweep:
/// the body, the grid and the node counts come from there.
pub(crate) struct Sweep {
    pub(crate) dir: PathBuf,
    pub(crate) manifest: Manifest,
    pub(crate) spec: spec::Sweep,
    pub(crate) body: BodyKind,
    /// The swept parameter paths, in column order.
    pub(crate) axes: Vec<String>,
    pub(crate) runs: Table,
    pub(crate) points: Table,
    pub(crate) curve_summary: Table,
    pub(crate) curves: Option<Table>,
    pub(crate) snapshots: Option<Table>,
    pub(crate) bindings: Option<Table>,
    /// The run the per-run figures show, as `report --point --replicate` asked.
    pub(crate) pick: Pick,
}

/// The run `report --point P --replicate R` asks the per-run figures to show; what is not
/// given is chosen: the best point by success rate, its median run by settle trial.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Pick {
    pub point: Option<u64>,
    pub replicate: Option<u64>,
}

/// The run a per-run figure shows, and why that one (for its subtitle).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Shown {
    pub(crate) point: u64,
    pub(crate) replicate: u64,
    pub(crate) why: String,
}

impl Sweep {
    pub(crate) fn load(dir: &Path) -> Result<Sweep> {
        Sweep::load_picking(dir, Pick::default())
    }

    /// [`Sweep::load`], the per-run figures showing `pick`; fails naming `--point` or
    /// `--replicate` when the sweep has no such point or run, before anything is drawn.
    pub(crate) fn load_picking(dir: &Path, pick: Pick) -> Result<Sweep> {
        let manifest = Manifest::read(dir)?.ok_or_else(|| {
            Error::file(dir, "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first")
        })?;
        let mpath = Manifest::path(dir);
        // A recorded sweep ran within the caps it was given then: read it with none (as the
        // merge's row checks do), so a sweep run with a raised `--max-trials` still reports.
        let spec = spec::parse_with(&manifest.spec, &mpath, &[], &spec::Limits::NONE).map_err(|e| {
            Error::file(&mpath, format!("its spec does not parse ({e}); run the sweep again into a fresh folder"))
        })?;
        let body = spec
            .points
            .first()
            .map(|p| p.body.kind)
            .ok_or_else(|| Error::file(&mpath, "its spec has no grid points"))?;
        Ok(Sweep {
            dir: dir.to_path_buf(),
            axes: spec.axis_paths(),
            runs: Table::read(dir, schema::RUNS)?,
            points: Table::read(dir, schema::POINTS)?,
            curve_summary: Table::read(dir, schema::CURVE_SUMMARY)?,
            curves: Table::read_if_exists(dir, schema::CURVES)?,
            snapshots: Table::read_if_exists(dir, schema::SNAPSHOTS)?,
            bindings: Table::read_if_exists(dir, schema::BINDINGS)?,
            manifest,
            spec,
            body,
            pick,
        })
        .and_then(|s| {
            s.shown_run()?;
            Ok(s)
        })
    }

    /// The point the per-point figures show: `--point`, else the best by success rate.
    pub(crate) fn shown_point(&self) -> Result<u64> {
        let n = self.spec.points.len() as u64;
        match self.pick.point {
            Some(p) if p >= n => Err(Error::config(
                "--point",
                format!("this sweep has points 0..{} (got {p}); see points.parquet", n.saturating_sub(1)),
            )),
            Some(p) => Ok(p),
            None => Ok(best_worst(self)?.0),
        }
    }

    /// The run the per-run figures (`weights.png`) show: `--point` and `--replicate`, else the
    /// best point's median run by settle trial among its runs with weight snapshots.
    pub(crate) fn shown_run(&self) -> Result<Shown> {
        let point = self.shown_point()?;
        let (rp, rr, settle) =
            (self.runs.u64s(col::POINT)?, self.runs.u64s(col::REPLICATE)?, self.runs.f64s(col::SETTLE_TRIAL)?);
        let snapped: Option<std::collections::BTreeSet<u64>> = match &self.snapshots {
            Some(t) if t.height() > 0 => {
                let (sp, sr) = (t.u64s(col::POINT)?, t.u64s(col::REPLICATE)?);
                Some(sp.iter().zip(&sr).filter(|(p, _)| **p == Some(point)).filter_map(|(_, r)| *r).collect())
            }
            _ => None,
        };
        let mut runs: Vec<(u64, Option<f64>)> = (0..self.runs.height())
            .filter(|&k| rp[k] == Some(point))
            .filter_map(|k| Some((rr[k]?, settle[k].filter(|v| v.is_finite()))))
            .filter(|(r, _)| snapped.as_ref().is_none_or(|s| s.contains(r)))
            .collect();
        let reps = self.spec.run.snapshot_replicates.min(self.spec.replicates);
        if let Some(r) = self.pick.replicate {
            return match runs.iter().find(|q| q.0 == r) {
                Some(_) => Ok(Shown { point, replicate: r, why: "as --replicate asked".into() }),
                None if snapped.is_some() => Err(Error::config(
                    "--replicate",
                    format!(
                        "point {point} has weight snapshots of replicates 0..{} only (run.snapshot_replicates = {reps}; got {r})",
                        reps.saturating_sub(1)
                    ),
                )),
                None => Err(Error::config("--replicate", format!("point {point} has no run with replicate {r}"))),
            };
        }
        runs.sort_by(|a, b| a.1.unwrap_or(f64::INFINITY).total_cmp(&b.1.unwrap_or(f64::INFINITY)).then(a.0.cmp(&b.0)));
        let Some(&(replicate, st)) = runs.get(runs.len().saturating_sub(1) / 2) else {
            return Ok(Shown { point, replicate: 0, why: "no run of this point is in runs.parquet".into() });
        };
        let settled = st.map_or("never settled".to_string(), |t| format!("settle trial {}", num(t)));
        let why = match (runs.len(), snapped.is_some()) {
            (1, true) => format!("the only run with weight snapshots (run.snapshot_replicates = {reps}); {settled}"),
            (n, true) => format!("the median by settle trial of the {n} runs with weight snapshots ({settled})"),
            (n, false) => format!("the median by settle trial of its {n} runs ({settled})"),
        };
        Ok(Shown { point, replicate, why })
    }

    /// The parameters of what a figure shows: of `point`, every learner parameter, its nodes and
    /// trials and its swept values; of the whole sweep (`None`), those every point shares.
    pub(crate) fn shared(&self, point: Option<u64>) -> String {
        let cfgs: Vec<&spec::PointConfig> = match point {
            Some(p) => usize::try_from(p).ok().and_then(|p| self.spec.points.get(p)).into_iter().collect(),
            None => self.spec.points.iter().collect(),
        };
        let Some(first) = cfgs.first() else { return String::new() };
        let same = |f: &dyn Fn(&spec::PointConfig) -> String| cfgs.iter().all(|c| f(c) == f(first));
        let mut parts = Vec::new();
        let nodes = |c: &spec::PointConfig| format!("{}×{} nodes", c.body.nt, c.body.no);
        if same(&nodes) {
            parts.push(nodes(first));
        }
        let trials = |c: &spec::PointConfig| format!("{} trials", c.plan.trials);
        if same(&trials) {
            parts.push(trials(first));
        }
        let show = |v: &crate::learner::params::Value| match v {
            crate::learner::params::Value::Num(x) => num(*x),
            crate::learner::params::Value::Str(s) => s.clone(),
        };
        for p in crate::learner::params::PARAMS.iter() {
            let Some(v) = p.get(&first.learner) else { continue };
            let of = |c: &spec::PointConfig| p.get(&c.learner).map(|v| show(&v)).unwrap_or_default();
            if same(&of) {
                parts.push(format!("{}={}", p.label, show(&v)));
            }
        }
        for (path, v) in first.values.iter().filter(|(path, _)| !path.starts_with("learner.")) {
            let of = |c: &spec::PointConfig| {
                c.values.iter().find(|(q, _)| q == path).map(|(_, v)| show(v)).unwrap_or_default()
            };
            if same(&of) {
                parts.push(format!("{}={}", axis_short(path), show(v)));
            }
        }
        parts.join(", ")
    }

    /// A figure's subtitle: [`Sweep::shared`], and of the whole sweep (`None`) then the swept
    /// axes and how many values each takes.
    pub(crate) fn params(&self, point: Option<u64>) -> String {
        let mut text = self.shared(point);
        if point.is_none() && !self.axes.is_empty() {
            let swept: Vec<String> = self
                .spec
                .dims
                .iter()
                .flat_map(|d| d.axes().iter().map(move |a| (a, d.len())))
                .map(|(a, n)| format!("{} ({n} values)", axis_short(&a.path)))
                .collect();
            text += &format!("; swept: {}", swept.join(", "));
        }
        text
    }

    /// "point P (σ=0.4, η=0.1)": a point and its swept values, for subtitles and legends.
    pub(crate) fn point_name(&self, point: u64) -> String {
        let v = self.swept_values(point, true);
        if v.is_empty() { format!("point {point}") } else { format!("point {point} ({v})") }
    }

    /// "0.4, 0.1": a point's swept values alone, for the captions of small panels.
    pub(crate) fn point_values(&self, point: u64) -> String {
        self.swept_values(point, false)
    }

    fn swept_values(&self, point: u64, named: bool) -> String {
        let Some(c) = usize::try_from(point).ok().and_then(|p| self.spec.points.get(p)) else { return String::new() };
        let show = |path: &str, v: String| if named { format!("{}={v}", axis_short(path)) } else { v };
        c.values
            .iter()
            .map(|(path, v)| match v {
                crate::learner::params::Value::Num(x) => show(path, num(*x)),
                crate::learner::params::Value::Str(s) => show(path, s.clone()),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// "name (body)" for figure titles.
    pub(crate) fn title(&self, what: &str) -> String {
        format!("{what} — {} ({})", self.manifest.name, self.body)
    }

    /// The swept axis at `path` and the index of its dimension in the grid.
    pub(crate) fn axis(&self, path: &str) -> Option<(usize, &spec::Axis)> {
        self.spec
            .dims
            .iter()
            .enumerate()
            .find_map(|(d, dim)| dim.axes().iter().find(|a| a.path == path).map(|a| (d, a)))
    }

    /// The spacing of a swept axis (linear when `path` is not swept).
    pub(crate) fn scale(&self, path: &str) -> Scale {
        self.axis(path).map(|(_, a)| a.scale).unwrap_or_default()
    }

    /// The number of double-touching and self-occlusion nodes of grid point `point`.
    pub(crate) fn nodes(&self, point: u64) -> (usize, usize) {
        let p = usize::try_from(point).ok().and_then(|p| self.spec.points.get(p));
        p.map(|p| (p.body.nt, p.body.no)).unwrap_or_else(|| self.body.default_nodes())
    }
}

/// A short name of an axis path for legends: a learner parameter's label (`learner.sigma` →
/// `σ`), else the path's last part.
pub(crate) fn axis_short(path: &str) -> String {
    match crate::learner::params::by_path(path) {
        Some(p) => p.label.into(),
        None => path.rsplit('.').next().unwrap_or(path).to_string(),
    }
}

/// The best and worst points by success rate (ties: lower / higher final error).
pub(crate) fn best_worst(s: &Sweep) -> Result<(u64, u64)> {
    let ids = s.points.u64s(col::POINT)?;
    let rate = s.points.f64s(col::SUCCESS_RATE)?;
    let fe = s.points.f64s(&col::summary(col::FINAL_ERRORS, col::MEAN))?;
    let key = |k: usize| (rate[k].unwrap_or(0.0), -fe[k].unwrap_or(f64::INFINITY));
    let cmp = |a: &usize, b: &usize| {
        let (x, y) = (key(*a), key(*b));
        x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1))
    };
    let idx: Vec<usize> = (0..s.points.height()).collect();
    let best = idx.iter().copied().max_by(cmp).unwrap_or(0);
    let worst = idx.iter().copied().min_by(cmp).unwrap_or(0);
    Ok((ids[best].unwrap_or(0), ids[worst].unwrap_or(0)))
}

/// The index of grid point `point` along each of the spec's dimensions, as the sweep numbers
/// its points (first dimension slowest); `None` for a point the spec does not have.
pub(crate) fn grid_index(spec: &spec::Sweep, point: u64) -> Option<Vec<usize>> {
    if point >= spec.points.len() as u64 {
        return None;
    }
    let mut rem = point as usize;
    let mut picks = vec![0; spec.dims.len()];
    for (d, dim) in spec.dims.iter().enumerate().rev() {
        picks[d] = rem % dim.len();
        rem /= dim.len();
    }
    Some(picks)
}

/// How an axis' spacing reads in REPORT.md and axis labels.
pub(crate) fn scale_name(s: Scale) -> &'static str {
    match s {
        Scale::Linear => "linear",
        Scale::Log => "log",
    }
}

/// The viridis colour map at `t` in [0, 1].
pub(crate) fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (STOPS.len() - 1) as f64;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - k as f64;
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * f).round() as u8;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Black or white, whichever reads better on `c`.
pub(crate) fn text_on(c: RGBColor) -> RGBColor {
    let l = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
    if l > 140.0 { BLACK } else { WHITE }
}

pub(crate) fn font(px: f64) -> TextStyle<'static> {
    (FONT, px).into_font().into()
}

/// Turns a plotters error into ours, naming the figure.
pub(crate) fn de<E: std::fmt::Debug>(path: &Path) -> impl FnOnce(E) -> Error + '_ {
    move |e| Error::file(path, format!("cannot draw: {e:?}"))
}

/// Draws a vertical colour bar for [lo, hi] into `area`, labelled `label`.
pub(crate) fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lo: f64,
    hi: f64,
    label: &str,
    path: &Path,
) -> Result<()> {
    colour_bar_at(area, lo, hi, label, (30, 60), path)
}

/// [`colour_bar`] with the bar's (top, bottom) margins in pixels.
pub(crate) fn colour_bar_at<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lo: f64,
    hi: f64,
    label: &str,
    margins: (u32, u32),
    path: &Path,
) -> Result<()> {
    let (lo, hi) = if hi > lo { (lo, hi) } else { (lo, lo + 1.0) };
    let mut chart = ChartBuilder::on(area)
        .margin_top(margins.0)
        .margin_bottom(margins.1)
        .margin_right(10)
        .y_label_area_size(80)
        .build_cartesian_2d(0f64..1f64, lo..hi)
        .map_err(de(path))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_label_style(font(TICK_PX))
        .y_desc(label)
        .axis_desc_style(font(LABEL_PX))
        .y_label_formatter(&|v| num(*v))
        .draw()
        .map_err(de(path))?;
    let n = 100;
    chart
        .draw_series((0..n).map(|k| {
            let a = lo + (hi - lo) * k as f64 / n as f64;
            let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
            Rectangle::new([(0.0, a), (1.0, b)], viridis((k as f64 + 0.5) / n as f64).filled())
        }))
        .map_err(de(path))?;
    chart
        .draw_series(std::iter::once(Rectangle::new([(0.0, lo), (1.0, hi)], BLACK.stroke_width(1))))
        .map_err(de(path))?;
    Ok(())
}

/// One figure written into the figures folder.
#[derive(Debug, Clone)]
pub(crate) struct Figure {
    /// File name inside `figures/`.
    pub(crate) file: String,
    pub(crate) title: String,
    /// Extra lines for the report (numbers the figure shows).
    pub(crate) notes: Vec<String>,
}

/// What drawing one figure came to.
#[derive(Debug, Clone)]
pub enum Drawn {
    /// The figure is written; the notes give REPORT.md the numbers it shows.
    Figure(Vec<String>),
    /// The sweep lacks the figure's data: why, for REPORT.md.
    Skipped(String),
    /// The figure is for another shape of sweep, and REPORT.md does not mention it: so a new
    /// figure leaves the reports of the sweeps it does not fit as they were.
    NotApplicable,
}

/// One figure of the report: it draws from a sweep's tables into a file, or says why the sweep
/// lacks its data. [`Figures`] runs each in turn, as hyperfine's exporters sit behind one
/// manager.
pub(crate) trait Plot {
    /// File name inside `figures/`.
    fn file(&self) -> &'static str;
    /// Heading in REPORT.md.
    fn title(&self) -> &'static str;
    /// Draws into `path`, or returns [`Drawn::Skipped`] without touching it.
    fn draw(&self, s: &Sweep, path: &Path) -> Result<Drawn>;
}

/// A figure drawn by one function: how the built-in figures implement [`Plot`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct FnPlot {
    pub(crate) file: &'static str,
    pub(crate) title: &'static str,
    /// Draws into the path, or says why the sweep lacks the data.
    pub(crate) draw: fn(&Sweep, &Path) -> Result<Drawn>,
}

impl Plot for FnPlot {
    fn file(&self) -> &'static str {
        self.file
    }

    fn title(&self) -> &'static str {
        self.title
    }

    fn draw(&self, s: &Sweep, path: &Path) -> Result<Drawn> {
        (self.draw)(s, path)
    }
}

/// The figures a report has, in the order REPORT.md shows them.
pub(crate) struct Figures {
    plots: Vec<Box<dyn Plot>>,
}

impl Default for Figures {
    /// Every figure: weights, error curve, binding order, the success and settle maps, rules,
    /// success against a swept value, the adapted widths, the share of runs at zero error, the
    /// scaling law over N.
    fn default() -> Self {
        Figures {
            plots: vec![
                Box::new(weights::WEIGHTS),
                Box::new(curves::ERROR_CURVE),
                Box::new(bindings::BINDING_ORDER),
                Box::new(maps::SUCCESS_MAP),
                Box::new(maps::SETTLE_MAP),
                Box::new(curves::RULES),
                Box::new(lines::SUCCESS_LINES),
                Box::new(sigma::SIGMA),
                Box::new(zero_share::ZERO_SHARE),
                Box::new(scaling::SCALING),
            ],
        }
    }
}

/// The figures drawn, and a line for each skipped one ("file: why").
#[derive(Debug, Clone, Default)]
pub(crate) struct Drawing {
    pub(crate) figures: Vec<Figure>,
    pub(crate) skipped: Vec<String>,
}

impl Figures {
    /// Draws every figure the sweep's data allows into `dir/figures/`.
    pub(crate) fn draw_all(&self, s: &Sweep) -> Result<Drawing> {
        register_font();
        let out = s.dir.join(FIGURES_DIR);
        std::fs::create_dir_all(&out).map_err(|e| Error::file(&out, format!("cannot create: {e}")))?;
        let mut d = Drawing::default();
        for p in &self.plots {
            match p.draw(s, &out.join(p.file()))? {
                Drawn::Figure(notes) => {
                    d.figures.push(Figure { file: p.file().into(), title: p.title().into(), notes })
                }
                Drawn::Skipped(why) => d.skipped.push(format!("{}: {why}", p.file())),
                Drawn::NotApplicable => {}
            }
        }
        Ok(d)
    }
}

/// A white canvas of `size` pixels at `path`.
pub(crate) fn canvas(path: &Path, size: (u32, u32)) -> Result<Area<'_>> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(de(path))?;
    Ok(root)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid index of every point picks the values the spec gave that point.
    #[test]
    fn grid_index_follows_the_spec() {
        let text = include_str!("../../sweeps/smoke.toml");
        let sweep = spec::parse(text, Path::new("smoke.toml"), &[], u64::MAX).unwrap();
        assert_eq!(grid_index(&sweep, sweep.points.len() as u64), None);
        for (p, cfg) in sweep.points.iter().enumerate() {
            let picks = grid_index(&sweep, p as u64).unwrap();
            for (dim, &k) in sweep.dims.iter().zip(&picks) {
                for a in dim.axes() {
                    let v = cfg.values.iter().find(|(path, _)| *path == a.path).map(|(_, v)| v);
                    assert_eq!(v, Some(&a.values[k]), "point {p}, {}", a.path);
                }
            }
        }
    }
}
