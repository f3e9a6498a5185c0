//! Fuzzy operators that combine cues into one opacity (thesis 1.2.4, 2.4.1), the Rust
//! mirrors of the `op_*` functions in `effects.wgsl`.
//!
//! Every operator maps [0, 1]ⁿ into [0, 1]. Inputs outside [0, 1] (or NaN) are clamped
//! (NaN to 0) first, so no operator can pass a NaN on to compositing.

use serde::{Deserialize, Serialize};

/// Clamps to [0, 1]; NaN becomes 0.
pub fn unit(x: f64) -> f64 {
    if x > 0.0 { x.min(1.0) } else { 0.0 }
}

/// The operators an opacity expression may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Op {
    /// a + b − ab (eq. 1.8), fuzzy OR.
    Probsum,
    /// max(a, b) (eq. 1.9).
    Max,
    /// min(a, b), fuzzy AND.
    Min,
    /// Σ wᵢxᵢ / Σ wᵢ (eq. 1.10, normalised into [0, 1]); all-zero weights give 0.
    Weighted,
    /// (a + b) / (1 + ab), the Einstein sum.
    Einstein,
    /// min(1, a + b), the bounded sum.
    Bounded,
    /// The Dubois–Prade t-conorm with parameter α ∈ [0, 1]:
    /// 1 − (1 − a)(1 − b) / max(1 − a, 1 − b, α). α = 1 is the probabilistic sum,
    /// α = 0 the maximum.
    DuboisPrade,
}

impl Op {
    pub fn name(self) -> &'static str {
        match self {
            Op::Probsum => "probsum",
            Op::Max => "max",
            Op::Min => "min",
            Op::Weighted => "weighted",
            Op::Einstein => "einstein",
            Op::Bounded => "bounded",
            Op::DuboisPrade => "dubois_prade",
        }
    }

    pub const ALL: [Op; 7] = [
        Op::Probsum,
        Op::Max,
        Op::Min,
        Op::Weighted,
        Op::Einstein,
        Op::Bounded,
        Op::DuboisPrade,
    ];
}

pub fn probsum(a: f64, b: f64) -> f64 {
    let (a, b) = (unit(a), unit(b));
    unit(a + b - a * b)
}

pub fn max(a: f64, b: f64) -> f64 {
    unit(a).max(unit(b))
}

pub fn min(a: f64, b: f64) -> f64 {
    unit(a).min(unit(b))
}

pub fn einstein(a: f64, b: f64) -> f64 {
    let (a, b) = (unit(a), unit(b));
    // 1 + ab ≥ 1: never a division by zero.
    unit((a + b) / (1.0 + a * b))
}

pub fn bounded(a: f64, b: f64) -> f64 {
    unit(unit(a) + unit(b))
}

pub fn dubois_prade(a: f64, b: f64, alpha: f64) -> f64 {
    let (a, b, alpha) = (unit(a), unit(b), unit(alpha));
    let d = (1.0 - a).max(1.0 - b).max(alpha);
    // d = 0 only when a = b = 1 and α = 0, where the conorm is 1.
    if !(d > 0.0) {
        return 1.0;
    }
    unit(1.0 - (1.0 - a) * (1.0 - b) / d)
}

/// Σ wᵢxᵢ / Σ wᵢ over non-negative weights; 0 when every weight is 0.
pub fn weighted(values: &[f64], weights: &[f64]) -> f64 {
    let mut num = 0.0;
    let mut den = 0.0;
    for (x, w) in values.iter().zip(weights) {
        let w = if *w > 0.0 { *w } else { 0.0 };
        num += w * unit(*x);
        den += w;
    }
    if den > 0.0 { unit(num / den) } else { 0.0 }
}

