//! Inboxes: what a listener receives, read by a thread (blocking or by
//! polling) or awaited by a tokio task. Two kinds behind one type:
//!
//! - a **channel** that a backend's callback or thread fills (Zenoh, the
//!   in-memory bus, presence): a sender wakes the one waiting task through
//!   a [`Notify`] after every message (a wake-up sent while nobody waits is
//!   kept, so none is lost) and when it is dropped (so a task waiting on a
//!   closed inbox sees the end);
//! - a **pulled** source (iceoryx2) that the reader drains itself, in its
//!   own thread or task: it decodes from shared memory where it stands and
//!   waits on the transport's own wake-up (a blocking wait, or a file
//!   descriptor tokio polls), with no thread or channel in between.

use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::mpsc::{self, Receiver, RecvError, RecvTimeoutError, SendError, Sender, TryRecvError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use tokio::sync::Notify;

use crate::msg::Envelope;

/// The receiving end: messages in order of arrival.
pub struct Inbox<T = Envelope> {
    source: Source<T>,
}

enum Source<T> {
    Channel {
        rx: Receiver<T>,
        wake: Arc<Notify>,
    },
    /// The source, and what it delivered that nobody has read yet.
    Pulled {
        source: Box<dyn Pull<T>>,
        queue: Mutex<VecDeque<T>>,
    },
}

/// A source an [`Inbox`] drains in the reader's thread or task.
pub(crate) trait Pull<T>: Send + Sync {
    /// Move every message that has arrived into `into`, without waiting;
    /// false once the source is closed (its bus is gone).
    fn pull(&self, into: &mut VecDeque<T>) -> bool;
    /// Block this thread until the transport signals more, or `timeout`.
    fn wait(&self, timeout: Duration);
    /// Resolve when the transport signals more (in a tokio task). Made
    /// before the reader looks, so a signal sent between the look and the
    /// await still resolves it.
    fn signalled(&self) -> Pin<Box<dyn Future<Output = ()> + Send + '_>>;
}

/// The sending end; cloned freely (one per backend callback or thread).
pub struct InboxSender<T = Envelope> {
    tx: Option<Sender<T>>,
    wake: Arc<Notify>,
}

/// A new inbox and its sender.
pub fn inbox<T>() -> (InboxSender<T>, Inbox<T>) {
    let (tx, rx) = mpsc::channel();
    let wake = Arc::new(Notify::new());
    (InboxSender { tx: Some(tx), wake: wake.clone() }, Inbox { source: Source::Channel { rx, wake } })
}

/// An inbox its reader fills from `source`.
pub(crate) fn pulled<T>(source: impl Pull<T> + 'static) -> Inbox<T> {
    Inbox { source: Source::Pulled { source: Box::new(source), queue: Mutex::new(VecDeque::new()) } }
}

impl<T> InboxSender<T> {
    /// Deliver `value`; an error when the inbox is gone.
    pub fn send(&self, value: T) -> Result<(), SendError<T>> {
        match &self.tx {
            Some(tx) => tx.send(value)?,
            None => return Err(SendError(value)),
        }
        self.wake.notify_one();
        Ok(())
    }
}

impl<T> Clone for InboxSender<T> {
    fn clone(&self) -> Self {
        Self { tx: self.tx.clone(), wake: self.wake.clone() }
    }
}

impl<T> Drop for InboxSender<T> {
    fn drop(&mut self) {
        // the channel end first, then the wake-up: a task woken now sees
        // the inbox closed if this was the last sender
        drop(self.tx.take());
        self.wake.notify_one();
    }
}

/// The messages [`Inbox::drain`] hands over.
pub enum Drain<'a, T> {
    /// Straight from the channel.
    Channel(mpsc::TryIter<'a, T>),
    /// Pulled before the call.
    Pulled(std::collections::vec_deque::IntoIter<T>),
}

impl<T> Iterator for Drain<'_, T> {
    type Item = T;
    fn next(&mut self) -> Option<T> {
        match self {
            Drain::Channel(i) => i.next(),
            Drain::Pulled(i) => i.next(),
        }
    }
}

