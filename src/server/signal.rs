//! A one-time signal to every connection: the server's drain (shutdown
//! has begun) and abandon (the shutdown deadline has passed). Not a stage:
//! no delay.
//!
//! Each connection waits on a oneshot whose sender is registered here: the
//! connections' tasks poll it on every wake, and polling a oneshot is an
//! atomic load, where a `CancellationToken` locks a mutex.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use tokio::sync::oneshot;

/// Fires once; whoever registered, before or after, hears it.
#[derive(Default)]
pub(crate) struct Signal {
    fired: AtomicBool,
    next_id: AtomicU64,
    waiting: Mutex<HashMap<u64, oneshot::Sender<()>>>,
}

/// A connection's place in a [`Signal`], given up when it is dropped.
pub(crate) struct Waiting {
    id: u64,
    signal: Arc<Signal>,
}

impl Signal {
    fn waiting(&self) -> MutexGuard<'_, HashMap<u64, oneshot::Sender<()>>> {
        self.waiting.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A receiver that resolves when the signal fires (at once if it has).
    pub(crate) fn register(self: &Arc<Self>) -> (Waiting, oneshot::Receiver<()>) {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let (tx, rx) = oneshot::channel();
        {
            // Under the lock, so that a `fire` either sees this sender or
            // has already set the flag.
            let mut waiting = self.waiting();
            if self.fired.load(Ordering::Acquire) {
                let _ = tx.send(());
            } else {
                waiting.insert(id, tx);
            }
        }
        let waiting = Waiting {
            id,
            signal: self.clone(),
        };
        (waiting, rx)
    }

    pub(crate) fn fire(&self) {
        let mut waiting = self.waiting();
        self.fired.store(true, Ordering::Release);
        for (_, tx) in waiting.drain() {
            let _ = tx.send(());
        }
    }

    pub(crate) fn fired(&self) -> bool {
        self.fired.load(Ordering::Acquire)
    }
}

impl Drop for Waiting {
    fn drop(&mut self) {
        self.signal.waiting().remove(&self.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn every_registered_receiver_and_every_later_one_hears_the_signal() {
        let signal = Arc::new(Signal::default());
        let (_early, mut early_rx) = signal.register();
        let (gone, _) = signal.register();
        drop(gone);
        assert_eq!(
            signal.waiting().len(),
            1,
            "a dropped registration is removed"
        );
        assert!(early_rx.try_recv().is_err(), "nothing before the signal");
        signal.fire();
        assert!(signal.fired());
        assert!(early_rx.await.is_ok());
        let (_late, late_rx) = signal.register();
        assert!(
            late_rx.await.is_ok(),
            "a registration after the signal hears it at once"
        );
        assert!(signal.waiting().is_empty());
    }
}
