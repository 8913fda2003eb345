//! The support of a body's event table: the pairs (i, j) that can ever be an event. Under
//! self-decay from zero weights only a step's winner can leave 0, so every non-zero weight lies
//! in the support, and a step at (i, j) need only visit the support's entries of column j and
//! row i (about 3 of 10 at slide1d 10x10, 7 of 25 at arm2d 25x25, 57 of 1,024 at arm2d 32x32).
//! Where each line's entries lie close together, this lays out one window per line for the
//! learner's step to update; for every body, each line's entries as a list of aligned 8-lane blocks.

use crate::body::{EventTable, Truth};

/// The widest window of [`LineWindows`], in blocks of 8.
pub(crate) const MAX_WINDOW_BLOCKS: usize = 4;

/// One line's window (see [`LineWindows`]): where it starts in the padded line, how many
/// blocks of 8 it has, and the bits of its lanes (bit e: lane `start + e`) that are in the
/// support and that are true pairs. One record of 16 bytes, so a step reads a line's window
/// from one place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(C)]
pub(crate) struct Window {
    pub(crate) start: u32,
    pub(crate) blocks: u32,
    pub(crate) bits: u32,
    pub(crate) truth: u32,
}

/// Every line's support entries within one window of at most `blocks` whole 8-lane blocks:
/// column j's window is `col[j]`, row i's `row[i]`, not necessarily at a multiple of 8, inside
/// the padded line. The step then updates exactly those blocks, with no mask to follow, and
/// mirrors only the line's support lanes (the set bits of its `bits`).
#[derive(Debug, Clone)]
pub(crate) struct LineWindows {
    pub(crate) blocks: usize,
    pub(crate) col: Vec<Window>,
    pub(crate) row: Vec<Window>,
    /// The most support lanes of any line's window.
    pub(crate) lanes: usize,
    /// Each line's support lanes (offsets in its window), ascending, then the last one repeated
    /// up to [`LineWindows::lanes`]: a mirror copies exactly `lanes` of them, a trip count the
    /// same at every step (a loop over a line's own bits ends where the branch predictor
    /// cannot tell), and copying a lane twice writes the same value twice.
    pub(crate) col_lanes: Vec<[u8; 32]>,
    pub(crate) row_lanes: Vec<[u8; 32]>,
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
        let window = |v: &Vec<usize>, padded: usize, is_true: &dyn Fn(usize) -> bool| {
            let nb = span(v).div_ceil(8).max(1);
            let start = match (v.first(), v.last()) {
                (Some(&lo), Some(&hi)) => {
                    let aligned = lo / 8 * 8;
                    if hi < aligned + 8 * nb && aligned + 8 * nb <= padded { aligned } else { lo.min(padded - 8 * nb) }
                }
                _ => 0,
            };
            // The bits of the window's lanes whose index passes `f`.
            let bits =
                |f: &dyn Fn(usize) -> bool| (0..8 * blocks).filter(|&e| f(start + e)).fold(0u32, |m, e| m | 1 << e);
            Window { start: start as u32, blocks: nb as u32, bits: bits(&|k| v.contains(&k)), truth: bits(is_true) }
        };
        let col: Vec<Window> =
            (0..no).map(|j| window(&col_lines[j], ntp, &|k| k < nt && truth.is_true(k, j))).collect();
        let row: Vec<Window> =
            (0..nt).map(|i| window(&row_lines[i], nop, &|l| l < no && truth.is_true(i, l))).collect();
        let lanes = col.iter().chain(&row).map(|w| w.bits.count_ones() as usize).max().unwrap_or(0);
        let listed = |w: &Window| {
            let mut l = [0u8; 32];
            let set: Vec<u8> = (0..32u8).filter(|&e| w.bits >> e & 1 == 1).collect();
            for (k, slot) in l.iter_mut().enumerate() {
                *slot = set.get(k).or(set.last()).copied().unwrap_or(0);
            }
            l
        };
        let (col_lanes, row_lanes) = (col.iter().map(listed).collect(), row.iter().map(listed).collect());
        Some(LineWindows { blocks, col, row, lanes, col_lanes, row_lanes })
    }
}