impl<T> Inbox<T> {
    /// The next message if one is waiting.
    pub fn try_recv(&self) -> Result<T, TryRecvError> {
        match &self.source {
            Source::Channel { rx, .. } => rx.try_recv(),
            Source::Pulled { source, queue } => pull_one(source.as_ref(), queue),
        }
    }
    /// The next message, waiting at most `timeout` (blocks the thread).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<T, RecvTimeoutError> {
        match &self.source {
            Source::Channel { rx, .. } => rx.recv_timeout(timeout),
            Source::Pulled { source, queue } => {
                let deadline = Instant::now() + timeout;
                loop {
                    match pull_one(source.as_ref(), queue) {
                        Ok(v) => return Ok(v),
                        Err(TryRecvError::Disconnected) => return Err(RecvTimeoutError::Disconnected),
                        Err(TryRecvError::Empty) => {}
                    }
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Err(RecvTimeoutError::Timeout);
                    }
                    source.wait(left);
                }
            }
        }
    }
    /// The next message, waiting as long as it takes (blocks the thread).
    pub fn recv(&self) -> Result<T, RecvError> {
        match &self.source {
            Source::Channel { rx, .. } => rx.recv(),
            Source::Pulled { source, queue } => loop {
                match pull_one(source.as_ref(), queue) {
                    Ok(v) => return Ok(v),
                    Err(TryRecvError::Disconnected) => return Err(RecvError),
                    Err(TryRecvError::Empty) => source.wait(Duration::from_secs(3600)),
                }
            },
        }
    }
    /// Every message waiting now.
    pub fn drain(&self) -> Drain<'_, T> {
        match &self.source {
            Source::Channel { rx, .. } => Drain::Channel(rx.try_iter()),
            Source::Pulled { source, queue } => {
                let mut queue = queue.lock().unwrap_or_else(PoisonError::into_inner);
                source.pull(&mut queue);
                Drain::Pulled(std::mem::take(&mut *queue).into_iter())
            }
        }
    }
    /// The next message, awaited; `None` once every sender is gone and
    /// nothing is left.
    pub async fn next(&self) -> Option<T> {
        loop {
            match &self.source {
                Source::Channel { rx, wake } => {
                    // armed before looking, so a message sent in between still wakes us
                    let woken = wake.notified();
                    match rx.try_recv() {
                        Ok(v) => return Some(v),
                        Err(TryRecvError::Disconnected) => return None,
                        Err(TryRecvError::Empty) => woken.await,
                    }
                }
                Source::Pulled { source, queue } => {
                    // the signal is armed before looking too (see `Pull::signalled`)
                    let signalled = source.signalled();
                    match pull_one(source.as_ref(), queue) {
                        Ok(v) => return Some(v),
                        Err(TryRecvError::Disconnected) => return None,
                        Err(TryRecvError::Empty) => signalled.await,
                    }
                }
            }
        }
    }
}

/// One message of a pulled source: the oldest not yet read, pulling
/// what has arrived when none is left.
fn pull_one<T>(source: &dyn Pull<T>, queue: &Mutex<VecDeque<T>>) -> Result<T, TryRecvError> {
    let mut queue = queue.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(v) = queue.pop_front() {
        return Ok(v);
    }
    let open = source.pull(&mut queue);
    match queue.pop_front() {
        Some(v) => Ok(v),
        None if open => Err(TryRecvError::Empty),
        None => Err(TryRecvError::Disconnected),
    }
}

/// The next message of an inbox a loop may not have (a presence feed, a
/// sensor): awaited as [`Inbox::next`], or never where there is none, so a
/// `select!` branch on it simply stays idle.
pub async fn next_of<T>(inbox: Option<&Inbox<T>>) -> Option<T> {
    match inbox {
        Some(i) => i.next().await,
        None => std::future::pending().await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_time().build().unwrap()
    }

    #[test]
    fn a_task_wakes_for_a_message_sent_from_a_thread_and_sees_the_end() {
        let (tx, rx) = inbox::<u32>();
        let sender = std::thread::spawn(move || {
            for i in 0..100 {
                tx.send(i).unwrap();
                if i % 10 == 0 {
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
        });
        let got = runtime().block_on(async {
            let mut got = Vec::new();
            let deadline = Duration::from_secs(10);
            while let Some(v) = tokio::time::timeout(deadline, rx.next()).await.expect("no wake-up came") {
                got.push(v);
            }
            got
        });
        sender.join().unwrap();
        assert_eq!(got, (0..100).collect::<Vec<_>>(), "lost, reordered or never closed");
    }

    #[test]
    fn a_message_sent_before_the_wait_is_not_missed_and_threads_can_block() {
        let (tx, rx) = inbox::<&str>();
        tx.send("early").unwrap();
        let v = runtime().block_on(async { tokio::time::timeout(Duration::from_secs(5), rx.next()).await });
        assert_eq!(v.unwrap(), Some("early"));
        let t0 = Instant::now();
        assert!(rx.recv_timeout(Duration::from_millis(30)).is_err());
        assert!(t0.elapsed() >= Duration::from_millis(25));
        let other = tx.clone();
        drop(tx);
        other.send("late").unwrap();
        assert_eq!(rx.drain().collect::<Vec<_>>(), vec!["late"]);
        drop(other);
        assert!(rx.recv().is_err(), "closed once every sender is gone");
    }
}
