//! The FPUNet training set: windows of a robot's partial map (input) and of
//! the clean floor plan (label) around each frontier an NBV explorer chooses.
//!
//! Encoding of both: one byte per cell, 0 = unknown (and outside the map —
//! windows are padded with unknown, identically here and at inference),
//! 1 = free, 2 = occupied. Files are NumPy `.npy` (uint8, shape N×S×S), so
//! `numpy.load` reads them directly.

use std::io::Write;
use std::path::Path;

use p2x_core::explore::Nbv;
use p2x_core::plan::{Candidates, Strategy};
use p2x_core::{CellPos, Grid};

pub use p2x_core::predict::{cell_code, context_window, window, CONTEXT_FACTOR};

/// A strategy (NBV unless told) that records, at every decision, the window
/// of the robot's map and of the floor plan around the chosen frontier.
pub struct WindowRecorder<'a> {
    inner: Box<dyn Strategy>,
    floor_plan: &'a Grid,
    size: u32,
    /// (input, label, centre) per decision.
    pub samples: Vec<(Vec<u8>, Vec<u8>, CellPos)>,
    /// Side of the coarse context recorded with each input (0: none).
    context_cells: u32,
    /// The input's coarse context ([`context_window`], cells of
    /// [`CONTEXT_FACTOR`]) per decision, when recorded.
    pub contexts: Vec<Vec<u8>>,
}

impl<'a> WindowRecorder<'a> {
    /// A recorder labelling with `floor_plan` (same frame as the explored scene).
    pub fn new(floor_plan: &'a Grid, size: u32) -> Self {
        Self::with_strategy(floor_plan, size, Box::new(Nbv::default()))
    }

    /// A recorder following `inner`'s choices, so the windows are the partial
    /// maps that planner makes.
    pub fn with_strategy(floor_plan: &'a Grid, size: u32, inner: Box<dyn Strategy>) -> Self {
        Self { inner, floor_plan, size, samples: Vec::new(), context_cells: 0, contexts: Vec::new() }
    }

    /// Also record each input's coarse context, `cells`×`cells` context
    /// cells; `None` when the window does not sit in the middle of it
    /// ([`context_window`]).
    pub fn with_context(mut self, cells: u32) -> Option<Self> {
        context_window(self.floor_plan, CellPos::new(0, 0), self.size, cells, CONTEXT_FACTOR)?;
        self.context_cells = cells;
        Some(self)
    }
}

impl Strategy for WindowRecorder<'_> {
    fn name(&self) -> &'static str {
        "window-recorder"
    }
    fn choose(&mut self, c: &Candidates<'_>) -> Option<usize> {
        let k = self.inner.choose(c)?;
        let centre = c.clusters[k].representative;
        self.samples.push((window(c.map, centre, self.size), window(self.floor_plan, centre, self.size), centre));
        if self.context_cells > 0 {
            let context =
                context_window(c.map, centre, self.size, self.context_cells, CONTEXT_FACTOR).unwrap_or_default();
            self.contexts.push(context);
        }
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

/// A uint8 N×S×S array read from `.npy`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WindowArray {
    /// Windows.
    pub n: usize,
    /// Window side.
    pub size: u32,
    /// N·S² bytes, window after window.
    pub data: Vec<u8>,
}

/// Read a uint8, C-order, three-dimensional N×S×S `.npy` file (what
/// [`write_npy`] and `numpy.save` of such an array write).
pub fn read_npy(path: &Path) -> Result<WindowArray, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = |why: &str| format!("{}: {why}", path.display());
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file"));
    }
    let (header_len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(bad(&format!("unsupported .npy version {v}"))),
    };
    let header = bytes.get(start..start + header_len).ok_or_else(|| bad("truncated header"))?;
    let header = String::from_utf8_lossy(header);
    if !header.contains("'|u1'") && !header.contains("'u1'") {
        return Err(bad(&format!("expected dtype uint8, header {header}")));
    }
    if header.contains("'fortran_order': True") {
        return Err(bad("Fortran-order arrays are not supported"));
    }
    let shape = header
        .split("'shape':")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .map(|r| {
            r.trim()
                .trim_start_matches('(')
                .split(',')
                .filter_map(|d| d.trim().parse::<usize>().ok())
                .collect::<Vec<_>>()
        })
        .ok_or_else(|| bad("no shape in header"))?;
    let [n, h, w] = shape[..] else { return Err(bad(&format!("expected shape N×S×S, got {shape:?}"))) };
    if h != w || h == 0 {
        return Err(bad(&format!("windows must be square, got {h}×{w}")));
    }
    let data = bytes[start + header_len..].to_vec();
    if data.len() != n * h * w {
        return Err(bad(&format!("{} data bytes for shape ({n}, {h}, {w})", data.len())));
    }
    Ok(WindowArray { n, size: h as u32, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trips_and_bad_files_are_errors() {
        let dir = std::env::temp_dir().join(format!("p2x-npy-rt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.npy");
        write_npy(&path, &[vec![1u8; 9], vec![2u8; 9]], 3).unwrap();
        let a = read_npy(&path).unwrap();
        assert_eq!((a.n, a.size), (2, 3));
        assert_eq!(&a.data[9..], &[2u8; 9]);
        std::fs::write(&path, b"garbage").unwrap();
        assert!(read_npy(&path).unwrap_err().contains("not a .npy"));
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
