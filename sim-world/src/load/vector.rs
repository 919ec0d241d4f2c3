//! Vector world formats: HouseExpo JSON (polygon in metres) and R2V text
//! (walls and doors in pixels). Both are drawn on a fine canvas (a quarter of
//! the target cell) and then resampled so thin walls survive.

use std::path::Path;

use p2x_core::{Cell, Grid};
use serde::Deserialize;

use super::LoadError;
use crate::world::{exterior_to_unknown, pad_unknown, resample, World, WorldFormat};

/// Fine canvas cells per target cell side.
const FINE: f64 = 4.0;

/// A fine drawing surface in metres.
struct Canvas {
    width: usize,
    height: usize,
    res_m: f64,
    origin_m: (f64, f64),
    cells: Vec<Cell>,
}

impl Canvas {
    fn new(min: (f64, f64), max: (f64, f64), pad_m: f64, res_m: f64, fill: Cell) -> Result<Self, String> {
        let width = ((max.0 - min.0 + 2.0 * pad_m) / res_m).ceil() as usize + 1;
        let height = ((max.1 - min.1 + 2.0 * pad_m) / res_m).ceil() as usize + 1;
        if width * height > 200_000_000 || width < 2 || height < 2 {
            return Err(format!("drawing of {width}x{height} cells is out of range"));
        }
        Ok(Self { width, height, res_m, origin_m: (min.0 - pad_m, min.1 - pad_m), cells: vec![fill; width * height] })
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        let c = ((x - self.origin_m.0) / self.res_m).floor();
        let r = ((y - self.origin_m.1) / self.res_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then(|| r as usize * self.width + c as usize)
    }

    /// Mark every cell the segment passes through (dense sampling: no gaps).
    fn draw_segment(&mut self, a: (f64, f64), b: (f64, f64), cell: Cell) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let steps = (len / (self.res_m * 0.25)).ceil().max(1.0) as usize;
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            if let Some(i) = self.cell_of(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t) {
                self.cells[i] = cell;
            }
        }
    }

    /// Fill cells whose centre lies inside the polygon (even–odd rule).
    fn fill_polygon(&mut self, verts: &[(f64, f64)], cell: Cell) {
        let n = verts.len();
        for r in 0..self.height {
            let y = self.origin_m.1 + (r as f64 + 0.5) * self.res_m;
            let mut xs: Vec<f64> = Vec::new();
            for i in 0..n {
                let (p, q) = (verts[i], verts[(i + 1) % n]);
                if (p.1 <= y) != (q.1 <= y) {
                    xs.push(p.0 + (y - p.1) / (q.1 - p.1) * (q.0 - p.0));
                }
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks(2) {
                if let [x0, x1] = pair {
                    let c0 = ((x0 - self.origin_m.0) / self.res_m - 0.5).ceil().max(0.0) as usize;
                    let c1 = ((x1 - self.origin_m.0) / self.res_m - 0.5).floor();
                    if c1 < 0.0 {
                        continue;
                    }
                    for c in c0..=(c1 as usize).min(self.width - 1) {
                        self.cells[r * self.width + c] = cell;
                    }
                }
            }
        }
    }

    /// Cells 4-connected to the canvas border through non-occupied cells.
    fn outside(&self) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        let mut seen = vec![false; w * h];
        let mut stack: Vec<usize> = Vec::new();
        for c in 0..w {
            stack.push(c);
            stack.push((h - 1) * w + c);
        }
        for r in 0..h {
            stack.push(r * w);
            stack.push(r * w + w - 1);
        }
        while let Some(i) = stack.pop() {
            if seen[i] || self.cells[i] == Cell::Occupied {
                continue;
            }
            seen[i] = true;
            let (r, c) = (i / w, i % w);
            if r > 0 {
                stack.push(i - w);
            }
            if r + 1 < h {
                stack.push(i + w);
            }
            if c > 0 {
                stack.push(i - 1);
            }
            if c + 1 < w {
                stack.push(i + 1);
            }
        }
        seen
    }

    fn into_grid(self, target_res_m: f64) -> Result<Grid, String> {
        let mut g = Grid::from_cells(self.width as u32, self.height as u32, self.res_m, self.cells)
            .map_err(|e| e.to_string())?;
        g.set_origin_m(self.origin_m);
        Ok(resample(&g, target_res_m))
    }
}

