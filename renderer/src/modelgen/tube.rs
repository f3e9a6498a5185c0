//! A closed tube along a Catmull–Rom spline through points (a protein's Cα trace),
//! with rotation-minimising frames so that it does not twist, and capped ends.

use super::surface::TriMesh;

type V = [f64; 3];

fn add(a: V, b: V) -> V {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn mul(a: V, s: f64) -> V {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V, b: V) -> V {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalize(a: V) -> Option<V> {
    let l = dot(a, a).sqrt();
    (l > 1e-12).then(|| mul(a, 1.0 / l))
}

/// Uniform Catmull–Rom through `points`, `per_segment` samples per segment.
fn spline(points: &[V], per_segment: usize) -> Vec<V> {
    let n = points.len();
    let at = |i: isize| points[i.clamp(0, n as isize - 1) as usize];
    let mut out = Vec::with_capacity((n - 1) * per_segment + 1);
    for s in 0..n - 1 {
        let (p0, p1, p2, p3) = (
            at(s as isize - 1),
            at(s as isize),
            at(s as isize + 1),
            at(s as isize + 2),
        );
        for k in 0..per_segment {
            let t = k as f64 / per_segment as f64;
            let (t2, t3) = (t * t, t * t * t);
            let c = [0, 1, 2].map(|d| {
                0.5 * (2.0 * p1[d]
                    + (-p0[d] + p2[d]) * t
                    + (2.0 * p0[d] - 5.0 * p1[d] + 4.0 * p2[d] - p3[d]) * t2
                    + (-p0[d] + 3.0 * p1[d] - 3.0 * p2[d] + p3[d]) * t3)
            });
            out.push(c);
        }
    }
    out.push(points[n - 1]);
    out
}

/// Appends a tube of `radius` with `sides` vertices per ring along `points` to `mesh`.
pub fn tube(mesh: &mut TriMesh, points: &[V], radius: f64, sides: usize, per_segment: usize) {
    if points.len() < 2 || sides < 3 {
        return;
    }
    let path = spline(points, per_segment.max(1));
    // Drop repeated samples so that every tangent is defined.
    let mut path: Vec<V> = path.into_iter().fold(Vec::new(), |mut acc, p| {
        if acc.last().is_none_or(|q: &V| dot(sub(p, *q), sub(p, *q)) > 1e-12) {
            acc.push(p);
        }
        acc
    });
    if path.len() < 2 {
        return;
    }
    if path.len() == 2 {
        let mid = mul(add(path[0], path[1]), 0.5);
        path.insert(1, mid);
    }
    let tangents: Vec<V> = (0..path.len())
        .map(|i| {
            let a = path[i.saturating_sub(1)];
            let b = path[(i + 1).min(path.len() - 1)];
            normalize(sub(b, a)).unwrap_or([0.0, 0.0, 1.0])
        })
        .collect();
    // Initial normal: any vector perpendicular to the first tangent.
    let t0 = tangents[0];
    let helper = if t0[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let mut normal = normalize(cross(t0, helper)).expect("helper is not parallel");
    let base = mesh.positions.len() as u32;
    for (i, &p) in path.iter().enumerate() {
        if i > 0 {
            // Double reflection (Wang et al. 2008) carries the frame along the curve.
            let v1 = sub(p, path[i - 1]);
            let c1 = dot(v1, v1);
            let r_l = sub(normal, mul(v1, 2.0 * dot(v1, normal) / c1));
            let t_l = sub(tangents[i - 1], mul(v1, 2.0 * dot(v1, tangents[i - 1]) / c1));
            let v2 = sub(tangents[i], t_l);
            let c2 = dot(v2, v2);
            normal = if c2 > 1e-18 {
                sub(r_l, mul(v2, 2.0 * dot(v2, r_l) / c2))
            } else {
                r_l
            };
            normal = normalize(sub(normal, mul(tangents[i], dot(normal, tangents[i])))).unwrap_or(normal);
        }
        let binormal = cross(tangents[i], normal);
        for s in 0..sides {
            let a = std::f64::consts::TAU * s as f64 / sides as f64;
            let dir = add(mul(normal, a.cos()), mul(binormal, a.sin()));
            mesh.positions.push(add(p, mul(dir, radius)));
        }
    }
    let ring = |i: usize, s: usize| base + (i * sides + s % sides) as u32;
    for i in 0..path.len() - 1 {
        for s in 0..sides {
            // Outward: the ring runs counter-clockwise about the tangent.
            let (a, b, c, d) = (ring(i, s), ring(i, s + 1), ring(i + 1, s + 1), ring(i + 1, s));
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
        }
    }
    // Caps: a centre vertex and a fan at each end.
    let first = mesh.positions.len() as u32;
    mesh.positions.push(path[0]);
    for s in 0..sides {
        mesh.triangles.push([first, ring(0, s + 1), ring(0, s)]);
    }
    let last_i = path.len() - 1;
    let last = mesh.positions.len() as u32;
    mesh.positions.push(path[last_i]);
    for s in 0..sides {
        mesh.triangles.push([last, ring(last_i, s), ring(last_i, s + 1)]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_tube_has_the_right_radius_and_outward_winding() {
        let mut m = TriMesh::default();
        tube(&mut m, &[[0.0, 0.0, 0.0], [0.0, 0.0, 4.0], [0.0, 0.0, 8.0]], 1.0, 12, 4);
        for p in &m.positions {
            let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
            assert!(r < 1.0 + 1e-9);
        }
        // Signed volume of a closed, outward-wound mesh is positive ≈ π r² L (12-gon).
        let vol: f64 = m
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.positions[i as usize]);
                dot(a, cross(b, c)) / 6.0
            })
            .sum();
        let expect = 0.5 * 12.0 * (std::f64::consts::TAU / 12.0).sin() * 8.0;
        assert!((vol - expect).abs() < 1e-6, "{vol} vs {expect}");
    }

    #[test]
    fn degenerate_inputs_add_nothing() {
        let mut m = TriMesh::default();
        tube(&mut m, &[[1.0, 1.0, 1.0]], 1.0, 8, 4);
        tube(&mut m, &[[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]], 1.0, 8, 4);
        assert!(m.triangles.is_empty());
    }
}
