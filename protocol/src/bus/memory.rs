//! In-memory bus for unit tests: messages go through the codec like on the
//! wire, then to every listener of a matching route in the same process.

use std::sync::{Arc, Mutex};

use super::{inbox, Bus, BusError, Inbox, InboxSender, Listen, Presence, PresenceToken, Route, SharedCounters};
use crate::codec::{self, CounterSnapshot};
use crate::msg::{Envelope, RobotId};

#[derive(Default)]
struct Hub {
    listeners: Vec<(Listen, InboxSender)>,
    presence: Vec<InboxSender<Presence>>,
}

/// An in-process bus; clones share the same hub (like peers on one network).
#[derive(Clone, Default)]
pub struct MemoryBus {
    hub: Arc<Mutex<Hub>>,
    counters: SharedCounters,
}

impl MemoryBus {
    /// A new, empty hub.
    pub fn new() -> Self {
        Self::default()
    }
    /// Deliver raw bytes on `route`, as a faulty or hostile peer might send
    /// them (for tests of the drop-and-count path). Like a Zenoh key, the
    /// route names the robot: a header naming another one is dropped.
    pub fn inject_raw(&self, route: Route, bytes: &[u8]) {
        let origin = codec::Origin { robot: Some(route.robot()), kind: None };
        if let Ok(e) = self.counters.accept(bytes, origin) {
            self.deliver(route, e);
        }
    }
    fn deliver(&self, route: Route, e: Envelope) {
        let Ok(mut hub) = self.hub.lock() else { return };
        hub.listeners.retain(|(l, tx)| !l.hears(route) || tx.send(e.clone()).is_ok());
    }
    fn broadcast(hub: &Arc<Mutex<Hub>>, p: Presence) {
        if let Ok(mut hub) = hub.lock() {
            hub.presence.retain(|tx| tx.send(p).is_ok());
        }
    }
}

/// Announces on creation, withdraws on drop.
struct MemoryToken {
    hub: Arc<Mutex<Hub>>,
    id: RobotId,
}

impl Drop for MemoryToken {
    fn drop(&mut self) {
        MemoryBus::broadcast(&self.hub, Presence::Left(self.id));
    }
}

impl Bus for MemoryBus {
    fn name(&self) -> &'static str {
        "memory"
    }
    fn send(&self, route: Route, message: &Envelope) -> Result<(), BusError> {
        let bytes = codec::encode(message)?;
        self.inject_raw(route, &bytes);
        Ok(())
    }
    fn listen(&self, what: Listen) -> Result<Inbox, BusError> {
        let (tx, rx) = inbox();
        self.hub.lock().map_err(|e| BusError::transport("memory", e))?.listeners.push((what, tx));
        Ok(rx)
    }
    fn announce(&self, id: RobotId) -> Result<Option<Box<dyn PresenceToken>>, BusError> {
        Self::broadcast(&self.hub, Presence::Joined(id));
        Ok(Some(Box::new(MemoryToken { hub: self.hub.clone(), id })))
    }
    fn presence(&self) -> Result<Option<Inbox<Presence>>, BusError> {
        let (tx, rx) = inbox();
        self.hub.lock().map_err(|e| BusError::transport("memory", e))?.presence.push(tx);
        Ok(Some(rx))
    }
    fn counters(&self) -> CounterSnapshot {
        self.counters.snapshot()
    }
    fn set_sender_budget(&self, budget: crate::codec::SenderBudget) {
        self.counters.set_budget(budget);
    }
    fn take_version_mismatches(&self) -> Vec<(RobotId, u16)> {
        self.counters.take_mismatches()
    }
}
