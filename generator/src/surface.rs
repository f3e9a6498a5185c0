//! What the viewer sees first at every pixel of a view, from the exact reference: the
//! first visible surface of the model, where it has silhouettes and occluding contours,
//! and how far every pixel lies from them.
//!
//! Gauge points and label anchors are only fair where the first surface is
//! unambiguous: away from the object's outline, away from places where the first
//! surface jumps to another, farther part of the model (an occluding contour inside the
//! outline), and away from the image border.

use diaphane_renderer::Scene;
use diaphane_renderer::reference::{ModelGeometry, Reference};
use diaphane_renderer::spec::Projection;
use glam::DVec3;
use rayon::prelude::*;

/// The first model sample at one pixel centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FirstSurface {
    /// View depth (distance along the viewing direction, fitted units).
    pub depth: f64,
    /// View depth of the last model sample on the same ray (the back of the model).
    pub back_depth: f64,
    /// View depth of the second model sample on the ray (where a label just behind the
    /// first surface must stay in front of, to be seen through one layer only); the
    /// back's depth when there is only one.
    pub second_depth: f64,
    /// Unit view-space normal as modelled (+z towards the viewer).
    pub normal: DVec3,
    pub mesh: u32,
    /// Samples along the ray (the pixel's depth complexity).
    pub samples: u32,
}

/// Depth jumps between neighbours larger than the surface's own slope predicts, plus
/// this many pixel widths, are occluding contours. Two pixel widths absorb the
/// curvature of a smooth surface between two pixel centres.
pub const JUMP_TOLERANCE_PX: f64 = 2.0;
/// Slopes are computed from normals with |n.z| at least this (about 89.4°), so that a
/// grazing normal gives a large but finite slope.
const MIN_NZ: f64 = 0.01;

pub struct SurfaceMap {
    pub width: usize,
    pub height: usize,
    /// Width of one pixel in view units (orthographic; at the model's centre for a
    /// perspective camera).
    pub pixel_size: f64,
    pub first: Vec<Option<FirstSurface>>,
    /// Pixels on the outline or on an occluding contour.
    pub edge: Vec<bool>,
    /// Euclidean distance in pixels from each pixel centre to the nearest edge pixel,
    /// uncovered pixel or image border (0 on them).
    pub edge_distance: Vec<f64>,
}

impl SurfaceMap {
    /// Casts one exact ray per pixel centre. `scene` should carry no labels: the map
    /// describes the model.
    pub fn new(scene: &Scene) -> SurfaceMap {
        SurfaceMap::with_geometry(scene).0
    }

    /// [`SurfaceMap::new`], and the reference's model geometry, so that the scenes of
    /// this view can be rendered without building it again.
    pub fn with_geometry(scene: &Scene) -> (SurfaceMap, ModelGeometry) {
        let (w, h) = (scene.width() as usize, scene.height() as usize);
        let model_meshes = scene.model.meshes.len() as u32;
        let reference = Reference::new(scene);
        let first: Vec<Option<FirstSurface>> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                let samples = reference.samples(x, y);
                let mut model = samples.iter().filter(|s| s.mesh < model_meshes);
                let front = model.next()?;
                let second = model.next();
                let back = model.next_back().or(second).unwrap_or(front);
                Some(FirstSurface {
                    depth: front.view_depth,
                    back_depth: back.view_depth,
                    second_depth: second.unwrap_or(back).view_depth,
                    normal: front.normal,
                    mesh: front.mesh,
                    samples: samples.len() as u32,
                })
            })
            .collect();
        let cam = &scene.camera;
        // Perspective: the pixel's width at the model's centre (the generator itself
        // uses orthographic views, as the thesis's study does).
        let at_centre = match cam.projection {
            Projection::Orthographic => 1.0,
            Projection::Perspective => scene.spec.camera.distance_and_half_extent().0,
        };
        let pixel_size = 2.0 * cam.half_extent[0] * at_centre / w as f64;
        let mut map = SurfaceMap {
            width: w,
            height: h,
            pixel_size,
            first,
            edge: vec![false; w * h],
            edge_distance: vec![0.0; w * h],
        };
        map.find_edges();
        map.edge_distance = distance_transform(w, h, |i| map.edge[i] || map.first[i].is_none());
        for y in 0..h {
            for x in 0..w {
                // The image border is an edge too: a gauge must not be cut off.
                let border = (x + 1).min(w - x).min(y + 1).min(h - y) as f64;
                let d = &mut map.edge_distance[y * w + x];
                *d = d.min(border);
            }
        }
        (map, reference.model_geometry())
    }

    /// Whether the model reaches the image border somewhere: the frame cuts it off.
    pub fn touches_border(&self) -> bool {
        let (w, h) = (self.width, self.height);
        (0..w).any(|x| self.first[x].is_some() || self.first[(h - 1) * w + x].is_some())
            || (0..h).any(|y| self.first[y * w].is_some() || self.first[y * w + w - 1].is_some())
    }

    pub fn at(&self, x: usize, y: usize) -> Option<&FirstSurface> {
        if x < self.width && y < self.height {
            self.first[y * self.width + x].as_ref()
        } else {
            None
        }
    }

    pub fn distance_at(&self, x: usize, y: usize) -> f64 {
        if x < self.width && y < self.height {
            self.edge_distance[y * self.width + x]
        } else {
            0.0
        }
    }

    fn find_edges(&mut self) {
        let (w, h) = (self.width, self.height);
        let s = self.pixel_size;
        let mut edge = vec![false; w * h];
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                let Some(p) = self.first[i] else { continue };
                // Right and down neighbours; each pair marks both of its pixels.
                for (dx, dy) in [(1usize, 0usize), (0, 1)] {
                    let (qx, qy) = (x + dx, y + dy);
                    if qx >= w || qy >= h {
                        continue;
                    }
                    let j = qy * w + qx;
                    match self.first[j] {
                        None => edge[i] = true,
                        Some(q) => {
                            if is_jump(&p, &q, dx == 1, s) {
                                edge[i] = true;
                                edge[j] = true;
                            }
                        }
                    }
                }
                // Up and left neighbours that are empty make this an outline pixel too.
                if (x > 0 && self.first[i - 1].is_none()) || (y > 0 && self.first[i - w].is_none()) {
                    edge[i] = true;
                }
            }
        }
        self.edge = edge;
    }
}

