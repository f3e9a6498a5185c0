//! A bounding volume hierarchy over triangles (binned SAH) that reports *every*
//! intersection along a ray, not just the nearest, with a watertight ray–triangle
//! test so that a ray through a shared edge hits at least one of its triangles.

use glam::DVec3;

/// A triangle in view space.
#[derive(Clone, Copy, Debug)]
pub struct Triangle {
    pub v: [DVec3; 3],
    pub mesh: u32,
    pub prim: u32,
}

/// One ray–triangle intersection.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Ray parameter; with the camera's rays (dir.z = −1) this is the view depth.
    pub t: f64,
    /// Index into the triangle slice the BVH was built over.
    pub triangle: u32,
    /// Barycentric weights of v0, v1, v2.
    pub bary: [f64; 3],
}

#[derive(Clone, Copy, Debug)]
struct Node {
    min: DVec3,
    max: DVec3,
    /// Leaf: first index into `order`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: number of triangles (> 0); inner: 0.
    count: u32,
}

pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF_SIZE: usize = 4;
const BINS: usize = 16;

impl Bvh {
    /// Builds over `tris`; zero-area triangles are left out (they can never be hit).
    pub fn build(tris: &[Triangle]) -> Bvh {
        let mut order: Vec<u32> = (0..tris.len() as u32)
            .filter(|&i| {
                let [a, b, c] = tris[i as usize].v;
                (b - a).cross(c - a).length_squared() > 0.0
            })
            .collect();
        let centroids: Vec<DVec3> = tris.iter().map(|t| (t.v[0] + t.v[1] + t.v[2]) / 3.0).collect();
        let mut nodes = Vec::with_capacity(2 * order.len() / LEAF_SIZE + 1);
        nodes.push(Node {
            min: DVec3::ZERO,
            max: DVec3::ZERO,
            start: 0,
            count: order.len() as u32,
        });
        // Explicit stack: (node index, start, end) of ranges still to split.
        let mut todo = vec![(0usize, 0usize, order.len())];
        while let Some((node, start, end)) = todo.pop() {
            let (min, max) = bounds(tris, &order[start..end]);
            nodes[node].min = min;
            nodes[node].max = max;
            nodes[node].start = start as u32;
            nodes[node].count = (end - start) as u32;
            if end - start <= LEAF_SIZE {
                continue;
            }
            let Some(mid) = split(tris, &centroids, &mut order[start..end]) else {
                continue;
            };
            let left = nodes.len();
            nodes.push(nodes[node]);
            nodes.push(nodes[node]);
            nodes[node].start = left as u32;
            nodes[node].count = 0;
            todo.push((left, start, start + mid));
            todo.push((left + 1, start + mid, end));
        }
        if order.is_empty() {
            nodes[0].min = DVec3::splat(f64::INFINITY);
            nodes[0].max = DVec3::splat(f64::NEG_INFINITY);
        }
        Bvh { nodes, order }
    }

    /// Calls `on_hit` for every intersection with `t_min <= t <= t_max`, in no order.
    pub fn for_each_hit(
        &self,
        tris: &[Triangle],
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
        mut on_hit: impl FnMut(Hit),
    ) {
        if self.order.is_empty() {
            return;
        }
        let inv = DVec3::ONE / dir;
        let prep = RayPrep::new(dir);
        let mut stack = Vec::with_capacity(64);
        stack.push(0u32);
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !slab(node.min, node.max, origin, dir, inv, t_min, t_max) {
                continue;
            }
            if node.count == 0 {
                stack.push(node.start);
                stack.push(node.start + 1);
                continue;
            }
            for &ti in &self.order[node.start as usize..(node.start + node.count) as usize] {
                if let Some((t, bary)) = prep.intersect(&tris[ti as usize], origin)
                    && t >= t_min
                    && t <= t_max
                {
                    on_hit(Hit { t, triangle: ti, bary });
                }
            }
        }
    }
}

fn bounds(tris: &[Triangle], idx: &[u32]) -> (DVec3, DVec3) {
    let mut min = DVec3::splat(f64::INFINITY);
    let mut max = DVec3::splat(f64::NEG_INFINITY);
    for &i in idx {
        for v in tris[i as usize].v {
            min = min.min(v);
            max = max.max(v);
        }
    }
    (min, max)
}

