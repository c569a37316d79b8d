//! Live things counted per key, each given back when its [`Slot`] drops:
//! connections per peer address ([`super::listen`]), streams per bearer
//! token. Not a stage (no delay).

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};

/// How many of something each key holds.
pub(crate) struct Tally<K> {
    live: Mutex<HashMap<K, usize>>,
}

impl<K> Default for Tally<K> {
    fn default() -> Self {
        Tally {
            live: Mutex::new(HashMap::new()),
        }
    }
}

impl<K: Hash + Eq + Clone> Tally<K> {
    /// Counts one more for `key`, unless it holds `limit` (`None`: no limit).
    pub(crate) fn admit(self: &Arc<Self>, key: K, limit: Option<usize>) -> Option<Slot<K>> {
        let mut live = self.live.lock().unwrap_or_else(|p| p.into_inner());
        let n = live.entry(key.clone()).or_default();
        if limit.is_some_and(|l| *n >= l) {
            if *n == 0 {
                live.remove(&key);
            }
            return None;
        }
        *n += 1;
        Some(Slot {
            tally: self.clone(),
            key,
        })
    }
}

/// One counted thing; counted out when dropped.
pub(crate) struct Slot<K: Hash + Eq + Clone> {
    tally: Arc<Tally<K>>,
    key: K,
}

impl<K: Hash + Eq + Clone> Drop for Slot<K> {
    fn drop(&mut self) {
        let mut live = self.tally.live.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = live.get_mut(&self.key) {
            *n -= 1;
            if *n == 0 {
                // An address seen once is not kept for ever.
                live.remove(&self.key);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_gets_its_slots_back_when_they_drop() {
        let tally = Arc::new(Tally::default());
        let a = tally.admit("a", Some(2)).unwrap();
        let _b = tally.admit("a", Some(2)).unwrap();
        assert!(tally.admit("a", Some(2)).is_none());
        assert!(tally.admit("b", Some(2)).is_some());
        drop(a);
        assert!(tally.admit("a", Some(2)).is_some());
        assert!(tally.admit("a", None).is_some());
        assert!(tally.admit("c", Some(0)).is_none());
        assert!(tally.live.lock().unwrap().keys().all(|k| *k == "a"));
    }
}
