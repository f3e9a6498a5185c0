//! The one bounded cache type of Diaphane: [`Lru`], a map that forgets its least recently
//! used entries once it holds more than its capacity, counted in entries or in a weight
//! of each value (bytes). Every cache of the renderer and the server is one, with its
//! bound a named constant beside it, so that a process that runs for weeks stays within
//! the memory it was given whatever it is fed.

use std::borrow::Borrow;
use std::collections::{BTreeMap, HashMap};
use std::hash::Hash;

struct Slot<V> {
    value: V,
    /// When it was last used: its key in `Lru::order`.
    used: u64,
    weight: usize,
}

/// A map bounded by a total weight (by default each entry weighs 1: a bound on the
/// count), forgetting the least recently used entry first. Reads that count as a use
/// ([`Lru::get`]) need `&mut`; [`Lru::peek`] does not.
pub struct Lru<K, V> {
    entries: HashMap<K, Slot<V>>,
    /// Keys by last use, oldest first.
    order: BTreeMap<u64, K>,
    clock: u64,
    capacity: usize,
    weight: usize,
    weigh: fn(&V) -> usize,
}

impl<K: Hash + Eq + Clone, V> Lru<K, V> {
    /// At most `entries` entries (at least one is always kept room for).
    pub fn new(entries: usize) -> Lru<K, V> {
        Lru::weighed(entries, |_| 1)
    }

    /// At most `capacity` in total of `weigh` over the values (bytes, say). A value that
    /// alone weighs more is not kept.
    pub fn weighed(capacity: usize, weigh: fn(&V) -> usize) -> Lru<K, V> {
        Lru {
            entries: HashMap::new(),
            order: BTreeMap::new(),
            clock: 0,
            capacity: capacity.max(1),
            weight: 0,
            weigh,
        }
    }

    /// The value of `key`, now the most recently used.
    pub fn get<Q>(&mut self, key: &Q) -> Option<&V>
    where
        K: Borrow<Q>,
        Q: Hash + Eq + ?Sized,
    {
        self.clock += 1;
        let slot = self.entries.get_mut(key)?;
        let k = self.order.remove(&slot.used).expect("every entry is in the order");
        slot.used = self.clock;
        self.order.insert(self.clock, k);
        Some(&slot.value)
    }

    /// The value of `key` to change in place (its weight is the one it was kept with),
    /// now the most recently used.
    pub fn get_mut<Q>(&mut self, key: &Q) -> Option<&mut V>
    where
        K: Borrow<Q>,
        Q: Hash + Eq + ?Sized,
    {
        self.get(key)?;
        self.entries.get_mut(key).map(|s| &mut s.value)
    }

    /// The value of `key`, without counting as a use.
    pub fn peek<Q>(&self, key: &Q) -> Option<&V>
    where
        K: Borrow<Q>,
        Q: Hash + Eq + ?Sized,
    {
        self.entries.get(key).map(|s| &s.value)
    }

    pub fn contains_key<Q>(&self, key: &Q) -> bool
    where
        K: Borrow<Q>,
        Q: Hash + Eq + ?Sized,
    {
        self.entries.contains_key(key)
    }

    /// Keeps `value` under `key` as the most recently used, replacing what was there, and
    /// forgets the least recently used entries until the total weight fits. Returns
    /// whether it was kept: a value heavier than the whole capacity is not (and what was
    /// under `key` is then gone too).
    pub fn insert(&mut self, key: K, value: V) -> bool {
        self.remove(&key);
        let weight = (self.weigh)(&value);
        if weight > self.capacity {
            return false;
        }
        while self.weight + weight > self.capacity {
            let (_, oldest) = self.order.pop_first().expect("a weight above zero has entries");
            let slot = self
                .entries
                .remove(&oldest)
                .expect("every key in the order has an entry");
            self.weight -= slot.weight;
        }
        self.clock += 1;
        self.order.insert(self.clock, key.clone());
        self.entries.insert(
            key,
            Slot {
                value,
                used: self.clock,
                weight,
            },
        );
        self.weight += weight;
        true
    }

    pub fn remove<Q>(&mut self, key: &Q) -> Option<V>
    where
        K: Borrow<Q>,
        Q: Hash + Eq + ?Sized,
    {
        let slot = self.entries.remove(key)?;
        self.order.remove(&slot.used);
        self.weight -= slot.weight;
        Some(slot.value)
    }

    /// Keeps only the entries for which `keep` is true.
    pub fn retain(&mut self, mut keep: impl FnMut(&K, &V) -> bool) {
        let gone: Vec<K> = self
            .entries
            .iter()
            .filter(|(k, s)| !keep(k, &s.value))
            .map(|(k, _)| k.clone())
            .collect();
        for k in gone {
            self.remove(&k);
        }
    }

