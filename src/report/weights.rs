//! `weights.png`: the weight matrix W at each snapshot trial of one run (the paper's Fig. 7 / 9),
//! one row of heatmaps with a shared colour bar, true pairs outlined. The run is the one
//! `report --point --replicate` picks, by default the best point's median run by settle trial.

use super::*;

const TRUE_PAIR: RGBColor = RGBColor(228, 26, 28);
const BAR_W: u32 = 160;
const YLAB_FIRST: u32 = 76;
const YLAB: u32 = 8;
const GAP: u32 = 18;
const CAP: u32 = 44;
const XLAB: u32 = 66;

/// The panel layout of the weights figure: 1200 px wide, square cells, one row of panels.
pub(crate) struct Layout {
    pub(crate) cell: u32,
    pub(crate) height: u32,
}

impl Layout {
    pub(crate) fn new(panels: usize, nt: usize, no: usize) -> Layout {
        let n = panels.max(1) as u32;
        let free = WIDE.0.saturating_sub(BAR_W + YLAB_FIRST + YLAB * (n - 1) + GAP * n + 4 * n);
        let cell = (free / (n * no.max(1) as u32)).clamp(4, 32).min(320 / nt.max(1) as u32).max(4);
        let height = (CAP + cell * nt as u32 + XLAB + 10).max(250);
        Layout { cell, height }
    }
    pub(crate) fn size(&self) -> (u32, u32) {
        (WIDE.0, self.height)
    }
}

/// The size of `weights.png`'s panels (under its title) for `panels` snapshots of an `nt` x
/// `no` weight matrix.
pub fn size(panels: usize, nt: usize, no: usize) -> (u32, u32) {
    Layout::new(panels, nt, no).size()
}

/// `weights.png`.
pub(crate) const WEIGHTS: FnPlot = FnPlot { file: "weights.png", title: "Weight evolution", draw };

fn draw(s: &Sweep, path: &Path) -> Result<Drawn> {
    let Some(snap) = s.snapshots.as_ref().filter(|d| d.height() > 0) else {
        return Ok(Drawn::Skipped("no weight snapshots (run.snapshots is empty)".into()));
    };
    let run = s.shown_run()?;
    let cells = snapshot_cells(snap, run.point, run.replicate)?;
    let mut trials: Vec<u64> = cells.iter().map(|c| c.0).collect();
    trials.sort_unstable();
    trials.dedup();
    if trials.is_empty() {
        return Ok(Drawn::Skipped(format!("no snapshots of replicate {} of point {}", run.replicate, run.point)));
    }
    let (nt0, no0) = s.nodes(run.point);
    let nt = cells.iter().map(|c| c.1 + 1).max().unwrap_or(0).max(nt0);
    let no = cells.iter().map(|c| c.2 + 1).max().unwrap_or(0).max(no0);
    let truth = true_pairs(s, run.point, run.replicate)?;
    let lay = Layout::new(trials.len(), nt, no);
    let shown = format!("{}, replicate {}: {}", s.point_name(run.point), run.replicate, run.why);
    let sub = format!("{shown}\n{}", s.params(Some(run.point)));
    let (root, body) = frame::framed(path, lay.size(), &s.title("Weight evolution W(i, j)"), &sub)?;
    let (bw, _) = body.dim_in_pixel();
    let (panels, bar) = body.split_horizontally(bw - BAR_W);
    let panel = Panel { cells: &cells, truth: &truth, nt, no, cell: lay.cell };
    let mut x0 = 0u32;
    for (k, &t) in trials.iter().enumerate() {
        x0 = panel.draw(&panels, k, t, x0, path)?;
    }
    let (bar_area, legend) = bar.split_vertically(CAP + lay.cell * nt as u32 + 8);
    colour_bar_at(&bar_area, 0.0, 1.0, "weight W", (CAP, 8), path)?;
    if !truth.is_empty() {
        legend.draw(&Rectangle::new([(90, 12), (108, 30)], TRUE_PAIR.stroke_width(2))).map_err(de(path))?;
        legend.draw(&Text::new("true", (114, 8), font(LEGEND_PX))).map_err(de(path))?;
        legend.draw(&Text::new("pair", (114, 30), font(LEGEND_PX))).map_err(de(path))?;
    }
    root.present().map_err(de(path))?;
    let mut data = frame::Data::new(&["point", "replicate", "trial", "i", "j", "w", "true_pair"]);
    for &(t, i, j, w) in &cells {
        let tp = truth.contains(&(i, j));
        let (p, r) = (run.point.to_string(), run.replicate.to_string());
        data.row(vec![p, r, t.to_string(), i.to_string(), j.to_string(), frame::cell(Some(w)), tp.to_string()]);
    }
    data.write(path)?;
    Ok(Drawn::Figure(vec![format!(
        "{shown}. Rows: double-touching nodes i (0..{}), columns: self-occlusion nodes j (0..{}); snapshots at trials {}; outlined cells are the {} true pairs.",
        nt - 1,
        no - 1,
        trials.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(", "),
        truth.len()
    )]))
}