/// Applies a binary operator to two values (`Weighted` with equal weights).
pub fn apply2(op: Op, a: f64, b: f64, alpha: f64) -> f64 {
    match op {
        Op::Probsum => probsum(a, b),
        Op::Max => max(a, b),
        Op::Min => min(a, b),
        Op::Weighted => weighted(&[a, b], &[1.0, 1.0]),
        Op::Einstein => einstein(a, b),
        Op::Bounded => bounded(a, b),
        Op::DuboisPrade => dubois_prade(a, b, alpha),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn x() -> impl Strategy<Value = f64> {
        prop_oneof![Just(0.0), Just(1.0), Just(1e-12), Just(1.0 - 1e-12), 0.0..=1.0f64]
    }

    fn any_x() -> impl Strategy<Value = f64> {
        prop_oneof![
            x(),
            Just(f64::NAN),
            Just(-1.0),
            Just(2.0),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY)
        ]
    }

    proptest! {
        #[test]
        fn every_operator_stays_in_the_unit_interval(a in any_x(), b in any_x(), alpha in any_x()) {
            for op in Op::ALL {
                let r = apply2(op, a, b, alpha);
                prop_assert!((0.0..=1.0).contains(&r), "{op:?}({a}, {b}) = {r}");
            }
        }

        #[test]
        fn binary_operators_commute(a in x(), b in x(), alpha in x()) {
            for op in Op::ALL {
                prop_assert!((apply2(op, a, b, alpha) - apply2(op, b, a, alpha)).abs() < 1e-12, "{op:?}");
            }
        }

        #[test]
        fn identity_elements(a in x(), alpha in x()) {
            // The t-conorms (OR-like) have identity 0; min (AND) has identity 1.
            for op in [Op::Probsum, Op::Max, Op::Einstein, Op::Bounded, Op::DuboisPrade] {
                prop_assert!((apply2(op, a, 0.0, alpha) - a).abs() < 1e-12, "{op:?}");
            }
            prop_assert_eq!(min(a, 1.0), a);
            // And the conorms' absorbing element is 1.
            for op in [Op::Probsum, Op::Max, Op::Einstein, Op::Bounded, Op::DuboisPrade] {
                prop_assert!((apply2(op, a, 1.0, alpha) - 1.0).abs() < 1e-12, "{op:?}");
            }
        }

        #[test]
        fn conorms_are_associative_and_monotone(a in x(), b in x(), c in x(), d in 0.0..0.5f64) {
            for op in [Op::Probsum, Op::Max, Op::Min, Op::Einstein, Op::Bounded] {
                let l = apply2(op, apply2(op, a, b, 0.0), c, 0.0);
                let r = apply2(op, a, apply2(op, b, c, 0.0), 0.0);
                prop_assert!((l - r).abs() < 1e-9, "{op:?} associativity");
                prop_assert!(apply2(op, unit(a + d), b, 0.0) >= apply2(op, a, b, 0.0) - 1e-12, "{op:?} monotone");
            }
        }

        #[test]
        fn dubois_prade_lies_between_max_and_probsum(a in x(), b in x(), alpha in x()) {
            let r = dubois_prade(a, b, alpha);
            prop_assert!(r >= max(a, b) - 1e-12 && r <= probsum(a, b) + 1e-12);
        }

        #[test]
        fn the_weighted_sum_is_a_mean(values in prop::collection::vec(x(), 1..6), weights in prop::collection::vec(0.0..10.0f64, 6)) {
            let r = weighted(&values, &weights[..values.len()]);
            let lo = values.iter().cloned().fold(1.0, f64::min);
            let hi = values.iter().cloned().fold(0.0, f64::max);
            if weights[..values.len()].iter().any(|w| *w > 0.0) {
                prop_assert!(r >= lo - 1e-12 && r <= hi + 1e-12);
            } else {
                prop_assert_eq!(r, 0.0);
            }
        }
    }

    #[test]
    fn edges_of_dubois_prade() {
        assert_eq!(dubois_prade(1.0, 1.0, 0.0), 1.0, "0/0 case");
        assert_eq!(dubois_prade(0.0, 0.0, 0.0), 0.0);
        assert!((dubois_prade(0.3, 0.6, 1.0) - probsum(0.3, 0.6)).abs() < 1e-12);
        assert!((dubois_prade(0.3, 0.6, 0.0) - 0.6).abs() < 1e-12);
    }

    #[test]
    fn weights_that_are_all_zero_give_zero_and_negative_weights_count_as_zero() {
        assert_eq!(weighted(&[0.5, 0.7], &[0.0, 0.0]), 0.0);
        assert_eq!(weighted(&[0.5, 0.7], &[-1.0, 1.0]), 0.7);
        assert_eq!(weighted(&[], &[]), 0.0);
    }
}