    pub fn clear(&mut self) {
        self.entries.clear();
        self.order.clear();
        self.weight = 0;
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The total weight held (the entry count for [`Lru::new`]).
    pub fn weight(&self) -> usize {
        self.weight
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_least_recently_used_goes_first_and_a_get_counts_as_a_use() {
        let mut c = Lru::new(2);
        c.insert("a", 1);
        c.insert("b", 2);
        assert_eq!(c.get("a"), Some(&1));
        c.insert("c", 3);
        assert_eq!((c.peek("a"), c.peek("b"), c.peek("c")), (Some(&1), None, Some(&3)));
        // A peek is no use: "a" is now the oldest.
        assert_eq!(c.peek("a"), Some(&1));
        c.insert("d", 4);
        assert!(!c.contains_key("a"));
        assert_eq!(c.len(), 2);
    }

    #[test]
    fn replacing_a_key_keeps_one_entry_and_its_new_weight() {
        let mut c: Lru<&str, Vec<u8>> = Lru::weighed(10, Vec::len);
        c.insert("a", vec![0; 4]);
        c.insert("a", vec![0; 6]);
        assert_eq!((c.len(), c.weight()), (1, 6));
        c.insert("b", vec![0; 4]);
        assert_eq!((c.len(), c.weight()), (2, 10));
        // Room for 5 more: forgetting the oldest ("a", 6) is enough.
        c.insert("c", vec![0; 5]);
        assert_eq!((c.peek("a"), c.len(), c.weight()), (None, 2, 9));
    }

    #[test]
    fn a_value_heavier_than_the_capacity_is_not_kept_and_evicts_nothing() {
        let mut c: Lru<u32, Vec<u8>> = Lru::weighed(8, Vec::len);
        c.insert(1, vec![0; 8]);
        assert!(!c.insert(2, vec![0; 9]));
        assert_eq!((c.len(), c.weight()), (1, 8));
        // Nothing or zero weight: kept, and never pushes the total past the capacity.
        assert!(c.insert(3, Vec::new()));
        assert_eq!(c.weight(), 8);
    }

    #[test]
    fn a_capacity_of_zero_still_keeps_one_entry() {
        let mut c = Lru::new(0);
        c.insert(1, "one");
        c.insert(2, "two");
        assert_eq!((c.len(), c.peek(&2)), (1, Some(&"two")));
    }

    #[test]
    fn retain_remove_and_clear_keep_the_weight_true() {
        let mut c: Lru<u32, Vec<u8>> = Lru::weighed(100, Vec::len);
        for i in 0..10 {
            c.insert(i, vec![0; i as usize]);
        }
        c.retain(|k, _| k % 2 == 0);
        assert_eq!((c.len(), c.weight()), (5, 2 + 4 + 6 + 8));
        assert_eq!(c.remove(&4).map(|v| v.len()), Some(4));
        assert_eq!(c.weight(), 16);
        c.clear();
        assert!(c.is_empty() && c.weight() == 0);
        c.insert(1, vec![0; 100]);
        assert_eq!(c.weight(), 100);
    }

    proptest! {
        /// Against a model of the same rule (a list in order of use), over any sequence
        /// of inserts, gets and removes: the same entries, the weight their sum, never
        /// over the capacity.
        #[test]
        fn it_behaves_as_a_list_in_order_of_use(ops in proptest::collection::vec((0u8..3, 0u8..8, 0usize..6), 0..200)) {
            let mut c: Lru<u8, usize> = Lru::weighed(10, |w| *w);
            let mut model: Vec<(u8, usize)> = Vec::new(); // oldest first
            for (op, k, w) in ops {
                match op {
                    0 => {
                        c.insert(k, w);
                        model.retain(|(mk, _)| *mk != k);
                        if w <= 10 {
                            while model.iter().map(|(_, w)| w).sum::<usize>() + w > 10 {
                                model.remove(0);
                            }
                            model.push((k, w));
                        }
                    }
                    1 => {
                        let got = c.get(&k).copied();
                        let i = model.iter().position(|(mk, _)| *mk == k);
                        prop_assert_eq!(got, i.map(|i| model[i].1));
                        if let Some(i) = i {
                            let e = model.remove(i);
                            model.push(e);
                        }
                    }
                    _ => {
                        let got = c.remove(&k);
                        let i = model.iter().position(|(mk, _)| *mk == k);
                        prop_assert_eq!(got, i.map(|i| model.remove(i).1));
                    }
                }
                prop_assert!(c.weight() <= 10);
                prop_assert_eq!(c.weight(), model.iter().map(|(_, w)| w).sum::<usize>());
                prop_assert_eq!(c.len(), model.len());
                for (mk, mw) in &model {
                    prop_assert_eq!(c.peek(mk), Some(mw));
                }
            }
        }
    }
}
