//! Vertex normals that are always finite and unit length.
//!
//! Computation is in f64: coordinates near f32::MAX would overflow a cross product in
//! f32 and turn into NaN.

/// The unit normal of triangle (a, b, c) by its winding (counter-clockwise = front),
/// or `None` if its area is zero (collinear or repeated vertices).
pub fn triangle_normal(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Option<[f64; 3]> {
    let n = cross(sub(b, a), sub(c, a));
    let len = dot(n, n).sqrt();
    (len > 0.0 && len.is_finite()).then(|| [n[0] / len, n[1] / len, n[2] / len])
}

/// Area-weighted vertex normals: each triangle adds its un-normalised cross product
/// (twice its area) to its three vertices. A vertex touched only by zero-area
/// triangles has no defined normal and gets `fallback`; such a vertex never shows,
/// since zero-area triangles produce neither fragments nor ray hits.
pub fn area_weighted_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]], fallback: [f32; 3]) -> Vec<[f32; 3]> {
    let mut acc = vec![[0.0f64; 3]; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = cross(sub(b, a), sub(c, a));
        if !(n[0].is_finite() && n[1].is_finite() && n[2].is_finite()) {
            continue;
        }
        for &i in t {
            let v = &mut acc[i as usize];
            for k in 0..3 {
                v[k] += n[k];
            }
        }
    }
    acc.into_iter().map(|n| normalize_or(n, fallback)).collect()
}

/// `n / |n|` in f32, or `fallback` when `n` is zero or not finite.
pub fn normalize_or(n: [f64; 3], fallback: [f32; 3]) -> [f32; 3] {
    // Scale first so that huge components do not overflow the squared length.
    let m = n[0].abs().max(n[1].abs()).max(n[2].abs());
    if !(m > 0.0 && m.is_finite()) {
        return fallback;
    }
    let s = [n[0] / m, n[1] / m, n[2] / m];
    let len = dot(s, s).sqrt();
    [(s[0] / len) as f32, (s[1] / len) as f32, (s[2] / len) as f32]
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    [
        a[0] as f64 - b[0] as f64,
        a[1] as f64 - b[1] as f64,
        a[2] as f64 - b[2] as f64,
    ]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const UP: [f32; 3] = [0.0, 0.0, 1.0];

    #[test]
    fn degenerate_triangles_contribute_nothing_and_never_nan() {
        // Triangle 0 is proper; 1 repeats a vertex; 2 is collinear.
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [2.0, 0.0, 0.0],
            [5.0, 5.0, 5.0],
        ];
        let t = [[0, 1, 2], [4, 4, 4], [0, 1, 3]];
        let n = area_weighted_normals(&p, &t, UP);
        assert_eq!(n[0], [0.0, 0.0, 1.0]);
        assert_eq!(n[3], UP, "vertex only in a collinear triangle takes the fallback");
        assert_eq!(n[4], UP, "vertex only in a point triangle takes the fallback");
        assert!(triangle_normal(p[4], p[4], p[4]).is_none());
        assert!(triangle_normal(p[0], p[1], p[3]).is_none());
    }

    #[test]
    fn opposite_faces_cancel_to_the_fallback() {
        let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let n = area_weighted_normals(&p, &[[0, 1, 2], [0, 2, 1]], UP);
        assert_eq!(n, vec![UP; 3]);
    }

    #[test]
    fn huge_coordinates_do_not_overflow() {
        let m = f32::MAX / 2.0;
        let p = [[-m, -m, 0.0], [m, -m, 0.0], [-m, m, 0.0]];
        let n = area_weighted_normals(&p, &[[0, 1, 2]], [1.0, 0.0, 0.0]);
        assert_eq!(n[0], [0.0, 0.0, 1.0]);
    }

    #[test]
    fn area_weighting_favours_the_larger_face() {
        // A big face in XY and a small face in XZ share vertex 0.
        let p = [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
        ];
        let n = area_weighted_normals(&p, &[[0, 1, 2], [0, 3, 4]], UP);
        assert!(n[0][2] > 0.99, "{:?}", n[0]);
    }

    proptest! {
        #[test]
        fn normals_are_unit_or_fallback(coords in prop::collection::vec(-1e6f32..1e6, 9..60)) {
            let positions: Vec<[f32; 3]> = coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            let n = positions.len() as u32;
            let triangles: Vec<[u32; 3]> = (0..n).map(|i| [i, (i + 1) % n, (i * 7 + 2) % n]).collect();
            for v in area_weighted_normals(&positions, &triangles, UP) {
                let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                prop_assert!(v.iter().all(|c| c.is_finite()));
                prop_assert!((len - 1.0).abs() < 1e-5, "{v:?}");
            }
        }
    }
}
