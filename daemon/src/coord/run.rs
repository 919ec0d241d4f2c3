//! The coordinator's run loop: events from the bus, timers, status and the end.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;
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
    let mut c = Coordinator::new(config, instance);
    let (mut last_cycle, mut last_status) = (t0, t0);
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
        if let Some(p) = &presence {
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
        if now - last_status >= status_every || finished_at == Some(now) {
            last_status = now;
            let s = c.status(cycle_ms);
            on_status(&s);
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
    // what already arrived is merged and counted, not dropped with the process
    let now = Instant::now();
    while let Ok(e) = inbox.recv_timeout(Duration::from_millis(50)) {
        c.handle(bus, e, now)?;
    }
    Ok(c.finish_report(t0.elapsed(), bus))
}

fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}
