//! Bounds every decoded message must keep before anyone acts on it: sizes,
//! finite numbers, sane frames. The codec calls [`check`] on every message
//! it accepts, so a receiver never sees a NaN pose, a zero-width frame or a
//! million-entry route. Checks that need the fleet's frame (a cell inside the
//! map, a tile inside the frame) stay with the receiver.

use crate::msg::*;

/// Largest map frame, in cells: 1 km² at 0.125 m (64 Mi cells, one byte each
/// in the merged map).
pub const MAX_FRAME_CELLS: u64 = 1 << 26;
/// Largest map frame area (m²): 1010 m × 1010 m, the 1 km² campus with its
/// outer walls and margin (the built-in campus is 5004 × 5004 cells at 0.2 m).
pub const MAX_FRAME_AREA_M2: f64 = 1010.0 * 1010.0;
/// Finest and coarsest accepted cell sides (m).
pub const RESOLUTION_RANGE_M: (f64, f64) = (0.01, 10.0);
/// Largest |coordinate| (m) of a frame origin or a scan pose.
pub const MAX_COORDINATE_M: f64 = 1e7;
/// Longest robot name, reason or stage name (bytes).
pub const MAX_TEXT_BYTES: usize = 1024;
/// Most alternatives on a goal.
pub const MAX_ALTERNATIVES: usize = 256;
/// Most cells on a goal's route.
pub const MAX_ROUTE_CELLS: usize = 1 << 18;
/// Most cells a goal's plan is for ([`crate::msg::GoalPlan::targets`]).
pub const MAX_PLAN_TARGETS: usize = 1 << 16;
/// Most rays in one scan.
pub const MAX_SCAN_RAYS: usize = 1 << 16;
/// Longest accepted sensor range (m).
pub const MAX_RANGE_M: f64 = 1000.0;
/// Most robots or stages in a status.
pub const MAX_STATUS_ENTRIES: usize = 4096;

/// `seconds` as a [`std::time::Duration`], never panicking: NaN and
/// negative values are zero, huge ones are clamped to [`MAX_DURATION_S`].
pub fn duration_s(seconds: f64) -> std::time::Duration {
    let s = if seconds.is_nan() { 0.0 } else { seconds.clamp(0.0, MAX_DURATION_S) };
    std::time::Duration::from_secs_f64(s)
}

/// Longest duration [`duration_s`] gives (s): about 31 years.
pub const MAX_DURATION_S: f64 = 1e9;

/// Why a decoded message is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Invalid {
    /// A map frame out of bounds (size, resolution, origin).
    #[error("bad map frame: {0}")]
    Frame(String),
    /// A number that must be finite (and in range) is not.
    #[error("{0} is not a finite number in range")]
    Number(&'static str),
    /// A list or text longer than its bound.
    #[error("{what} has {len} entries, over the limit of {max}")]
    TooLong {
        /// What overflowed.
        what: &'static str,
        /// Its length.
        len: usize,
        /// The bound.
        max: usize,
    },
}

impl Invalid {
    /// Short cause name for counters and logs.
    pub fn cause(&self) -> &'static str {
        match self {
            Invalid::Frame(_) => "bad_frame",
            Invalid::Number(_) => "bad_number",
            Invalid::TooLong { .. } => "too_long",
        }
    }
}

fn finite(v: f64, what: &'static str) -> Result<(), Invalid> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Invalid::Number(what))
    }
}

fn within(v: f64, lo: f64, hi: f64, what: &'static str) -> Result<(), Invalid> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Invalid::Number(what))
    }
}

fn bounded(len: usize, max: usize, what: &'static str) -> Result<(), Invalid> {
    if len <= max {
        Ok(())
    } else {
        Err(Invalid::TooLong { what, len, max })
    }
}