/// Whether two neighbouring first-surface samples lie on different parts of the model:
/// their depth difference exceeds what the flatter of the two surfaces' slopes explains.
pub fn is_jump(p: &FirstSurface, q: &FirstSurface, horizontal: bool, pixel_size: f64) -> bool {
    let slope = |n: DVec3| {
        let along = if horizontal { n.x } else { n.y };
        along.abs() / n.z.max(MIN_NZ)
    };
    let predicted = slope(p.normal).min(slope(q.normal)) * pixel_size;
    (p.depth - q.depth).abs() > predicted * 1.5 + JUMP_TOLERANCE_PX * pixel_size
}

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher 2012): distance in
/// pixels from every pixel centre to the nearest pixel for which `site` holds. Without
/// any site, every distance is infinite.
pub fn distance_transform(w: usize, h: usize, site: impl Fn(usize) -> bool) -> Vec<f64> {
    const INF: f64 = 1e20;
    let mut f: Vec<f64> = (0..w * h).map(|i| if site(i) { 0.0 } else { INF }).collect();
    let mut column = vec![0.0; h];
    let mut out = vec![0.0; h.max(w)];
    for x in 0..w {
        for y in 0..h {
            column[y] = f[y * w + x];
        }
        squared_1d(&column, &mut out[..h]);
        for y in 0..h {
            f[y * w + x] = out[y];
        }
    }
    let mut row = vec![0.0; w];
    for y in 0..h {
        row.copy_from_slice(&f[y * w..(y + 1) * w]);
        squared_1d(&row, &mut out[..w]);
        f[y * w..(y + 1) * w].copy_from_slice(&out[..w]);
    }
    f.into_iter()
        .map(|d| if d >= INF { f64::INFINITY } else { d.sqrt() })
        .collect()
}

/// One-dimensional squared distance transform by the lower envelope of parabolas.
fn squared_1d(f: &[f64], d: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let inter = |q: usize, p: usize| {
        let (q, p) = (q as f64, p as f64);
        ((f[q as usize] + q * q) - (f[p as usize] + p * p)) / (2.0 * q - 2.0 * p)
    };
    for q in 1..n {
        let mut s = inter(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = inter(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let dq = q as f64 - v[k] as f64;
        d[q] = dq * dq + f[v[k]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(w: usize, h: usize, sites: &[bool]) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (0..w * h)
                    .filter(|&j| sites[j])
                    .map(|j| (((j % w) as f64 - x).powi(2) + ((j / w) as f64 - y).powi(2)).sqrt())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    proptest! {
        #[test]
        fn distance_transform_is_exact(w in 1usize..12, h in 1usize..12, bits in proptest::collection::vec(any::<u8>(), 144)) {
            let sites: Vec<bool> = (0..w * h).map(|i| bits[i] < 40).collect();
            let fast = distance_transform(w, h, |i| sites[i]);
            let slow = brute(w, h, &sites);
            for i in 0..w * h {
                prop_assert!(fast[i] == slow[i] || (fast[i] - slow[i]).abs() < 1e-9, "{i}: {} vs {}", fast[i], slow[i]);
            }
        }
    }

    #[test]
    fn no_sites_means_infinitely_far() {
        assert!(distance_transform(3, 2, |_| false).iter().all(|d| d.is_infinite()));
        assert_eq!(distance_transform(3, 1, |i| i == 0), vec![0.0, 1.0, 2.0]);
    }

    fn sample(depth: f64, normal: DVec3) -> FirstSurface {
        FirstSurface {
            depth,
            back_depth: depth,
            second_depth: depth,
            normal: normal.normalize(),
            mesh: 0,
            samples: 1,
        }
    }

    #[test]
    fn a_slope_is_not_a_jump_but_a_step_is() {
        let s = 0.01;
        // A plane tilted 60° about the vertical axis: depth grows tan(60°)·s per pixel.
        let n = DVec3::new(60f64.to_radians().sin(), 0.0, 60f64.to_radians().cos());
        let a = sample(1.0, n);
        let b = sample(1.0 + 60f64.to_radians().tan() * s, n);
        assert!(!is_jump(&a, &b, true, s));
        // The same difference vertically is a step: the plane does not slope that way.
        assert!(is_jump(&a, &sample(1.0 + 4.0 * s, n), false, s));
        // A step from a grazing front part to a facing back part is a jump even though
        // the grazing normal alone would explain almost any difference.
        let grazing = sample(1.0, DVec3::new(1.0, 0.0, 0.001));
        let facing = sample(1.5, DVec3::Z);
        assert!(is_jump(&grazing, &facing, true, s));
        // Two grazing samples of one continuous surface are not.
        assert!(!is_jump(
            &grazing,
            &sample(1.0 + 0.5 * s / 0.01, DVec3::new(1.0, 0.0, 0.001)),
            true,
            s
        ));
        // Normals facing away (n.z ≤ 0) give the largest slope, never a division by zero.
        let away = sample(1.0, DVec3::new(1.0, 0.0, -0.5));
        assert!(!is_jump(&away, &sample(1.0 + 50.0 * s, away.normal), true, s));
    }
}
