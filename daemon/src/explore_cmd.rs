//! `p2x explore`: the main job — one robot explores a built-in generated
//! building (or a world file) and the run is summarised and rendered.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use p2x_sim::bench::{random_start, StrategyKind};
use p2x_sim::generate::{generate_building, BuildingParams};
use p2x_sim::mission::run_mission;
use p2x_sim::oracle::{run_oracle, OracleConfig};
use p2x_sim::render::render_run;
use p2x_sim::world::World;

/// Arguments of `p2x explore`.
#[derive(Debug, clap::Args)]
pub struct ExploreArgs {
    /// Explore this world file instead of a generated building.
    #[arg(long)]
    pub world: Option<PathBuf>,
    /// Generated building preset: small-office, office, campus.
    #[arg(long, default_value = "office")]
    pub building: String,
    /// Seed for the building, its clutter and the start.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Strategy: nearest, nbv, tsp, p2-observed (or oracle, evaluation only).
    #[arg(long, default_value = "tsp")]
    pub strategy: String,
    /// Room-order weight λ of p2-observed (paper: 0.08).
    #[arg(long, default_value_t = 0.08)]
    pub lambda: f64,
    /// Grid resolution (m/cell).
    #[arg(long, default_value_t = 0.2)]
    pub resolution: f64,
    /// Start as ROW,COL in the world's own pixels (default: seeded random).
    #[arg(long)]
    pub start: Option<String>,
    /// Robot radius (m) by which obstacles are grown for planning (0 as in the paper).
    #[arg(long, default_value_t = 0.0)]
    pub robot_radius: f64,
    /// Output picture.
    #[arg(long, default_value = "explore.png")]
    pub out: PathBuf,
}

/// Run the exploration.
pub fn run(args: &ExploreArgs) -> Result<()> {
    let kind = StrategyKind::parse(&args.strategy)?;
    let world = match &args.world {
        Some(path) => p2x_sim::load_world(path, args.resolution, None)?,
        None => {
            let mut params = BuildingParams::preset(&args.building).with_context(|| {
                format!("unknown building preset `{}` (small-office, office, campus)", args.building)
            })?;
            params.resolution_m = args.resolution;
            let grid = generate_building(&params, args.seed);
            World::from_grid(format!("{}-seed{}", args.building, args.seed), grid)
        }
    };
    let start = match &args.start {
        Some(text) => {
            let (r, c) = text.split_once(',').context("--start must be ROW,COL")?;
            let (r, c): (f64, f64) = (r.trim().parse()?, c.trim().parse()?);
            let cell = world.native_to_cell(r, c).with_context(|| format!("start {r},{c} is outside the map"))?;
            if world.grid.get(cell) != Some(p2x_core::Cell::Free) {
                bail!("start {r},{c} is not a free cell");
            }
            cell
        }
        None => random_start(&world, args.seed).context("the world has no free cell")?,
    };
    let res = world.grid.resolution_m();
    eprintln!(
        "exploring {} ({}x{} cells at {res} m) from cell ({}, {}) with {}",
        world.name,
        world.grid.width(),
        world.grid.height(),
        start.row,
        start.col,
        kind.label()
    );
    let config = crate::mission_config(args.seed, args.robot_radius)?;
    let result = match kind.make(args.lambda) {
        Some(mut strategy) => run_mission(&world.grid, start, strategy.as_mut(), &config, &mut |p| {
            if p.decisions % 20 == 0 {
                eprintln!(
                    "  decision {:>4}: path {:>8.1} m, explored {:>5.1} % of the reachable free area",
                    p.decisions,
                    p.path_length_m,
                    (100.0 * p.known_free_cells as f64 / p.reachable_cells.max(1) as f64).min(100.0)
                );
            }
        }),
        None => run_oracle(&world.grid, start, &OracleConfig::default()),
    };
    render_run(&world.grid, &result.observed, &result.path, &args.out)?;
    println!("world            {}", world.name);
    println!("strategy         {}", kind.label());
    println!("outcome          {:?}", result.outcome);
    println!("path length      {:.1} m", result.path_length_m);
    println!(
        "coverage         {:.2} % of {:.0} m² reachable free area",
        100.0 * result.coverage,
        result.reachable_free_m2
    );
    println!("decisions        {}", result.decisions);
    println!("planning         median {:.2} ms, max {:.2} ms", result.plan_median_s() * 1e3, result.plan_max_s() * 1e3);
    println!("wall time        {:.2} s", result.wall_s);
    println!("picture          {}", args.out.display());
    Ok(())
}
