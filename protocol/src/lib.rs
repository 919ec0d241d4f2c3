//! p2x-protocol: the wire protocol's version and key-expression prefix.
//!
//! Messages, the postcard codec and the Zenoh / iceoryx2 / in-memory buses
//! arrive with the fleet issue; this crate fixes the names they will use.

/// Version every wire message will carry; peers with another version are refused.
pub const PROTOCOL_VERSION: u16 = 1;

/// Key expression of one robot's topic: `p2x/<fleet>/robot/<id>/<topic>`.
pub fn robot_key(fleet: &str, robot_id: &str, topic: &str) -> String {
    format!("p2x/{fleet}/robot/{robot_id}/{topic}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn keys_live_under_the_fleet_prefix() {
        assert_eq!(super::robot_key("lab", "r1", "map"), "p2x/lab/robot/r1/map");
    }
}
