//! The coordinator's run loop: events from the bus, timers, status and the end.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use p2x_protocol::bus::{Bus, Listen, Presence, Route};
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;

use super::{ms, Coordinator, CoordinatorConfig, CoordinatorReport};

/// Run the coordinator on `bus` until exploration is finished (when so
/// configured), `shutdown` is set, or the runtime limit passes;
/// `on_status` sees every status published.
pub fn run_coordinator(
    bus: &dyn Bus,
    config: CoordinatorConfig,
    shutdown: &AtomicBool,
    on_status: &mut dyn FnMut(&CoordinatorStatus),
) -> Result<CoordinatorReport> {
    let instance = p2x_core::rng::mix_seed(&[std::process::id() as u64, now_ns()]);
    let inbox = bus.listen(Listen::Uplinks)?;
    let presence = bus.presence()?;
    let t0 = Instant::now();
    let cycle_every = duration_s(config.cycle_every_s);
    let status_every = duration_s(config.status_every_s);
    let silence = duration_s(config.silence_timeout_s);
    let max_runtime = config.max_runtime_s;
    let exit_when_finished = config.exit_when_finished;
    let state_dir = config.state_dir.clone();
    let mut c = Coordinator::new(config, instance);
    if let Some(dir) = &state_dir {
        c.load_state(dir, t0)?;
    }
    let beat = Heartbeat::default();
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        s.spawn(|| beat.run(bus, status_every, &done));
        let r = drive(
            bus,
            &mut c,
            &inbox,
            presence.as_ref(),
            &beat,
            shutdown,
            on_status,
            t0,
            cycle_every,
            status_every,
            silence,
            max_runtime,
            exit_when_finished,
        );
        done.store(true, Ordering::Relaxed);
        r
    })?;
    // what already arrived is merged and counted, not dropped with the process
    let now = Instant::now();
    while let Ok(e) = inbox.recv_timeout(Duration::from_millis(50)) {
        c.handle(bus, e, now)?;
    }
    if let Some(dir) = &state_dir {
        c.save_state(dir).with_context(|| format!("saving the state to {}", dir.display()))?;
    }
    Ok(c.finish_report(t0.elapsed(), bus))
}

/// The last status published, sent again by a thread of its own whenever
/// the loop has been silent for longer than the status period (a planning
/// cycle on a huge map): robots keep hearing the coordinator and stay
/// registered, and liveness never waits for planning.
#[derive(Default)]
struct Heartbeat {
    last: std::sync::Mutex<Option<(Instant, CoordinatorStatus)>>,
}

impl Heartbeat {
    fn published(&self, s: &CoordinatorStatus) {
        if let Ok(mut last) = self.last.lock() {
            *last = Some((Instant::now(), s.clone()));
        }
    }
    fn run(&self, bus: &dyn Bus, every: Duration, done: &AtomicBool) {
        let every = every.max(Duration::from_millis(50));
        while !done.load(Ordering::Relaxed) {
            std::thread::sleep(every / 4);
            let due = self.last.lock().ok().and_then(|mut last| match last.as_mut() {
                Some((at, s)) if at.elapsed() > every + every / 2 => {
                    *at = Instant::now();
                    Some(s.clone())
                }
                _ => None,
            });
            if let Some(s) = due {
                let _ = bus.send(Route::Status, &Envelope::new(0, Message::Status(s)));
            }
        }
    }
}

