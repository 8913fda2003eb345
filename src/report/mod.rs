//! Figures of a sweep folder, drawn with plotters into PNGs: weight evolution, error curves,
//! binding order, success and settle maps, and rule comparisons. Each figure is drawn only when
//! the folder's tables hold the data it needs. Text uses the embedded DejaVu Sans, so no system
//! font library is needed.

pub mod bindings;
pub mod curves;
pub mod maps;
pub mod weights;

use crate::error::{Error, Result};
use crate::schema;
use crate::sweep::manifest::Manifest;
use plotters::prelude::*;
use polars::prelude::*;
use std::path::{Path, PathBuf};

/// Size of the wide figures (weights, error curves, binding order, rules).
pub const WIDE: (u32, u32) = (1200, 500);
/// Size of the two-axis maps (success, settle).
pub const MAP: (u32, u32) = (1000, 760);
/// The folder of a sweep folder the figures go into.
pub const FIGURES_DIR: &str = "figures";

pub const FONT: &str = "sans-serif";
// plotters' ab_glyph backend draws a font of size s at s / 1.24 pixels per em.
pub const TITLE_PX: f64 = 30.0;
pub const LABEL_PX: f64 = 25.0;
pub const TICK_PX: f64 = 21.0;
pub const LEGEND_PX: f64 = 21.0;

static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the embedded font as plotters' `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_err() {
            panic!("the embedded DejaVuSans.ttf is not a valid font");
        }
    });
}

/// The tables and manifest of a sweep folder.
pub struct Sweep {
    pub dir: PathBuf,
    pub manifest: Manifest,
    pub runs: DataFrame,
    pub points: DataFrame,
    pub curve_summary: DataFrame,
    pub curves: Option<DataFrame>,
    pub snapshots: Option<DataFrame>,
    pub bindings: Option<DataFrame>,
}

fn read_table(dir: &Path, table: &str) -> Result<Option<DataFrame>> {
    let p = dir.join(schema::table_file(table));
    if !p.exists() {
        return Ok(None);
    }
    let f = std::fs::File::open(&p).map_err(|e| Error::file(&p, e))?;
    ParquetReader::new(f).finish().map(Some).map_err(|e| Error::polars(format!("reading {}", p.display()), e))
}

impl Sweep {
    pub fn load(dir: &Path) -> Result<Sweep> {
        let manifest = Manifest::read(dir)?.ok_or_else(|| {
            Error::file(dir, "not a sweep folder (no manifest.toml); run `crossanchor sweep SPEC --out DIR` first")
        })?;
        let need = |t: &str| -> Result<DataFrame> {
            read_table(dir, t)?.ok_or_else(|| {
                Error::file(
                    dir.join(schema::table_file(t)),
                    "missing; run `crossanchor merge DIR` (or finish the sweep) first",
                )
            })
        };
        Ok(Sweep {
            dir: dir.to_path_buf(),
            runs: need(schema::RUNS)?,
            points: need(schema::POINTS)?,
            curve_summary: need(schema::CURVE_SUMMARY)?,
            curves: read_table(dir, schema::CURVES)?,
            snapshots: read_table(dir, schema::SNAPSHOTS)?,
            bindings: read_table(dir, schema::BINDINGS)?,
            manifest,
        })
    }

    /// "name (body)" for figure titles.
    pub fn title(&self, what: &str) -> String {
        format!("{what} — {} ({})", self.manifest.name, self.manifest.body)
    }

    pub fn is_arm2d(&self) -> bool {
        self.manifest.body == crate::body::BodyKind::Arm2d
    }

    /// The manifest's scale of an axis ("log" or "linear").
    pub fn scale(&self, axis: &str) -> &str {
        self.manifest
            .axes
            .iter()
            .position(|a| a == axis)
            .and_then(|k| self.manifest.scales.get(k))
            .map(|s| s.name())
            .unwrap_or("linear")
    }

    /// The number of double-touching and self-occlusion nodes, from the spec (or the data).
    pub fn nodes(&self) -> (usize, usize) {
        let spec: Option<toml::Table> = toml::from_str(&self.manifest.spec).ok();
        let body = spec.as_ref().and_then(|s| s.get("body")).and_then(|b| b.as_table());
        let get = |k: &str| {
            body.and_then(|b| b.get(k)).and_then(|v| v.as_integer().or_else(|| v.as_float().map(|f| f as i64)))
        };
        let from_points =
            |k: &str| f64s(&self.points, k).ok().and_then(|v| v.into_iter().flatten().next()).map(|f| f as i64);
        let nt = from_points("body.nt").or_else(|| get("nt"));
        let no = from_points("body.no").or_else(|| get("no"));
        let default = if self.is_arm2d() { 25 } else { 10 };
        (nt.unwrap_or(default).max(1) as usize, no.unwrap_or(default).max(1) as usize)
    }
}

