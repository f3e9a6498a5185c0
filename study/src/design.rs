//! The study design: balanced Latin squares (Williams designs) that counterbalance the
//! order of models, and the (row, method) cells participants are assigned to.
//!
//! Thesis sec. 5.3: the models are counterbalanced so that each one is preceded and
//! followed equally often by every other; methods are between-subject, so each
//! participant sees one method and one row of model orders (fig. 5.4: 4 rows × 4 methods
//! = 16 cells for the thesis's 4 models).

/// Largest number of conditions a square is made for (a study has at most this many
/// models; the rows grow as 2n, the cells as 2n × methods).
pub const MAX_CONDITIONS: usize = 64;

/// A Latin square that cannot be made.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DesignError {
    #[error("a Latin square needs 1..={MAX_CONDITIONS} conditions, got {0}")]
    Conditions(usize),
}

/// The rows of a balanced Latin square (Williams design) for `n` conditions, each a
/// permutation of `0..n` (0-based). Even n: n rows. Odd n: 2n rows, the square and its
/// mirror, since no single square of odd order is balanced for first-order carry-over
/// (the rule holds at n = 1 too: two identical rows, as the project's test vectors have it).
///
/// Construction: the first row is 0, 1, n−1, 2, n−2, 3, …; row i adds i (mod n) to it.
/// For n = 4 this is the thesis's fig. 5.3 (1 2 4 3 / 2 3 1 4 / 3 4 2 1 / 4 1 3 2).
pub fn williams(n: usize) -> Result<Vec<Vec<usize>>, DesignError> {
    if n == 0 || n > MAX_CONDITIONS {
        return Err(DesignError::Conditions(n));
    }
    let mut first = Vec::with_capacity(n);
    let (mut low, mut high) = (1usize, n - 1);
    first.push(0);
    for k in 1..n {
        if k % 2 == 1 {
            first.push(low);
            low += 1;
        } else {
            first.push(high);
            high -= 1;
        }
    }
    let mut rows: Vec<Vec<usize>> = (0..n).map(|i| first.iter().map(|c| (c + i) % n).collect()).collect();
    if n % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows.iter().map(|r| r.iter().rev().copied().collect()).collect();
        rows.extend(mirrored);
    }
    Ok(rows)
}

/// The rows as the CLI prints them: 1-based condition numbers.
pub fn williams_one_based(n: usize) -> Result<Vec<Vec<usize>>, DesignError> {
    Ok(williams(n)?
        .into_iter()
        .map(|r| r.into_iter().map(|c| c + 1).collect())
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn four_conditions_give_the_thesis_square() {
        // Thesis fig. 5.3.
        assert_eq!(
            williams_one_based(4).unwrap(),
            vec![vec![1, 2, 4, 3], vec![2, 3, 1, 4], vec![3, 4, 2, 1], vec![4, 1, 3, 2]]
        );
    }

    #[test]
    fn small_and_invalid_sizes() {
        assert_eq!(williams_one_based(1).unwrap(), vec![vec![1], vec![1]]);
        assert_eq!(williams_one_based(2).unwrap(), vec![vec![1, 2], vec![2, 1]]);
        assert_eq!(williams(3).unwrap().len(), 6);
        assert!(williams(0).is_err());
        assert!(williams(MAX_CONDITIONS + 1).is_err());
    }

    proptest! {
        /// Every row is a permutation; every condition takes every position equally
        /// often; every ordered pair of distinct conditions is adjacent equally often
        /// (once per square for even n, twice over square + mirror for odd n).
        #[test]
        fn squares_are_balanced(n in 1usize..=MAX_CONDITIONS) {
            let rows = williams(n).unwrap();
            prop_assert_eq!(rows.len(), if n % 2 == 0 { n } else { 2 * n });
            let per_position = rows.len() / n;
            let mut position = vec![vec![0usize; n]; n];
            let mut pairs = vec![vec![0usize; n]; n];
            for r in &rows {
                let mut seen = vec![false; n];
                for (p, &c) in r.iter().enumerate() {
                    prop_assert!(c < n && !seen[c]);
                    seen[c] = true;
                    position[c][p] += 1;
                }
                for w in r.windows(2) {
                    pairs[w[0]][w[1]] += 1;
                }
            }
            for c in 0..n {
                for p in 0..n {
                    prop_assert_eq!(position[c][p], per_position);
                }
            }
            let expected = if n % 2 == 0 { 1 } else { 2 };
            for a in 0..n {
                for b in 0..n {
                    if a != b {
                        prop_assert_eq!(pairs[a][b], expected, "pair ({}, {}) for n = {}", a, b, n);
                    }
                }
            }
        }
    }
}
