//! The difference map of a comparison: over two numeric paired axes, a cell per pair coloured by
//! B - A (blue below 0, red above), a ring on each significant pair; otherwise the differences
//! with their intervals along the pairs.

use super::{Comparison, Val};
use crate::error::Result;
use crate::report::{LABEL_PX, TICK_PX, de, font, frame, register_font};
use plotters::prelude::*;
use std::path::Path;

/// Blue at -1, white at 0, red at +1.
fn diverging(d: f64) -> RGBColor {
    let t = if d.is_finite() { d.clamp(-1.0, 1.0) } else { 0.0 };
    let (to, f) = if t < 0.0 { ((33.0, 102.0, 172.0), -t) } else { ((178.0, 24.0, 43.0), t) };
    let mix = |c: f64| (255.0 + (c - 255.0) * f).round() as u8;
    RGBColor(mix(to.0), mix(to.1), mix(to.2))
}

fn label(v: &Val) -> String {
    match v {
        Val::Num(x) => crate::report::format::num(*x),
        Val::Str(s) => s.clone(),
    }
}

/// The distinct values of key column `k` in order (numbers ascending).
fn levels(c: &Comparison, k: usize) -> Vec<Val> {
    let mut v: Vec<Val> = Vec::new();
    for p in &c.pairs {
        if !v.contains(&p.key[k]) {
            v.push(p.key[k].clone());
        }
    }
    v.sort_by(|x, y| match (x, y) {
        (Val::Num(a), Val::Num(b)) => a.total_cmp(b),
        _ => std::cmp::Ordering::Equal,
    });
    v
}

/// The subtitle: what each side is, what the pairs share, and the parameters both sweeps' points
/// all have (A's, when they are one sweep; otherwise those on which A's and B's agree).
fn subtitle(c: &Comparison) -> Result<String> {
    let side = |s: &super::Side, label: String| format!("{label}: {} ({})", s.name, s.dir.display());
    let shared = crate::report::Sweep::load(&c.a.dir)?.shared(None);
    let shared = if c.a.dir == c.b.dir {
        shared
    } else {
        let b = crate::report::Sweep::load(&c.b.dir)?.shared(None);
        let b: Vec<&str> = b.split(", ").collect();
        shared.split(", ").filter(|p| b.contains(p)).collect::<Vec<_>>().join(", ")
    };
    let sides = if c.a.dir == c.b.dir {
        format!("A = {}, B = {}, both of {} ({})", c.label_a(), c.label_b(), c.a.name, c.a.dir.display())
    } else {
        format!("A = {}, B = {}", side(&c.a, c.label_a()), side(&c.b, c.label_b()))
    };
    let key = if c.key.is_empty() { "no axis".to_string() } else { c.key.join(", ") };
    Ok(format!("{sides}; {} pairs on {key}\n{shared}", c.pairs.len()))
}

/// Draws the difference map of `c` at `path`.
pub(crate) fn draw(c: &Comparison, path: &Path) -> Result<()> {
    register_font();
    let mark = if c.key.len() == 2 { "rings" } else { "filled" };
    let title = format!("success rate, {} minus {} ({mark}: significant)", c.label_b(), c.label_a());
    let (root, area) = frame::framed(path, (1100, 800), &title, &subtitle(c)?)?;
    let (plot, bar) = area.split_horizontally(940);
    if c.key.len() == 2 {
        let (ys, xs) = (levels(c, 0), levels(c, 1));
        let (nx, ny) = (xs.len() as i32, ys.len() as i32);
        let mut chart = ChartBuilder::on(&plot)
            .margin(20)
            .x_label_area_size(70)
            .y_label_area_size(100)
            // A segmented range holds its end: 0..n-1 has the n cells.
            .build_cartesian_2d((0..(nx - 1).max(1)).into_segmented(), (0..(ny - 1).max(1)).into_segmented())
            .map_err(de(path))?;
        let tick = |levels: &[Val], v: &SegmentValue<i32>| match v {
            SegmentValue::CenterOf(k) if *k >= 0 && (*k as usize) < levels.len() => label(&levels[*k as usize]),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(xs.len().min(9))
            .y_labels(ys.len().min(12))
            .x_label_formatter(&|v| tick(&xs, v))
            .y_label_formatter(&|v| tick(&ys, v))
            .x_desc(c.key[1].as_str())
            .y_desc(c.key[0].as_str())
            .label_style(font(TICK_PX))
            .axis_desc_style(font(LABEL_PX))
            .draw()
            .map_err(de(path))?;
        let at = |levels: &[Val], v: &Val| levels.iter().position(|l| l == v).unwrap_or(0) as i32;
        chart
            .draw_series(c.pairs.iter().map(|p| {
                let (x, y) = (at(&xs, &p.key[1]), at(&ys, &p.key[0]));
                let cell = [
                    (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                ];
                Rectangle::new(cell, diverging(p.diff).filled())
            }))
            .map_err(de(path))?;
        chart
            .draw_series(c.pairs.iter().filter(|p| p.significant()).map(|p| {
                let (x, y) = (at(&xs, &p.key[1]), at(&ys, &p.key[0]));
                Circle::new((SegmentValue::CenterOf(x), SegmentValue::CenterOf(y)), 6, BLACK.stroke_width(2))
            }))
            .map_err(de(path))?;
    } else {
        let n = c.pairs.len() as f64;
        let mut chart = ChartBuilder::on(&plot)
            .margin(20)
            .x_label_area_size(70)
            .y_label_area_size(100)
            .build_cartesian_2d(-0.5f64..n - 0.5, -1f64..1f64)
            .map_err(de(path))?;
        let names: Vec<String> =
            c.pairs.iter().map(|p| p.key.iter().map(label).collect::<Vec<_>>().join(", ")).collect();
        chart
            .configure_mesh()
            .x_labels(c.pairs.len().min(20))
            .x_label_formatter(&|v| {
                let k = v.round();
                if (v - k).abs() < 1e-9 && k >= 0.0 {
                    names.get(k as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .x_desc(if c.key.is_empty() { "point".to_string() } else { c.key.join(", ") })
            .y_desc("difference B - A (Newcombe 95%)")
            .label_style(font(TICK_PX))
            .axis_desc_style(font(LABEL_PX))
            .draw()
            .map_err(de(path))?;
        chart
            .draw_series(c.pairs.iter().enumerate().map(|(k, p)| {
                PathElement::new(vec![(k as f64, p.diff_lo), (k as f64, p.diff_hi)], BLACK.stroke_width(2))
            }))
            .map_err(de(path))?;
        chart
            .draw_series(c.pairs.iter().enumerate().map(|(k, p)| {
                let style = if p.significant() { diverging(p.diff.signum()).filled() } else { WHITE.filled() };
                Circle::new((k as f64, p.diff), 7, style)
            }))
            .map_err(de(path))?;
        chart.draw_series(LineSeries::new([(-0.5, 0.0), (n - 0.5, 0.0)], BLACK.mix(0.4))).map_err(de(path))?;
    }
    // The colour key: -1 to +1.
    let mut key = ChartBuilder::on(&bar)
        .margin_top(80)
        .margin_bottom(90)
        .margin_right(10)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..1f64, -1f64..1f64)
        .map_err(de(path))?;
    key.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_style(font(TICK_PX))
        .draw()
        .map_err(de(path))?;
    key.draw_series((0..100).map(|k| {
        let y = -1.0 + k as f64 * 0.02;
        Rectangle::new([(0.0, y), (1.0, y + 0.02)], diverging(y + 0.01).filled())
    }))
    .map_err(de(path))?;
    root.present().map_err(de(path))
}
