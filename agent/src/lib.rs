//! p2x-agent: one robot of the fleet (scans into a local grid, publishes
//! deltas, follows goals). Its runtime arrives with the fleet issue; today a
//! single simulated robot runs in-process through `p2x_sim::mission`.
