//! The agent loop, a tokio task: one `select!` over its inboxes (downlink,
//! status, sensor) and a pause timer wakes it, and it drains the inboxes
//! into the agent's state machine ([`crate::machine::Agent`]), which moves
//! one cell per step (paced by `step_hz`), scans after every move, flushes
//! changed tiles (and its pose) at `publish_hz` and always before feedback,
//! so the coordinator plans on what the robot has seen.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use p2x_core::fleet::PlanParams;
use p2x_core::{CellPos, Grid};
use p2x_protocol::bus::inbox::next_of;
use p2x_protocol::bus::{Bus, BusError, Inbox, Listen, Route};
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;
use p2x_sim::lidar::LidarConfig;
use p2x_sim::mission::blank_like;

use crate::machine::{integrate, Agent, AgentEvent};

/// Agent settings.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    /// Robot id (unique in the fleet).
    pub id: RobotId,
    /// Name shown by the coordinator.
    pub name: String,
    /// The simulated sensor.
    pub lidar: LidarConfig,
    /// Moves per second (0 = as fast as possible).
    pub step_hz: f64,
    /// Tile and pose publications per second.
    pub publish_hz: f64,
    /// Explore alone after this long without a word from the coordinator (s).
    pub solo_after_s: f64,
    /// Repeat `Hello` this often until welcomed (s).
    pub hello_every_s: f64,
    /// Give up after this long without ever being welcomed (s); 0 = never.
    pub give_up_after_s: f64,
    /// Planning settings of solo exploration.
    pub plan: PlanParams,
}

impl Default for AgentConfig {
    fn default() -> Self {
        Self {
            id: 1,
            name: "robot".into(),
            lidar: LidarConfig::default(),
            step_hz: 0.0,
            publish_hz: 10.0,
            solo_after_s: 3.0,
            hello_every_s: 0.25,
            give_up_after_s: 30.0,
            plan: PlanParams::default(),
        }
    }
}

/// Why an agent stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// The coordinator refused the robot.
    #[error("the coordinator refused robot {id}: {reason}")]
    Refused {
        /// Robot id.
        id: RobotId,
        /// Its reason.
        reason: String,
    },
    /// Nobody answered.
    #[error("no coordinator answered robot {0}'s hello")]
    NoCoordinator(RobotId),
    /// The robot's bridge sent no usable scan.
    #[error("no scan arrived from robot {0}'s sensor bridge")]
    NoScan(RobotId),
    /// The coordinator speaks another protocol version.
    #[error("the coordinator speaks protocol version {0}, this agent speaks {1}")]
    Version(u16, u16),
    /// The start is not a free cell.
    #[error("start ({0}, {1}) is not a free cell of the world")]
    BadStart(u32, u32),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The agent's tokio runtime could not start.
    #[error("starting the agent's tokio runtime: {0}")]
    Runtime(std::io::Error),
}

/// What the agent did.
#[derive(Debug, Clone)]
pub struct AgentReport {
    /// Cells it occupied, in order.
    pub path: Vec<CellPos>,
    /// Path length (m).
    pub path_m: f64,
    /// Coordinator goals followed.
    pub goals: usize,
    /// Goals it chose alone.
    pub solo_goals: usize,
    /// Map tile messages sent.
    pub tiles_sent: u64,
    /// Its final local map.
    pub map: Grid,
    /// Whether the coordinator declared exploration finished.
    pub finished: bool,
}

/// Where an agent's observations come from.
pub enum Sensing<'a> {
    /// The simulator: a LiDAR on the ground truth; the agent drives the robot
    /// along its goals' routes, one cell per step.
    Simulated {
        /// Ground truth.
        truth: &'a Grid,
        /// Start cell.
        start: CellPos,
    },
    /// A real robot (or a simulator bridge) publishing [`Scan`]s on its
    /// sensor route; the robot drives itself along the goals' routes (it
    /// reads them from its downlink) and the agent maps, publishes and
    /// reports. `frame` is a grid of the fleet's frame (its cells are ignored).
    Bridge {
        /// The map frame.
        frame: &'a Grid,
    },
}

/// Run one simulated robot on `truth` from `start` until the coordinator
/// declares exploration finished or `shutdown` is set.
pub fn run_agent(
    bus: &dyn Bus,
    config: &AgentConfig,
    truth: &Grid,
    start: CellPos,
    shutdown: &AtomicBool,
) -> Result<AgentReport, AgentError> {
    run_with(bus, config, Sensing::Simulated { truth, start }, shutdown)
}

/// Run an agent with the given sensing until the coordinator declares
/// exploration finished or `shutdown` is set: the bus into
/// [`Agent::step`], its messages out. Builds its own tokio runtime (one
/// worker); call it from outside any runtime.
pub fn run_with(
    bus: &dyn Bus,
    config: &AgentConfig,
    sensing: Sensing<'_>,
    shutdown: &AtomicBool,
) -> Result<AgentReport, AgentError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("p2x-agent")
        .enable_all()
        .build()
        .map_err(AgentError::Runtime)?;
    runtime.block_on(run_async(bus, config, sensing, shutdown))
}

/// The longest the loop sleeps without a message or a due tick: how soon
/// it sees `shutdown`.
const MAX_PAUSE: Duration = Duration::from_millis(50);

/// What woke the loop.
enum Woke {
    Status(Envelope),
    Downlink(Envelope),
    Scan(Envelope),
    Timer,
}