fn pe(ctx: &str) -> impl FnOnce(PolarsError) -> Error + '_ {
    move |e| Error::polars(ctx.to_string(), e)
}

/// A column as f64 values (nulls as None).
pub fn f64s(df: &DataFrame, name: &str) -> Result<Vec<Option<f64>>> {
    let c = df.column(name).map_err(pe(name))?.cast(&DataType::Float64).map_err(pe(name))?;
    Ok(c.f64().map_err(pe(name))?.iter().collect())
}

/// A column as u64 values (nulls as None).
pub fn u64s(df: &DataFrame, name: &str) -> Result<Vec<Option<u64>>> {
    let c = df.column(name).map_err(pe(name))?.cast(&DataType::UInt64).map_err(pe(name))?;
    Ok(c.u64().map_err(pe(name))?.iter().collect())
}

/// A column as strings (nulls and non-strings as "").
pub fn strs(df: &DataFrame, name: &str) -> Result<Vec<String>> {
    let c = df.column(name).map_err(pe(name))?.cast(&DataType::String).map_err(pe(name))?;
    Ok(c.str().map_err(pe(name))?.iter().map(|s| s.unwrap_or("").to_string()).collect())
}

pub fn has_column(df: &DataFrame, name: &str) -> bool {
    df.get_column_names().iter().any(|n| n.as_str() == name)
}

/// The p-quantile (linear interpolation) of sorted values.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * p;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (h - lo as f64)
}

/// The viridis colour map at `t` in [0, 1].
pub fn viridis(t: f64) -> RGBColor {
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
pub fn text_on(c: RGBColor) -> RGBColor {
    let l = 0.299 * c.0 as f64 + 0.587 * c.1 as f64 + 0.114 * c.2 as f64;
    if l > 140.0 { BLACK } else { WHITE }
}

/// Distinct line colours.
pub fn palette(k: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    P[k % P.len()]
}

/// The legend box every figure uses: upper right, on a translucent white background.
pub fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    path: &Path,
) -> Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(font(LEGEND_PX))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .map_err(de(path))
}

pub fn font(px: f64) -> TextStyle<'static> {
    (FONT, px).into_font().into()
}

/// Turns a plotters error into ours, naming the figure.
pub fn de<E: std::fmt::Debug>(path: &Path) -> impl FnOnce(E) -> Error + '_ {
    move |e| Error::file(path, format!("cannot draw: {e:?}"))
}

/// Compact number format for tick labels and legends.
pub fn num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let s = if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.1 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    };
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

/// Draws a vertical colour bar for [lo, hi] into `area`, labelled `label`.
pub fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    lo: f64,
    hi: f64,
    label: &str,
    path: &Path,
) -> Result<()> {
    colour_bar_at(area, lo, hi, label, (30, 60), path)
}

/// [`colour_bar`] with the bar's (top, bottom) margins in pixels.
pub fn colour_bar_at<DB: DrawingBackend>(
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
pub struct Figure {
    /// File name inside `figures/`.
    pub file: String,
    pub title: String,
    /// Extra lines for the report (numbers the figure shows).
    pub notes: Vec<String>,
}

/// Draws every figure the sweep's data allows into `dir/figures/`. Figures that lack data are
/// skipped, with the reason in the second list.
pub fn draw_all(s: &Sweep) -> Result<(Vec<Figure>, Vec<String>)> {
    register_font();
    let out = s.dir.join(FIGURES_DIR);
    std::fs::create_dir_all(&out).map_err(|e| Error::file(&out, format!("cannot create: {e}")))?;
    let mut figs = Vec::new();
    let mut skipped = Vec::new();
    let mut take = |r: Result<std::result::Result<Figure, String>>| -> Result<()> {
        match r? {
            Ok(f) => figs.push(f),
            Err(why) => skipped.push(why),
        }
        Ok(())
    };
    take(weights::draw(s, &out))?;
    take(curves::error_curve(s, &out))?;
    take(bindings::draw(s, &out))?;
    take(maps::draw(s, &out, maps::Kind::Success))?;
    take(maps::draw(s, &out, maps::Kind::Settle))?;
    take(curves::rules(s, &out))?;
    Ok((figs, skipped))
}
