//! The coordinator's run loop: events from the bus, timers, status and the end.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use p2x_protocol::bus::{Bus, Listen, Presence, Route};
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;

use super::{Coordinator, CoordinatorConfig, CoordinatorReport, Event, Outputs};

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
    let status_every = duration_s(config.status_every_s);
    let state_dir = config.state_dir.clone();
    let mut c = Coordinator::new(config, instance, t0);
    if let Some(dir) = &state_dir {
        c.load_state(dir, t0)?;
    }
    let beat = Heartbeat::default();
    let done = AtomicBool::new(false);
    let mut shell = Shell { bus, beat: &beat, on_status, state_dir: state_dir.as_deref() };
    std::thread::scope(|s| {
        s.spawn(|| beat.run(bus, status_every, &done));
        let r = drive(&mut shell, &mut c, &inbox, presence.as_ref(), shutdown);
        done.store(true, Ordering::Relaxed);
        r
    })?;
    // what already arrived is merged and counted, not dropped with the process
    let now = Instant::now();
    while let Ok(e) = inbox.recv_timeout(Duration::from_millis(50)) {
        let out = c.step(Event::Message(e), now)?;
        shell.carry_out(&c, out)?;
    }
    let out = c.step(Event::Shutdown, Instant::now())?;
    shell.carry_out(&c, out)?;
    if let Some(dir) = &state_dir {
        c.save_state(dir).with_context(|| format!("saving the state to {}", dir.display()))?;
    }
    let bus_drops: Vec<(String, u64)> =
        bus.counters().by_cause().into_iter().map(|(cause, n)| (cause.to_string(), n)).collect();
    Ok(c.finish_report(t0.elapsed(), &bus_drops))
}

/// What the run loop does with a step's [`Outputs`].
struct Shell<'a> {
    bus: &'a dyn Bus,
    beat: &'a Heartbeat,
    on_status: &'a mut dyn FnMut(&CoordinatorStatus),
    state_dir: Option<&'a std::path::Path>,
}

impl Shell<'_> {
    /// Send the messages, show the status and write the snapshot; whether to stop.
    fn carry_out(&mut self, c: &Coordinator, out: Outputs) -> Result<bool> {
        for (route, e) in &out.send {
            self.bus.send(*route, e)?;
        }
        if let Some(s) = &out.status {
            (self.on_status)(s);
            self.beat.published(s);
        }
        if let Some(dir) = self.state_dir.filter(|_| out.save_state) {
            if let Err(e) = c.save_state(dir) {
                tracing::warn!("could not save the state: {e:#}");
            }
        }
        Ok(out.stop)
    }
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

/// The loop: bus events and ticks into the state machine, its outputs
/// out, until it says stop or `shutdown` is set.
fn drive(
    shell: &mut Shell,
    c: &mut Coordinator,
    inbox: &p2x_protocol::bus::Inbox,
    presence: Option<&std::sync::mpsc::Receiver<Presence>>,
    shutdown: &AtomicBool,
) -> Result<()> {
    let bus = shell.bus;
    while !shutdown.load(Ordering::Relaxed) {
        let mut events = Vec::new();
        match inbox.recv_timeout(Duration::from_millis(5)) {
            Ok(e) => {
                events.push(Event::Message(e));
                events.extend(std::iter::from_fn(|| inbox.try_recv().ok()).map(Event::Message));
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => anyhow::bail!("the {} bus closed", bus.name()),
        }
        events.extend(bus.take_version_mismatches().into_iter().map(|(id, v)| Event::VersionMismatch(id, v)));
        if let Some(p) = presence {
            events.extend(std::iter::from_fn(|| p.try_recv().ok()).filter_map(|ev| match ev {
                Presence::Left(id) => Some(Event::Left(id)),
                _ => None,
            }));
        }
        events.push(Event::Tick);
        let now = Instant::now();
        for event in events {
            let out = c.step(event, now)?;
            if shell.carry_out(c, out)? {
                return Ok(());
            }
        }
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
