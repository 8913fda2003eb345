//! `binding_order.png`: when each true pair gets bound (median over the replicates of one point,
//! p10–p90 whiskers) against the t-node index; for arm2d also the t-node grid coloured by the
//! median binding trial. Shows the binding spreading from the cue nodes. A sweep of several points
//! shows its best point by success rate (the report's "best point").

use super::*;
use crate::stats::quantile_sorted;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::collections::BTreeMap;

/// Per true pair (i, j): the binding trials of the replicates that bound it, and how many did not.
pub(crate) struct PairStats {
    /// The pair's double-touching node (its self-occlusion node is the truth's partner of `i`).
    pub(crate) i: usize,
    pub(crate) p10: f64,
    pub(crate) p50: f64,
    pub(crate) p90: f64,
    pub(crate) bound: usize,
    pub(crate) unbound: usize,
}

/// The true pairs' binding trials over the replicates of `point`.
pub(crate) fn pair_stats(s: &Sweep, point: u64) -> Result<Vec<PairStats>> {
    let Some(b) = &s.bindings else {
        return Ok(Vec::new());
    };
    let (p, i, j, t) = (b.u64s(col::POINT)?, b.u64s(col::I)?, b.u64s(col::J)?, b.f64s(col::BINDING_TRIAL)?);
    let mut g: BTreeMap<(usize, usize), (Vec<f64>, usize)> = BTreeMap::new();
    for k in 0..b.height() {
        let (Some(q), Some(i), Some(j)) = (p[k], i[k], j[k]) else {
            continue;
        };
        if q != point || i >= crate::body::MAX_NODES as u64 || j >= crate::body::MAX_NODES as u64 {
            continue;
        }
        let e = g.entry((i as usize, j as usize)).or_default();
        match t[k] {
            Some(v) if v.is_finite() => e.0.push(v),
            _ => e.1 += 1,
        }
    }
    Ok(g.into_iter()
        .map(|((i, _), (mut v, unbound))| {
            v.sort_by(f64::total_cmp);
            PairStats {
                i,
                p10: quantile_sorted(&v, 0.1),
                p50: quantile_sorted(&v, 0.5),
                p90: quantile_sorted(&v, 0.9),
                bound: v.len(),
                unbound,
            }
        })
        .collect())
}

/// Grid shape `(cols, rows)` of `n` nodes, as the arm2d body lays them out.
pub(crate) fn grid_shape(n: usize) -> (usize, usize) {
    crate::body::table::grid_dims(n)
}

fn index_plot(area: &Area, st: &[PairStats], nt: usize, tmax: f64, path: &Path) -> Result<()> {
    let labels = st.iter().any(|p| p.unbound > 0) && nt <= 16;
    let c = frame::look(0);
    let mut entries = vec![
        (frame::Swatch::Thin(c.colour, 2), "p10–p90 over replicates".to_string()),
        (frame::Swatch::Marker(c), "median over replicates that bound it".to_string()),
    ];
    if labels {
        entries.push((frame::Swatch::Thin(WHITE, 1), "n/N: replicates that bound the pair".to_string()));
    }
    let legend = frame::Legend::new(entries, area.dim_in_pixel().0);
    let area = legend.below(area, path)?;
    let mut chart = ChartBuilder::on(&area)
        .margin(12)
        .margin_right(frame::right_margin(frame::widest([format!("{}", nt.saturating_sub(1))])))
        .x_label_area_size(70)
        .y_label_area_size(96)
        // Headroom above the whiskers for their n/N labels where drawn.
        .build_cartesian_2d(-0.5f64..nt as f64 - 0.5, 0f64..tmax * if labels { 1.15 } else { 1.05 })
        .map_err(de(path))?;
    let avail = chart.plotting_area().dim_in_pixel().0;
    let every = frame::tick_every(nt, frame::widest([format!("{}", nt.saturating_sub(1))]), avail);
    chart
        .configure_mesh()
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(225, 225, 225))
        .x_labels(nt + 1)
        .x_label_formatter(&|x| {
            let r = x.round();
            if (x - r).abs() < 1e-6 && r >= 0.0 && (r as usize).is_multiple_of(every) {
                format!("{}", r as usize)
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| num(*v))
        .x_desc("t-node index i")
        .y_desc("binding trial (trials)")
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(path))?;
    let bound: Vec<&PairStats> = st.iter().filter(|p| p.bound > 0).collect();
    let c = c.colour;
    chart
        .draw_series(bound.iter().flat_map(|p| {
            let (x, d) = (p.i as f64, 0.12);
            [
                PathElement::new(vec![(x, p.p10), (x, p.p90)], c.stroke_width(2)),
                PathElement::new(vec![(x - d, p.p10), (x + d, p.p10)], c.stroke_width(2)),
                PathElement::new(vec![(x - d, p.p90), (x + d, p.p90)], c.stroke_width(2)),
            ]
        }))
        .map_err(de(path))?;
    for p in &bound {
        chart.plotting_area().draw(&frame::look(0).marker((p.i as f64, p.p50), 6)).map_err(de(path))?;
    }
    // Share of replicates that bound each pair, above its whisker, when some did not.
    if labels {
        let style = font(16.0).color(&RGBColor(90, 90, 90)).pos(Pos::new(HPos::Center, VPos::Bottom));
        chart
            .draw_series(st.iter().map(|p| {
                let y = if p.bound > 0 { p.p90 } else { 0.0 };
                Text::new(format!("{}/{}", p.bound, p.bound + p.unbound), (p.i as f64, y + tmax * 0.03), style.clone())
            }))
            .map_err(de(path))?;
    }
    Ok(())
}

