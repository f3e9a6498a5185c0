//! The 2.5D layer stack, as both renderers produce it, and the comparison of two
//! stacks that the tests and the accuracy study use.
//!
//! Layer `k` at a pixel is the k-th *sample* along that pixel's ray, counted front to
//! back, where a sample is a group of surface hits closer together than
//! [`DEPTH_MERGE_EPSILON`] (see `docs/peeling.md`): coincident surfaces form one
//! sample, represented by the hit of the lowest mesh index (then the lowest triangle
//! index), and the sample's depth is that of its nearest hit.

use serde::Serialize;

/// Hits closer than this in normalised depth (a fraction of far − near) are one
/// sample. It must exceed the disagreement between the GPU's interpolated depth and
/// the CPU's ray parameter (about 1e-7 for f32 interpolation) by orders of magnitude,
/// so that both renderers group the same hits, and stay well below the depth
/// tolerance of the tests (1e-4) and any real gap between surfaces (one pixel of the
/// fitted model at 512² is about 2e-3 of the depth range).
pub const DEPTH_MERGE_EPSILON: f32 = 1e-5;

/// Largest layer stack a render keeps in host memory (per-layer capture on the GPU,
/// the CPU reference): 4 GiB, e.g. 4096² pixels × 7 layers, or 1024² × 100.
pub const MAX_STACK_BYTES: u64 = 4 << 30;

/// Next-sample distance of a sample with no next sample (distances are never negative).
pub const NO_NEXT: f32 = -1.0;

/// Mesh value of a pixel with no sample in a layer (meshes are stored as index + 1).
pub const NO_SAMPLE: u32 = 0;

#[derive(Clone, Debug, Default)]
pub struct Layer {
    /// Normalised depth in [0, 1]; 0 where there is no sample.
    pub depth: Vec<f32>,
    /// Mesh index + 1; [`NO_SAMPLE`] where there is none.
    pub mesh: Vec<u32>,
    /// Unit view-space normal as modelled (may face away from the viewer); zero where
    /// there is no sample.
    pub normal: Vec<[f32; 3]>,
    /// Straight colour and the opacity used in compositing; zero where no sample.
    pub rgba: Vec<[f32; 4]>,
    /// Normalised distance to the next sample along the ray (thesis eq. 2.1), which may
    /// lie beyond the layer budget; [`NO_NEXT`] where there is no sample or no next one.
    pub next: Vec<f32>,
}

impl Layer {
    pub fn empty(pixels: usize) -> Layer {
        Layer {
            depth: vec![0.0; pixels],
            mesh: vec![NO_SAMPLE; pixels],
            normal: vec![[0.0; 3]; pixels],
            rgba: vec![[0.0; 4]; pixels],
            next: vec![NO_NEXT; pixels],
        }
    }

    pub fn covered(&self, i: usize) -> bool {
        self.mesh[i] != NO_SAMPLE
    }

    pub fn coverage(&self) -> usize {
        self.mesh.iter().filter(|&&m| m != NO_SAMPLE).count()
    }
}

#[derive(Clone, Debug, Default)]
pub struct LayerStack {
    pub width: u32,
    pub height: u32,
    pub layers: Vec<Layer>,
}

impl LayerStack {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Normalised distance from layer `k`'s sample at pixel `i` to the next sample
    /// along the ray (thesis eq. 2.1), or `None` if either is missing.
    pub fn next_distance(&self, k: usize, i: usize) -> Option<f32> {
        let d = *self.layers.get(k)?.next.get(i)?;
        (d >= 0.0).then_some(d)
    }

    /// Number of samples along each pixel's ray.
    pub fn depth_complexity(&self) -> Vec<u32> {
        (0..self.pixels())
            .map(|i| self.layers.iter().filter(|l| l.covered(i)).count() as u32)
            .collect()
    }
}

