//! What every figure shares around its data: a title and a parameter subtitle fitted inside the
//! canvas, a legend strip outside the data, series looks (colour and marker, both cycled), tick
//! counts thinned by the axis' width, and the figure's data written beside it as `NAME.csv`.

use super::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Pixels kept free at each side of a title or subtitle line.
const SIDE: u32 = 16;
/// The subtitle's font size.
pub(crate) const SUB_PX: f64 = 19.0;
/// The smallest size a title is shrunk to before it is wrapped.
const MIN_TITLE_PX: f64 = 18.0;

/// The width and height in pixels of `text` at font size `px`.
pub(crate) fn text_size(text: &str, px: f64) -> (u32, u32) {
    register_font();
    font(px).font.box_size(text).unwrap_or((text.chars().count() as u32 * px as u32 / 2, px as u32))
}

/// The font size at most `px` at which `text` fits `width` pixels (a panel's caption).
pub(crate) fn fit_px(text: &str, px: f64, width: u32) -> f64 {
    Line::fit(text.to_string(), px, width.saturating_sub(2 * SIDE)).px
}

/// `text` split at spaces into lines no wider than `width` at `px` (a word wider than that
/// stays whole on its own line; [`Header`] shrinks it).
fn wrap(text: &str, px: f64, width: u32) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split(' ').filter(|w| !w.is_empty()) {
        match lines.last_mut() {
            Some(l) if text_size(&format!("{l} {word}"), px).0 <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines
}

/// One line of the header at the size that fits the width.
#[derive(Debug, Clone)]
struct Line {
    text: String,
    px: f64,
    height: u32,
}

impl Line {
    fn fit(text: String, px: f64, width: u32) -> Line {
        let mut px = px;
        while px > 8.0 && text_size(&text, px).0 > width {
            px *= 0.94;
        }
        let height = text_size("Ág", px).1 + 6;
        Line { text, px, height }
    }
}

/// A figure's title and subtitle laid out for a canvas `width` pixels wide: the title shrunk
/// (down to 18 px, then wrapped) and the subtitle wrapped so that every line fits the canvas.
#[derive(Debug, Clone)]
pub(crate) struct Header {
    lines: Vec<(Line, bool)>,
    width: u32,
}

impl Header {
    pub(crate) fn new(width: u32, title: &str, subtitle: &str) -> Header {
        let free = width.saturating_sub(2 * SIDE).max(40);
        let mut lines = Vec::new();
        let mut px = TITLE_PX;
        while px > MIN_TITLE_PX && text_size(title, px).0 > free {
            px *= 0.94;
        }
        for l in wrap(title, px, free) {
            lines.push((Line::fit(l, px, free), true));
        }
        for part in subtitle.split('\n').filter(|p| !p.is_empty()) {
            for l in wrap(part, SUB_PX, free) {
                lines.push((Line::fit(l, SUB_PX, free), false));
            }
        }
        Header { lines, width }
    }

    /// The header's height in pixels.
    pub(crate) fn height(&self) -> u32 {
        10 + self.lines.iter().map(|(l, _)| l.height).sum::<u32>() + 6
    }

    /// Draws the header at the top of `root` and returns the area under it.
    pub(crate) fn draw<'a>(&self, root: &Area<'a>, path: &Path) -> Result<Area<'a>> {
        let mut y = 10i32;
        let x = self.width as i32 / 2;
        for (l, title) in &self.lines {
            let colour = if *title { BLACK } else { RGBColor(70, 70, 70) };
            let style = font(l.px).color(&colour).pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(l.text.clone(), (x, y), style)).map_err(de(path))?;
            y += l.height as i32;
        }
        Ok(root.clone().split_vertically(self.height()).1)
    }
}

/// A white canvas at `path` with the title and subtitle on top: `body` is the size of the
/// area under them. Returns the canvas and that area.
pub(crate) fn framed<'a>(
    path: &'a Path,
    body: (u32, u32),
    title: &str,
    subtitle: &str,
) -> Result<(Area<'a>, Area<'a>)> {
    let header = Header::new(body.0, title, subtitle);
    let root = canvas(path, (body.0, body.1 + header.height()))?;
    let area = header.draw(&root, path)?;
    Ok((root, area))
}

/// The series' colours: Tableau's ten.
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