fn grid_plot(area: &Area, st: &[PairStats], nt: usize, tmax: f64, path: &Path) -> Result<()> {
    let (cols, rows) = grid_shape(nt);
    let (w, _) = area.dim_in_pixel();
    let bar_w = 140u32;
    let (grid_area, bar) = area.split_horizontally(w - bar_w);
    let (gw, gh) = grid_area.dim_in_pixel();
    let (xlab, ylab, cap) = (56u32, 56u32, 34u32);
    let cell =
        ((gw.saturating_sub(ylab + 20)) / cols as u32).min(gh.saturating_sub(xlab + cap + 10) / rows as u32).max(8);
    let (pw, ph) = (cell * cols as u32 + ylab + 10, cell * rows as u32 + xlab + cap);
    let sub = grid_area.shrink(((gw.saturating_sub(pw)) as i32 / 2, 0), (pw, ph));
    let mut chart = ChartBuilder::on(&sub)
        .caption("median binding trial per t-node", font(LABEL_PX))
        .x_label_area_size(xlab)
        .y_label_area_size(ylab)
        .margin_right(10)
        .build_cartesian_2d(-0.5f64..cols as f64 - 0.5, -0.5f64..rows as f64 - 0.5)
        .map_err(de(path))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(cols + 1)
        .y_labels(rows + 1)
        .x_label_formatter(&|x| {
            let r = x.round();
            if (x - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < cols {
                format!("{}", r as usize)
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| {
            let r = y.round();
            let row = rows as f64 - 1.0 - r;
            if (y - r).abs() < 1e-6 && row >= 0.0 && (row as usize) < rows {
                format!("{}", row as usize)
            } else {
                String::new()
            }
        })
        .x_desc("column")
        .y_desc("row")
        .x_label_style(font(TICK_PX))
        .y_label_style(font(TICK_PX))
        .axis_desc_style(font(LABEL_PX))
        .draw()
        .map_err(de(path))?;
    grid_cells(&mut chart, st, nt, (cols, rows), cell, tmax, path)?;
    colour_bar(&bar, 0.0, tmax, "binding trial (trials)", path)?;
    Ok(())
}

/// The t-node grid's cells, coloured by the median binding trial (grey: never bound), with the
/// trial written in when the cells are large enough.
fn grid_cells(
    chart: &mut Chart,
    st: &[PairStats],
    nt: usize,
    (cols, rows): (usize, usize),
    cell: u32,
    tmax: f64,
    path: &Path,
) -> Result<()> {
    let mut med: Vec<Option<f64>> = vec![None; nt];
    for p in st.iter().filter(|p| p.bound > 0 && p.i < nt) {
        med[p.i] = Some(p.p50);
    }
    let yy = |r: usize| (rows - 1 - r) as f64;
    for (i, m) in med.iter().enumerate() {
        let (c, r) = ((i % cols) as f64, yy(i / cols));
        let colour = m.map(|m| viridis(m / tmax)).unwrap_or(RGBColor(200, 200, 200));
        chart
            .draw_series(std::iter::once(Rectangle::new([(c - 0.5, r - 0.5), (c + 0.5, r + 0.5)], colour.filled())))
            .map_err(de(path))?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(c - 0.5, r - 0.5), (c + 0.5, r + 0.5)],
                WHITE.stroke_width(1),
            )))
            .map_err(de(path))?;
        if cell >= 34 {
            let txt = m.map(num).unwrap_or_else(|| "—".into());
            let tc = text_on(colour);
            let style = font(if cell >= 60 && txt.len() <= 4 {
                TICK_PX
            } else if cell >= 60 {
                18.0
            } else {
                15.0
            })
            .color(&tc)
            .pos(Pos::new(HPos::Center, VPos::Center));
            chart.draw_series(std::iter::once(Text::new(txt, (c, r), style))).map_err(de(path))?;
        }
    }
    Ok(())
}