/// A frame a fleet can map into: at least one cell, at most
/// [`MAX_FRAME_CELLS`] and [`MAX_FRAME_AREA_M2`], a finite resolution in
/// [`RESOLUTION_RANGE_M`], a finite origin.
pub fn check_frame(f: &MapFrame) -> Result<(), Invalid> {
    let bad = |s: String| Err(Invalid::Frame(s));
    let (lo, hi) = RESOLUTION_RANGE_M;
    if !(f.resolution_m.is_finite() && (lo..=hi).contains(&f.resolution_m)) {
        return bad(format!("resolution {} m is outside {lo}..={hi} m", f.resolution_m));
    }
    if f.width == 0 || f.height == 0 {
        return bad(format!("{}x{} cells is empty", f.width, f.height));
    }
    let cells = u64::from(f.width) * u64::from(f.height);
    let area_m2 = cells as f64 * f.resolution_m * f.resolution_m;
    if cells > MAX_FRAME_CELLS || area_m2 > MAX_FRAME_AREA_M2 {
        return bad(format!(
            "{}x{} cells ({area_m2:.0} m²) is over {MAX_FRAME_CELLS} cells or {MAX_FRAME_AREA_M2} m²",
            f.width, f.height
        ));
    }
    for (v, what) in [(f.origin_x_m, "origin x"), (f.origin_y_m, "origin y")] {
        if !(v.is_finite() && v.abs() <= MAX_COORDINATE_M) {
            return bad(format!("{what} {v} m is not finite or beyond {MAX_COORDINATE_M} m"));
        }
    }
    Ok(())
}

