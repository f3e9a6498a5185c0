//! Front-to-back compositing with the under operator (thesis eq. 1.4–1.6) and the
//! final blend with the background (eq. 2.2). The Rust mirror of `gpu/shade.wgsl`'s
//! accumulation and `gpu/finish.wgsl`.
//!
//! The accumulator holds premultiplied colour `C` and accumulated opacity `A = 1 − T`
//! (T is the thesis's transparency). Keeping `A` rather than `T` lets the GPU start
//! from a zero-filled buffer.

/// Premultiplied colour and opacity accumulated front to back along one ray.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Accum {
    pub colour: [f64; 3],
    pub alpha: f64,
}

impl Accum {
    pub const EMPTY: Accum = Accum {
        colour: [0.0; 3],
        alpha: 0.0,
    };

    /// Adds a sample with straight colour `c` and opacity `a` behind everything so far:
    /// `C += T·a·c`, `T *= (1 − a)`.
    pub fn under(&mut self, c: [f64; 3], a: f64) {
        let t = 1.0 - self.alpha;
        for k in 0..3 {
            self.colour[k] += t * a * c[k];
        }
        self.alpha += t * a;
    }

    /// Blends the accumulated stack over the background (eq. 2.2: `c = c_t + T·c_bg`,
    /// generalised to a background with alpha) and returns straight RGBA.
    pub fn over_background(&self, bg: [f64; 4]) -> [f64; 4] {
        let t = 1.0 - self.alpha;
        let alpha = self.alpha + t * bg[3];
        if !(alpha > 0.0) {
            return [0.0; 4];
        }
        let mut out = [0.0; 4];
        for k in 0..3 {
            out[k] = ((self.colour[k] + t * bg[3] * bg[k]) / alpha).clamp(0.0, 1.0);
        }
        out[3] = alpha.clamp(0.0, 1.0);
        out
    }
}

/// Composites straight-alpha samples, nearest first, over the background.
pub fn composite(samples: impl IntoIterator<Item = ([f64; 3], f64)>, bg: [f64; 4]) -> [f64; 4] {
    let mut acc = Accum::EMPTY;
    for (c, a) in samples {
        acc.under(c, a);
    }
    acc.over_background(bg)
}

/// Unit float → 8-bit, exactly as WGSL's `pack4x8unorm`: `floor(0.5 + 255·clamp(v, 0, 1))`.
pub fn quantize(v: f64) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    (0.5 + 255.0 * v).floor() as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const WHITE: [f64; 4] = [1.0; 4];

    fn unit() -> impl Strategy<Value = f64> {
        prop_oneof![Just(0.0), Just(1.0), 0.0..=1.0f64]
    }

    fn sample() -> impl Strategy<Value = ([f64; 3], f64)> {
        ([unit(), unit(), unit()], unit()).prop_map(|(c, a)| (c, a))
    }

    fn background() -> impl Strategy<Value = [f64; 4]> {
        [unit(), unit(), unit(), unit()]
    }

    proptest! {
        #[test]
        fn result_is_in_the_unit_range(samples in prop::collection::vec(sample(), 0..40), bg in background()) {
            let out = composite(samples, bg);
            prop_assert!(out.iter().all(|v| (0.0..=1.0).contains(v)), "{out:?}");
        }

        #[test]
        fn empty_stack_is_the_background(bg in background()) {
            let out = composite([], bg);
            if bg[3] > 0.0 {
                for k in 0..4 { prop_assert!((out[k] - bg[k]).abs() < 1e-12); }
            } else {
                prop_assert_eq!(out, [0.0; 4]);
            }
        }

        #[test]
        fn an_opaque_layer_hides_everything_behind_it(
            front in prop::collection::vec(sample(), 0..8),
            c in [unit(), unit(), unit()],
            behind_a in prop::collection::vec(sample(), 0..8),
            behind_b in prop::collection::vec(sample(), 0..8),
            bg in background(),
        ) {
            let stack = |behind: &Vec<([f64; 3], f64)>| {
                let mut s = front.clone();
                s.push((c, 1.0));
                s.extend(behind.iter().copied());
                composite(s, bg)
            };
            let (a, b) = (stack(&behind_a), stack(&behind_b));
            for k in 0..4 { prop_assert!((a[k] - b[k]).abs() < 1e-12, "{a:?} vs {b:?}"); }
            prop_assert!((a[3] - 1.0).abs() < 1e-12);
        }

        #[test]
        fn transparent_samples_change_nothing(samples in prop::collection::vec(sample(), 0..10), c in [unit(), unit(), unit()], at in 0usize..10, bg in background()) {
            let mut with = samples.clone();
            with.insert(at.min(samples.len()), (c, 0.0));
            let (a, b) = (composite(samples, bg), composite(with, bg));
            for k in 0..4 { prop_assert!((a[k] - b[k]).abs() < 1e-12); }
        }

        #[test]
        fn under_equals_the_over_operator_back_to_front(samples in prop::collection::vec(sample(), 0..12)) {
            // Eq. 1.3: C = C1 + C2(1 − α1) + …, i.e. the over operator applied back to front.
            let mut over = [0.0f64; 3];
            let mut over_a = 0.0f64;
            for (c, a) in samples.iter().rev() {
                for k in 0..3 { over[k] = a * c[k] + (1.0 - a) * over[k]; }
                over_a = a + (1.0 - a) * over_a;
            }
            let mut acc = Accum::EMPTY;
            for (c, a) in &samples { acc.under(*c, *a); }
            for k in 0..3 { prop_assert!((acc.colour[k] - over[k]).abs() < 1e-9); }
            prop_assert!((acc.alpha - over_a).abs() < 1e-9);
        }
    }

    #[test]
    fn half_transparent_layer_over_white_matches_eq_2_2() {
        // One sample c = (0, 0, 0), α = 0.5 over white: 0 + 0.5 · 1 = 0.5.
        assert_eq!(composite([([0.0; 3], 0.5)], WHITE), [0.5, 0.5, 0.5, 1.0]);
        // Two such layers: T = 0.25.
        assert_eq!(
            composite([([0.0; 3], 0.5), ([0.0; 3], 0.5)], WHITE),
            [0.25, 0.25, 0.25, 1.0]
        );
    }

    #[test]
    fn transparent_background_keeps_straight_alpha() {
        let out = composite([([1.0, 0.0, 0.0], 0.5)], [0.0; 4]);
        assert_eq!(out, [1.0, 0.0, 0.0, 0.5]);
    }

    #[test]
    fn quantize_matches_pack4x8unorm() {
        assert_eq!(quantize(0.0), 0);
        assert_eq!(quantize(1.0), 255);
        assert_eq!(quantize(-3.0), 0);
        assert_eq!(quantize(7.0), 255);
        assert_eq!(quantize(f64::NAN), 0);
        assert_eq!(quantize(0.5), 128);
        assert_eq!(quantize(127.49 / 255.0), 127);
    }
}
