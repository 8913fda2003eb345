//! `adaptive_map.png`, the figure of a map folder (a spec with `[map]`): the finest grid, each
//! cell coloured by the estimated success rate of `map.parquet` (a measured point's own rate,
//! else the multilinear interpolation of its leaf cell's corners), the measured points marked
//! by the round that first measured them, and the contour: the line where the estimated rate
//! crosses the level, through the cells of `boundary.parquet`. A 3-axis map is drawn as slices of its last axis.

use super::*;
use crate::map::manifest::MapManifest;
use crate::map::plan::Grid;

/// The figure's file, inside the map folder's `figures/`.
pub(crate) const FILE: &str = "adaptive_map.png";

/// Slices of a 3-axis map drawn at most.
const MAX_SLICES: usize = 6;

/// What the figure draws, read from a map folder's tables.
struct MapData {
    grid: Grid,
    axes: Vec<String>,
    /// Each axis's finest values.
    values: Vec<Vec<f64>>,
    /// Per finest point: the estimated rate.
    rate: Vec<f64>,
    /// Per measured point: its finest coordinates and first round.
    measured: Vec<(Vec<u64>, u64)>,
    /// The contour's cells: the rows of `boundary.parquet`.
    boundary: usize,
    level: f64,
    rounds: u64,
}

impl MapData {
    fn read(dir: &Path, mm: &MapManifest) -> Result<MapData> {
        let grid = Grid { res: mm.map.resolution, steps: vec![2; mm.axes.len()] };
        let map = Table::read(dir, schema::MAP)?;
        let ids = map.u64s(col::POINT)?;
        let mut values = vec![vec![f64::NAN; mm.map.resolution as usize]; mm.axes.len()];
        let mut rate = vec![f64::NAN; grid.len() as usize];
        let cols: Vec<Vec<Option<f64>>> = mm.axes.iter().map(|a| map.f64s(a)).collect::<Result<_>>()?;
        for (r, (id, v)) in ids.iter().zip(map.f64s(col::SUCCESS_RATE)?).enumerate() {
            let Some(f) = id.filter(|&f| f < grid.len()) else { continue };
            rate[f as usize] = v.unwrap_or(f64::NAN);
            for (d, c) in grid.coords(f).into_iter().enumerate() {
                values[d][c as usize] = cols[d][r].unwrap_or(f64::NAN);
            }
        }
        let points = Table::read(dir, schema::POINTS)?;
        let measured: Vec<(Vec<u64>, u64)> = points
            .u64s(col::POINT)?
            .into_iter()
            .zip(points.u64s(col::ROUND)?)
            .filter_map(|(p, r)| Some((grid.coords(p.filter(|&p| p < grid.len())?), r.unwrap_or(0))))
            .collect();
        let boundary = Table::read(dir, schema::BOUNDARY)?.height();
        let rounds = mm.rounds.len() as u64;
        Ok(MapData { grid, axes: mm.axes.clone(), values, rate, measured, boundary, level: mm.map.level, rounds })
    }
}

/// The plot axes: x, y, and for a 3-axis map the sliced axis (σ-like axes on x first).
fn layout(axes: &[String]) -> (usize, usize, Option<usize>) {
    let sigma = axes.iter().position(|a| a.starts_with(col::LEARNER_SIGMA));
    match axes.len() {
        2 => match sigma {
            Some(1) => (1, 0, None),
            _ => (0, 1, None),
        },
        _ => {
            let x = sigma.unwrap_or(0);
            let y = (0..axes.len()).find(|&d| d != x && axes[d].starts_with(col::LEARNER_SIGMA)).unwrap_or(if x == 0 {
                1
            } else {
                0
            });
            let z = (0..axes.len()).find(|&d| d != x && d != y).unwrap_or(2);
            (x, y, Some(z))
        }
    }
}