/// The marker shapes, cycled apart from the colours (7 shapes, 10 colours: 70 distinct looks).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
    Plus,
    Star,
}

const SHAPES: [Shape; 7] =
    [Shape::Circle, Shape::Square, Shape::Triangle, Shape::Diamond, Shape::Cross, Shape::Plus, Shape::Star];

/// How series `k` is drawn: its colour and marker. Colour and shape cycle with coprime periods,
/// so no two of the first 70 series look alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Look {
    pub(crate) colour: RGBColor,
    pub(crate) shape: Shape,
}

pub(crate) fn look(k: usize) -> Look {
    Look { colour: COLOURS[k % COLOURS.len()], shape: SHAPES[k % SHAPES.len()] }
}

impl Look {
    /// The marker at `at` (backend or chart coordinates), `size` pixels from its centre.
    pub(crate) fn marker<'a, DB: DrawingBackend + 'a, C: Clone + 'a>(self, at: C, size: i32) -> DynElement<'a, DB, C> {
        let (fill, line) = (self.colour.filled(), self.colour.stroke_width(3));
        let s = size;
        let poly = |pts: Vec<(i32, i32)>| Polygon::new(pts, fill);
        let e = EmptyElement::at(at);
        match self.shape {
            Shape::Circle => (e + Circle::new((0, 0), s, fill) + Circle::new((0, 0), s, BLACK)).into_dyn(),
            Shape::Square => (e + Rectangle::new([(-s + 1, -s + 1), (s - 1, s - 1)], fill)).into_dyn(),
            Shape::Triangle => (e + poly(vec![(0, -s - 1), (s + 1, s), (-s - 1, s)])).into_dyn(),
            Shape::Diamond => (e + poly(vec![(0, -s - 1), (s + 1, 0), (0, s + 1), (-s - 1, 0)])).into_dyn(),
            Shape::Cross => {
                (e + PathElement::new(vec![(-s, -s), (s, s)], line) + PathElement::new(vec![(-s, s), (s, -s)], line))
                    .into_dyn()
            }
            Shape::Plus => (e
                + PathElement::new(vec![(-s - 1, 0), (s + 1, 0)], line)
                + PathElement::new(vec![(0, -s - 1), (0, s + 1)], line))
            .into_dyn(),
            Shape::Star => {
                let pts = (0..10)
                    .map(|k| {
                        let r = if k % 2 == 0 { s as f64 + 2.0 } else { s as f64 * 0.45 };
                        let a = std::f64::consts::PI * (k as f64 / 5.0 - 0.5);
                        ((r * a.cos()).round() as i32, (r * a.sin()).round() as i32)
                    })
                    .collect();
                (e + poly(pts)).into_dyn()
            }
        }
    }
}

/// The indices of about `n` points spread evenly over `len`, where a line's markers go.
pub(crate) fn marker_indices(len: usize, n: usize, offset: usize) -> impl Iterator<Item = usize> {
    let step = len.div_ceil(n.max(1)).max(1);
    (offset % step..len).step_by(step)
}

/// The symbol of a legend entry.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Swatch {
    /// A line in the series' look, with its marker.
    Line(Look),
    /// A marker alone.
    Marker(Look),
    /// A filled band in a colour at an opacity.
    Band(RGBColor, f64),
    /// A thin line in a colour (a level, a secondary curve).
    Thin(RGBColor, u32),
    /// A white-on-black outline line (a boundary or contour).
    Outline,
    /// An open circle (a marked point).
    Ring(RGBColor),
}

/// A legend entry: its symbol and text.
pub(crate) type Entry = (Swatch, String);

const SWATCH_W: i32 = 34;
const ROW_H: u32 = 34;

/// A legend laid out in rows across a strip `width` pixels wide, outside the data.
pub(crate) struct Legend {
    entries: Vec<Entry>,
    rows: Vec<Vec<(usize, i32)>>,
}

impl Legend {
    pub(crate) fn new(entries: Vec<Entry>, width: u32) -> Legend {
        let free = width.saturating_sub(2 * SIDE) as i32;
        let mut rows: Vec<Vec<(usize, i32)>> = Vec::new();
        let mut x = free;
        for (k, (_, text)) in entries.iter().enumerate() {
            let w = SWATCH_W + 10 + text_size(text, LEGEND_PX).0 as i32 + 30;
            if x + w > free && x > 0 {
                rows.push(Vec::new());
                x = 0;
            }
            if let Some(row) = rows.last_mut() {
                row.push((k, SIDE as i32 + x));
            }
            x += w;
        }
        Legend { entries, rows }
    }