/// `binding_order.png`.
pub(crate) const BINDING_ORDER: FnPlot = FnPlot { file: "binding_order.png", title: "Binding order", draw };

fn draw(s: &Sweep, path: &Path) -> Result<Drawn> {
    let point = s.shown_point()?;
    let st = pair_stats(s, point)?;
    if st.is_empty() {
        return Ok(Drawn::Skipped(format!("bindings.parquet holds no true pairs of point {point}")));
    }
    let (nt0, _) = s.nodes(point);
    let nt = st.iter().map(|p| p.i + 1).max().unwrap_or(0).max(nt0);
    let tmax = st.iter().filter(|p| p.bound > 0).map(|p| p.p90).fold(1.0f64, f64::max);
    let reps = st.iter().map(|p| p.bound + p.unbound).max().unwrap_or(0);
    let why = if s.pick.point.is_some() { "as --point asked" } else { "the best point by success rate" };
    let sub = format!("{}, {why}; {reps} replicates\n{}", s.point_name(point), s.params(Some(point)));
    let (root, area) = frame::framed(path, WIDE, &s.title("Binding order of the true pairs"), &sub)?;
    if s.body == BodyKind::Arm2d {
        let (w, _) = area.dim_in_pixel();
        let (l, r) = area.split_horizontally(w / 2);
        grid_plot(&l, &st, nt, tmax, path)?;
        index_plot(&r, &st, nt, tmax, path)?;
    } else {
        index_plot(&area, &st, nt, tmax, path)?;
    }
    root.present().map_err(de(path))?;
    let mut d = frame::Data::new(&[
        "point",
        "i",
        "replicates_bound",
        "replicates_unbound",
        "binding_trial_p10",
        "binding_trial_p50",
        "binding_trial_p90",
    ]);
    for p in &st {
        let q = |v: f64| frame::cell((p.bound > 0).then_some(v));
        d.row(vec![
            point.to_string(),
            p.i.to_string(),
            p.bound.to_string(),
            p.unbound.to_string(),
            q(p.p10),
            q(p.p50),
            q(p.p90),
        ]);
    }
    d.write(path)?;
    let first = st.iter().filter(|p| p.bound > 0).min_by(|a, b| a.p50.total_cmp(&b.p50));
    let last = st.iter().filter(|p| p.bound > 0).max_by(|a, b| a.p50.total_cmp(&b.p50));
    let mut notes = Vec::new();
    if let (Some(f), Some(l)) = (first, last) {
        notes.push(format!(
            "First pair bound: t-node {} (median trial {}); last: t-node {} (median trial {}).",
            f.i,
            num(f.p50),
            l.i,
            num(l.p50)
        ));
    }
    let unbound: usize = st.iter().map(|p| p.unbound).sum();
    if unbound > 0 {
        notes.push(format!(
            "{unbound} of {} pair-runs never bound the pair.",
            st.iter().map(|p| p.bound + p.unbound).sum::<usize>()
        ));
    }
    Ok(Drawn::Figure(notes))
}
