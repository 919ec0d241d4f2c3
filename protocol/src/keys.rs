//! Zenoh key expressions, all under `p2x/<fleet>/`:
//!
//! | key | direction | messages |
//! |---|---|---|
//! | `p2x/<fleet>/robot/<id>/hello` | robot → coordinator | `Hello` |
//! | `p2x/<fleet>/robot/<id>/map` | robot → coordinator | `MapTile` |
//! | `p2x/<fleet>/robot/<id>/pose` | robot → coordinator | `Pose` |
//! | `p2x/<fleet>/robot/<id>/feedback` | robot → coordinator | `Feedback` |
//! | `p2x/<fleet>/robot/<id>/bye` | robot → coordinator | `Bye` |
//! | `p2x/<fleet>/robot/<id>/goal` | coordinator → robot | `Goal` |
//! | `p2x/<fleet>/robot/<id>/control` | coordinator → robot | `Welcome`, `Refused`, `ResyncRequest`, `ResyncSince` |
//! | `p2x/<fleet>/coordinator/status` | coordinator → all | `CoordinatorStatus` |
//! | `p2x/<fleet>/robot/<id>/scan` | robot's sensor bridge → its agent | `Scan` |
//! | `p2x/<fleet>/alive/<id>` | liveliness token | robot presence |

use crate::bus::{Listen, Route};
use crate::msg::RobotId;

/// Message kinds a robot sends.
pub const UPLINK_KINDS: [&str; 5] = ["hello", "map", "pose", "feedback", "bye"];
/// Message kinds the coordinator sends to one robot.
pub const DOWNLINK_KINDS: [&str; 2] = ["goal", "control"];

/// Key of one robot's topic: `p2x/<fleet>/robot/<id>/<topic>`.
pub fn robot_key(fleet: &str, robot: RobotId, topic: &str) -> String {
    format!("p2x/{fleet}/robot/{robot}/{topic}")
}

/// Key a message of `kind` takes on `route`.
pub fn route_key(fleet: &str, route: Route, kind: &str) -> String {
    match route {
        Route::Uplink(id) | Route::Downlink(id) | Route::Sensor(id) => robot_key(fleet, id, kind),
        Route::Status => format!("p2x/{fleet}/coordinator/status"),
    }
}

/// Keys to subscribe to for `what`.
pub fn listen_keys(fleet: &str, what: Listen) -> Vec<String> {
    match what {
        Listen::Uplinks => UPLINK_KINDS.iter().map(|k| format!("p2x/{fleet}/robot/*/{k}")).collect(),
        Listen::Uplink(id) => UPLINK_KINDS.iter().map(|k| robot_key(fleet, id, k)).collect(),
        Listen::Downlink(id) => DOWNLINK_KINDS.iter().map(|k| robot_key(fleet, id, k)).collect(),
        Listen::Status => vec![format!("p2x/{fleet}/coordinator/status")],
        Listen::Sensor(id) => vec![robot_key(fleet, id, "scan")],
    }
}

/// The robot and message kind a key names: `(id, kind)` for
/// `p2x/<fleet>/robot/<id>/<kind>`, `(0, "status")` for the status key;
/// `None` for anything else.
pub fn origin_of<'k>(fleet: &str, key: &'k str) -> Option<(RobotId, &'k str)> {
    let rest = key.strip_prefix("p2x/")?.strip_prefix(fleet)?.strip_prefix('/')?;
    if rest == "coordinator/status" {
        return Some((0, "status"));
    }
    let (id, kind) = rest.strip_prefix("robot/")?.split_once('/')?;
    let id: RobotId = id.parse().ok().filter(|_| id.bytes().all(|b| b.is_ascii_digit()))?;
    (!kind.contains('/')).then_some((id, kind))
}

/// Prefix of presence tokens: `p2x/<fleet>/alive/`.
pub fn alive_prefix(fleet: &str) -> String {
    format!("p2x/{fleet}/alive/")
}

/// Presence token of robot `id`.
pub fn alive(fleet: &str, id: RobotId) -> String {
    format!("{}{id}", alive_prefix(fleet))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_live_under_the_fleet_prefix() {
        assert_eq!(robot_key("lab", 1, "map"), "p2x/lab/robot/1/map");
        assert_eq!(route_key("lab", Route::Status, "status"), "p2x/lab/coordinator/status");
        assert_eq!(route_key("lab", Route::Downlink(3), "goal"), "p2x/lab/robot/3/goal");
        assert_eq!(listen_keys("lab", Listen::Uplinks).len(), 5);
        let one = listen_keys("lab", Listen::Uplink(7));
        assert_eq!(one.len(), 5);
        assert!(one
            .iter()
            .all(|k| origin_of("lab", k).is_some_and(|(id, kind)| id == 7 && UPLINK_KINDS.contains(&kind))));
        assert!(Listen::Uplink(7).hears(Route::Uplink(7)) && !Listen::Uplink(7).hears(Route::Uplink(8)));
        assert!(!Listen::Uplink(7).hears(Route::Downlink(7)));
        assert_eq!(alive("lab", 4), "p2x/lab/alive/4");
        assert_eq!(origin_of("lab", "p2x/lab/robot/12/map"), Some((12, "map")));
        assert_eq!(origin_of("lab", "p2x/lab/coordinator/status"), Some((0, "status")));
        for bad in ["p2x/lab/robot/x/map", "p2x/lab/robot/+1/map", "p2x/other/robot/1/map", "p2x/lab/robot/1/a/b"] {
            assert_eq!(origin_of("lab", bad), None, "{bad}");
        }
    }
}
