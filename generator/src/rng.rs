//! The generator's random numbers: a keyed blake3 output stream.
//!
//! Packages must be byte-identical for the same inputs and seed on every machine and
//! every future build, which rules out generators whose output may change between
//! crate versions. blake3's extendable output is specified, portable and already a
//! dependency; the generator draws a few thousand numbers, so its speed does not matter.
//! Every scene gets a stream of its own, keyed by the seed and the scene's id, so that
//! adding a model or a view never changes the scenes that were already there.

pub struct Stream {
    reader: blake3::OutputReader,
}

impl Stream {
    /// The stream for `purpose` (e.g. a scene id) under `seed`.
    pub fn new(seed: u64, purpose: &str) -> Stream {
        let mut h = blake3::Hasher::new_derive_key("diaphane generator 2026 stream");
        h.update(&seed.to_le_bytes());
        h.update(purpose.as_bytes());
        Stream {
            reader: h.finalize_xof(),
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut b = [0u8; 8];
        self.reader.fill(&mut b);
        u64::from_le_bytes(b)
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform index in 0..n (n > 0), without modulo bias (rejection sampling).
    pub fn index(&mut self, n: usize) -> usize {
        assert!(n > 0, "index of an empty range");
        let n = n as u64;
        let zone = u64::MAX - (u64::MAX % n);
        loop {
            let v = self.next_u64();
            if v < zone {
                return (v % n) as usize;
            }
        }
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, items: &mut [T]) {
        for i in (1..items.len()).rev() {
            let j = self.index(i + 1);
            items.swap(i, j);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_repeat_for_the_same_key_and_differ_otherwise() {
        let a: Vec<u64> = (0..4)
            .map({
                let mut s = Stream::new(7, "bunny-v1-shape");
                move |_| s.next_u64()
            })
            .collect();
        let b: Vec<u64> = (0..4)
            .map({
                let mut s = Stream::new(7, "bunny-v1-shape");
                move |_| s.next_u64()
            })
            .collect();
        let c = Stream::new(8, "bunny-v1-shape").next_u64();
        let d = Stream::new(7, "bunny-v1-depth-1").next_u64();
        assert_eq!(a, b);
        assert_ne!(a[0], c);
        assert_ne!(a[0], d);
    }

    #[test]
    fn units_and_indices_stay_in_range() {
        let mut s = Stream::new(1, "range");
        for _ in 0..10_000 {
            let u = s.unit();
            assert!((0.0..1.0).contains(&u));
            assert!(s.index(3) < 3);
            let r = s.range(-2.0, 5.0);
            assert!((-2.0..5.0).contains(&r));
        }
        assert_eq!(s.index(1), 0);
    }

    #[test]
    fn indices_are_roughly_uniform() {
        let mut s = Stream::new(2, "uniform");
        let mut counts = [0u32; 5];
        for _ in 0..50_000 {
            counts[s.index(5)] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }
}