/// How many layers a render peeled and whether the budget cut any off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct LayerStats {
    pub budget: u32,
    /// Layers peeled and composited (≤ budget).
    pub rendered: u32,
    /// True when no sample lies beyond the last rendered layer.
    pub complete: bool,
    /// The scene's depth complexity (most samples along any ray): always known when
    /// complete; when the budget cut layers off, measured unless
    /// `layers.measure_depth_complexity` is false, and unknown (`None`) beyond the
    /// measuring limit of 1024 layers.
    pub needed: Option<u32>,
}

/// Agreement of one layer of two stacks, `a` usually the GPU and `b` the reference.
#[derive(Clone, Debug, Serialize)]
pub struct LayerAgreement {
    pub layer: usize,
    /// Fraction of all pixels where both have a sample or both have none.
    pub coverage: f64,
    /// Pixels where both have a sample and the pixel's stacks are consistent.
    pub both: usize,
    /// Largest |depth difference| over those pixels.
    pub max_depth_error: f32,
    /// Of those pixels: depth differs by more than the depth tolerance.
    pub depth_outliers: usize,
    /// Which pixels those are (the first 1000), for a caller to explain or report.
    #[serde(skip)]
    pub depth_outlier_pixels: Vec<usize>,
    /// Of those pixels: the representative mesh differs.
    pub mesh_mismatches: usize,
    /// Of those pixels: normals differ by more than the tolerance (radians).
    pub normal_outliers: usize,
    /// Of those pixels: one has a next sample and the other not, or the distances to it
    /// differ by more than twice the depth tolerance (a difference of two depths).
    pub next_outliers: usize,
    /// Largest per-channel difference of colour and opacity over those pixels whose
    /// normals agree (where they do not, e.g. on a crease, both colours are right).
    pub max_rgba_error: f32,
    /// Of those pixels: colour or opacity differ by more than the colour tolerance.
    pub rgba_outliers: usize,
    /// Any NaN or infinity in either layer.
    pub non_finite: usize,
}

/// Agreement of two whole stacks.
///
/// Per pixel, the two sample sequences are matched in order: samples within the
/// alignment tolerance of each other (looser than the depth tolerance, so that a depth
/// error is measured rather than hidden) correspond. A pixel whose samples all
/// correspond is *consistent*. Near silhouettes a ray can graze a fold of the surface,
/// and whether a pixel centre lies just inside or just outside a triangle then depends
/// on rounding (the GPU snaps vertices to a sub-pixel grid); such a pixel gains or loses
/// a pair of samples and every deeper layer shifts. Counting it once, as inconsistent,
/// keeps the per-layer checks strict for every sample that does correspond.
#[derive(Clone, Debug, Serialize)]
pub struct StackAgreement {
    pub layers: Vec<LayerAgreement>,
    /// Pixels of the image.
    pub pixels: usize,
    /// Pixels with at least one sample in either stack.
    pub covered_pixels: usize,
    /// Pixels with a sample that only one stack has (no partner within `align`).
    pub inconsistent_pixels: usize,
}

impl StackAgreement {
    /// Inconsistent pixels as a fraction of the image, the unit of the per-layer
    /// coverage criterion. (Relative to covered pixels it would punish thin objects,
    /// whose pixels are nearly all silhouette.)
    pub fn inconsistent_fraction(&self) -> f64 {
        if self.pixels == 0 {
            0.0
        } else {
            self.inconsistent_pixels as f64 / self.pixels as f64
        }
    }
}

/// Tolerances of [`compare`].
#[derive(Clone, Copy, Debug)]
pub struct Tolerances {
    /// Samples closer than this (normalised depth) correspond.
    pub align: f32,
    /// Corresponding samples whose depths differ by more are depth outliers.
    pub depth: f32,
    /// Corresponding samples whose normals differ by more (radians) are normal outliers.
    pub normal_rad: f32,
    /// Corresponding samples whose colour or opacity differ by more are colour outliers.
    pub rgba: f32,
}

