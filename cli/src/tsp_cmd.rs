//! `p2x tsp`: solve a TSPLIB instance and print the tour length and time.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use p2x_core::tsp::tsplib::parse_tsplib;
use p2x_core::tsp::{solve_open_path, solve_tour, SolverOptions};

/// Arguments of `p2x tsp`.
#[derive(Debug, clap::Args)]
pub struct TspArgs {
    /// TSPLIB file (TSP or ATSP; EXPLICIT or EUC_2D).
    pub file: PathBuf,
    /// Solve the open path starting at node K (1-based, as in TSPLIB) instead of a closed tour.
    #[arg(long)]
    pub open_from: Option<usize>,
    /// Iterated-local-search kicks (plus `--kicks-per-node` × n²/100).
    #[arg(long, default_value_t = 20)]
    pub kicks: usize,
    /// Kicks per n²/100 (n nodes), so large instances get more: 20 takes
    /// about 0.8 s at 300 nodes on a 2-core dev machine (the planners use 5
    /// or fewer).
    #[arg(long, default_value_t = 20)]
    pub kicks_per_node: usize,
    /// Seed of the kicks.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Independent searches whose shared edges are fixed before a last
    /// search on the rest (1: one search; more: about 1.4 × the kicks of one).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub merge_runs: u16,
}

/// Solve and report.
pub fn run(args: &TspArgs) -> Result<()> {
    let text = std::fs::read_to_string(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let inst = parse_tsplib(&text).with_context(|| format!("{}", args.file.display()))?;
    let n = inst.costs.len();
    let opts = SolverOptions {
        kicks: args.kicks,
        kicks_per_node: args.kicks_per_node,
        seed: args.seed,
        merge_runs: usize::from(args.merge_runs),
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let sol = match args.open_from {
        Some(k) if k == 0 || k > n => bail!("--open-from {k} is not a node (1..={n})"),
        Some(k) => solve_open_path(&inst.costs, k - 1, &opts),
        None => solve_tour(&inst.costs, &opts),
    };
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let kind = if args.open_from.is_some() { "open path" } else { "tour" };
    println!(
        "{} ({} nodes, {}): {kind} length {} in {ms:.2} ms",
        inst.name,
        n,
        if inst.asymmetric { "ATSP" } else { "TSP" },
        sol.cost
    );
    Ok(())
}