#[derive(Deserialize)]
struct HouseExpoJson {
    verts: Vec<[f64; 2]>,
}

/// Load a HouseExpo layout. Its "pixels" are cells of `target_res_m` in the
/// JSON's metric frame: pixel (row, col) = (y, x) / resolution.
pub fn load_houseexpo(path: &Path, text: &str, target_res_m: f64) -> Result<World, LoadError> {
    let bad = |reason: String| LoadError::Decode { path: path.to_path_buf(), reason };
    let json: HouseExpoJson = serde_json::from_str(text).map_err(|e| bad(format!("not a HouseExpo layout: {e}")))?;
    let verts: Vec<(f64, f64)> = json.verts.iter().map(|v| (v[0], v[1])).collect();
    if verts.len() < 3 || verts.iter().any(|v| !v.0.is_finite() || !v.1.is_finite()) {
        return Err(bad("`verts` must hold at least 3 finite points".into()));
    }
    let min = verts.iter().fold((f64::INFINITY, f64::INFINITY), |m, v| (m.0.min(v.0), m.1.min(v.1)));
    let max = verts.iter().fold((f64::NEG_INFINITY, f64::NEG_INFINITY), |m, v| (m.0.max(v.0), m.1.max(v.1)));
    let mut canvas = Canvas::new(min, max, 2.0 * target_res_m, target_res_m / FINE, Cell::Occupied).map_err(bad)?;
    canvas.fill_polygon(&verts, Cell::Free);
    let mut grid = canvas.into_grid(target_res_m).map_err(bad)?;
    exterior_to_unknown(&mut grid);
    Ok(finish(path, WorldFormat::HouseExpo, grid, target_res_m))
}

fn finish(path: &Path, format: WorldFormat, grid: Grid, native_m_per_px: f64) -> World {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    World { name, format: Some(format), grid: pad_unknown(&grid, 1), native_m_per_px, native_origin_m: (0.0, 0.0) }
}

/// One R2V line item.
struct R2vItem {
    a: (f64, f64),
    b: (f64, f64),
    category: String,
}

fn parse_r2v(path: &Path, text: &str) -> Result<Vec<R2vItem>, LoadError> {
    let mut items = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split('\t').map(str::trim).filter(|f| !f.is_empty()).collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() < 5 {
            return Err(LoadError::Decode {
                path: path.to_path_buf(),
                reason: format!("line {}: expected x_min y_min x_max y_max category", n + 1),
            });
        }
        let mut v = [0.0; 4];
        for (k, f) in fields[..4].iter().enumerate() {
            v[k] = f.parse().ok().filter(|x: &f64| x.is_finite()).ok_or_else(|| LoadError::Decode {
                path: path.to_path_buf(),
                reason: format!("line {}: bad coordinate `{f}`", n + 1),
            })?;
        }
        items.push(R2vItem { a: (v[0], v[1]), b: (v[2], v[3]), category: fields[4].to_string() });
    }
    Ok(items)
}

/// Metres per pixel of an R2V plan: `0.8 m / median door length`, unless that
/// makes the plan's largest extent implausible for an apartment (outside
/// 4–30 m) or there are no doors; then 0.02 m/px (the data set's median
/// extent of 445 px ≈ 8.8 m).
pub fn r2v_scale(door_lengths_px: &[f64], extent_px: f64) -> f64 {
    const FALLBACK: f64 = 0.02;
    if door_lengths_px.is_empty() {
        return FALLBACK;
    }
    let by_doors = 0.8 / door_lengths_px[door_lengths_px.len() / 2];
    if (4.0..=30.0).contains(&(extent_px * by_doors)) {
        by_doors
    } else {
        FALLBACK
    }
}