/// Check every bound of `m` that does not need the fleet's frame.
pub fn check(m: &Message) -> Result<(), Invalid> {
    match m {
        Message::Hello(h) => {
            bounded(h.name.len(), MAX_TEXT_BYTES, "robot name")?;
            check_frame(&h.frame)
        }
        Message::Refused(r) => bounded(r.reason.len(), MAX_TEXT_BYTES, "refusal reason"),
        Message::Pose(p) => {
            finite(p.yaw_rad, "pose yaw")?;
            within(p.path_m, 0.0, f64::MAX, "pose path length")
        }
        Message::Goal(g) => {
            bounded(g.alternatives.len(), MAX_ALTERNATIVES, "goal alternatives")?;
            bounded(g.route.len(), MAX_ROUTE_CELLS, "goal route")?;
            bounded(g.plan.as_ref().map_or(0, |p| p.targets.len()), MAX_PLAN_TARGETS, "plan targets")?;
            g.alternatives.iter().try_for_each(|a| finite(a.cost, "alternative cost"))
        }
        Message::Feedback(f) => match f.status {
            GoalStatus::Progress { remaining_m } => within(remaining_m, 0.0, f64::MAX, "remaining path"),
            _ => Ok(()),
        },
        Message::Status(s) => {
            finite(s.cycle_ms, "cycle time")?;
            bounded(s.robots.len(), MAX_STATUS_ENTRIES, "status robots")?;
            bounded(s.stages.len(), MAX_STATUS_ENTRIES, "status stages")?;
            for st in &s.stages {
                bounded(st.stage.len(), MAX_TEXT_BYTES, "stage name")?;
                finite(st.ms, "stage time")?;
            }
            s.robots.iter().try_for_each(|r| finite(r.path_m, "status path length"))
        }
        Message::Scan(s) => {
            bounded(s.ranges_m.len(), MAX_SCAN_RAYS, "scan rays")?;
            within(s.x_m, -MAX_COORDINATE_M, MAX_COORDINATE_M, "scan x")?;
            within(s.y_m, -MAX_COORDINATE_M, MAX_COORDINATE_M, "scan y")?;
            finite(s.yaw_rad, "scan yaw")?;
            finite(s.angle_min_rad, "scan first angle")?;
            finite(s.angle_increment_rad, "scan angle increment")?;
            within(s.range_max_m, f64::MIN_POSITIVE, MAX_RANGE_M, "scan range")
        }
        // a tile's length is checked against its place in the frame by the receiver
        Message::MapTile(_)
        | Message::Welcome(_)
        | Message::Stopping(_)
        | Message::ResyncRequest
        | Message::ResyncSince(_)
        | Message::CancelGoal(_)
        | Message::Bye => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> MapFrame {
        MapFrame { width: 100, height: 70, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
    }

    /// A tile index from the wire far beyond the map has no cells (its
    /// first cell's column would overflow).
    #[test]
    fn a_tile_beyond_the_map_has_no_cells() {
        assert_eq!(frame().tile_size(1, 1), (36, 6));
        assert_eq!(frame().tile_size(1 << 26, 0), (0, 64));
        assert_eq!(frame().tile_size(0, u32::MAX), (64, 0));
    }

    #[test]
    fn frames_out_of_bounds_are_refused() {
        assert!(check_frame(&frame()).is_ok());
        let bad = [
            MapFrame { width: 0, ..frame() },
            MapFrame { height: 0, ..frame() },
            MapFrame { resolution_m: f64::NAN, ..frame() },
            MapFrame { resolution_m: 0.0, ..frame() },
            MapFrame { resolution_m: -0.2, ..frame() },
            MapFrame { resolution_m: f64::INFINITY, ..frame() },
            MapFrame { width: 4_000_000_000, height: 4_000_000_000, ..frame() },
            MapFrame { width: 10_000, height: 10_000, resolution_m: 0.2, ..frame() }, // 4 km²
            MapFrame { origin_x_m: f64::NAN, ..frame() },
            MapFrame { origin_y_m: 1e300, ..frame() },
        ];
        for f in bad {
            assert!(matches!(check_frame(&f), Err(Invalid::Frame(_))), "{f:?}");
        }
        // the built-in 1 km² campus (walls included) at 0.2 m is fine
        assert!(check_frame(&MapFrame { width: 5004, height: 5004, ..frame() }).is_ok());
        assert!(check_frame(&MapFrame { width: 5100, height: 5100, ..frame() }).is_err());
    }

    #[test]
    fn durations_never_panic() {
        assert_eq!(duration_s(f64::NAN), std::time::Duration::ZERO);
        assert_eq!(duration_s(-3.0), std::time::Duration::ZERO);
        assert_eq!(duration_s(f64::INFINITY).as_secs_f64(), MAX_DURATION_S);
        assert_eq!(duration_s(1.5).as_millis(), 1500);
    }

    #[test]
    fn non_finite_numbers_and_long_lists_are_refused() {
        let at = WireCell { row: 1, col: 1 };
        let pose = |yaw_rad: f64, path_m: f64| {
            Message::Pose(Pose { seq: 1, at, yaw_rad, path_m, mode: RobotMode::Idle, map_seq: 0 })
        };
        assert!(check(&pose(0.1, 2.0)).is_ok());
        assert_eq!(check(&pose(f64::NAN, 2.0)), Err(Invalid::Number("pose yaw")));
        assert_eq!(check(&pose(0.0, -1.0)), Err(Invalid::Number("pose path length")));
        let goal = Message::Goal(Goal {
            plan_id: 1,
            target: Some(at),
            room: None,
            alternatives: vec![],
            route: vec![at; MAX_ROUTE_CELLS + 1],
            expiry_ms: 0,
            plan: None,
        });
        assert!(matches!(check(&goal), Err(Invalid::TooLong { what: "goal route", .. })));
        let plan = |n: usize| {
            Message::Goal(Goal {
                plan_id: 1,
                target: Some(at),
                room: None,
                alternatives: vec![],
                route: vec![at],
                expiry_ms: 0,
                plan: Some(GoalPlan { viewpoint: at, targets: vec![at; n] }),
            })
        };
        assert!(check(&plan(MAX_PLAN_TARGETS)).is_ok());
        assert!(matches!(check(&plan(MAX_PLAN_TARGETS + 1)), Err(Invalid::TooLong { what: "plan targets", .. })));
        let name = Message::Hello(Hello { name: "x".repeat(MAX_TEXT_BYTES + 1), frame: frame(), at, map_seq: 0 });
        assert_eq!(check(&name).map_err(|e| e.cause()), Err("too_long"));
    }
}
