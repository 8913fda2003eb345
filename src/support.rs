//! The support of a body's event table: the pairs (i, j) that can ever be an event. Under
//! self-decay from zero weights only a step's winner can leave 0, so every non-zero weight lies
//! in the support, and a step at (i, j) need only visit the support's entries of column j and
//! row i (about 3 of 10 at slide1d 10x10, 7 of 25 at arm2d 25x25). Where each line's entries
//! lie close together, this lays out one window per line for the learner's step to update.

use crate::body::{EventTable, Truth};

/// The widest window of [`LineWindows`], in blocks of 8.
pub(crate) const MAX_WINDOW_BLOCKS: usize = 4;

/// Every line's support entries within one window of at most `blocks` whole 8-lane blocks:
/// column j's window is `col_blocks[j]` blocks from `col[j]` (row i's `row_blocks[i]` from
/// `row[i]`), not necessarily at a multiple of 8, inside the padded line. The step then updates
/// exactly those blocks, with no mask to follow, and mirrors only the line's support entries:
/// `col_entries[j * col_len..][..col_len]` are the rows of column j in the support, repeated
/// at the end up to the longest column's count (a repeated mirror writes the same value again),
/// likewise `row_entries` with `row_len`. Bit e of `col_bits[j]` is set when lane e of the
/// window is in the support, of `col_truth[j]` when it is a true pair (likewise for rows).
#[derive(Debug, Clone)]
pub(crate) struct LineWindows {
    pub blocks: usize,
    pub col: Vec<u32>,
    pub row: Vec<u32>,
    pub col_blocks: Vec<u8>,
    pub row_blocks: Vec<u8>,
    pub col_len: usize,
    pub row_len: usize,
    pub col_entries: Vec<u32>,
    pub row_entries: Vec<u32>,
    pub col_bits: Vec<u32>,
    pub row_bits: Vec<u32>,
    pub col_truth: Vec<u32>,
    pub row_truth: Vec<u32>,
}

const _: () = assert!(8 * MAX_WINDOW_BLOCKS <= 32, "a window's lanes are the bits of a u32");

impl LineWindows {
    /// The windows of lines with these support entries (`col_lines[j]`: the rows of column j), if
    /// every line's entries fit in [`MAX_WINDOW_BLOCKS`] blocks that fit in both padded lines.
    fn new(col_lines: &[Vec<usize>], row_lines: &[Vec<usize>], truth: &Truth) -> Option<Self> {
        let (nt, no) = (truth.nt, truth.no);
        let span = |v: &Vec<usize>| v.last().map_or(0, |&hi| hi - v[0] + 1);
        let widest = col_lines.iter().chain(row_lines).map(span).max()?;
        let blocks = widest.div_ceil(8).max(1);
        let (ntp, nop) = (nt.next_multiple_of(8), no.next_multiple_of(8));
        if blocks > MAX_WINDOW_BLOCKS || 8 * blocks > ntp.min(nop) {
            return None;
        }
        // A line's window has as many blocks as its span needs. It starts at a multiple of 8
        // where such a window covers the line's entries (whole cache lines: an unaligned block
        // spans two), else at the first entry.
        let line_blocks = |lines: &[Vec<usize>]| lines.iter().map(|v| span(v).div_ceil(8).max(1) as u8).collect();
        let starts = |lines: &[Vec<usize>], nb: &[u8], padded: usize| {
            let start = |v: &Vec<usize>, nb: usize| {
                let (Some(&lo), Some(&hi)) = (v.first(), v.last()) else { return 0 };
                let aligned = lo / 8 * 8;
                if hi < aligned + 8 * nb && aligned + 8 * nb <= padded { aligned } else { lo.min(padded - 8 * nb) }
            };
            lines.iter().zip(nb).map(|(v, &nb)| start(v, nb as usize) as u32).collect()
        };
        let entries = |lines: &[Vec<usize>]| {
            let len = lines.iter().map(Vec::len).max().unwrap_or(0);
            let mut e = Vec::with_capacity(lines.len() * len);
            for v in lines {
                let last = v.last().copied().unwrap_or(0);
                e.extend((0..len).map(|k| v.get(k).copied().unwrap_or(last) as u32));
            }
            (len, e)
        };
        let ((col_len, col_entries), (row_len, row_entries)) = (entries(col_lines), entries(row_lines));
        let (col_blocks, row_blocks): (Vec<u8>, Vec<u8>) = (line_blocks(col_lines), line_blocks(row_lines));
        let (col, row): (Vec<u32>, Vec<u32>) =
            (starts(col_lines, &col_blocks, ntp), starts(row_lines, &row_blocks, nop));
        // The bits of a line's window lanes (from `start`) for which `f(index)` holds.
        let bits = |start: u32, f: &dyn Fn(usize) -> bool| {
            (0..8 * blocks).filter(|&e| f(start as usize + e)).fold(0u32, |m, e| m | 1 << e)
        };
        Some(LineWindows {
            blocks,
            col_bits: (0..no).map(|j| bits(col[j], &|k| col_lines[j].contains(&k))).collect(),
            row_bits: (0..nt).map(|i| bits(row[i], &|l| row_lines[i].contains(&l))).collect(),
            col_truth: (0..no).map(|j| bits(col[j], &|k| k < nt && truth.is_true(k, j))).collect(),
            row_truth: (0..nt).map(|i| bits(row[i], &|l| l < no && truth.is_true(i, l))).collect(),
            col,
            row,
            col_blocks,
            row_blocks,
            col_len,
            row_len,
            col_entries,
            row_entries,
        })
    }
}

/// The pairs of an event table that can be events, and the lines' windows where they fit.
#[derive(Debug, Clone)]
pub struct Support {
    nt: usize,
    no: usize,
    /// Per (i, j), row-major.
    inside: Vec<bool>,
    windows: Option<LineWindows>,
    truth: Truth,
}

impl Support {
    /// The support of `table`, its windows' truth bits taken from `truth`.
    pub fn new(table: &EventTable, truth: &Truth) -> Self {
        let (nt, no) = (table.nt, table.no);
        assert!((truth.nt, truth.no) == (nt, no), "truth and table of different sizes");
        let inside = |i: usize, j: usize| table.get(i, j) > 0.0;
        let col: Vec<Vec<usize>> = (0..no).map(|j| (0..nt).filter(|&k| inside(k, j)).collect()).collect();
        let row: Vec<Vec<usize>> = (0..nt).map(|i| (0..no).filter(|&l| inside(i, l)).collect()).collect();
        Support {
            nt,
            no,
            inside: (0..nt * no).map(|k| inside(k / no, k % no)).collect(),
            windows: LineWindows::new(&col, &row, truth),
            truth: truth.clone(),
        }
    }

    pub fn nodes(&self) -> (usize, usize) {
        (self.nt, self.no)
    }

    /// The truth the windows' truth bits were taken from.
    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    /// Whether (i, j) can be an event.
    #[inline]
    pub fn contains(&self, i: usize, j: usize) -> bool {
        self.inside[i * self.no + j]
    }

    /// Every line's window, where they fit (see [`LineWindows`]).
    #[inline]
    pub(crate) fn windows(&self) -> Option<&LineWindows> {
        self.windows.as_ref()
    }
}
