//! `p2x`: the p2x command line (benchmark, exploration, and later the coordinator daemon).

mod agent_cmd;
mod bench_cmd;
mod bench_cycle_cmd;
mod bounds;
mod certs_cmd;
mod chaos_cmd;
mod daemon_cmd;
mod dataset_cmd;
mod explore_cmd;
mod fleet_cmd;
mod flood;
mod fuzz_cmd;
mod live_args;
mod loadtest_cmd;
mod model_args;
mod planning_args;
mod predict_cmd;
mod progress;
mod report;
mod router_cmd;
mod segment_cmd;
mod shell_args;
mod shm_ring;
mod transport_bench_cmd;
mod tsp_cmd;

use std::fmt::Write as _;

use anyhow::Result;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// p2x — multi-robot exploration with floor-plan prediction.
#[derive(Debug, Parser)]
#[command(name = "p2x", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: daemon + N simulated agents as processes explore a generated building (or a world file).
    Explore(explore_cmd::ExploreArgs),
    /// The coordinator daemon: registry, merged map, planning cycle, goals.
    Daemon(daemon_cmd::DaemonArgs),
    /// One robot: simulated LiDAR into a local grid, tiles out, goals in.
    Agent(agent_cmd::AgentArgs),
    /// Run strategies on every scene of a manifest and print per-size-class statistics.
    Bench(bench_cmd::BenchArgs),
    /// Segment a map into rooms and doors; draw them with the room graph.
    Segment(segment_cmd::SegmentArgs),
    /// Solve a TSPLIB instance (tour, or open path with --open-from) and print length and time.
    Tsp(tsp_cmd::TspArgs),
    /// Score room segmentation on the IPA maps against their ground truth.
    SegmentEval(segment_cmd::SegEvalArgs),
    /// Load test: N simulated agents against one daemon; rates, latencies, losses, CPU, memory.
    Loadtest(loadtest_cmd::LoadtestArgs),
    /// Transport benchmark: a 1 MiB map message between two processes over iceoryx2, Zenoh and raw Zenoh.
    BenchTransport(transport_bench_cmd::TransportBenchArgs),
    /// FPUNet training set: windows of partial maps and their floor plans from every source, along several strategies' routes.
    Dataset(dataset_cmd::DatasetArgs),
    /// Wall prediction scores (paper Table I) of an FPUNet model on a `p2x dataset` split.
    PredictEval(predict_cmd::PredictEvalArgs),
    /// Predict the floor plan of a partial map: observed | predicted | predicted rooms.
    Predict(predict_cmd::PredictArgs),
    /// Inference benchmark: windows per second at batch 1 and 16 on the chosen backend.
    BenchPredict(predict_cmd::BenchPredictArgs),
    /// A fleet's CA, robot and coordinator certificates, and mutual-TLS Zenoh configs with access control.
    Certs(certs_cmd::CertsArgs),
    /// Seeded fault injection over a whole Zenoh mission: kills, restarts, pauses and a hostile peer; a JSON report.
    Chaos(chaos_cmd::ChaosArgs),
    /// A plain Zenoh router for robots and the daemon to connect to (where `zenohd` is not installed).
    Router(router_cmd::RouterArgs),
    /// Fuzz the receive path, the coordinator and an agent with seeded hostile input; fails on any panic.
    Fuzz(fuzz_cmd::FuzzArgs),
    /// Fleet gain: makespan of 1, 2, 4… robots on the largest scenes of a manifest.
    FleetBench(fleet_cmd::FleetBenchArgs),
    /// The coordinator's planning cycle without the network: stage times (p50, p99) over a scripted mission.
    BenchCycle(bench_cycle_cmd::BenchCycleArgs),
}