    /// The strip's height in pixels (0 without entries).
    pub(crate) fn height(&self) -> u32 {
        if self.rows.is_empty() { 0 } else { 8 + ROW_H * self.rows.len() as u32 }
    }

    /// Draws the entries into `strip`.
    pub(crate) fn draw(&self, strip: &Area, path: &Path) -> Result<()> {
        for (r, row) in self.rows.iter().enumerate() {
            let y = 4 + ROW_H as i32 * r as i32 + ROW_H as i32 / 2;
            for &(k, x) in row {
                let (swatch, text) = &self.entries[k];
                draw_swatch(strip, *swatch, x, y, path)?;
                let style = font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center));
                strip.draw(&Text::new(text.clone(), (x + SWATCH_W + 10, y), style)).map_err(de(path))?;
            }
        }
        Ok(())
    }

    /// Splits `area` into the part above the legend and the legend strip, and draws the legend.
    pub(crate) fn below<'a>(&self, area: &Area<'a>, path: &Path) -> Result<Area<'a>> {
        let (_, h) = area.dim_in_pixel();
        let (main, strip) = area.split_vertically(h.saturating_sub(self.height()));
        self.draw(&strip, path)?;
        Ok(main)
    }
}

fn draw_swatch(a: &Area, s: Swatch, x: i32, y: i32, path: &Path) -> Result<()> {
    let w = SWATCH_W;
    match s {
        Swatch::Line(l) => {
            a.draw(&PathElement::new(vec![(x, y), (x + w, y)], l.colour.stroke_width(3))).map_err(de(path))?;
            a.draw(&l.marker((x + w / 2, y), 6)).map_err(de(path))
        }
        Swatch::Marker(l) => a.draw(&l.marker((x + w / 2, y), 7)).map_err(de(path)),
        Swatch::Band(c, o) => {
            a.draw(&Rectangle::new([(x, y - 9), (x + w, y + 9)], c.mix(o).filled())).map_err(de(path))
        }
        Swatch::Thin(c, t) => a.draw(&PathElement::new(vec![(x, y), (x + w, y)], c.stroke_width(t))).map_err(de(path)),
        Swatch::Outline => {
            for (c, t) in [(BLACK, 6), (WHITE, 3)] {
                a.draw(&PathElement::new(vec![(x, y), (x + w, y)], c.stroke_width(t))).map_err(de(path))?;
            }
            Ok(())
        }
        Swatch::Ring(c) => a.draw(&Circle::new((x + w / 2, y), 10, c.stroke_width(3))).map_err(de(path)),
    }
}

/// How many tick labels an axis `avail` pixels long holds when its widest label is `widest`
/// pixels: each label gets its width and a gap, so that no two touch.
pub(crate) fn tick_count(avail: u32, widest: u32) -> usize {
    (avail / (widest + 28).max(1)).clamp(2, 12) as usize
}

/// Every how many of `n` evenly spaced category labels (the widest `widest` pixels) one is
/// drawn on an axis `avail` pixels long.
pub(crate) fn tick_every(n: usize, widest: u32, avail: u32) -> usize {
    let fit = (avail / (widest + 20).max(1)).max(1) as usize;
    n.div_ceil(fit).max(1)
}

/// The widest of `labels` at the tick font, in pixels.
pub(crate) fn widest(labels: impl IntoIterator<Item = String>) -> u32 {
    labels.into_iter().map(|l| text_size(&l, TICK_PX).0).max().unwrap_or(0)
}

/// The right margin a chart needs so that its last x tick label (at most `widest` pixels)
/// is not cut at the canvas' edge.
pub(crate) fn right_margin(widest: u32) -> u32 {
    (widest / 2 + 12).max(28)
}

/// The figure's data, written beside it as `NAME.csv`: a header and rows of cells.
pub(crate) struct Data {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Data {
    pub(crate) fn new(header: &[&str]) -> Data {
        Data { header: header.iter().map(|h| h.to_string()).collect(), rows: Vec::new() }
    }