/// The finest indices of the slices drawn of axis `z`: up to [`MAX_SLICES`], evenly spread.
fn slices(res: u64, z: Option<usize>) -> Vec<Option<u64>> {
    match z {
        None => vec![None],
        Some(_) => {
            let n = (MAX_SLICES as u64).min(res);
            (0..n).map(|k| Some(k * (res - 1) / (n - 1).max(1))).collect()
        }
    }
}

/// Draws the figure of the map folder `dir` into `path`; the notes for the report.
pub fn draw(dir: &Path, path: &Path) -> Result<Drawn> {
    let Some(mm) = MapManifest::read(dir)? else {
        return Ok(Drawn::Skipped("not a map folder".into()));
    };
    if !dir.join(schema::table_file(schema::MAP)).exists() {
        return Ok(Drawn::Skipped("the map has no tables yet (`crossanchor map finish DIR`)".into()));
    }
    register_font();
    let data = MapData::read(dir, &mm)?;
    let (x, y, z) = layout(&data.axes);
    let cuts = slices(data.grid.res, z);
    let cols = cuts.len().min(3);
    let rows = cuts.len().div_ceil(cols);
    let (pw, ph) = if z.is_some() { (620, 600) } else { (1100, 1000) };
    let width = pw * cols as u32 + 170;
    let items = legend_items(&data);
    let strip_h = legend_height(&items, width);
    let refining = data.measured.iter().map(|m| m.1).collect::<std::collections::BTreeSet<u64>>().len();
    let title = format!("Adaptive success map — {}", mm.name);
    let sub = format!(
        "{} rounds, {refining} adding points; {} of {} finest-grid points measured; level {}%",
        data.rounds,
        data.measured.len(),
        data.grid.len(),
        100.0 * data.level
    );
    let (root, area) = frame::framed(path, (width, ph * rows as u32 + 30 + strip_h), &title, &sub)?;
    let (w, h) = area.dim_in_pixel();
    let (main, strip) = area.split_vertically(h - strip_h);
    let (panels, bar) = main.split_horizontally(w - 170);
    for (k, panel) in panels.split_evenly((rows, cols)).iter().enumerate().take(cuts.len()) {
        draw_panel(panel, &data, (x, y, z, cuts[k]), path)?;
    }
    colour_bar(&bar, 0.0, 1.0, "estimated success rate", path)?;
    legend(&strip, &items, data.level, path)?;
    root.present().map_err(de(path))?;
    let mut header: Vec<&str> = vec!["point"];
    header.extend(data.axes.iter().map(String::as_str));
    header.extend(["estimated_success_rate", "first_round"]);
    let mut d = frame::Data::new(&header);
    let first: std::collections::BTreeMap<Vec<u64>, u64> = data.measured.iter().cloned().collect();
    for f in 0..data.grid.len() {
        let c = data.grid.coords(f);
        let mut row = vec![f.to_string()];
        row.extend(c.iter().enumerate().map(|(k, &i)| frame::cell(Some(data.values[k][i as usize]))));
        row.push(frame::cell(Some(data.rate[f as usize])));
        row.push(first.get(&c).map(u64::to_string).unwrap_or_default());
        d.row(row);
    }
    d.write(path)?;
    Ok(Drawn::Figure(vec![format!(
        "Cells: the estimated success rate on the {}-point finest grid (measured points' own rates, the others interpolated from their cell's corners); markers: the points measured, by the round that first measured them; the line: the {}% contour of the estimated rate, through the {} finest cells of boundary.parquet.",
        data.grid.len(),
        100.0 * data.level,
        data.boundary
    )]))
}

/// Whether finest coordinates `c` lie in the slice `at` of axis `z`.
fn in_slice(c: &[u64], z: Option<usize>, at: Option<u64>) -> bool {
    match (z, at) {
        (Some(z), Some(at)) => c[z] == at,
        _ => true,
    }
}