/// Every line's support entries as the aligned 8-lane blocks that hold them, in ascending order:
/// column j's are `col[col_at[j]..col_at[j + 1]]`, row i's likewise. A block is packed in a
/// `u32`: its first lane's index / 8 above bit 8, the bits of its support lanes (bit e: lane
/// 8 b + e) below. A 2-D patch of a skin-scale body spans several grid rows (in row-major node
/// order), so its line holds a few short runs of entries far apart: no single window covers
/// them, but a step that visits only these blocks costs what the support costs, at any size.
#[derive(Debug, Clone)]
pub(crate) struct LineBlocks {
    col_at: Vec<u32>,
    col: Vec<u32>,
    row_at: Vec<u32>,
    row: Vec<u32>,
}

impl LineBlocks {
    fn new(col_lines: &[Vec<usize>], row_lines: &[Vec<usize>]) -> Self {
        let pack = |lines: &[Vec<usize>]| {
            let (mut at, mut blocks) = (vec![0u32], Vec::new());
            for line in lines {
                let first = blocks.len();
                for &k in line {
                    let b = (k / 8) as u32;
                    match blocks[first..].last_mut() {
                        Some(last) if *last >> 8 == b => *last |= 1 << (k % 8),
                        _ => blocks.push(b << 8 | 1 << (k % 8)),
                    }
                }
                at.push(u32::try_from(blocks.len()).expect("fewer than 2^32 support blocks"));
            }
            (at, blocks)
        };
        let ((col_at, col), (row_at, row)) = (pack(col_lines), pack(row_lines));
        LineBlocks { col_at, col, row_at, row }
    }

    /// Column j's blocks.
    #[inline(always)]
    pub(crate) fn col(&self, j: usize) -> &[u32] {
        &self.col[self.col_at[j] as usize..self.col_at[j + 1] as usize]
    }

    /// Row i's blocks.
    #[inline(always)]
    pub(crate) fn row(&self, i: usize) -> &[u32] {
        &self.row[self.row_at[i] as usize..self.row_at[i + 1] as usize]
    }
}

/// The pairs of an event table that can be events, the lines' windows where they fit, and every
/// line's blocks.
#[derive(Debug, Clone)]
pub struct Support {
    nt: usize,
    no: usize,
    /// Per (i, j), row-major.
    inside: Vec<bool>,
    windows: Option<LineWindows>,
    blocks: LineBlocks,
    /// The support's entries of each column and of each row, ascending.
    col_lines: Vec<Vec<u32>>,
    row_lines: Vec<Vec<u32>>,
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
        let narrow = |lines: &[Vec<usize>]| lines.iter().map(|v| v.iter().map(|&k| k as u32).collect()).collect();
        Support {
            nt,
            no,
            inside: (0..nt * no).map(|k| inside(k / no, k % no)).collect(),
            windows: LineWindows::new(&col, &row, truth),
            blocks: LineBlocks::new(&col, &row),
            col_lines: narrow(&col),
            row_lines: narrow(&row),
            truth: truth.clone(),
        }
    }

    /// Every line's blocks (see [`LineBlocks`]).
    #[inline(always)]
    pub(crate) fn blocks(&self) -> &LineBlocks {
        &self.blocks
    }

    /// The support's entries of column j (its rows), ascending.
    pub(crate) fn col_entries(&self, j: usize) -> &[u32] {
        &self.col_lines[j]
    }

    /// The support's entries of row i (its columns), ascending.
    pub(crate) fn row_entries(&self, i: usize) -> &[u32] {
        &self.row_lines[i]
    }

    pub(crate) fn nodes(&self) -> (usize, usize) {
        (self.nt, self.no)
    }

    /// The truth the windows' truth bits were taken from.
    pub(crate) fn truth(&self) -> &Truth {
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
