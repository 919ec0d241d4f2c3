//! `p2x fuzz`: hostile input at full speed against the real state machines.
//! Seeded structure-aware messages and byte-level mutations
//! ([`p2x_protocol::fuzz`]) go through the receive path (decode, bounds,
//! header-against-key check), then into a coordinator with registered robots
//! (its message handler, planning cycle and assignment), and onto the
//! downlink and status of a running simulated agent. Any panic fails the run.

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use p2x_agent::{run_agent, AgentConfig};
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::memory::MemoryBus;
use p2x_protocol::bus::Route;
use p2x_protocol::codec::{Counters, Origin};
use p2x_protocol::fuzz::{envelope, mutate, FuzzRng};
use p2x_protocol::msg::*;
use serde::Serialize;

use p2x_daemon::coord::{Coordinator, CoordinatorConfig, Event};

/// Arguments of `p2x fuzz`.
#[derive(Debug, clap::Args)]
pub struct FuzzArgs {
    /// Inputs to generate.
    #[arg(long, default_value_t = 1_000_000)]
    pub inputs: u64,
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// What a fuzz run saw.
#[derive(Debug, Default, Serialize)]
pub struct FuzzReport {
    /// Inputs fed.
    pub inputs: u64,
    /// Inputs the receive path accepted.
    pub accepted: u64,
    /// Inputs dropped, per cause.
    pub dropped: BTreeMap<String, u64>,
    /// Accepted inputs handled by the coordinator.
    pub coordinator_messages: u64,
    /// Coordinator handler errors (a bus failure; none expected).
    pub coordinator_errors: u64,
    /// Inputs sent to the agent.
    pub agent_messages: u64,
    /// Agent runs that ended, by how (restarted each time).
    pub agent_exits: BTreeMap<String, u64>,
    /// Panics anywhere: must be 0.
    pub panics: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Inputs per second.
    pub inputs_per_s: f64,
}

const ROBOTS: u32 = 4;

fn world() -> Result<Grid> {
    let mut rows = vec!["#".repeat(64)];
    for r in 1..63 {
        let wall = if r == 31 { "#".repeat(30) + ".." + &"#".repeat(30) } else { ".".repeat(62) };
        rows.push(format!("#{wall}#"));
    }
    rows.push("#".repeat(64));
    Grid::from_ascii(&rows.join("\n"), 0.2).context("the fuzz world")
}

fn frame() -> MapFrame {
    MapFrame { width: 64, height: 64, resolution_m: 0.2, origin_x_m: 0.0, origin_y_m: 0.0 }
}

/// Run the fuzzer.
pub fn run(args: &FuzzArgs) -> Result<()> {
    crate::shell_args::init_logging_at("error");
    let truth = world()?;
    let mut report = FuzzReport::default();
    let mut rng = FuzzRng::new(args.seed);
    let counters = Counters::default();
    // every tick plans (a cycle per tick), silence never ends a robot
    let cfg = CoordinatorConfig { silence_timeout_s: 1e6, cycle_every_s: 0.0, ..CoordinatorConfig::default() };
    let t0 = Instant::now();
    let mut coordinator = Coordinator::new(cfg, 1, t0);
    for id in 0..ROBOTS {
        let hello = Hello { name: format!("fuzz{id}"), frame: frame(), at: WireCell { row: 2, col: 2 }, map_seq: 0 };
        coordinator.step(Event::Message(Envelope::new(id, Message::Hello(hello))), t0)?;
    }
    let agent_bus = MemoryBus::new();
    let stop = AtomicBool::new(false);
    let progress_every = (args.inputs / 20).max(1);
    std::thread::scope(|s| -> Result<()> {
        let spawn_agent = || {
            s.spawn(|| {
                let cfg = AgentConfig { id: 1, solo_after_s: 0.5, give_up_after_s: 0.0, ..AgentConfig::default() };
                run_agent(&agent_bus, &cfg, &truth, CellPos::new(2, 2), &stop)
            })
        };
        let mut agent = spawn_agent();
        for i in 0..args.inputs {
            let e = envelope(&mut rng, ROBOTS);
            let key = if rng.chance(85) { e.robot } else { rng.below(u64::from(ROBOTS)) as u32 };
            let bytes = mutate(&mut rng, &e, ROBOTS);
            let now = t0 + Duration::from_micros(i * 50); // a fake clock: 20 000 messages a second
            let outcome = catch_unwind(AssertUnwindSafe(|| {
                let accepted = counters.accept(&bytes, Origin { robot: Some(key), kind: None });
                let handled = accepted.map(|e| coordinator.step(Event::Message(e), now).is_ok());
                if i % 1000 == 999 {
                    let _ = coordinator.step(Event::Tick, now);
                }
                handled
            }));
            match outcome {
                Err(_) => report.panics += 1,
                Ok(Ok(true)) => report.coordinator_messages += 1,
                Ok(Ok(false)) => report.coordinator_errors += 1,
                Ok(Err(_)) => {}
            }
            if rng.chance(10) {
                // onto the agent's own routes: its key names it, or another robot
                let route = if rng.chance(50) { Route::Status } else { Route::Downlink(1) };
                agent_bus.inject_raw(route, &bytes);
                report.agent_messages += 1;
            }
            if agent.is_finished() {
                let how = match agent.join() {
                    Err(_) => {
                        report.panics += 1;
                        "panicked".to_string()
                    }
                    Ok(Ok(r)) if r.finished => "finished (told so)".into(),
                    Ok(Ok(_)) => "stopped".into(),
                    Ok(Err(e)) => format!("error: {}", error_kind(&e)),
                };
                *report.agent_exits.entry(how).or_default() += 1;
                agent = spawn_agent();
            }
            if i % progress_every == progress_every - 1 {
                eprintln!(
                    "fuzz: {} / {} inputs, {} panics, {:.0} inputs/s",
                    i + 1,
                    args.inputs,
                    report.panics,
                    (i + 1) as f64 / t0.elapsed().as_secs_f64()
                );
            }
        }
        stop.store(true, Ordering::Relaxed);
        if agent.join().is_err() {
            report.panics += 1;
        }
        Ok(())
    })?;
    let c = counters.snapshot();
    report.inputs = args.inputs;
    report.accepted = c.received;
    report.dropped = c.by_cause().into_iter().map(|(cause, n)| (cause.to_string(), n)).collect();
    report.wall_s = t0.elapsed().as_secs_f64();
    report.inputs_per_s = args.inputs as f64 / report.wall_s.max(1e-9);
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if report.panics > 0 {
        bail!("{} panics in {} inputs (seed {})", report.panics, args.inputs, args.seed);
    }
    Ok(())
}

fn error_kind(e: &p2x_agent::AgentError) -> &'static str {
    use p2x_agent::AgentError::*;
    match e {
        Refused { .. } => "refused before registration",
        NoCoordinator(_) => "no coordinator",
        NoScan(_) => "no scan",
        Version(..) => "another version before registration",
        BadStart(..) => "bad start",
        Bus(_) => "bus",
        Runtime(_) => "runtime",
    }
}
