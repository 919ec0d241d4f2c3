//! PNG rendering of a run: ground truth, what was explored, and the path.

use std::path::Path;

use p2x_core::{Cell, CellPos, Grid};

/// Errors writing an image.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The file could not be created or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// Output file.
        path: std::path::PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("{}: {reason}", path.display())]
    Encode {
        /// Output file.
        path: std::path::PathBuf,
        /// Cause.
        reason: String,
    },
}

/// An RGB picture.
#[derive(Debug, Clone)]
pub struct Picture {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major RGB bytes.
    pub rgb: Vec<u8>,
}

impl Picture {
    /// Paint one pixel (ignored outside).
    pub fn put(&mut self, row: i64, col: i64, colour: [u8; 3]) {
        if row >= 0 && col >= 0 && (row as u32) < self.height && (col as u32) < self.width {
            let i = (row as usize * self.width as usize + col as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }

    /// Write as PNG.
    pub fn save(&self, path: &Path) -> Result<(), RenderError> {
        let bytes = self.png().map_err(|reason| RenderError::Encode { path: path.to_path_buf(), reason })?;
        std::fs::write(path, bytes).map_err(|source| RenderError::Io { path: path.to_path_buf(), source })
    }

    /// Encode as PNG.
    pub fn png(&self) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(&self.rgb).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
        Ok(out)
    }
}

/// Pixels per cell so that the picture is about `target_px` on its long side (1..=8).
pub fn auto_scale(grid: &Grid, target_px: u32) -> u32 {
    (target_px / grid.width().max(grid.height()).max(1)).clamp(1, 8)
}

/// Draw ground truth and the explored map: explored free white, unexplored
/// free light grey, seen obstacles black, unseen obstacles mid grey, outside
/// blue-grey. `observed = None` draws the ground truth alone.
pub fn render_map(truth: &Grid, observed: Option<&Grid>, scale: u32) -> Picture {
    let (w, h) = (truth.width() * scale, truth.height() * scale);
    let mut pic = Picture { width: w, height: h, rgb: vec![0; w as usize * h as usize * 3] };
    for (i, &t) in truth.cells().iter().enumerate() {
        let seen = observed.is_none_or(|o| o.cells()[i] != Cell::Unknown);
        let colour = match (t, seen) {
            (Cell::Free, true) => [255, 255, 255],
            (Cell::Free, false) => [205, 205, 205],
            (Cell::Occupied, true) => [0, 0, 0],
            (Cell::Occupied, false) => [110, 110, 110],
            (Cell::Unknown, true) => [60, 60, 90],
            (Cell::Unknown, false) => [170, 175, 195],
        };
        let p = truth.pos(i);
        fill_cell(&mut pic, p, scale, colour);
    }
    pic
}

/// Paint cell `p` as a `scale`×`scale` block.
pub fn fill_cell(pic: &mut Picture, p: CellPos, scale: u32, colour: [u8; 3]) {
    for dr in 0..scale {
        for dc in 0..scale {
            pic.put((p.row * scale + dr) as i64, (p.col * scale + dc) as i64, colour);
        }
    }
}

/// Draw a path (red, start green, end blue) over a picture.
pub fn draw_path(pic: &mut Picture, path: &[CellPos], scale: u32, colour: [u8; 3]) {
    for &p in path {
        fill_cell(pic, p, scale, colour);
    }
    let dot = |pic: &mut Picture, p: CellPos, c: [u8; 3]| {
        let (r, cc) = ((p.row * scale + scale / 2) as i64, (p.col * scale + scale / 2) as i64);
        let rad = (scale as i64 * 2).max(2);
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                if dr * dr + dc * dc <= rad * rad {
                    pic.put(r + dr, cc + dc, c);
                }
            }
        }
    };
    if let (Some(&a), Some(&b)) = (path.first(), path.last()) {
        dot(pic, a, [0, 170, 0]);
        dot(pic, b, [0, 60, 220]);
    }
}

/// Ground truth, explored map and path in one picture, written to `path`.
pub fn render_run(truth: &Grid, observed: &Grid, robot_path: &[CellPos], out: &Path) -> Result<(), RenderError> {
    run_picture(truth, observed, robot_path, 900).save(out)
}

/// Ground truth, explored map and path in one picture about `target_px` on
/// its long side (at least one pixel a cell).
pub fn run_picture(truth: &Grid, observed: &Grid, robot_path: &[CellPos], target_px: u32) -> Picture {
    let scale = auto_scale(truth, target_px);
    let mut pic = render_map(truth, Some(observed), scale);
    draw_path(&mut pic, robot_path, scale, [220, 30, 30]);
    pic
}