/// Load an R2V plan (scale: see [`r2v_scale`]).
/// Walls and doors are barriers when finding the outside; doors with the
/// outside on one side are closed, interior doors stay open; the outside
/// becomes unknown.
pub fn load_r2v(path: &Path, text: &str, target_res_m: f64) -> Result<World, LoadError> {
    let bad = |reason: String| LoadError::Decode { path: path.to_path_buf(), reason };
    let items = parse_r2v(path, text)?;
    let walls: Vec<&R2vItem> = items.iter().filter(|i| i.category == "wall").collect();
    let doors: Vec<&R2vItem> = items.iter().filter(|i| i.category == "door").collect();
    if walls.is_empty() {
        return Err(bad("no wall lines".into()));
    }
    let mut door_len: Vec<f64> =
        doors.iter().map(|d| ((d.b.0 - d.a.0).powi(2) + (d.b.1 - d.a.1).powi(2)).sqrt()).filter(|&l| l > 0.0).collect();
    door_len.sort_by(f64::total_cmp);
    let extent_px = walls
        .iter()
        .flat_map(|w| [w.a, w.b])
        .fold((f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY), |e, p| {
            (e.0.min(p.0), e.1.max(p.0), e.2.min(p.1), e.3.max(p.1))
        });
    let extent_px = (extent_px.1 - extent_px.0).max(extent_px.3 - extent_px.2);
    let m_per_px = r2v_scale(&door_len, extent_px);
    let to_m = |p: (f64, f64)| (p.0 * m_per_px, p.1 * m_per_px);
    let pts = walls.iter().flat_map(|w| [to_m(w.a), to_m(w.b)]);
    let (min, max) = pts
        .fold(((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY)), |(lo, hi), p| {
            ((lo.0.min(p.0), lo.1.min(p.1)), (hi.0.max(p.0), hi.1.max(p.1)))
        });
    let mut canvas = Canvas::new(min, max, 3.0 * target_res_m, target_res_m / FINE, Cell::Free).map_err(bad)?;
    for w in &walls {
        canvas.draw_segment(to_m(w.a), to_m(w.b), Cell::Occupied);
    }
    // Which doors open to the outside? Find the outside with every door
    // closed; a door with the outside on either side stays closed. Interior
    // doors are cut open (some plans draw them over continuous walls), one at
    // a time, and a cut that lets the outside in is undone.
    for d in &doors {
        canvas.draw_segment(to_m(d.a), to_m(d.b), Cell::Occupied);
    }
    let mut outside = canvas.outside();
    let mut outside_cells = outside.iter().filter(|&&o| o).count();
    let probe_m = 0.3;
    for d in &doors {
        let (a, b) = (to_m(d.a), to_m(d.b));
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt().max(1e-9);
        let (nx, ny) = (-(b.1 - a.1) / len, (b.0 - a.0) / len);
        let mid = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
        let side =
            |s: f64| canvas.cell_of(mid.0 + nx * probe_m * s, mid.1 + ny * probe_m * s).is_none_or(|i| outside[i]);
        if side(1.0) || side(-1.0) {
            continue;
        }
        let before = canvas.cells.clone();
        canvas.draw_segment(a, b, Cell::Free);
        let after = canvas.outside();
        let after_cells = after.iter().filter(|&&o| o).count();
        if after_cells > outside_cells + 2 * (len / canvas.res_m) as usize {
            canvas.cells = before;
        } else {
            outside = after;
            outside_cells = after_cells;
        }
    }
    let outside = canvas.outside();
    let interior = outside.iter().zip(&canvas.cells).filter(|(o, c)| !**o && **c == Cell::Free).count();
    if interior == 0 {
        return Err(bad("walls enclose no interior".into()));
    }
    for (i, o) in outside.iter().enumerate() {
        if *o {
            canvas.cells[i] = Cell::Unknown;
        }
    }
    let grid = canvas.into_grid(target_res_m).map_err(bad)?;
    Ok(finish(path, WorldFormat::R2v, grid, m_per_px))
}