    pub(crate) fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    /// Writes the rows beside the figure at `png` (`NAME.png` -> `NAME.csv`), atomically.
    pub(crate) fn write(&self, png: &Path) -> Result<()> {
        let out = png.with_extension("csv");
        crate::fsutil::write_atomic(&out, |w| {
            let mut c = csv::Writer::from_writer(w);
            c.write_record(&self.header).map_err(std::io::Error::other)?;
            for r in &self.rows {
                c.write_record(r).map_err(std::io::Error::other)?;
            }
            c.flush()
        })
    }
}

/// A number as a CSV cell: the shortest text that reads back to it; empty when missing.
pub(crate) fn cell(v: Option<f64>) -> String {
    v.filter(|v| v.is_finite()).map(|v| v.to_string()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Renders a header for `title` into a buffer `width` pixels wide; returns the pixels and
    /// the header's height.
    fn render(title: &str, subtitle: &str, width: u32) -> (Vec<u8>, u32) {
        register_font();
        let header = Header::new(width, title, subtitle);
        let h = header.height();
        let mut buf = vec![0u8; (width * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (width, h)).into_drawing_area();
            root.fill(&WHITE).unwrap();
            header.draw(&root, Path::new("t.png")).unwrap();
            root.present().unwrap();
        }
        (buf, h)
    }

    /// Whether any pixel of column `x` is not white.
    fn inked_column(buf: &[u8], width: u32, h: u32, x: u32) -> bool {
        (0..h).any(|y| {
            let k = ((y * width + x) * 3) as usize;
            buf[k..k + 3] != [255, 255, 255]
        })
    }

    /// A title far wider than the canvas is drawn whole inside it: the outer columns carry no
    /// ink (clipped text would run into them), every line's box fits the width, and the text is
    /// there.
    #[test]
    fn a_long_title_is_not_clipped() {
        let title = "Mean matching error over replicates, best and worst point by success rate — success-humanoid-with-a-very-long-name (table)";
        let sub = "σ_t=0.5, σ_o=6, η=0.2, η_t=4, η_o=2, rule self-decay, adapt topographic, 12×6 nodes, 40000 trials; point 17 of 432: the median run by settle trial";
        for width in [500u32, 1000, 1200] {
            let (buf, h) = render(title, sub, width);
            for x in [0, 1, 2, width - 3, width - 2, width - 1] {
                assert!(!inked_column(&buf, width, h, x), "width {width}: ink at column {x}");
            }
            assert!((0..width).filter(|&x| inked_column(&buf, width, h, x)).count() > width as usize / 2);
            for (l, _) in &Header::new(width, title, sub).lines {
                assert!(text_size(&l.text, l.px).0 <= width - 2 * SIDE, "{:?} at {}", l.text, l.px);
            }
        }
    }

    /// Colour and marker cycle with coprime periods: the first 70 looks differ.
    #[test]
    fn looks_differ() {
        let looks: Vec<Look> = (0..70).map(look).collect();
        for a in 0..70 {
            for b in a + 1..70 {
                assert_ne!(looks[a], looks[b], "series {a} and {b}");
            }
        }
        assert_ne!(look(0), look(8), "rounds 0 and 8 of a map look alike");
    }

    /// Ticks are thinned so that their labels fit the axis with a gap between them.
    #[test]
    fn ticks_fit() {
        let w = widest(["100000".to_string()]);
        let n = tick_count(500, w);
        assert!(n as u32 * (w + 20) <= 500, "{n} labels of {w} px on 500 px");
        let every = tick_every(40, w, 600);
        assert!(40usize.div_ceil(every) as u32 * (w + 20) <= 600);
    }

    /// A legend wraps into rows that fit its width.
    #[test]
    fn legend_rows_fit() {
        let entries: Vec<Entry> =
            (0..14).map(|k| (Swatch::Line(look(k)), format!("point {k} (σ=0.{k}, adapt=topographic)"))).collect();
        let l = Legend::new(entries, 1200);
        assert!(l.rows.len() > 1);
        for row in &l.rows {
            let &(k, x) = row.last().unwrap();
            let end = x + SWATCH_W + 10 + text_size(&l.entries[k].1, LEGEND_PX).0 as i32;
            assert!(end <= 1200 - SIDE as i32, "row ends at {end}");
        }
    }
}
