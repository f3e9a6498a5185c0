//! Molecular surfaces: a Gaussian ("blobby") density of the atoms, triangulated by
//! surface nets.
//!
//! The density is Blinn's blobby molecule, `D(x) = Σ exp(B (|x − c|² / r² − 1))` with
//! blobbiness B < 0; the surface is `D = 1`, which for an isolated atom is its sphere of
//! radius r and for neighbouring atoms a smooth blend (the "Gaussian surface" of VMD's
//! QuickSurf and Chimera). Surface nets puts one vertex in every grid cell the surface
//! crosses (at the mean of the edge crossings) and one quad across every grid edge it
//! crosses; the result is closed, with no lookup tables and no ambiguous cases.

use std::collections::HashMap;

/// Parameters of a Gaussian surface.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceParams {
    /// Grid spacing in Å; triangle count grows as 1/spacing².
    pub spacing: f64,
    /// Blinn's blobbiness B (< 0); closer to 0 is smoother.
    pub blobbiness: f64,
    /// Added to every radius (Å): 0 for a van der Waals-like surface, ~1.4 for a
    /// solvent-accessible envelope.
    pub radius_offset: f64,
}

impl Default for SurfaceParams {
    fn default() -> Self {
        SurfaceParams {
            spacing: 0.5,
            blobbiness: -2.3,
            radius_offset: 0.0,
        }
    }
}

/// An indexed triangle mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Contribution below which an atom is ignored at a grid point.
const CUTOFF: f64 = 1e-4;

/// The Gaussian surface of spheres (`centres`, `radii`).
///
/// # Panics
/// If `p.spacing <= 0` or `p.blobbiness >= 0`; [`super::molecule`] checks its recipe
/// before calling this.
pub fn gaussian_surface(centres: &[[f64; 3]], radii: &[f64], p: &SurfaceParams) -> TriMesh {
    assert_eq!(centres.len(), radii.len());
    assert!(p.spacing > 0.0 && p.blobbiness < 0.0);
    if centres.is_empty() {
        return TriMesh::default();
    }
    let radii: Vec<f64> = radii.iter().map(|r| r + p.radius_offset).collect();
    // exp(B (d²/r² − 1)) < CUTOFF  ⇔  d > r · sqrt(1 + ln(CUTOFF) / B).
    let reach = (1.0 + CUTOFF.ln() / p.blobbiness).sqrt();
    let r_max = radii.iter().cloned().fold(0.0, f64::max);
    let margin = r_max * reach + 2.0 * p.spacing;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for c in centres {
        for k in 0..3 {
            lo[k] = lo[k].min(c[k] - margin);
            hi[k] = hi[k].max(c[k] + margin);
        }
    }
    let h = p.spacing;
    let dims: [usize; 3] = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / h).ceil() as usize + 1);
    let idx = |i: usize, j: usize, k: usize| (k * dims[1] + j) * dims[0] + i;
    let mut density = vec![0.0f64; dims[0] * dims[1] * dims[2]];
    for (c, &r) in centres.iter().zip(&radii) {
        let cut = r * reach;
        let range = |k: usize| {
            let a = ((c[k] - cut - lo[k]) / h).floor().max(0.0) as usize;
            let b = (((c[k] + cut - lo[k]) / h).ceil() as usize).min(dims[k] - 1);
            a..=b
        };
        let inv_r2 = 1.0 / (r * r);
        for gk in range(2) {
            let dz = lo[2] + gk as f64 * h - c[2];
            for gj in range(1) {
                let dy = lo[1] + gj as f64 * h - c[1];
                for gi in range(0) {
                    let dx = lo[0] + gi as f64 * h - c[0];
                    let d2 = dx * dx + dy * dy + dz * dz;
                    density[idx(gi, gj, gk)] += (p.blobbiness * (d2 * inv_r2 - 1.0)).exp();
                }
            }
        }
    }
    // Inside is D > 1; f > 0 inside.
    let f = |i: usize, j: usize, k: usize| density[idx(i, j, k)] - 1.0;

    // One vertex per cell (i, j, k) = the cube from grid point (i, j, k) to (i+1, j+1, k+1).
    let mut mesh = TriMesh::default();
    let mut cell_vertex: HashMap<(usize, usize, usize), u32> = HashMap::new();
    const CORNERS: [[usize; 3]; 8] = [
        [0, 0, 0],
        [1, 0, 0],
        [0, 1, 0],
        [1, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [0, 1, 1],
        [1, 1, 1],
    ];
    const EDGES: [(usize, usize); 12] = [
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ];
    for k in 0..dims[2] - 1 {
        for j in 0..dims[1] - 1 {
            for i in 0..dims[0] - 1 {
                let v: [f64; 8] = CORNERS.map(|c| f(i + c[0], j + c[1], k + c[2]));
                let inside = v.iter().filter(|x| **x > 0.0).count();
                if inside == 0 || inside == 8 {
                    continue;
                }
                let mut sum = [0.0; 3];
                let mut n = 0.0;
                for (a, b) in EDGES {
                    if (v[a] > 0.0) != (v[b] > 0.0) {
                        let t = v[a] / (v[a] - v[b]);
                        for d in 0..3 {
                            sum[d] += CORNERS[a][d] as f64 + t * (CORNERS[b][d] as f64 - CORNERS[a][d] as f64);
                        }
                        n += 1.0;
                    }
                }
                let cell = [i, j, k];
                let pos = [0, 1, 2].map(|d| lo[d] + (cell[d] as f64 + sum[d] / n) * h);
                cell_vertex.insert((i, j, k), mesh.positions.len() as u32);
                mesh.positions.push(pos);
            }
        }
    }
    // One quad per crossed grid edge, between the four cells around it, wound so that
    // its normal points out of the molecule (towards lower density).
    for k in 1..dims[2] - 1 {
        for j in 1..dims[1] - 1 {
            for i in 1..dims[0] - 1 {
                let here = f(i, j, k);
                for axis in 0..3 {
                    let mut q = [i, j, k];
                    q[axis] += 1;
                    if q[axis] >= dims[axis] {
                        continue;
                    }
                    let there = f(q[0], q[1], q[2]);
                    if (here > 0.0) == (there > 0.0) {
                        continue;
                    }
                    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
                    let cell = |db: usize, dc: usize| {
                        let mut p = [i, j, k];
                        p[b] = p[b] + db - 1;
                        p[c] = p[c] + dc - 1;
                        cell_vertex.get(&(p[0], p[1], p[2])).copied()
                    };
                    // Counter-clockwise about +axis (b × c = axis).
                    let (Some(v0), Some(v1), Some(v2), Some(v3)) = (cell(0, 0), cell(1, 0), cell(1, 1), cell(0, 1))
                    else {
                        continue;
                    };
                    let mut quad = [v0, v1, v2, v3];
                    if here <= 0.0 {
                        quad.reverse();
                    }
                    push_quad(&mut mesh, quad);
                }
            }
        }
    }
    mesh
}