/// [`run_picture`] at most `max_px` on its long side: a floor larger than
/// that is drawn at one pixel a cell and shrunk, each pixel showing the most telling one of its block
/// (start and end, then the path, seen walls, unseen walls, explored free).
pub fn run_thumbnail(truth: &Grid, observed: &Grid, robot_path: &[CellPos], max_px: u32) -> Picture {
    if truth.width().max(truth.height()) <= max_px {
        return run_picture(truth, observed, robot_path, max_px); // small floors drawn larger
    }
    let full = run_picture(truth, observed, robot_path, 1);
    let k = full.width.max(full.height).div_ceil(max_px.max(1)).max(1);
    let rank = |c: &[u8]| match c {
        [0, 170, 0] | [0, 60, 220] => 6,
        [220, 30, 30] => 5,
        [0, 0, 0] => 4,
        [110, 110, 110] => 3,
        [255, 255, 255] => 2,
        _ => 1,
    };
    let (w, h) = (full.width.div_ceil(k), full.height.div_ceil(k));
    let mut pic = Picture { width: w, height: h, rgb: vec![0; w as usize * h as usize * 3] };
    for row in 0..h {
        for col in 0..w {
            let mut best: (i32, [u8; 3]) = (0, [0; 3]);
            for r in row * k..((row + 1) * k).min(full.height) {
                for c in col * k..((col + 1) * k).min(full.width) {
                    let i = (r as usize * full.width as usize + c as usize) * 3;
                    let px = &full.rgb[i..i + 3];
                    if rank(px) > best.0 {
                        best = (rank(px), [px[0], px[1], px[2]]);
                    }
                }
            }
            pic.put(row as i64, col as i64, best.1);
        }
    }
    pic
}

/// Colour of robot `k` in fleet pictures.
pub fn robot_colour(k: usize) -> [u8; 3] {
    const COLOURS: [[u8; 3]; 8] = [
        [220, 30, 30],
        [30, 110, 230],
        [20, 160, 60],
        [230, 140, 0],
        [150, 40, 200],
        [0, 170, 170],
        [200, 60, 140],
        [90, 90, 20],
    ];
    COLOURS[k % COLOURS.len()]
}

/// Draw straight segments between consecutive cells of `trail` (poses
/// reported at a fixed rate are not adjacent cells).
pub fn draw_polyline(pic: &mut Picture, trail: &[CellPos], scale: u32, colour: [u8; 3]) {
    let mut cells = Vec::new();
    for pair in trail.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let steps = a.row.abs_diff(b.row).max(a.col.abs_diff(b.col)).max(1);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let r = a.row as f64 + t * (b.row as f64 - a.row as f64);
            let c = a.col as f64 + t * (b.col as f64 - a.col as f64);
            cells.push(CellPos::new(r.round() as u32, c.round() as u32));
        }
    }
    if trail.len() == 1 {
        cells.push(trail[0]);
    }
    if let (Some(&first), Some(&last)) = (trail.first(), trail.last()) {
        cells.insert(0, first);
        cells.push(last);
    }
    draw_path(pic, &cells, scale, colour);
}

/// A fleet's final picture: the merged map over the ground truth when
/// known, free cells tinted by room (`room` ids per cell, `u32::MAX` for
/// none), and each robot's trail in its colour.
pub fn render_fleet(
    truth: Option<&Grid>,
    merged: &Grid,
    room: Option<&[u32]>,
    trails: &[Vec<CellPos>],
    out: &Path,
) -> Result<(), RenderError> {
    let scale = auto_scale(merged, 900);
    let mut pic = match truth {
        Some(t) => render_map(t, Some(merged), scale),
        None => render_map(merged, None, scale),
    };
    if let Some(room) = room {
        for (i, &l) in room.iter().enumerate() {
            if l != u32::MAX && merged.cells()[i] == Cell::Free {
                let h = (l as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
                let tint = [200 + (h % 56) as u8, 200 + ((h >> 8) % 56) as u8, 200 + ((h >> 16) % 56) as u8];
                fill_cell(&mut pic, merged.pos(i), scale, tint);
            }
        }
    }
    for (k, trail) in trails.iter().enumerate() {
        draw_polyline(&mut pic, trail, scale, robot_colour(k));
    }
    pic.save(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thumbnail_fits_its_size_and_keeps_the_path() {
        let row = format!("#{}#", ".".repeat(998));
        let truth = Grid::from_ascii(&[row.as_str(); 6].join("\n"), 0.2).unwrap();
        let path: Vec<CellPos> = (1..999).map(|c| CellPos::new(3, c)).collect();
        let pic = run_thumbnail(&truth, &truth, &path, 300);
        assert!(pic.width <= 300 && pic.height >= 1, "{}x{}", pic.width, pic.height);
        let red = pic.rgb.chunks(3).filter(|p| p == &[220, 30, 30]).count();
        assert!(red * 2 > pic.width as usize, "the path survives the shrink: {red} red pixels");
        assert!(pic.png().is_ok_and(|png| png.starts_with(b"\x89PNG")));
        // a small floor is drawn larger, up to the size
        let small = Grid::from_ascii("#....#\n#....#", 0.2).unwrap();
        let pic = run_thumbnail(&small, &small, &[CellPos::new(0, 1)], 300);
        assert!(pic.width > 6 && pic.width <= 300, "{}", pic.width);
    }
}
