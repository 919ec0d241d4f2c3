//! The coordinator's saved state (`--state-dir`): the merged map, the
//! registry, the departed robots, the blacklist and the plan numbering,
//! written atomically (a temporary file, then a rename) every few seconds
//! and on exit, and read back by a restarted daemon. The file is our own,
//! but it is checked like wire input: a frame out of bounds or a map of the
//! wrong size is an error, never a panic.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{CoordError, Result};
use p2x_core::plan::BlacklistDisc;
use p2x_core::{CellPos, Grid};
use p2x_protocol::msg::{pack_cells, unpack_cells, MapFrame};
use serde::{Deserialize, Serialize};

use super::registry::{RobotEntry, SavedRobot};
use super::{Coordinator, RobotSummary};

/// Version of the snapshot layout.
const SNAPSHOT_VERSION: u32 = 1;

/// A departed robot's line, as saved.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct SavedSummary {
    robot: u32,
    name: String,
    path_m: f64,
    goals: u64,
    left_at_s: Option<f64>,
    lost_tiles: u64,
    resynced_tiles: u64,
    trail: Vec<(u32, u32)>,
}

/// Everything a restarted coordinator resumes from.
#[derive(Debug, Serialize, Deserialize)]
struct Snapshot {
    version: u32,
    frame: MapFrame,
    /// The merged map, 2 bits a cell (`pack_cells`), row-major.
    cells: Vec<u8>,
    robots: Vec<SavedRobot>,
    departed: Vec<SavedSummary>,
    blacklist: Vec<(u32, u32, f64)>,
    next_plan_id: u64,
    joined: usize,
    tiles: u64,
}

/// The snapshot file in `dir`.
pub fn snapshot_path(dir: &Path) -> PathBuf {
    dir.join("coordinator.state")
}

impl Coordinator {
    /// Write the state to `dir` atomically; nothing is written before the first robot joined.
    pub(crate) fn save_state(&self, dir: &Path) -> Result<()> {
        let (Some(frame), Some(merged)) = (self.frame, self.merged.as_ref()) else { return Ok(()) };
        let states: Vec<_> = merged.cells().iter().map(|&c| p2x_agent::tiles::to_wire(c)).collect();
        let snap = Snapshot {
            version: SNAPSHOT_VERSION,
            frame,
            cells: pack_cells(&states),
            robots: self.robots.values().map(RobotEntry::saved).collect(),
            departed: self
                .departed
                .iter()
                .map(|d| SavedSummary {
                    robot: d.robot,
                    name: d.name.clone(),
                    path_m: d.path_m,
                    goals: d.goals,
                    left_at_s: d.left_at_s,
                    lost_tiles: d.lost_tiles,
                    resynced_tiles: d.resynced_tiles,
                    trail: d.trail.iter().map(|c| (c.row, c.col)).collect(),
                })
                .collect(),
            blacklist: self.blacklist.iter().map(|b| (b.centre.row, b.centre.col, b.radius_cells)).collect(),
            next_plan_id: self.next_plan_id,
            joined: self.joined,
            tiles: self.report.tiles,
        };
        std::fs::create_dir_all(dir).map_err(CoordError::io("creating", dir))?;
        let bytes = postcard::to_allocvec(&snap).map_err(CoordError::Encode)?;
        let path = snapshot_path(dir);
        let tmp = path.with_extension("state.tmp");
        std::fs::write(&tmp, bytes).map_err(CoordError::io("writing", &tmp))?;
        std::fs::rename(&tmp, &path).map_err(CoordError::io("renaming into place", &tmp))?;
        Ok(())
    }

    /// Resume from the snapshot in `dir`, if there is one; returns whether there was.
    pub(crate) fn load_state(&mut self, dir: &Path, now: Instant) -> Result<bool> {
        let path = snapshot_path(dir);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
            Err(e) => return Err(CoordError::io("reading", &path)(e)),
        };
        let snap: Snapshot = postcard::from_bytes(&bytes)
            .map_err(|e| CoordError::bad_state(&path, format!("not a p2x coordinator state ({e})")))?;
        if snap.version != SNAPSHOT_VERSION {
            let reason = format!("state version {} (this build reads {SNAPSHOT_VERSION})", snap.version);
            return Err(CoordError::bad_state(&path, reason));
        }
        p2x_protocol::validate::check_frame(&snap.frame).map_err(|e| CoordError::bad_state(&path, e))?;
        let f = snap.frame;
        let n = f.width as usize * f.height as usize;
        let states = unpack_cells(&snap.cells, n).ok_or_else(|| CoordError::bad_state(&path, "map of a wrong size"))?;
        let cells = states.into_iter().map(p2x_agent::tiles::from_wire).collect();
        let mut merged =
            Grid::from_cells(f.width, f.height, f.resolution_m, cells).map_err(|e| CoordError::bad_state(&path, e))?;
        merged.set_origin_m((f.origin_x_m, f.origin_y_m));
        self.share_model()?;
        for saved in &snap.robots {
            let strategy = self.fleet_strategy()?;
            self.robots.insert(saved.id, RobotEntry::restored(saved, strategy, now));
        }
        self.departed = snap
            .departed
            .into_iter()
            .map(|d| RobotSummary {
                robot: d.robot,
                name: d.name,
                path_m: d.path_m,
                goals: d.goals,
                left: true,
                left_at_s: d.left_at_s,
                lost_tiles: d.lost_tiles,
                resynced_tiles: d.resynced_tiles,
                trail: d.trail.into_iter().map(|(r, c)| CellPos::new(r, c)).collect(),
            })
            .collect();
        self.blacklist = snap
            .blacklist
            .into_iter()
            .filter(|&(_, _, r)| r.is_finite() && r >= 0.0)
            .map(|(row, col, radius_cells)| BlacklistDisc { centre: CellPos::new(row, col), radius_cells })
            .collect();
        self.next_plan_id = snap.next_plan_id.max(1);
        self.joined = snap.joined;
        self.assembled = self.joined >= self.config.expect_robots;
        self.report.tiles = snap.tiles;
        self.frame = Some(f);
        self.merged = Some(merged);
        self.derived.reset();
        self.changed = true;
        tracing::info!(
            "resumed from {}: {} robots, {} departed, {} known cells",
            path.display(),
            self.robots.len(),
            self.departed.len(),
            self.merged.as_ref().map_or(0, |g| g.len() - g.count(p2x_core::Cell::Unknown))
        );
        Ok(true)
    }
}