/// One panel: the cells, the contour cells and the measured points of one slice.
fn draw_panel(
    area: &Area<'_>,
    data: &MapData,
    view: (usize, usize, Option<usize>, Option<u64>),
    path: &Path,
) -> Result<()> {
    let (x, y, z, at) = view;
    let n = data.grid.res as f64;
    let caption = match (z, at) {
        (Some(z), Some(at)) => format!("{} = {}", data.axes[z], num(data.values[z][at as usize])),
        _ => String::new(),
    };
    let small = z.is_some();
    let mut chart = ChartBuilder::on(area)
        .caption(caption, font(LABEL_PX))
        .margin(10)
        .x_label_area_size(if small { 50 } else { 70 })
        .y_label_area_size(if small { 70 } else { 100 })
        .build_cartesian_2d(-0.5f64..n - 0.5, -0.5f64..n - 0.5)
        .map_err(de(path))?;
    let (pw, _) = chart_width(area, small);
    let every =
        frame::tick_every(data.grid.res as usize, frame::widest(data.values.iter().flatten().map(|v| num(*v))), pw);
    let tick = |d: usize, v: f64| {
        let r = v.round();
        let ok = (v - r).abs() < 1e-6 && r >= 0.0 && r < n && (r as usize).is_multiple_of(every);
        if ok { num(data.values[d][r as usize]) } else { String::new() }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(data.grid.res as usize + 1)
        .y_labels(data.grid.res as usize + 1)
        .x_label_formatter(&|v| tick(x, *v))
        .y_label_formatter(&|v| tick(y, *v))
        .x_desc(data.axes[x].as_str())
        .y_desc(data.axes[y].as_str())
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(path))?;
    let grey = RGBColor(200, 200, 200);
    let cells = (0..data.grid.len()).filter_map(|f| {
        let c = data.grid.coords(f);
        in_slice(&c, z, at).then(|| {
            let (cx, cy) = (c[x] as f64, c[y] as f64);
            let r = data.rate[f as usize];
            let colour = if r.is_finite() { viridis(r) } else { grey };
            Rectangle::new([(cx - 0.5, cy - 0.5), (cx + 0.5, cy + 0.5)], colour.filled())
        })
    });
    chart.draw_series(cells).map_err(de(path))?;
    for e in contour(data, (x, y, z, at)) {
        for (colour, width) in [(BLACK, 5), (WHITE, 2)] {
            chart
                .draw_series(std::iter::once(PathElement::new(e.to_vec(), colour.stroke_width(width))))
                .map_err(de(path))?;
        }
    }
    let px = chart.plotting_area().dim_in_pixel().0 as f64 / n;
    let size = (px * 0.22).clamp(2.0, 6.0) as i32;
    for (c, round) in data.measured.iter().filter(|(c, _)| in_slice(c, z, at)) {
        let pos = (c[x] as f64, c[y] as f64);
        chart.plotting_area().draw(&marker(*round, pos, size)).map_err(de(path))?;
    }
    Ok(())
}

/// The plotting width and height of a panel in `area` (its label areas taken off).
fn chart_width(area: &Area<'_>, small: bool) -> (u32, u32) {
    let (w, h) = area.dim_in_pixel();
    let (xl, yl) = if small { (50, 70) } else { (70, 100) };
    (w.saturating_sub(yl + 20), h.saturating_sub(xl + 40))
}