fn consistent(a: &LayerStack, b: &LayerStack, i: usize, align: f32) -> bool {
    let da: Vec<f32> = a.layers.iter().filter(|l| l.covered(i)).map(|l| l.depth[i]).collect();
    let db: Vec<f32> = b.layers.iter().filter(|l| l.covered(i)).map(|l| l.depth[i]).collect();
    da.len() == db.len() && da.iter().zip(&db).all(|(x, y)| (x - y).abs() <= align)
}

/// Compares `a` and `b` layer by layer (missing layers count as empty).
pub fn compare(a: &LayerStack, b: &LayerStack, tol: Tolerances) -> StackAgreement {
    assert_eq!((a.width, a.height), (b.width, b.height), "stacks of different sizes");
    let n = a.pixels();
    let empty = Layer::empty(n);
    let cos_tol = tol.normal_rad.cos();
    let depth_count = a.layers.len().max(b.layers.len());
    let ok: Vec<bool> = (0..n).map(|i| consistent(a, b, i, tol.align)).collect();
    let covered_pixels = (0..n)
        .filter(|&i| a.layers.first().is_some_and(|l| l.covered(i)) || b.layers.first().is_some_and(|l| l.covered(i)))
        .count();
    let layers = (0..depth_count)
        .map(|k| {
            let la = a.layers.get(k).unwrap_or(&empty);
            let lb = b.layers.get(k).unwrap_or(&empty);
            let mut agree = 0usize;
            let mut r = LayerAgreement {
                layer: k,
                coverage: 0.0,
                both: 0,
                max_depth_error: 0.0,
                depth_outliers: 0,
                depth_outlier_pixels: Vec::new(),
                mesh_mismatches: 0,
                normal_outliers: 0,
                next_outliers: 0,
                max_rgba_error: 0.0,
                rgba_outliers: 0,
                non_finite: 0,
            };
            for l in [la, lb] {
                r.non_finite += l.depth.iter().filter(|v| !v.is_finite()).count();
                r.non_finite += l.normal.iter().flatten().filter(|v| !v.is_finite()).count();
                r.non_finite += l.rgba.iter().flatten().filter(|v| !v.is_finite()).count();
                r.non_finite += l.next.iter().filter(|v| !v.is_finite()).count();
            }
            for i in 0..n {
                let (ca, cb) = (la.covered(i), lb.covered(i));
                if ca == cb {
                    agree += 1;
                }
                if !(ca && cb && ok[i]) {
                    continue;
                }
                r.both += 1;
                let e = (la.depth[i] - lb.depth[i]).abs();
                r.max_depth_error = r.max_depth_error.max(e);
                if !(e <= tol.depth) {
                    r.depth_outliers += 1;
                    if r.depth_outlier_pixels.len() < 1000 {
                        r.depth_outlier_pixels.push(i);
                    }
                }
                if la.mesh[i] != lb.mesh[i] {
                    r.mesh_mismatches += 1;
                }
                let (xa, xb) = (la.next[i], lb.next[i]);
                if (xa >= 0.0) != (xb >= 0.0) || !((xa - xb).abs() <= 2.0 * tol.depth) {
                    r.next_outliers += 1;
                }
                let (na, nb) = (la.normal[i], lb.normal[i]);
                let dot = na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2];
                if !(dot >= cos_tol) {
                    r.normal_outliers += 1;
                    continue;
                }
                let e = (0..4)
                    .map(|c| (la.rgba[i][c] - lb.rgba[i][c]).abs())
                    .fold(0.0, f32::max);
                r.max_rgba_error = r.max_rgba_error.max(e);
                if !(e <= tol.rgba) {
                    r.rgba_outliers += 1;
                }
            }
            r.coverage = if n == 0 { 1.0 } else { agree as f64 / n as f64 };
            r
        })
        .collect();
    StackAgreement {
        layers,
        pixels: n,
        covered_pixels,
        inconsistent_pixels: ok.iter().filter(|v| !**v).count(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack(depths: &[&[Option<f32>]]) -> LayerStack {
        let n = depths[0].len();
        let mut s = LayerStack {
            width: n as u32,
            height: 1,
            layers: depths
                .iter()
                .map(|l| {
                    let mut layer = Layer::empty(n);
                    for (i, d) in l.iter().enumerate() {
                        if let Some(d) = d {
                            layer.depth[i] = *d;
                            layer.mesh[i] = 1;
                            layer.normal[i] = [0.0, 0.0, 1.0];
                        }
                    }
                    layer
                })
                .collect(),
        };
        // Next distances from consecutive layers, as a renderer would record them.
        for k in 0..s.layers.len() {
            for i in 0..n {
                let next = s.layers.get(k + 1).filter(|l| l.covered(i)).map(|l| l.depth[i]);
                if let (true, Some(d)) = (s.layers[k].covered(i), next) {
                    s.layers[k].next[i] = d - s.layers[k].depth[i];
                }
            }
        }
        s
    }

    const TOL: Tolerances = Tolerances {
        align: 1e-3,
        depth: 1e-4,
        normal_rad: 0.01,
        rgba: 0.02,
    };

    #[test]
    fn next_distance_needs_both_samples() {
        let s = stack(&[&[Some(0.1), Some(0.2)], &[Some(0.5), None]]);
        assert!((s.next_distance(0, 0).unwrap() - 0.4).abs() < 1e-7);
        assert_eq!(s.next_distance(0, 1), None);
        assert_eq!(s.next_distance(1, 0), None);
        assert_eq!(s.depth_complexity(), vec![2, 1]);
    }

    #[test]
    fn comparison_counts_coverage_and_depth_outliers() {
        let a = stack(&[&[Some(0.1), Some(0.2), None, None], &[Some(0.3), None, None, None]]);
        let b = stack(&[&[Some(0.1), Some(0.21), Some(0.4), None]]);
        let r = compare(&a, &b, TOL);
        assert_eq!(r.layers.len(), 2);
        // A depth error between the alignment and depth tolerances is measured, not hidden.
        let c = stack(&[&[Some(0.1005), Some(0.2), None, None], &[Some(0.3), None, None, None]]);
        let rc = compare(&a, &c, TOL);
        assert_eq!(rc.inconsistent_pixels, 0);
        assert_eq!(rc.layers[0].depth_outliers, 1);
        assert!((rc.layers[0].max_depth_error - 5e-4).abs() < 1e-6);
        assert_eq!(
            rc.layers[0].next_outliers, 1,
            "pixel 0's next distance inherits the 5e-4 error"
        );
        assert_eq!(r.layers[0].coverage, 0.75);
        assert_eq!(r.layers[1].coverage, 0.75, "a missing layer counts as empty");
        // Pixel 0: b lacks the second sample; pixel 1: depths differ; pixel 2: only b.
        assert_eq!(r.covered_pixels, 3);
        assert_eq!(r.inconsistent_pixels, 3);
        assert_eq!(
            r.layers[0].both, 0,
            "inconsistent pixels are not compared sample by sample"
        );
        let same = compare(&a, &a, TOL);
        assert_eq!(same.inconsistent_pixels, 0);
        assert_eq!(same.layers[0].both, 2);
        assert_eq!(same.layers[0].max_depth_error, 0.0);
    }

    #[test]
    fn comparison_flags_non_finite_values() {
        let mut a = stack(&[&[Some(0.1)]]);
        a.layers[0].depth[0] = f32::NAN;
        let b = stack(&[&[Some(0.1)]]);
        let r = compare(&a, &b, TOL);
        assert_eq!(r.layers[0].non_finite, 1);
        assert_eq!(r.inconsistent_pixels, 1, "NaN is never within tolerance");
    }
}
