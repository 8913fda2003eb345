//! `weights.png`: the weight matrix W at each snapshot trial of replicate 0 of point 0 (the
//! paper's Fig. 7 / 9), one row of heatmaps with a shared colour bar, true pairs outlined.

use super::*;

const TRUE_PAIR: RGBColor = RGBColor(228, 26, 28);
const BAR_W: u32 = 160;
const YLAB_FIRST: u32 = 76;
const YLAB: u32 = 8;
const GAP: u32 = 18;
const CAP: u32 = 44;
const XLAB: u32 = 66;
const TITLE_H: u32 = 50;

/// The panel layout of the weights figure: 1200 px wide, square cells, one row of panels.
pub struct Layout {
    pub cell: u32,
    pub height: u32,
}

impl Layout {
    pub fn new(panels: usize, nt: usize, no: usize) -> Layout {
        let n = panels.max(1) as u32;
        let free = WIDE.0.saturating_sub(BAR_W + YLAB_FIRST + YLAB * (n - 1) + GAP * n + 4 * n);
        let cell = (free / (n * no.max(1) as u32)).clamp(4, 32).min(320 / nt.max(1) as u32).max(4);
        let height = (TITLE_H + CAP + cell * nt as u32 + XLAB + 10).max(300);
        Layout { cell, height }
    }
    pub fn size(&self) -> (u32, u32) {
        (WIDE.0, self.height)
    }
}

/// The size of `weights.png` for `panels` snapshots of an `nt` x `no` weight matrix.
pub fn size(panels: usize, nt: usize, no: usize) -> (u32, u32) {
    Layout::new(panels, nt, no).size()
}