/// The contour in a slice: the edges between neighbouring finest cells on either side of the
/// level by the estimated rate (the line through the cells of `boundary.parquet`).
fn contour(data: &MapData, view: (usize, usize, Option<usize>, Option<u64>)) -> Vec<[(f64, f64); 2]> {
    let (x, y, z, at) = view;
    let res = data.grid.res;
    let mut base = vec![0; data.grid.dims()];
    if let (Some(z), Some(at)) = (z, at) {
        base[z] = at;
    }
    let above = |i: u64, j: u64| {
        let mut p = base.clone();
        (p[x], p[y]) = (i, j);
        data.rate[data.grid.index(&p) as usize] >= data.level
    };
    let mut edges = Vec::new();
    for (i, j) in (0..res).flat_map(|i| (0..res).map(move |j| (i, j))) {
        // The neighbour one step up each axis, and the edge they share (centre, half-length).
        for (di, dj) in [(1u64, 0u64), (0, 1)] {
            if i + di < res && j + dj < res && above(i, j) != above(i + di, j + dj) {
                let (cx, cy) = (i as f64 + di as f64 / 2.0, j as f64 + dj as f64 / 2.0);
                let (hx, hy) = (dj as f64 / 2.0, di as f64 / 2.0);
                edges.push([(cx - hx, cy - hy), (cx + hx, cy + hy)]);
            }
        }
    }
    edges
}

/// The marker of round `round` at `at`: a look per round (70 before one repeats).
fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(round: u64, at: C, size: i32) -> DynElement<'a, DB, C> {
    frame::look(round as usize).marker(at, size)
}

/// The legend's entries: each round that added points, with how many.
fn legend_items(data: &MapData) -> Vec<(u64, String)> {
    let mut per_round = vec![0u64; data.rounds.max(1) as usize];
    for (_, r) in &data.measured {
        if let Some(n) = per_round.get_mut(*r as usize) {
            *n += 1;
        }
    }
    per_round
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(r, n)| (r as u64, format!("round {r}: {n} new")))
        .collect()
}

/// Pixels a legend entry takes: its marker, its text (at about 11 px a character of the legend
/// font) and the gap after it.
const LEGEND_SLOT_PAD: u32 = 14 + 30;
const LEGEND_CHAR_PX: u32 = 11;
const LEGEND_ROW_PX: u32 = 34;
const LEGEND_LEFT: u32 = 100;

/// Entries per legend row on a figure `width` pixels wide (every entry gets the widest one's slot).
fn legend_columns(items: &[(u64, String)], width: u32) -> (u32, u32) {
    let chars = items.iter().map(|(_, t)| t.chars().count() as u32).max().unwrap_or(12).max(12);
    let slot = LEGEND_SLOT_PAD + LEGEND_CHAR_PX * chars;
    (((width.saturating_sub(LEGEND_LEFT + 20)) / slot).max(1), slot)
}

/// The height of the legend strip: its rows of entries, the contour's entry last.
fn legend_height(items: &[(u64, String)], width: u32) -> u32 {
    let (per_row, _) = legend_columns(items, width);
    26 + LEGEND_ROW_PX * (items.len() as u32 + 1).div_ceil(per_row)
}

/// The legend strip: one marker per round that added points, and the contour, in rows.
fn legend(strip: &Area<'_>, items: &[(u64, String)], level: f64, path: &Path) -> Result<()> {
    let (per_row, slot) = legend_columns(items, strip.dim_in_pixel().0);
    let at = |k: usize| {
        let (row, col) = (k as u32 / per_row, k as u32 % per_row);
        ((LEGEND_LEFT + col * slot) as i32, (22 + row * LEGEND_ROW_PX) as i32)
    };
    for (k, (r, text)) in items.iter().enumerate() {
        let (lx, ly) = at(k);
        strip.draw(&marker(*r, (lx, ly), 7)).map_err(de(path))?;
        strip.draw(&Text::new(text.clone(), (lx + 14, ly - 10), font(LEGEND_PX))).map_err(de(path))?;
    }
    let (lx, ly) = at(items.len());
    for (colour, width) in [(BLACK, 5), (WHITE, 2)] {
        strip.draw(&PathElement::new(vec![(lx, ly), (lx + 30, ly)], colour.stroke_width(width))).map_err(de(path))?;
    }
    let t = format!("{}% contour", 100.0 * level);
    strip.draw(&Text::new(t, (lx + 40, ly - 10), font(LEGEND_PX))).map_err(de(path))
}
