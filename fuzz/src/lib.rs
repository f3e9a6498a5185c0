//! Mutations of valid inputs for the robustness ("fuzz") tests of every parser — OBJ
//! files, scene specs, study packages, trial posts, CSV — driven by random numbers that
//! proptest chooses (and shrinks). Structure-aware enough to get past the first byte:
//! besides flipping, inserting and deleting bytes it splices in tokens that parsers of
//! these formats find hard (huge and negative numbers, NaN, deep nesting, quotes, line
//! breaks, invalid UTF-8).

/// Tokens that have broken parsers of text formats before.
pub const NASTY: &[&[u8]] = &[
    b"1e309",
    b"-1e309",
    b"NaN",
    b"inf",
    b"-0",
    b"0",
    b"-1",
    b"18446744073709551616",
    b"4294967296",
    b"9999999999",
    b"\"\"",
    b"null",
    b"[]",
    b"{}",
    b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
    b"\"\\u0000\"",
    b"\xff\xfe",
    b"\r\n",
    b"\n",
    b",",
    b"\"",
    b"f 1 2 3",
    b"v 1e38 1e38 1e38",
    b"f -1 -2 -3",
    b"f 0 0 0",
    b"../../etc/passwd",
    b"/etc/passwd",
    b"<script>",
];

/// A tiny deterministic generator (Knuth's MMIX LCG, high bits) for tests that need
/// reproducible choices without proptest: a killer's moments, clients' pauses, data.
#[derive(Clone, Debug)]
pub struct Lcg(pub u64);

impl Lcg {
    /// The next number in `0..below` (`below` > 0).
    pub fn next(&mut self, below: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 33) % below
    }

    /// The next number in [0, 1), in steps of 2⁻³⁰.
    pub fn unit(&mut self) -> f64 {
        self.next(1 << 30) as f64 / (1u64 << 30) as f64
    }
}

/// Runs `f` on its own thread and waits at most `limit` for it: `None` is a hang (the
/// thread is left behind; the test fails on it). A check after the call returns could
/// never see a hang.
pub fn within<T: Send + 'static>(limit: std::time::Duration, f: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(limit).ok()
}

/// Applies one mutation per pair of numbers in `choices` to `input`.
pub fn mutate(input: &[u8], choices: &[(u64, u64)]) -> Vec<u8> {
    let mut out = input.to_vec();
    for &(kind, at) in choices {
        let pos = if out.is_empty() {
            0
        } else {
            (at as usize) % (out.len() + 1)
        };
        match kind % 6 {
            // Flip a byte.
            0 if !out.is_empty() => {
                let i = pos.min(out.len() - 1);
                out[i] ^= 1 << (at % 8);
            }
            // Delete a short range.
            1 if !out.is_empty() => {
                let end = (pos + 1 + (at as usize >> 8) % 16).min(out.len());
                out.drain(pos.min(end)..end);
            }
            // Duplicate a short range (repetition finds quadratic behaviour).
            2 if !out.is_empty() => {
                let start = pos.min(out.len() - 1);
                let end = (start + 1 + (at as usize >> 8) % 64).min(out.len());
                let copy = out[start..end].to_vec();
                out.splice(start..start, copy);
            }
            // Splice in a nasty token, replacing what is there.
            3 => {
                let token = NASTY[(at as usize >> 8) % NASTY.len()];
                let end = (pos + (at as usize >> 16) % 8).min(out.len());
                out.splice(pos..end, token.iter().copied());
            }
            // Insert a random byte.
            4 => out.insert(pos, (at >> 24) as u8),
            // Truncate.
            _ => out.truncate(pos),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_stay_within_bounds_and_change_things() {
        let input = b"v 0 0 0\nf 1 2 3\n";
        assert_eq!(mutate(input, &[]), input);
        for kind in 0..6 {
            for at in [0, 1, 7, 255, 1 << 20, u64::MAX] {
                let m = mutate(input, &[(kind, at)]);
                assert!(m.len() <= input.len() + 64, "{kind} {at}");
            }
        }
        assert!(mutate(b"", &[(0, 3), (1, 3), (2, 3), (3, 3), (4, 3), (5, 3)]).len() < 64);
        assert_ne!(mutate(input, &[(3, 0)]), input);
        assert_eq!(within(std::time::Duration::from_secs(5), || 7), Some(7));
        assert_eq!(
            within(std::time::Duration::from_millis(10), || std::thread::sleep(
                std::time::Duration::from_secs(1)
            )),
            None,
            "a hang is seen"
        );
    }

    #[test]
    fn the_generator_is_reproducible_and_in_range() {
        let (mut a, mut b) = (Lcg(2018), Lcg(2018));
        let xs: Vec<u64> = (0..1000).map(|_| a.next(7)).collect();
        assert_eq!(xs, (0..1000).map(|_| b.next(7)).collect::<Vec<_>>());
        assert!(
            xs.iter().all(|x| *x < 7) && (0..7).all(|v| xs.contains(&v)),
            "every value comes"
        );
        assert!((0..100).all(|_| a.next(1) == 0));
        let us: Vec<f64> = (0..1000).map(|_| a.unit()).collect();
        assert!(us.iter().all(|u| (0.0..1.0).contains(u)));
        let mean = us.iter().sum::<f64>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.05, "{mean}");
    }
}
