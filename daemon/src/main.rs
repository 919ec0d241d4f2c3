//! `p2x`: the p2x command line (benchmark, exploration, and later the coordinator daemon).

mod bench_cmd;
mod explore_cmd;
mod progress;

use anyhow::Result;
use clap::{Parser, Subcommand};

/// p2x — multi-robot exploration with floor-plan prediction.
#[derive(Debug, Parser)]
#[command(name = "p2x", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Single-robot exploration of a generated building (or a world file), with a summary and a PNG.
    Explore(explore_cmd::ExploreArgs),
    /// Run strategies on every scene of a manifest and print per-size-class statistics.
    Bench(bench_cmd::BenchArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Command::Explore(args) => explore_cmd::run(args),
        Command::Bench(args) => bench_cmd::run(args),
    }
}