async fn run_async(
    bus: &dyn Bus,
    config: &AgentConfig,
    sensing: Sensing<'_>,
    shutdown: &AtomicBool,
) -> Result<AgentReport, AgentError> {
    let id = config.id;
    let downlink = bus.listen(Listen::Downlink(id))?;
    let status = bus.listen(Listen::Status)?;
    let scans = match &sensing {
        Sensing::Bridge { .. } => Some(bus.listen(Listen::Sensor(id))?),
        Sensing::Simulated { .. } => None,
    };
    let _presence = bus.announce(id)?;
    let mut agent = match sensing {
        Sensing::Simulated { truth, start } => Agent::simulated(config, truth, start, Instant::now())?,
        Sensing::Bridge { frame } => {
            let mut map = blank_like(frame);
            let at = first_scan(scans.as_ref(), &mut map, config, shutdown).await?;
            Agent::bridged(config, map, at, Instant::now())
        }
    };
    let send = |messages: &[Envelope]| messages.iter().try_for_each(|e| bus.send(Route::Uplink(id), e));
    let mut woke = Woke::Timer;
    while !shutdown.load(Ordering::Relaxed) && !agent.is_done() {
        let (mut first_status, mut first_downlink, mut first_scan) = (None, None, None);
        match woke {
            Woke::Status(e) => first_status = Some(e),
            Woke::Downlink(e) => first_downlink = Some(e),
            Woke::Scan(e) => first_scan = Some(e),
            Woke::Timer => {}
        }
        let mut events: Vec<AgentEvent> =
            first_status.into_iter().chain(status.drain()).map(AgentEvent::Status).collect();
        events.extend(first_downlink.into_iter().chain(downlink.drain()).map(AgentEvent::Downlink));
        if let Some(&(_, v)) = bus.take_version_mismatches().first() {
            events.push(AgentEvent::VersionMismatch(v));
        }
        let scanned = first_scan.into_iter().chain(scans.iter().flat_map(|i| i.drain()));
        events.extend(scanned.filter_map(|e| match e.message {
            Message::Scan(scan) => Some(AgentEvent::Scan(scan)),
            _ => None,
        }));
        events.push(AgentEvent::Tick);
        let now = Instant::now();
        let mut moved = false;
        for event in events {
            let out = agent.step(event, now)?;
            moved |= out.moved;
            send(&out.send)?;
        }
        if moved {
            woke = Woke::Timer;
            tokio::task::yield_now().await;
            continue;
        }
        // asleep until the agent has something to do or a message comes
        // (at most MAX_PAUSE, to see `shutdown`)
        let pause = agent.next_due(now).saturating_duration_since(Instant::now()).min(MAX_PAUSE);
        woke = tokio::select! {
            Some(e) = status.next() => Woke::Status(e),
            Some(e) = downlink.next() => Woke::Downlink(e),
            Some(e) = next_of(scans.as_ref()) => Woke::Scan(e),
            () = tokio::time::sleep(pause) => Woke::Timer,
        };
    }
    let (last, report) = agent.finish();
    let bye = last.len().saturating_sub(1);
    send(&last[..bye])?;
    let _ = send(&last[bye..]); // the bye is best effort: the liveliness token says it too
    Ok(report)
}

/// Wait for the bridge's first scan (the robot's start).
async fn first_scan(
    inbox: Option<&Inbox>,
    map: &mut Grid,
    config: &AgentConfig,
    shutdown: &AtomicBool,
) -> Result<CellPos, AgentError> {
    let t0 = Instant::now();
    while !shutdown.load(Ordering::Relaxed) {
        if config.give_up_after_s > 0.0 && t0.elapsed() > duration_s(config.give_up_after_s) {
            break;
        }
        let next = tokio::time::timeout(Duration::from_millis(50), next_of(inbox)).await;
        let Ok(Some(e)) = next else { continue };
        if let Message::Scan(scan) = e.message {
            if let Some(cell) = integrate(map, &scan) {
                return Ok(cell);
            }
            tracing::warn!("robot {}: scan pose ({:.2}, {:.2}) m is outside the map", config.id, scan.x_m, scan.y_m);
        }
    }
    Err(AgentError::NoScan(config.id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_protocol::bus::memory::MemoryBus;

    #[test]
    fn a_coordinator_of_another_protocol_version_is_a_clear_error() {
        let truth = Grid::from_ascii("#####\n#...#\n#####", 0.2).unwrap();
        let bus = MemoryBus::new();
        let stop = AtomicBool::new(false);
        let err = std::thread::scope(|s| {
            let agent = s.spawn(|| run_agent(&bus, &AgentConfig::default(), &truth, CellPos::new(1, 2), &stop));
            let mut newer = Envelope::new(1, Message::Bye);
            newer.version = p2x_protocol::PROTOCOL_VERSION + 1;
            let bytes = p2x_protocol::codec::encode(&newer).unwrap();
            let t0 = Instant::now();
            while !agent.is_finished() && t0.elapsed() < Duration::from_secs(5) {
                bus.inject_raw(Route::Downlink(1), &bytes);
                std::thread::sleep(Duration::from_millis(20));
            }
            stop.store(true, Ordering::Relaxed);
            agent.join().unwrap().unwrap_err()
        });
        assert!(matches!(err, AgentError::Version(v, _) if v == p2x_protocol::PROTOCOL_VERSION + 1), "{err}");
        assert!(err.to_string().contains("protocol version"));
    }

    #[test]
    fn a_start_inside_a_wall_is_refused() {
        let truth = Grid::from_ascii("###\n#.#\n###", 0.2).unwrap();
        let bus = MemoryBus::new();
        let r = run_agent(&bus, &AgentConfig::default(), &truth, CellPos::new(0, 0), &AtomicBool::new(false));
        assert!(matches!(r, Err(AgentError::BadStart(0, 0))));
    }
}