fn area(min: DVec3, max: DVec3) -> f64 {
    let d = (max - min).max(DVec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// Partitions `idx` by the best binned-SAH plane; `None` if no split beats a leaf.
fn split(tris: &[Triangle], centroids: &[DVec3], idx: &mut [u32]) -> Option<usize> {
    let mut cmin = DVec3::splat(f64::INFINITY);
    let mut cmax = DVec3::splat(f64::NEG_INFINITY);
    for &i in idx.iter() {
        cmin = cmin.min(centroids[i as usize]);
        cmax = cmax.max(centroids[i as usize]);
    }
    let extent = cmax - cmin;
    let mut best: Option<(f64, usize, usize)> = None; // (cost, axis, bin boundary)
    for axis in 0..3 {
        if !(extent[axis] > 0.0) {
            continue;
        }
        let mut count = [0usize; BINS];
        let mut bmin = [DVec3::splat(f64::INFINITY); BINS];
        let mut bmax = [DVec3::splat(f64::NEG_INFINITY); BINS];
        let scale = BINS as f64 / extent[axis];
        for &i in idx.iter() {
            let b = (((centroids[i as usize][axis] - cmin[axis]) * scale) as usize).min(BINS - 1);
            count[b] += 1;
            for v in tris[i as usize].v {
                bmin[b] = bmin[b].min(v);
                bmax[b] = bmax[b].max(v);
            }
        }
        // Sweep from the right to get the cost of every boundary.
        let mut right_area = [0.0; BINS];
        let mut right_count = [0usize; BINS];
        let (mut rmin, mut rmax, mut rc) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY), 0);
        for b in (1..BINS).rev() {
            rmin = rmin.min(bmin[b]);
            rmax = rmax.max(bmax[b]);
            rc += count[b];
            right_area[b] = area(rmin, rmax);
            right_count[b] = rc;
        }
        let (mut lmin, mut lmax, mut lc) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY), 0);
        for b in 1..BINS {
            lmin = lmin.min(bmin[b - 1]);
            lmax = lmax.max(bmax[b - 1]);
            lc += count[b - 1];
            if lc == 0 || right_count[b] == 0 {
                continue;
            }
            let cost = lc as f64 * area(lmin, lmax) + right_count[b] as f64 * right_area[b];
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let (cost, axis, boundary) = best?;
    let (pmin, pmax) = bounds(tris, idx);
    let leaf_cost = idx.len() as f64 * area(pmin, pmax);
    if idx.len() <= 2 * LEAF_SIZE && cost >= leaf_cost {
        return None;
    }
    let scale = BINS as f64 / extent[axis];
    let mut mid = 0;
    for j in 0..idx.len() {
        let c = centroids[idx[j] as usize][axis];
        let b = (((c - cmin[axis]) * scale) as usize).min(BINS - 1);
        if b < boundary {
            idx.swap(j, mid);
            mid += 1;
        }
    }
    (mid > 0 && mid < idx.len()).then_some(mid)
}

/// Ray–box slab test. An axis along which the ray does not move is decided by the
/// origin alone (the slab formula would compute 0 · ∞ = NaN on the box's faces).
fn slab(min: DVec3, max: DVec3, o: DVec3, dir: DVec3, inv: DVec3, t_min: f64, t_max: f64) -> bool {
    let mut lo = t_min;
    let mut hi = t_max;
    for k in 0..3 {
        if dir[k] == 0.0 {
            if o[k] < min[k] || o[k] > max[k] {
                return false;
            }
            continue;
        }
        let t1 = (min[k] - o[k]) * inv[k];
        let t2 = (max[k] - o[k]) * inv[k];
        lo = lo.max(t1.min(t2));
        hi = hi.min(t1.max(t2));
    }
    lo <= hi
}

/// Per-ray constants of the watertight test (Woop, Benthin, Wald 2013): the ray is
/// sheared so that it runs along +Z, then edge functions decide inside/outside with
/// no epsilon, so adjacent triangles leave no cracks.
struct RayPrep {
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f64,
    sy: f64,
    sz: f64,
}

impl RayPrep {
    fn new(dir: DVec3) -> RayPrep {
        let a = dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        RayPrep {
            kx,
            ky,
            kz,
            sx: dir[kx] / dir[kz],
            sy: dir[ky] / dir[kz],
            sz: 1.0 / dir[kz],
        }
    }