pub fn draw(s: &Sweep, out: &Path) -> Result<std::result::Result<Figure, String>> {
    let Some(snap) = s.snapshots.as_ref().filter(|d| d.height() > 0) else {
        return Ok(Err("weights.png: no weight snapshots (run.snapshots is empty)".into()));
    };
    let (point, rep, trial, i, j, w) = (
        u64s(snap, "point")?,
        u64s(snap, "replicate")?,
        u64s(snap, "trial")?,
        u64s(snap, "i")?,
        u64s(snap, "j")?,
        f64s(snap, "w")?,
    );
    let mut cells: Vec<(u64, usize, usize, f64)> = Vec::new();
    for k in 0..snap.height() {
        if point[k] == Some(0)
            && rep[k] == Some(0)
            && let (Some(t), Some(i), Some(j)) = (trial[k], i[k], j[k])
        {
            cells.push((t, i as usize, j as usize, w[k].unwrap_or(f64::NAN)));
        }
    }
    let mut trials: Vec<u64> = cells.iter().map(|c| c.0).collect();
    trials.sort_unstable();
    trials.dedup();
    if trials.is_empty() {
        return Ok(Err("weights.png: no snapshots of replicate 0 of point 0".into()));
    }
    let (nt0, no0) = s.nodes();
    let nt = cells.iter().map(|c| c.1 + 1).max().unwrap_or(0).max(nt0);
    let no = cells.iter().map(|c| c.2 + 1).max().unwrap_or(0).max(no0);
    let mut truth: Vec<(usize, usize)> = Vec::new();
    if let Some(b) = &s.bindings {
        let (bp, br, bi, bj) = (u64s(b, "point")?, u64s(b, "replicate")?, u64s(b, "i")?, u64s(b, "j")?);
        for k in 0..b.height() {
            if bp[k] == Some(0)
                && br[k] == Some(0)
                && let (Some(i), Some(j)) = (bi[k], bj[k])
            {
                truth.push((i as usize, j as usize));
            }
        }
    }

    let file = "weights.png";
    let path = out.join(file);
    let lay = Layout::new(trials.len(), nt, no);
    let root = BitMapBackend::new(&path, lay.size()).into_drawing_area();
    root.fill(&WHITE).map_err(de(&path))?;
    let title = s.title("Weight evolution W(i, j), point 0, replicate 0");
    let body = root.titled(&title, font(TITLE_PX)).map_err(de(&path))?;
    let (bw, bh) = body.dim_in_pixel();
    let (panels, bar) = body.split_horizontally(bw - BAR_W);
    let v = |x: f64| {
        if x.is_finite() { x.clamp(0.0, 1.0) } else { 0.0 }
    };
    let step = |n: usize| {
        let digits = format!("{}", n.saturating_sub(1)).len() as u32;
        (digits * 13 + 6).div_ceil(lay.cell).max(1) as usize
    };
    let (ex, ey) = (step(no), step(nt));
    let mut x0 = 0u32;
    for (k, &t) in trials.iter().enumerate() {
        let ylab = if k == 0 { YLAB_FIRST } else { YLAB };
        let (pw, ph) = (ylab + lay.cell * no as u32 + 4, CAP + lay.cell * nt as u32 + XLAB);
        let area = panels.clone().shrink((x0 as i32, 0), (pw, ph));
        x0 += pw + GAP;
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("trial {t}"), font(LABEL_PX))
            .x_label_area_size(XLAB)
            .y_label_area_size(ylab)
            .margin_right(4)
            .build_cartesian_2d(-0.5f64..no as f64 - 0.5, -0.5f64..nt as f64 - 0.5)
            .map_err(de(&path))?;
        let xfmt = move |x: &f64| {
            let r = x.round();
            if (x - r).abs() < 1e-6 && r >= 0.0 && (r as usize) < no && (r as usize).is_multiple_of(ex) {
                format!("{}", r as usize)
            } else {
                String::new()
            }
        };
        let yfmt = move |y: &f64| {
            let r = y.round();
            let i = nt as f64 - 1.0 - r;
            if k == 0 && (y - r).abs() < 1e-6 && i >= 0.0 && (i as usize) < nt && (i as usize).is_multiple_of(ey) {
                format!("{}", i as usize)
            } else {
                String::new()
            }
        };
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh()
            .x_labels(no + 1)
            .y_labels(nt + 1)
            .x_label_formatter(&xfmt)
            .y_label_formatter(&yfmt)
            .x_label_style(font(TICK_PX))
            .y_label_style(font(TICK_PX))
            .axis_desc_style(font(LABEL_PX))
            .x_desc("o-node j");
        if k == 0 {
            mesh.y_desc("t-node i");
        }
        mesh.draw().map_err(de(&path))?;
        let yy = |i: usize| (nt - 1 - i) as f64;
        chart
            .draw_series(cells.iter().filter(|c| c.0 == t).map(|&(_, i, j, w)| {
                Rectangle::new([(j as f64 - 0.5, yy(i) - 0.5), (j as f64 + 0.5, yy(i) + 0.5)], viridis(v(w)).filled())
            }))
            .map_err(de(&path))?;
        // Small cells get a thin outline just outside the cell, so the weight stays visible.
        let (d, stroke) = if lay.cell >= 14 { (0.40, 2) } else { (0.5, 1) };
        chart
            .draw_series(truth.iter().map(|&(i, j)| {
                Rectangle::new([(j as f64 - d, yy(i) - d), (j as f64 + d, yy(i) + d)], TRUE_PAIR.stroke_width(stroke))
            }))
            .map_err(de(&path))?;
    }
    let plot_h = lay.cell * nt as u32;
    let (bar_area, legend) = bar.split_vertically(CAP + plot_h + 8);
    colour_bar_at(&bar_area, 0.0, 1.0, "weight W", (CAP, 8), &path)?;
    if !truth.is_empty() {
        let _ = bh;
        legend.draw(&Rectangle::new([(90, 12), (108, 30)], TRUE_PAIR.stroke_width(2))).map_err(de(&path))?;
        legend.draw(&Text::new("true", (114, 8), font(LEGEND_PX))).map_err(de(&path))?;
        legend.draw(&Text::new("pair", (114, 30), font(LEGEND_PX))).map_err(de(&path))?;
    }
    root.present().map_err(de(&path))?;
    let notes = vec![format!(
        "Rows: double-touching nodes i (0..{}), columns: self-occlusion nodes j (0..{}); snapshots at trials {}; outlined cells are the {} true pairs.",
        nt - 1,
        no - 1,
        trials.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(", "),
        truth.len()
    )];
    Ok(Ok(Figure { file: file.into(), title: "Weight evolution".into(), notes }))
}