/// The commands as `p2x --help` lists them, by what they are for (their
/// names stay flat: scripts call `p2x daemon`, not `p2x fleet daemon`).
const GROUPS: &[(&str, &[&str])] = &[
    ("Fleet", &["explore", "daemon", "agent", "router", "certs"]),
    ("Evaluation", &["bench", "fleet-bench", "predict-eval", "predict", "dataset", "segment", "segment-eval", "tsp"]),
    ("Performance and robustness", &["bench-cycle", "bench-predict", "bench-transport", "loadtest", "chaos", "fuzz"]),
];

/// The command line, its help listing the commands by group.
fn command() -> clap::Command {
    let cmd = Cli::command();
    let mut groups = String::new();
    for (title, names) in GROUPS {
        let _ = writeln!(groups, "{title}:");
        for name in *names {
            let about =
                cmd.find_subcommand(name).and_then(|c| c.get_about()).map(|a| a.to_string()).unwrap_or_default();
            let _ = writeln!(groups, "  {name:<16} {about}");
        }
        groups.push('\n');
    }
    cmd.help_template(format!(
        "{{about-with-newline}}\n{{usage-heading}} {{usage}}\n\n{groups}Options:\n{{options}}\n\nSee `p2x COMMAND --help` for a command's arguments."
    ))
}

/// The machine's cores (1 when they cannot be told).
fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Threads of one kind (path-cost searches, inference sessions): `flag`,
/// or by default the cores (at most 4) shared by `workers` workers of the
/// command itself.
fn shared_cores(flag: Option<usize>, workers: usize) -> usize {
    flag.unwrap_or_else(|| (cores() / workers.max(1)).clamp(1, 4))
}

/// The mission settings both commands share, with their arguments checked.
fn mission_config(seed: u64, robot_radius_m: f64) -> Result<p2x_sim::mission::MissionConfig> {
    if !(robot_radius_m.is_finite() && robot_radius_m >= 0.0) {
        anyhow::bail!("--robot-radius must be a non-negative number of metres, got {robot_radius_m}");
    }
    Ok(p2x_sim::mission::MissionConfig { seed, robot_radius_m, ..Default::default() })
}

fn main() -> Result<()> {
    let cli = Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit());
    match &cli.command {
        Command::Explore(args) => explore_cmd::run(args),
        Command::Daemon(args) => daemon_cmd::run(args),
        Command::Agent(args) => agent_cmd::run(args),
        Command::Bench(args) => bench_cmd::run(args),
        Command::Segment(args) => segment_cmd::run_segment(args),
        Command::SegmentEval(args) => segment_cmd::run(args),
        Command::Tsp(args) => tsp_cmd::run(args),
        Command::FleetBench(args) => fleet_cmd::run(args),
        Command::BenchCycle(args) => bench_cycle_cmd::run(args),
        Command::Fuzz(args) => fuzz_cmd::run(args),
        Command::Certs(args) => certs_cmd::run(args),
        Command::Chaos(args) => chaos_cmd::run(args),
        Command::Router(args) => router_cmd::run(args),
        Command::Dataset(args) => dataset_cmd::run(args),
        Command::Loadtest(args) => loadtest_cmd::run(args),
        Command::BenchTransport(args) => transport_bench_cmd::run(args),
        Command::PredictEval(args) => predict_cmd::eval(args),
        Command::Predict(args) => predict_cmd::predict(args),
        Command::BenchPredict(args) => predict_cmd::bench(args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_is_listed_in_exactly_one_group() {
        let listed: Vec<&str> = GROUPS.iter().flat_map(|(_, names)| names.iter().copied()).collect();
        let commands: Vec<String> = Cli::command().get_subcommands().map(|c| c.get_name().to_string()).collect();
        for c in &commands {
            assert_eq!(listed.iter().filter(|&&n| n == c).count(), 1, "`{c}` is not listed once in GROUPS");
        }
        assert_eq!(listed.len(), commands.len(), "GROUPS names a command that does not exist: {listed:?}");
        let help = command().render_help().to_string();
        assert!(help.contains("Evaluation:\n  bench ") && help.contains("  daemon "), "{help}");
    }
}