    fn intersect(&self, tri: &Triangle, origin: DVec3) -> Option<(f64, [f64; 3])> {
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let a = tri.v[0] - origin;
        let b = tri.v[1] - origin;
        let c = tri.v[2] - origin;
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let t_scaled = u * (self.sz * a[kz]) + v * (self.sz * b[kz]) + w * (self.sz * c[kz]);
        let inv = 1.0 / det;
        Some((t_scaled * inv, [u * inv, v * inv, w * inv]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri(a: [f64; 3], b: [f64; 3], c: [f64; 3], prim: u32) -> Triangle {
        Triangle {
            v: [a.into(), b.into(), c.into()],
            mesh: 0,
            prim,
        }
    }

    fn hits(tris: &[Triangle], o: [f64; 3], d: [f64; 3]) -> Vec<(f64, u32)> {
        let bvh = Bvh::build(tris);
        let mut v = Vec::new();
        bvh.for_each_hit(tris, o.into(), d.into(), 0.0, f64::INFINITY, |h| {
            v.push((h.t, tris[h.triangle as usize].prim))
        });
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v
    }

    #[test]
    fn finds_every_layer_of_a_stack_of_quads() {
        let mut tris = Vec::new();
        for k in 0..50 {
            let z = -(k as f64) - 1.0;
            tris.push(tri([-1.0, -1.0, z], [1.0, -1.0, z], [1.0, 1.0, z], 2 * k));
            tris.push(tri([-1.0, -1.0, z], [1.0, 1.0, z], [-1.0, 1.0, z], 2 * k + 1));
        }
        let h = hits(&tris, [0.3, -0.2, 0.0], [0.0, 0.0, -1.0]);
        assert_eq!(h.len(), 50);
        for (k, (t, _)) in h.iter().enumerate() {
            assert!((t - (k as f64 + 1.0)).abs() < 1e-12);
        }
    }

    #[test]
    fn a_ray_through_a_shared_edge_or_vertex_is_not_lost() {
        // Two triangles share the diagonal x = y; the ray passes exactly through it.
        let tris = [
            tri([-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [1.0, 1.0, -1.0], 0),
            tri([-1.0, -1.0, -1.0], [1.0, 1.0, -1.0], [-1.0, 1.0, -1.0], 1),
        ];
        assert!(!hits(&tris, [0.25, 0.25, 0.0], [0.0, 0.0, -1.0]).is_empty());
        assert!(!hits(&tris, [1.0, 1.0, 0.0], [0.0, 0.0, -1.0]).is_empty());
    }

    #[test]
    fn degenerate_and_edge_on_triangles_are_never_hit() {
        let tris = [
            tri([0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [2.0, 0.0, -1.0], 0),
            tri([0.5, 0.5, -1.0], [0.5, 0.5, -1.0], [0.5, 0.5, -1.0], 1),
            // Contains the ray direction: seen exactly edge-on.
            tri([0.0, -1.0, -1.0], [0.0, 1.0, -1.0], [0.0, 0.0, -3.0], 2),
        ];
        assert!(hits(&tris, [0.5, 0.0, 0.0], [0.0, 0.0, -1.0]).is_empty());
        assert!(hits(&tris, [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]).is_empty());
    }

    #[test]
    fn barycentrics_reconstruct_the_hit_point() {
        let t = tri([-1.0, -1.0, -2.0], [1.0, -1.0, -3.0], [0.0, 1.0, -4.0], 0);
        let bvh = Bvh::build(&[t]);
        let (o, d) = (DVec3::ZERO, DVec3::new(0.1, 0.05, -1.0));
        let mut got = None;
        bvh.for_each_hit(&[t], o, d, 0.0, 100.0, |h| got = Some(h));
        let h = got.unwrap();
        let p = t.v[0] * h.bary[0] + t.v[1] * h.bary[1] + t.v[2] * h.bary[2];
        assert!((p - (o + d * h.t)).length() < 1e-12);
    }

    #[test]
    fn identical_centroids_do_not_recurse_forever() {
        let tris: Vec<_> = (0..1000)
            .map(|i| tri([-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [0.0, 2.0, -1.0], i))
            .collect();
        assert_eq!(hits(&tris, [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]).len(), 1000);
    }

    #[test]
    fn empty_bvh_reports_nothing() {
        assert!(hits(&[], [0.0; 3], [0.0, 0.0, -1.0]).is_empty());
    }
}