/// The loop: events, timers, status, until the end.
#[allow(clippy::too_many_arguments)]
fn drive(
    bus: &dyn Bus,
    c: &mut Coordinator,
    inbox: &p2x_protocol::bus::Inbox,
    presence: Option<&std::sync::mpsc::Receiver<Presence>>,
    beat: &Heartbeat,
    shutdown: &AtomicBool,
    on_status: &mut dyn FnMut(&CoordinatorStatus),
    t0: Instant,
    cycle_every: Duration,
    status_every: Duration,
    silence: Duration,
    max_runtime: f64,
    exit_when_finished: bool,
) -> Result<()> {
    let instance = c.instance;
    let (mut last_cycle, mut last_status, mut last_save) = (t0, t0, t0);
    let save_every = duration_s(c.config.snapshot_every_s);
    let mut cycle_ms = 0.0;
    let mut finished_at: Option<Instant> = None;
    while !shutdown.load(Ordering::Relaxed) {
        let now = Instant::now();
        if max_runtime > 0.0 && now - t0 > duration_s(max_runtime) {
            break;
        }
        match inbox.recv_timeout(Duration::from_millis(5)) {
            Ok(e) => {
                let now = Instant::now();
                c.handle(bus, e, now)?;
                while let Ok(e) = inbox.try_recv() {
                    c.handle(bus, e, now)?;
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => anyhow::bail!("the {} bus closed", bus.name()),
        }
        let now = Instant::now();
        for (id, version) in bus.take_version_mismatches() {
            if c.refused.get(&id).is_none_or(|t| now - *t > Duration::from_secs(1)) {
                c.refused.insert(id, now);
                let reason = format!(
                    "robot {id} speaks protocol version {version}, this coordinator speaks {}",
                    p2x_protocol::PROTOCOL_VERSION
                );
                tracing::error!("refused: {reason}");
                bus.send(Route::Downlink(id), &Envelope::new(id, Message::Refused(Refused { reason })))?;
            }
        }
        if let Some(p) = presence {
            while let Ok(ev) = p.try_recv() {
                if let Presence::Left(id) = ev {
                    c.leave(id, "liveliness token gone");
                }
            }
        }
        let silent: Vec<RobotId> = c.robots.values().filter(|r| now - r.last_heard > silence).map(|r| r.id).collect();
        for id in silent {
            c.leave(id, "silent");
        }
        c.resync_stale(bus, now)?;
        if now - last_cycle >= cycle_every {
            last_cycle = now;
            let t = Instant::now();
            c.last_stages = c.cycle(bus);
            let ta = Instant::now();
            c.assign(bus, now)?;
            c.last_stages.push(StageTime { stage: "assignment".into(), ms: ms(ta.elapsed()) });
            cycle_ms = ms(t.elapsed());
            c.report.cycles += 1;
            c.report.cycle_ms.push(cycle_ms);
        } else {
            c.assign(bus, now)?;
        }
        if c.finished && finished_at.is_none() {
            finished_at = Some(now);
        }
        if let Some(dir) = c.config.state_dir.as_ref().filter(|_| now - last_save >= save_every) {
            last_save = now;
            if let Err(e) = c.save_state(dir) {
                c.log.warn("state", || format!("could not save the state: {e:#}"));
            }
        }
        if now - last_status >= status_every || finished_at == Some(now) {
            last_status = now;
            let s = c.status(cycle_ms);
            on_status(&s);
            beat.published(&s);
            bus.send(Route::Status, &Envelope::new(0, Message::Status(s)))?;
            if c.finished {
                // the end, repeated until every robot has said bye
                for id in c.robots.keys().copied().collect::<Vec<_>>() {
                    let done = Goal {
                        plan_id: 0,
                        target: None,
                        room: None,
                        alternatives: vec![],
                        route: vec![],
                        expiry_ms: 0,
                    };
                    bus.send(Route::Downlink(id), &Envelope::new(id, Message::Goal(done)))?;
                }
            }
        }
        // linger until every robot said bye (at most 3 s)
        let lingered = finished_at.map(|t| now - t);
        if exit_when_finished
            && lingered
                .is_some_and(|d| (c.robots.is_empty() && d > Duration::from_millis(200)) || d > Duration::from_secs(3))
        {
            break;
        }
    }
    if !c.finished {
        // a signal or the runtime limit: the robots go on alone and join the next coordinator
        tracing::warn!("coordinator stopping before exploration finished; telling the robots");
        let _ = bus.send(Route::Status, &Envelope::new(0, Message::Stopping(Stopping { coordinator: instance })));
    }
    Ok(())
}

fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use p2x_protocol::bus::memory::MemoryBus;

    #[test]
    fn the_heartbeat_speaks_while_the_loop_is_busy_and_only_then() {
        let bus = MemoryBus::new();
        let heard = bus.listen(Listen::Status).unwrap();
        let (beat, done) = (Heartbeat::default(), AtomicBool::new(false));
        let every = Duration::from_millis(100);
        let s = CoordinatorStatus {
            coordinator: 3,
            cycles: 0,
            cycle_ms: 0.0,
            stages: vec![],
            robots: vec![],
            known_cells: 0,
            free_cells: 0,
            frontiers: 0,
            open_rooms: 0,
            finished: false,
        };
        std::thread::scope(|sc| {
            sc.spawn(|| beat.run(&bus, every, &done));
            // the loop publishes on time: the heartbeat stays quiet
            for _ in 0..6 {
                beat.published(&s);
                std::thread::sleep(every / 2);
            }
            assert!(heard.try_recv().is_err(), "the heartbeat spoke over a live loop");
            // the loop blocks for a second (a long planning cycle): statuses keep coming
            std::thread::sleep(Duration::from_secs(1));
            done.store(true, Ordering::Relaxed);
        });
        let beats = std::iter::from_fn(|| heard.try_recv().ok()).count();
        assert!((4..=8).contains(&beats), "{beats} heartbeats in a 1 s stall at a 100 ms period");
    }
}
