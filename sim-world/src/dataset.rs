//! The FPUNet training set: windows of a robot's partial map (input) and of
//! the clean floor plan (label) around each frontier an NBV explorer chooses.
//!
//! Encoding of both: one byte per cell, 0 = unknown (and outside the map —
//! windows are padded with unknown, identically here and at inference),
//! 1 = free, 2 = occupied. Files are NumPy `.npy` (uint8, shape N×S×S), so
//! `numpy.load` reads them directly.

use std::io::Write;
use std::path::Path;

use p2x_core::strategy::{Candidates, Nbv, Strategy};
use p2x_core::{Cell, CellPos, Grid};

/// Byte of a cell in a window.
pub fn cell_code(c: Cell) -> u8 {
    match c {
        Cell::Unknown => 0,
        Cell::Free => 1,
        Cell::Occupied => 2,
    }
}

/// The `size`×`size` window of `grid` centred on `centre` (row-major codes);
/// cells outside the grid are unknown (0).
pub fn window(grid: &Grid, centre: CellPos, size: u32) -> Vec<u8> {
    let half = (size / 2) as i64;
    let mut out = Vec::with_capacity((size * size) as usize);
    for r in 0..size as i64 {
        for c in 0..size as i64 {
            out.push(cell_code(grid.get_signed(centre.row as i64 - half + r, centre.col as i64 - half + c)));
        }
    }
    out
}

/// NBV that records, at every decision, the window of the robot's map and
/// of the floor plan around the chosen frontier.
pub struct WindowRecorder<'a> {
    inner: Nbv,
    floor_plan: &'a Grid,
    size: u32,
    /// (input, label, centre) per decision.
    pub samples: Vec<(Vec<u8>, Vec<u8>, CellPos)>,
}

impl<'a> WindowRecorder<'a> {
    /// A recorder labelling with `floor_plan` (same frame as the explored scene).
    pub fn new(floor_plan: &'a Grid, size: u32) -> Self {
        Self { inner: Nbv::default(), floor_plan, size, samples: Vec::new() }
    }
}

impl Strategy for WindowRecorder<'_> {
    fn name(&self) -> &'static str {
        "nbv-recorder"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        let k = self.inner.choose(c)?;
        let centre = c.clusters[k].representative;
        self.samples.push((window(c.map, centre, self.size), window(self.floor_plan, centre, self.size), centre));
        Some(k)
    }
}

/// Keep at most `cap` of `n` items, evenly spread (all when `n ≤ cap`).
pub fn spread_indices(n: usize, cap: usize) -> Vec<usize> {
    if n <= cap {
        return (0..n).collect();
    }
    (0..cap).map(|i| i * n / cap).collect()
}

/// Write `windows` (each `size`×`size` bytes) as a uint8 `.npy` array.
pub fn write_npy(path: &Path, windows: &[Vec<u8>], size: u32) -> std::io::Result<()> {
    let header = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': ({}, {size}, {size}), }}", windows.len());
    // magic (6) + version (2) + length (2) + header + '\n', padded to 64
    let unpadded = 10 + header.len() + 1;
    let pad = (64 - unpadded % 64) % 64;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&((header.len() + pad + 1) as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(&vec![b' '; pad])?;
    f.write_all(b"\n")?;
    for w in windows {
        f.write_all(w)?;
    }
    f.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_pad_with_unknown() {
        let g = Grid::from_ascii("#.\n..", 0.2).unwrap();
        let w = window(&g, CellPos::new(0, 0), 4);
        // centre (0, 0) sits at (2, 2) of the window
        assert_eq!(&w[8..12], &[0, 0, 2, 1]);
        assert_eq!(&w[12..16], &[0, 0, 1, 1]);
        assert!(w[..8].iter().all(|&b| b == 0), "outside the map is unknown");
    }

    #[test]
    fn npy_header_is_aligned_and_sized() {
        let dir = std::env::temp_dir().join(format!("p2x-npy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npy");
        write_npy(&path, &[vec![1u8; 16], vec![2u8; 16]], 4).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        assert!(String::from_utf8_lossy(&bytes[10..10 + header_len]).contains("'shape': (2, 4, 4)"));
        assert_eq!(bytes.len(), 10 + header_len + 32);
        assert_eq!(spread_indices(10, 3), vec![0, 3, 6]);
    }
}
