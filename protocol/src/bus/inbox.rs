//! Inboxes: a channel that a thread reads blocking or by polling and a
//! tokio task awaits, with no thread in between. A sender wakes the one
//! waiting task through a [`Notify`] after every message (a wake-up sent
//! while nobody waits is kept, so none is lost) and when it is dropped (so
//! a task waiting on a closed inbox sees the end).

use std::sync::mpsc::{self, Receiver, RecvError, RecvTimeoutError, SendError, Sender, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::Notify;

use crate::msg::Envelope;

/// The receiving end: messages in order of arrival.
pub struct Inbox<T = Envelope> {
    rx: Receiver<T>,
    wake: Arc<Notify>,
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
    (InboxSender { tx: Some(tx), wake: wake.clone() }, Inbox { rx, wake })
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

impl<T> Inbox<T> {
    /// The next message if one is waiting.
    pub fn try_recv(&self) -> Result<T, TryRecvError> {
        self.rx.try_recv()
    }
    /// The next message, waiting at most `timeout` (blocks the thread).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<T, RecvTimeoutError> {
        self.rx.recv_timeout(timeout)
    }
    /// The next message, waiting as long as it takes (blocks the thread).
    pub fn recv(&self) -> Result<T, RecvError> {
        self.rx.recv()
    }
    /// Every message waiting now.
    pub fn drain(&self) -> impl Iterator<Item = T> + '_ {
        self.rx.try_iter()
    }
    /// The next message, awaited; `None` once every sender is gone and
    /// nothing is left.
    pub async fn next(&self) -> Option<T> {
        loop {
            // armed before looking, so a message sent in between still wakes us
            let woken = self.wake.notified();
            match self.rx.try_recv() {
                Ok(v) => return Some(v),
                Err(TryRecvError::Disconnected) => return None,
                Err(TryRecvError::Empty) => woken.await,
            }
        }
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