/// The snapshot weights of replicate `rep` of point `p`: (trial, i, j, w).
fn snapshot_cells(snap: &Table, p: u64, rep: u64) -> Result<Vec<(u64, usize, usize, f64)>> {
    let (point, replicate, trial, i, j, w) = (
        snap.u64s(col::POINT)?,
        snap.u64s(col::REPLICATE)?,
        snap.u64s(col::TRIAL)?,
        snap.u64s(col::I)?,
        snap.u64s(col::J)?,
        snap.f64s(col::W)?,
    );
    let mut cells = Vec::new();
    for k in 0..snap.height() {
        if point[k] == Some(p)
            && replicate[k] == Some(rep)
            && let (Some(t), Some(i), Some(j)) = (trial[k], i[k], j[k])
            && i < crate::body::MAX_NODES as u64
            && j < crate::body::MAX_NODES as u64
        {
            cells.push((t, i as usize, j as usize, w[k].unwrap_or(f64::NAN)));
        }
    }
    Ok(cells)
}

/// The true pairs (i, j) of replicate `rep` of point `p`, from `bindings.parquet` when there.
fn true_pairs(s: &Sweep, p: u64, rep: u64) -> Result<Vec<(usize, usize)>> {
    let mut truth = Vec::new();
    if let Some(b) = &s.bindings {
        let (bp, br, bi, bj) = (b.u64s(col::POINT)?, b.u64s(col::REPLICATE)?, b.u64s(col::I)?, b.u64s(col::J)?);
        for k in 0..b.height() {
            if bp[k] == Some(p)
                && br[k] == Some(rep)
                && let (Some(i), Some(j)) = (bi[k], bj[k])
            {
                truth.push((i as usize, j as usize));
            }
        }
    }
    Ok(truth)
}

/// What every panel of the figure shares: the weights, the true pairs, the matrix shape.
struct Panel<'a> {
    cells: &'a [(u64, usize, usize, f64)],
    truth: &'a [(usize, usize)],
    nt: usize,
    no: usize,
    cell: u32,
}

impl Panel<'_> {
    /// Every how many nodes an axis of `n` nodes gets a label, so that labels do not overlap.
    fn label_step(&self, n: usize) -> usize {
        let digits = format!("{}", n.saturating_sub(1)).len() as u32;
        (digits * 13 + 6).div_ceil(self.cell).max(1) as usize
    }

    /// Draws the `k`-th panel (trial `t`) at `x0` pixels into `panels`; returns the next
    /// panel's `x0`.
    fn draw(&self, panels: &Area, k: usize, t: u64, x0: u32, path: &Path) -> Result<u32> {
        let (nt, no) = (self.nt, self.no);
        let ylab = if k == 0 { YLAB_FIRST } else { YLAB };
        let (pw, ph) = (ylab + self.cell * no as u32 + 4, CAP + self.cell * nt as u32 + XLAB);
        let area = panels.clone().shrink((x0 as i32, 0), (pw, ph));
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("trial {t}"), font(LABEL_PX))
            .x_label_area_size(XLAB)
            .y_label_area_size(ylab)
            .margin_right(4)
            .build_cartesian_2d(-0.5f64..no as f64 - 0.5, -0.5f64..nt as f64 - 0.5)
            .map_err(de(path))?;
        self.draw_mesh(&mut chart, k == 0, path)?;
        let yy = |i: usize| (nt - 1 - i) as f64;
        let v = |x: f64| {
            if x.is_finite() { x.clamp(0.0, 1.0) } else { 0.0 }
        };
        chart
            .draw_series(self.cells.iter().filter(|c| c.0 == t && c.1 < nt && c.2 < no).map(|&(_, i, j, w)| {
                Rectangle::new([(j as f64 - 0.5, yy(i) - 0.5), (j as f64 + 0.5, yy(i) + 0.5)], viridis(v(w)).filled())
            }))
            .map_err(de(path))?;
        // Small cells get a thin outline just outside the cell, so the weight stays visible.
        let (d, stroke) = if self.cell >= 14 { (0.40, 2) } else { (0.5, 1) };
        chart
            .draw_series(self.truth.iter().filter(|&&(i, _)| i < nt).map(|&(i, j)| {
                Rectangle::new([(j as f64 - d, yy(i) - d), (j as f64 + d, yy(i) + d)], TRUE_PAIR.stroke_width(stroke))
            }))
            .map_err(de(path))?;
        Ok(x0 + pw + GAP)
    }

    /// Node-index labels: o-nodes on every panel, t-nodes (top row = 0) on the first.
    fn draw_mesh(&self, chart: &mut Chart, first: bool, path: &Path) -> Result<()> {
        let (nt, no) = (self.nt, self.no);
        let (ex, ey) = (self.label_step(no), self.label_step(nt));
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
            if first && (y - r).abs() < 1e-6 && i >= 0.0 && (i as usize) < nt && (i as usize).is_multiple_of(ey) {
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
        if first {
            mesh.y_desc("t-node i");
        }
        mesh.draw().map_err(de(path))
    }
}