/// Splits a quad along its shorter diagonal.
fn push_quad(mesh: &mut TriMesh, [a, b, c, d]: [u32; 4]) {
    let p = |i: u32| mesh.positions[i as usize];
    let d2 = |x: [f64; 3], y: [f64; 3]| (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>();
    if d2(p(a), p(c)) <= d2(p(b), p(d)) {
        mesh.triangles.push([a, b, c]);
        mesh.triangles.push([a, c, d]);
    } else {
        mesh.triangles.push([a, b, d]);
        mesh.triangles.push([b, c, d]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn volume_and_area(m: &TriMesh) -> (f64, f64) {
        let mut vol = 0.0;
        let mut area = 0.0;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let cr = [
                (b[1] - a[1]) * (c[2] - a[2]) - (b[2] - a[2]) * (c[1] - a[1]),
                (b[2] - a[2]) * (c[0] - a[0]) - (b[0] - a[0]) * (c[2] - a[2]),
                (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]),
            ];
            area += 0.5 * (cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]).sqrt();
            vol += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0;
        }
        (vol, area)
    }

    #[test]
    fn one_atom_gives_its_sphere_closed_and_outward() {
        let m = gaussian_surface(
            &[[1.0, 2.0, 3.0]],
            &[2.0],
            &SurfaceParams {
                spacing: 0.1,
                ..Default::default()
            },
        );
        for p in &m.positions {
            let r = ((p[0] - 1.0).powi(2) + (p[1] - 2.0).powi(2) + (p[2] - 3.0).powi(2)).sqrt();
            assert!((r - 2.0).abs() < 0.02, "{r}");
        }
        let (vol, area) = volume_and_area(&m);
        let sphere_vol = 4.0 / 3.0 * std::f64::consts::PI * 8.0;
        assert!(
            (vol - sphere_vol).abs() / sphere_vol < 0.02,
            "positive volume = outward winding: {vol}"
        );
        assert!(area > 0.0);
        // Closed: every edge is shared by exactly two triangles.
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!(edges.values().all(|&n| n == 2));
    }

    #[test]
    fn neighbouring_atoms_blend_into_one_surface_and_the_offset_inflates_it() {
        let centres = [[0.0, 0.0, 0.0], [2.5, 0.0, 0.0]];
        let p = SurfaceParams {
            spacing: 0.2,
            ..Default::default()
        };
        let (v0, _) = volume_and_area(&gaussian_surface(&centres, &[1.7, 1.7], &p));
        let (v1, _) = volume_and_area(&gaussian_surface(
            &centres,
            &[1.7, 1.7],
            &SurfaceParams {
                radius_offset: 1.4,
                ..p
            },
        ));
        assert!(v1 > 2.0 * v0);
    }

    #[test]
    fn no_atoms_no_surface() {
        assert!(
            gaussian_surface(&[], &[], &SurfaceParams::default())
                .triangles
                .is_empty()
        );
    }
}
