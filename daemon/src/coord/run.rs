//! The coordinator's run loop, a tokio task: one `select!` over the bus,
//! presence, a 5 ms timer and shutdown feeds [`Coordinator::step`], which
//! runs on a blocking worker (`spawn_blocking`: a planning cycle may take
//! seconds), while a heartbeat task beside it keeps the status going out.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::error::{CoordError, Result};
use p2x_protocol::bus::inbox::next_of;
use p2x_protocol::bus::{Bus, Inbox, Listen, Presence, Route};
use p2x_protocol::msg::*;
use p2x_protocol::validate::duration_s;

use super::{Coordinator, CoordinatorConfig, CoordinatorReport, Event, ObservedRooms, Outputs, RoomSegmenter};
use crate::view::{Observer, OBSERVE_EVERY};

/// How long the loop waits for a message before it ticks the state machine.
const TICK: Duration = Duration::from_millis(5);

/// Run the coordinator on `bus` until exploration is finished (when so
/// configured), `shutdown` is set, or the runtime limit passes;
/// `on_status` sees every status published. Builds its own tokio runtime
/// (two workers); call it from outside any runtime.
pub fn run_coordinator(
    bus: &dyn Bus,
    config: CoordinatorConfig,
    shutdown: &AtomicBool,
    on_status: &mut dyn FnMut(&CoordinatorStatus),
) -> Result<CoordinatorReport> {
    run_coordinator_observed(bus, config, shutdown, on_status, None)
}

/// [`run_coordinator`], with `observer` (a live view) handed the state at
/// most every [`OBSERVE_EVERY`] and once at the end.
pub fn run_coordinator_observed(
    bus: &dyn Bus,
    config: CoordinatorConfig,
    shutdown: &AtomicBool,
    on_status: &mut dyn FnMut(&CoordinatorStatus),
    observer: Option<&mut dyn Observer>,
) -> Result<CoordinatorReport> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("p2x-coordinator")
        .enable_all()
        .build()
        .map_err(CoordError::Runtime)?;
    runtime.block_on(run_async(bus, config, shutdown, on_status, observer))
}

async fn run_async(
    bus: &dyn Bus,
    config: CoordinatorConfig,
    shutdown: &AtomicBool,
    on_status: &mut dyn FnMut(&CoordinatorStatus),
    observer: Option<&mut dyn Observer>,
) -> Result<CoordinatorReport> {
    let instance = p2x_core::rng::mix_seed(&[std::process::id() as u64, now_ns()]);
    if let Some(budget) = config.robot_budget {
        bus.set_sender_budget(budget);
    }
    let inbox = bus.listen(Listen::Uplinks)?;
    let presence = bus.presence()?;
    let t0 = Instant::now();
    let status_every = duration_s(config.status_every_s);
    let state_dir = config.state_dir.clone();
    // the observed rooms are found on a worker of their own, off the cycle
    let config = CoordinatorConfig { segment_apart: true, ..config };
    let (rooms_tx, mut rooms_rx) = tokio::sync::mpsc::unbounded_channel();
    let mut c = Coordinator::new(config, instance, t0);
    if let Some(dir) = &state_dir {
        c.load_state(dir, t0)?;
    }
    if observer.is_some() {
        c.watch();
    }
    let beat = Heartbeat::default();
    let mut shell = Shell {
        bus,
        beat: &beat,
        on_status,
        state_dir: state_dir.as_deref(),
        observer: observer.map(|o| -> &mut dyn Observer { o }),
        observed: None,
        last_status: None,
        rooms: rooms_tx,
        segmenter: Default::default(),
    };
    let c = tokio::select! {
        r = drive(&mut shell, c, &inbox, presence.as_ref(), &mut rooms_rx, shutdown) => r?,
        () = beat.run(bus, status_every) => unreachable!("the heartbeat never ends"),
    };
    // what already arrived is merged and counted, not dropped with the process
    let mut events: Vec<Event> = Vec::new();
    while let Ok(Some(e)) = tokio::time::timeout(Duration::from_millis(50), inbox.next()).await {
        events.push(Event::Message(e));
    }
    events.push(Event::Shutdown);
    let (mut c, outs) = step_blocking(c, events, Instant::now()).await?;
    for out in outs {
        shell.carry_out(&c, out?)?;
    }
    if let Some(observer) = shell.observer.as_deref_mut() {
        observer.finish(c.view_frame(Instant::now()).as_ref(), shell.last_status.as_ref());
    }
    if let Some(dir) = &state_dir {
        c.save_state(dir)?;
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
    observer: Option<&'a mut dyn Observer>,
    /// When the observer last saw the state.
    observed: Option<Instant>,
    last_status: Option<CoordinatorStatus>,
    /// Where the segmentation worker sends the rooms it found.
    rooms: tokio::sync::mpsc::UnboundedSender<ObservedRooms>,
    /// The segmentation worker's copy of the map and its rooms.
    segmenter: std::sync::Arc<std::sync::Mutex<RoomSegmenter>>,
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
            if self.observer.is_some() {
                self.last_status = Some(s.clone());
            }
        }
        if let Some(request) = out.segment {
            let tx = self.rooms.clone();
            let segmenter = self.segmenter.clone();
            tokio::task::spawn_blocking(move || {
                let t = Instant::now();
                // one request at a time: the lock is never contended; after
                // a panic the copy starts again (its rooms are refused and
                // the coordinator sends the whole map next)
                let mut segmenter = segmenter.lock().unwrap_or_else(|poisoned| {
                    let mut kept = poisoned.into_inner();
                    *kept = RoomSegmenter::default();
                    kept
                });
                let rooms = segmenter.segment(request);
                let _ = tx.send(ObservedRooms { ms: t.elapsed().as_secs_f64() * 1e3, ..rooms });
            });
        }
        if let Some(dir) = self.state_dir.filter(|_| out.save_state) {
            if let Err(e) = c.save_state(dir) {
                tracing::warn!("could not save the state: {e:#}");
            }
        }
        Ok(out.stop)
    }

    /// Hand the observer the state, if it is due.
    fn observe(&mut self, c: &mut Coordinator) {
        let Some(observer) = self.observer.as_deref_mut() else { return };
        if self.observed.is_some_and(|t| t.elapsed() < OBSERVE_EVERY) {
            return;
        }
        let now = Instant::now();
        self.observed = Some(now);
        if let Some(frame) = c.view_frame(now) {
            observer.observe(&frame, self.last_status.as_ref());
        }
    }
}

