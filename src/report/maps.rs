//! `success_map.png` and `settle_map.png`: heatmaps over the two swept numeric axes. Cells are
//! laid out by grid index, which on a log-spaced axis is a log axis; the 50% success boundary is
//! outlined along cell edges, and the paper's parameter values are marked when inside the grid.

use super::curves::axis_short;
use super::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Success,
    Settle,
}

/// The two swept numeric axes, when there are exactly two.
pub fn map_axes(s: &Sweep) -> Option<(String, String)> {
    let num: Vec<&String> = s
        .manifest
        .axes
        .iter()
        .filter(|a| s.points.column(a.as_str()).map(|c| c.dtype().is_numeric()).unwrap_or(false))
        .collect();
    if num.len() != 2 {
        return None;
    }
    // σ reads best on x when it is one of the two.
    let (a, b) = (num[0].clone(), num[1].clone());
    if b == "learner.sigma" { Some((b, a)) } else { Some((a, b)) }
}

/// The paper's (sigma, eta) for this body.
fn paper_values(body: &str) -> Option<(f64, f64)> {
    match body {
        "slide1d" => Some((1.0, 0.1)),
        "arm2d" => Some((3.0, 0.1)),
        _ => None,
    }
}

/// The fractional grid index of `v` among sorted `vals` (interpolated in log or linear space),
/// when it lies within the outer cell edges.
fn frac_index(vals: &[f64], v: f64, log: bool) -> Option<f64> {
    let t = |x: f64| if log { x.ln() } else { x };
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

fn axis_name(s: &Sweep, a: &str) -> String {
    let short = axis_short(a);
    let base = if short != a { format!("{short} ({a})") } else { a.to_string() };
    if s.scale(a) == "log" { format!("{base}, log scale") } else { base }
}

#[allow(clippy::needless_range_loop)]
pub fn draw(s: &Sweep, out: &Path, kind: Kind) -> Result<std::result::Result<Figure, String>> {
    let file = match kind {
        Kind::Success => "success_map.png",
        Kind::Settle => "settle_map.png",
    };
    let Some((ax, ay)) = map_axes(s) else {
        return Ok(Err(format!(
            "{file}: needs exactly two swept numeric axes (this sweep has {})",
            s.manifest.axes.len()
        )));
    };
    let (xs, ys) = (f64s(&s.points, &ax)?, f64s(&s.points, &ay)?);
    let uniq = |v: &[Option<f64>]| {
        let mut u: Vec<f64> = v.iter().flatten().copied().filter(|x| x.is_finite()).collect();
        u.sort_by(f64::total_cmp);
        u.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * a.abs().max(1.0));
        u
    };
    let (ux, uy) = (uniq(&xs), uniq(&ys));
    if ux.len() < 2 || uy.len() < 2 {
        return Ok(Err(format!("{file}: the two axes need at least two values each")));
    }
    let find = |u: &[f64], v: f64| u.iter().position(|x| (x - v).abs() <= 1e-12 * v.abs().max(1.0));
    let rate = f64s(&s.points, "success_rate")?;
    let value = match kind {
        Kind::Success => rate.clone(),
        Kind::Settle => f64s(&s.points, "settle_trial_p50")?,
    };
    let (nx, ny) = (ux.len(), uy.len());
    let mut grid: Vec<Vec<Option<f64>>> = vec![vec![None; ny]; nx];
    let mut rgrid: Vec<Vec<Option<f64>>> = vec![vec![None; ny]; nx];
    for k in 0..s.points.height() {
        let (Some(x), Some(y)) = (xs[k], ys[k]) else {
            continue;
        };
        let (Some(i), Some(j)) = (find(&ux, x), find(&uy, y)) else {
            continue;
        };
        grid[i][j] = value[k].filter(|v| v.is_finite());
        rgrid[i][j] = rate[k].filter(|v| v.is_finite());
    }
    let vals: Vec<f64> = grid.iter().flatten().flatten().copied().collect();
    let (lo, hi, bar_label) = match kind {
        Kind::Success => (0.0, 1.0, "success rate"),
        Kind::Settle => {
            let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if vals.is_empty() {
                (0.0, 1.0, "median settle trial (trials)")
            } else {
                (lo.min(hi), hi.max(lo + 1.0), "median settle trial (trials)")
            }
        }
    };
    let path = out.join(file);
    let root = BitMapBackend::new(&path, MAP).into_drawing_area();
    root.fill(&WHITE).map_err(de(&path))?;
    let what = match kind {
        Kind::Success => "Success rate",
        Kind::Settle => "Median settle trial",
    };
    let area = root.titled(&s.title(what), font(TITLE_PX)).map_err(de(&path))?;
    let (w, h) = area.dim_in_pixel();
    let (main, strip) = area.split_vertically(h - 40);
    let (plot, bar) = main.split_horizontally(w - 160);
    let mut chart = ChartBuilder::on(&plot)
        .margin(14)
        .margin_right(20)
        .x_label_area_size(76)
        .y_label_area_size(100)
        .build_cartesian_2d(-0.5f64..nx as f64 - 0.5, -0.5f64..ny as f64 - 0.5)
        .map_err(de(&path))?;
    let (ex, ey) = (nx.div_ceil(10), ny.div_ceil(10));
    let (uxc, uyc) = (ux.clone(), uy.clone());
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx + 1)
        .y_labels(ny + 1)
        .x_label_formatter(&move |x| {
            let r = x.round();
            if (x - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < nx && (r as usize).is_multiple_of(ex) {
                num(uxc[r as usize])
            } else {
                String::new()
            }
        })
        .y_label_formatter(&move |y| {
            let r = y.round();
            if (y - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < ny && (r as usize).is_multiple_of(ey) {
                num(uyc[r as usize])
            } else {
                String::new()
            }
        })
        .x_desc(axis_name(s, &ax))
        .y_desc(axis_name(s, &ay))
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(&path))?;
    let grey = RGBColor(200, 200, 200);
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let cell_px = (pw / nx as u32).min(ph / ny as u32);
    for i in 0..nx {
        for j in 0..ny {
            let (x, y) = (i as f64, j as f64);
            let v = grid[i][j];
            let colour = v.map(|v| viridis((v - lo) / (hi - lo))).unwrap_or(grey);
            chart
                .draw_series(std::iter::once(Rectangle::new([(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)], colour.filled())))
                .map_err(de(&path))?;
            if cell_px >= 40 {
                let txt = match (kind, v) {
                    (Kind::Success, Some(v)) => format!("{:.0}%", v * 100.0),
                    (Kind::Settle, Some(v)) => num(v),
                    (_, None) => "none".into(),
                };
                let px = if cell_px >= 90 { LABEL_PX } else { 18.0 };
                let tc = text_on(colour);
                let style = font(px).color(&tc).pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
                chart.draw_series(std::iter::once(Text::new(txt, (x, y), style))).map_err(de(&path))?;
            }
        }
    }
    // The 50% success boundary: cell edges between cells on either side of 0.5.
    let above = |i: usize, j: usize| rgrid[i][j].map(|r| r >= 0.5).unwrap_or(false);
    let mut edges: Vec<[(f64, f64); 2]> = Vec::new();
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
    let line = RGBColor(255, 255, 255);
    let has_edges = !edges.is_empty();
    for e in &edges {
        chart.draw_series(std::iter::once(PathElement::new(e.to_vec(), BLACK.stroke_width(6)))).map_err(de(&path))?;
        chart.draw_series(std::iter::once(PathElement::new(e.to_vec(), line.stroke_width(3)))).map_err(de(&path))?;
    }
    // A legend strip under the map, so it never hides cells.
    let mut lx = 110i32;
    let ly = 18i32;
    if has_edges {
        strip.draw(&PathElement::new(vec![(lx, ly), (lx + 30, ly)], BLACK.stroke_width(6))).map_err(de(&path))?;
        strip.draw(&PathElement::new(vec![(lx, ly), (lx + 30, ly)], WHITE.stroke_width(3))).map_err(de(&path))?;
        let t = "50% success boundary";
        strip.draw(&Text::new(t, (lx + 40, ly - 10), font(LEGEND_PX))).map_err(de(&path))?;
        lx += 40 + strip.estimate_text_size(t, &font(LEGEND_PX)).map(|s| s.0 as i32).unwrap_or(200) + 40;
    }
    let mut notes = Vec::new();
    let paper = paper_values(s.manifest.body.name()).and_then(|(sig, eta)| {
        let at = |a: &str| match a {
            "learner.sigma" => Some(sig),
            "learner.eta" => Some(eta),
            _ => None,
        };
        let (vx, vy) = (at(&ax)?, at(&ay)?);
        Some((vx, vy, frac_index(&ux, vx, s.scale(&ax) == "log")?, frac_index(&uy, vy, s.scale(&ay) == "log")?))
    });
    if let Some((vx, vy, fx, fy)) = paper {
        let red = RGBColor(228, 26, 28);
        let label = format!("paper: {}={}, {}={}", axis_short(&ax), num(vx), axis_short(&ay), num(vy));
        chart.draw_series(std::iter::once(Circle::new((fx, fy), 13, WHITE.stroke_width(6)))).map_err(de(&path))?;
        chart.draw_series(std::iter::once(Circle::new((fx, fy), 13, red.stroke_width(3)))).map_err(de(&path))?;
        strip.draw(&Circle::new((lx + 12, ly), 10, red.stroke_width(3))).map_err(de(&path))?;
        strip.draw(&Text::new(label.clone(), (lx + 32, ly - 10), font(LEGEND_PX))).map_err(de(&path))?;
        notes.push(format!("The circle marks the paper's values ({label})."));
    }
    colour_bar(&bar, lo, hi, bar_label, &path)?;
    root.present().map_err(de(&path))?;
    if kind == Kind::Settle && grid.iter().flatten().any(|v| v.is_none()) {
        notes.push("Grey cells: no run converged, so no settle trial.".into());
    }
    Ok(Ok(Figure { file: file.into(), title: what.into(), notes }))
}
