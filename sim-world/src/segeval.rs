//! Room-segmentation evaluation against the IPA ground truth (Bormann et al.
//! 2016): recall = for each ground-truth room, the largest share of it that
//! one segment covers, averaged over rooms; precision = the same from each
//! segment's side. Ground-truth rooms are 4-connected components of gray
//! > 250 in `<name>_gt_segmentation.png`, at least 1 m².

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use p2x_core::rooms::segment::{components4, segment_rooms, SegmentParams, NO_ROOM};
use p2x_core::{Cell, Grid};

use crate::load::{decode_png, LoadError};
use crate::world::WorldFormat;

/// Scores of one map.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SegScore {
    /// Map file stem.
    pub map: String,
    /// Mean best coverage of ground-truth rooms.
    pub recall: f64,
    /// Mean best coverage of segments.
    pub precision: f64,
    /// Ground-truth rooms.
    pub gt_rooms: usize,
    /// Segments found.
    pub segments: usize,
    /// Segmentation runtime (ms), loading excluded.
    pub runtime_ms: f64,
}

/// Ground-truth room labels (`NO_ROOM` outside rooms) of an IPA GT image.
pub fn ipa_ground_truth(path: &Path, resolution_m: f64) -> Result<(Vec<u32>, u32, u32), LoadError> {
    let bytes = std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
    let img = decode_png(path, &bytes)?;
    let (w, h) = (img.width as usize, img.height as usize);
    let (mut label, sizes) = components4(w, h, |i| img.pixels[i] > 250);
    // speckles under 1 m² are no room; the rest are renumbered densely
    let min_cells = (1.0 / (resolution_m * resolution_m)).ceil() as usize;
    let mut dense = vec![NO_ROOM; sizes.len()];
    let mut next = 0u32;
    for (l, &n) in sizes.iter().enumerate() {
        if n >= min_cells {
            dense[l] = next;
            next += 1;
        }
    }
    for l in label.iter_mut() {
        if *l != NO_ROOM {
            *l = dense[*l as usize];
        }
    }
    Ok((label, img.width, img.height))
}

/// Mean over the groups of `a` of the largest share of the group that one
/// group of `b` covers (cells where either is `NO_ROOM` are left out of the
/// overlaps but count in the group sizes of `a`).
fn mean_best_share(a: &[u32], b: &[u32]) -> (f64, usize) {
    let mut size: HashMap<u32, usize> = HashMap::new();
    let mut overlap: HashMap<(u32, u32), usize> = HashMap::new();
    for (&x, &y) in a.iter().zip(b) {
        if x == NO_ROOM {
            continue;
        }
        *size.entry(x).or_default() += 1;
        if y != NO_ROOM {
            *overlap.entry((x, y)).or_default() += 1;
        }
    }
    let mut best: HashMap<u32, usize> = HashMap::new();
    for (&(x, _), &n) in &overlap {
        let e = best.entry(x).or_default();
        *e = (*e).max(n);
    }
    let n = size.len();
    if n == 0 {
        return (0.0, 0);
    }
    let total: f64 = size.iter().map(|(x, &s)| best.get(x).copied().unwrap_or(0) as f64 / s as f64).sum();
    (total / n as f64, n)
}

/// Segment `map` (an IPA PNG at 0.05 m) and score it against `gt`.
pub fn evaluate_map(map: &Path, gt: &Path, params: &SegmentParams) -> Result<SegScore, LoadError> {
    let world = crate::load_world(map, 0.05, Some(WorldFormat::Ipa))?;
    // the loader adds a one-cell border: strip it to align with the GT image
    let g = &world.grid;
    let (w, h) = (g.width() - 2, g.height() - 2);
    let inner: Vec<Cell> = (0..h)
        .flat_map(|r| (0..w).map(move |c| (r, c)))
        .map(|(r, c)| g.cells()[((r + 1) * g.width() + c + 1) as usize])
        .collect();
    let grid = Grid::from_cells(w, h, 0.05, inner)
        .map_err(|e| LoadError::Decode { path: map.to_path_buf(), reason: e.to_string() })?;
    let (gt_label, gw, gh) = ipa_ground_truth(gt, 0.05)?;
    if (gw, gh) != (w, h) {
        return Err(LoadError::Decode {
            path: gt.to_path_buf(),
            reason: format!("size {gw}x{gh} differs from the map's {w}x{h}"),
        });
    }
    let t0 = Instant::now();
    let seg = segment_rooms(&grid, params);
    let runtime_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (recall, gt_rooms) = mean_best_share(&gt_label, &seg.room);
    let (precision, segments) = mean_best_share(&seg.room, &gt_label);
    let map_name = map.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Ok(SegScore { map: map_name, recall, precision, gt_rooms, segments, runtime_ms })
}