/// The last status published, sent again by a task of its own whenever
/// the loop has been silent for longer than the status period (a planning
/// cycle on a huge map, running on a blocking worker): robots keep hearing
/// the coordinator and stay registered, and liveness never waits for planning.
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
    /// Forever: every quarter period, resend the last status if it is stale.
    async fn run(&self, bus: &dyn Bus, every: Duration) {
        let every = every.max(Duration::from_millis(50));
        let mut timer = tokio::time::interval(every / 4);
        timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            timer.tick().await;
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

/// Resolves once `shutdown` is set (a signal handler's flag), looking every 10 ms.
async fn stop_requested(shutdown: &AtomicBool) {
    while !shutdown.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Step `events` in order on a blocking worker, stopping after the first
/// that says stop; the coordinator comes back with the outputs.
async fn step_blocking(
    mut c: Coordinator,
    events: Vec<Event>,
    now: Instant,
) -> Result<(Coordinator, Vec<Result<Outputs>>)> {
    let worker = tokio::task::spawn_blocking(move || {
        let mut outs = Vec::with_capacity(events.len());
        for event in events {
            let out = c.step(event, now);
            let stop = out.as_ref().map_or(true, |o| o.stop);
            outs.push(out);
            if stop {
                break;
            }
        }
        (c, outs)
    });
    Ok(worker.await?)
}

/// The loop: bus events and ticks into the state machine, its outputs
/// out, until it says stop or `shutdown` is set; gives the coordinator back.
async fn drive(
    shell: &mut Shell<'_>,
    mut c: Coordinator,
    inbox: &Inbox,
    presence: Option<&Inbox<Presence>>,
    rooms: &mut tokio::sync::mpsc::UnboundedReceiver<ObservedRooms>,
    shutdown: &AtomicBool,
) -> Result<Coordinator> {
    let bus = shell.bus;
    loop {
        let mut events = Vec::new();
        let mut left = None;
        tokio::select! {
            biased;
            () = stop_requested(shutdown) => return Ok(c),
            e = inbox.next() => match e {
                Some(e) => events.push(Event::Message(e)),
                None => return Err(CoordError::BusClosed(bus.name())),
            },
            Some(Presence::Left(id)) = next_of(presence) => left = Some(Event::Left(id)),
            Some(r) = rooms.recv() => events.push(Event::Rooms(r)),
            () = tokio::time::sleep(TICK) => {}
        }
        // a robot's last messages before its departure: messages come first
        events.extend(inbox.drain().map(Event::Message));
        events.extend(bus.take_version_mismatches().into_iter().map(|(id, v)| Event::VersionMismatch(id, v)));
        events.extend(left);
        if let Some(p) = presence {
            events.extend(p.drain().filter_map(|ev| match ev {
                Presence::Left(id) => Some(Event::Left(id)),
                Presence::Joined(_) => None,
            }));
        }
        events.push(Event::Tick);
        let (back, outs) = step_blocking(c, events, Instant::now()).await?;
        c = back;
        for out in outs {
            if shell.carry_out(&c, out?)? {
                return Ok(c);
            }
        }
        shell.observe(&mut c);
    }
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
        let beat = Heartbeat::default();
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
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
        runtime.block_on(async {
            let the_loop = async {
                // the loop publishes on time: the heartbeat stays quiet
                for _ in 0..6 {
                    beat.published(&s);
                    tokio::time::sleep(every / 2).await;
                }
                assert!(heard.try_recv().is_err(), "the heartbeat spoke over a live loop");
                // a second-long planning step on the blocking worker: statuses keep coming
                tokio::task::spawn_blocking(|| std::thread::sleep(Duration::from_secs(1))).await.unwrap();
            };
            tokio::select! {
                () = the_loop => {}
                () = beat.run(&bus, every) => unreachable!(),
            }
        });
        let beats = std::iter::from_fn(|| heard.try_recv().ok()).count();
        assert!((4..=8).contains(&beats), "{beats} heartbeats in a 1 s stall at a 100 ms period");
    }
}
