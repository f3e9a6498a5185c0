// The one-pass composite: for scenes that need no per-layer image (no cue reads a
// layer's neighbouring pixels, no layer is captured), everything after the collect
// pass's single geometry pass happens here, in one compute pass and in registers.
// Per pixel it reads its fragment list, sorts it by depth, groups coincident
// fragments by the rule of list.wgsl's sort and peel.wgsl (a layer's depth is its
// nearest fragment, its members lie within EPS of it, its representative has the
// lowest mesh index, then the lowest primitive), shades each of the first `budget`
// layers with sample.wgsl's `shade_sample` (the next layer's distance is the next
// group's depth), composites them front to back with `under`, blends the background
// and packs RGBA8. Nothing is written per layer.
//
// It counts what list.wgsl's sort counts (the longest list, the most layers, the
// pixels beyond MAX_PER_PIXEL), so that the host knows the depth complexity and never
// loses a fragment silently. No early termination: a remaining transmittance as small
// as 1/512 can still carry a channel across an 8-bit rounding boundary (docs/peeling.md).
//
// list_nodes.wgsl, sample.wgsl and background.wgsl are prepended (gpu::shader).

@group(0) @binding(2) var<uniform> composite: Composite;
@group(0) @binding(3) var<storage, read_write> out_rgba8: array<u32>;
@group(0) @binding(4) var<storage, read_write> out_f32: array<vec4<f32>>;

// Also keep the unquantised result (for exact comparisons).
override CAPTURE: bool = false;

@compute @workgroup_size(8, 8)
fn composite_pixels(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= list.width || gid.y >= list.height {
        return;
    }
    let pixel = gid.y * list.width + gid.x;
    // Depths and node indices only: sorting 8 bytes per fragment instead of a node's 32.
    var depth: array<f32, MAX_PER_PIXEL>;
    var index: array<u32, MAX_PER_PIXEL>;
    var n = 0u;
    var total = 0u;
    var link = atomicLoad(&heads[pixel]);
    // As in list.wgsl: the bound only guards against a pool the collect pass never wrote.
    while link != 0u && total < list.capacity {
        let i = link - 1u;
        let d = nodes[i].depth;
        if n < MAX_PER_PIXEL {
            var j = n;
            while j > 0u && depth[j - 1u] > d {
                depth[j] = depth[j - 1u];
                index[j] = index[j - 1u];
                j -= 1u;
            }
            depth[j] = d;
            index[j] = i;
            n += 1u;
        }
        total += 1u;
        link = nodes[i].next;
    }
    if total > 0u {
        atomicMax(&summary.longest, total);
    }
    if total > MAX_PER_PIXEL {
        atomicAdd(&summary.overflowed, 1u);
        out_rgba8[pixel] = 0u;
        return;
    }
    var acc = vec4<f32>(0.0);
    var layers = 0u;
    var i = 0u;
    while i < n {
        let nearest = depth[i];
        var best = nodes[index[i]];
        var j = i + 1u;
        while j < n && depth[j] <= nearest + list.eps {
            let other = nodes[index[j]];
            if precedes(other, best) {
                best = other;
            }
            j += 1u;
        }
        if layers < composite.budget {
            var next = -1.0;
// #if NEXT
            if j < n {
                next = depth[j] - nearest;
            }
// #endif
            let surface = vec4<f32>(best.nx, best.ny, best.nz, best.coverage);
            acc = under(acc, shade_sample(gid.xy, best.mesh + 1u, nearest, surface, next, acc.a, 0.0, 0.0));
        }
        layers += 1u;
        i = j;
    }
    if layers > 0u {
        atomicMax(&summary.layers, layers);
    }
    let c = over_background(acc, composite.background);
    out_rgba8[pixel] = pack4x8unorm(c);
    if CAPTURE {
        out_f32[pixel] = c;
    }
}
