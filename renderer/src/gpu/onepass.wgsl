// The one-pass composite: for scenes that need no per-layer image (no cue reads a
// layer's neighbouring pixels, no layer is captured), everything after the collect
// pass's single geometry pass happens here, in one compute pass and in registers.
// Per pixel it reads its fragments, sorts them by depth, groups coincident fragments
// by the rule of list.wgsl's sort and peel.wgsl (a layer's depth is its nearest
// fragment, its members lie within EPS of it, its representative has the lowest mesh
// index, then the lowest primitive), shades each of the first `budget` layers with
// sample.wgsl's `shade_sample` (the next layer's distance is the next group's depth),
// composites them front to back with `under`, blends the background and packs RGBA8.
// Nothing is written per layer.
//
// Two variants, chosen by the host (gpu::shader::one_pass_source):
// - SLOTS: the fragments are in the pixel's slots (at most eight of them), and only
//   the 8×8 tiles that have any are composited (the host fills the rest with the
//   background that background_value computes). Eight
//   registers hold their depths, a sorting network orders them, and the front is
//   consumed by shifting: no private array, no pointer to follow. A pixel with more
//   fragments than it has slots is counted in `summary.beyond_slots` and left black;
//   the host renders again with more slots, or with lists.
// - LISTS: the fragments are in the pixel's linked list in the pool, read and
//   insertion-sorted into private arrays (deep scenes, or sizes whose slots would not
//   fit the memory bound).
// Both compute every sample and every sum in the same order, so they give the same bits
// (tests/one_pass.rs holds them to it).
//
// Why two variants and not one shader with both paths: llvmpipe (lavapipe) runs a
// shader's `if` bodies under a mask, never skipping them, so every invocation would
// pay for the path it does not take.
//
// It counts what list.wgsl's sort counts (the longest list, the most layers; LISTS: the
// pixels beyond MAX_PER_PIXEL; SLOTS: the pixels beyond their slots, which covers those
// as well, since slots are at most 8), so that the host knows the depth complexity and
// never loses a fragment silently. No early termination: a remaining transmittance as small
// as 1/512 can still carry a channel across an 8-bit rounding boundary (docs/peeling.md).
//
// list_nodes.wgsl, sample.wgsl and background.wgsl are prepended (gpu::shader).

@group(0) @binding(2) var<uniform> composite: Composite;
@group(0) @binding(3) var<storage, read_write> out_rgba8: array<u32>;
@group(0) @binding(4) var<storage, read_write> out_f32: array<vec4<f32>>;

// Also keep the unquantised result (for exact comparisons).
override CAPTURE: bool = false;

// The shaded sample of one layer, composited under what lies in front of it: the
// layer's depth is `nearest`, its representative `best`, the next layer's distance
// `next` (−1: none).
fn composite_layer(acc: vec4<f32>, pixel: vec2<u32>, best: Node, nearest: f32, next: f32) -> vec4<f32> {
    let surface = vec4<f32>(best.nx, best.ny, best.nz, best.coverage);
    return under(acc, shade_sample(pixel, best.mesh + 1u, nearest, surface, next, acc.a, 0.0, 0.0));
}

// #if SLOTS
// Fragments per pixel, counted by the collect pass (atomically there, read plainly here).
@group(1) @binding(5) var<storage, read_write> counts: array<u32>;
// The slots' depths, four to a vector: llvmpipe reads a vector in one pass over the
// lanes, and a scalar in one pass each.
@group(1) @binding(6) var<storage, read_write> slot_depths4: array<vec4<f32>>;

// Pads the registers beyond a pixel's fragments: after every fragment (depths are below 1).
const AFTER_ALL: f32 = 2.0;
// #endif

// #if SLOTS
// The pixel of invocation `local` of the workgroup that takes the `nth` tile of the
// list at `list_start` (`count` tiles); none (x beyond the image) where there is none.
fn tile_pixel(list_start: u32, count: u32, nth: u32, local: vec2<u32>) -> vec2<u32> {
    if nth >= count {
        return vec2<u32>(list.width, 0u);
    }
    let tile = tiles[list_start + nth];
    return vec2<u32>(tile % tiles_across(), tile / tiles_across()) * TILE + local;
}

// The background, as composite_pixels writes it where a pixel has no fragment, computed
// once, after the tiles' counts (`BACKGROUND_AT` in list_nodes.wgsl): the host writes it
// into the tiles without fragments as it reads the image back. (A dispatch that wrote
// it there, a workgroup per tile for what is a memset, took a tenth of the bunny's
// CPU time at 512² on llvmpipe: docs/benchmarks.md.)
@compute @workgroup_size(1)
fn background_value() {
    let c = over_background(vec4<f32>(0.0), composite.background);
    let at = 3u * tile_total() + BACKGROUND_AT;
    tiles[at] = pack4x8unorm(c);
    tiles[at + 1u] = bitcast<u32>(c.x);
    tiles[at + 2u] = bitcast<u32>(c.y);
    tiles[at + 3u] = bitcast<u32>(c.z);
    tiles[at + 4u] = bitcast<u32>(c.w);
}
// #endif

@compute @workgroup_size(8, 8)
// #if SLOTS
fn composite_pixels(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) local: vec3<u32>) {
    // One workgroup per tile with fragments (the others: background_value).
    let total = tile_total();
    let gid = tile_pixel(total, tiles[3u * total], wg.y * TILE_ROW + wg.x, local.xy);
// #endif
// #if LISTS
fn composite_pixels(@builtin(global_invocation_id) global: vec3<u32>) {
    let gid = global.xy;
// #endif
    let found = composite_pixel(gid);
    // The maxima change in a handful of pixels per frame, so each invocation reads them
    // and writes only a larger value. Contended read-modify-writes on one address cost
    // llvmpipe a third of this pass when every pixel did two; gathering them per
    // workgroup instead cost a barrier, whose coroutine switches took a sixth.
    if found.x > atomicLoad(&summary.longest) {
        atomicMax(&summary.longest, found.x);
    }
    if found.y > atomicLoad(&summary.layers) {
        atomicMax(&summary.layers, found.y);
    }
    // Rare, and then the render is repeated.
    if found.z > 0u {
        atomicAdd(&summary.beyond_slots, found.z);
    }
    if found.w > 0u {
        atomicAdd(&summary.overflowed, found.w);
    }
}

// Composites the pixel at `gid` (if it is in the image), and returns its fragment count,
// its layers, and 1 in z where it has more fragments than slots, in w where it has more
// than MAX_PER_PIXEL (the pixel is then left black, for the host to render again).
fn composite_pixel(gid: vec2<u32>) -> vec4<u32> {
    if gid.x >= list.width || gid.y >= list.height {
        return vec4<u32>(0u);
    }
    let pixel = gid.y * list.width + gid.x;
    var acc = vec4<f32>(0.0);
    var layers = 0u;
// #if SLOTS
    let count = counts[pixel];
    if count > list.slots {
        out_rgba8[pixel] = 0u;
        return vec4<u32>(count, 0u, 1u, 0u);
    }
    if count > 0u {
        // k: depths, s: their slots. Ties may sort either way: a group's members and its
        // representative do not depend on their order.
        let base = pixel * list.slots;
        // One vector load per four depths (the slots per pixel are 4 or 8).
        let front = slot_depths4[base / 4u];
        var k0 = front.x;
        var k1 = select(AFTER_ALL, front.y, count > 1u);
        var k2 = select(AFTER_ALL, front.z, count > 2u);
        var k3 = select(AFTER_ALL, front.w, count > 3u);
        var back = vec4<f32>(AFTER_ALL);
        if count > 4u {
            back = slot_depths4[base / 4u + 1u];
        }
        var k4 = back.x;
        var k5 = select(AFTER_ALL, back.y, count > 5u);
        var k6 = select(AFTER_ALL, back.z, count > 6u);
        var k7 = select(AFTER_ALL, back.w, count > 7u);
        var s0 = 0u;
        var s1 = 1u;
        var s2 = 2u;
        var s3 = 3u;
        var s4 = 4u;
        var s5 = 5u;
        var s6 = 6u;
        var s7 = 7u;
        if k2 < k0 {
            let k = k0; k0 = k2; k2 = k;
            let s = s0; s0 = s2; s2 = s;
        }
        if k3 < k1 {
            let k = k1; k1 = k3; k3 = k;
            let s = s1; s1 = s3; s3 = s;
        }
        if k6 < k4 {
            let k = k4; k4 = k6; k6 = k;
            let s = s4; s4 = s6; s6 = s;
        }
        if k7 < k5 {
            let k = k5; k5 = k7; k7 = k;
            let s = s5; s5 = s7; s7 = s;
        }
        if k4 < k0 {
            let k = k0; k0 = k4; k4 = k;
            let s = s0; s0 = s4; s4 = s;
        }
        if k5 < k1 {
            let k = k1; k1 = k5; k5 = k;
            let s = s1; s1 = s5; s5 = s;
        }
        if k6 < k2 {
            let k = k2; k2 = k6; k6 = k;
            let s = s2; s2 = s6; s6 = s;
        }
        if k7 < k3 {
            let k = k3; k3 = k7; k7 = k;
            let s = s3; s3 = s7; s7 = s;
        }
        if k1 < k0 {
            let k = k0; k0 = k1; k1 = k;
            let s = s0; s0 = s1; s1 = s;
        }
        if k3 < k2 {
            let k = k2; k2 = k3; k3 = k;
            let s = s2; s2 = s3; s3 = s;
        }
        if k5 < k4 {
            let k = k4; k4 = k5; k5 = k;
            let s = s4; s4 = s5; s5 = s;
        }
        if k7 < k6 {
            let k = k6; k6 = k7; k7 = k;
            let s = s6; s6 = s7; s7 = s;
        }
        if k4 < k2 {
            let k = k2; k2 = k4; k4 = k;
            let s = s2; s2 = s4; s4 = s;
        }
        if k5 < k3 {
            let k = k3; k3 = k5; k5 = k;
            let s = s3; s3 = s5; s5 = s;
        }
        if k4 < k1 {
            let k = k1; k1 = k4; k4 = k;
            let s = s1; s1 = s4; s4 = s;
        }
        if k6 < k3 {
            let k = k3; k3 = k6; k6 = k;
            let s = s3; s3 = s6; s6 = s;
        }
        if k2 < k1 {
            let k = k1; k1 = k2; k2 = k;
            let s = s1; s1 = s2; s2 = s;
        }
        if k4 < k3 {
            let k = k3; k3 = k4; k4 = k;
            let s = s3; s3 = s4; s4 = s;
        }
        if k6 < k5 {
            let k = k5; k5 = k6; k6 = k;
            let s = s5; s5 = s6; s6 = s;
        }
        // One iteration per fragment, front to back, and no loop inside: a group of
        // coincident fragments (rare) is merged across iterations, and a layer is
        // composited in the iteration of its last member. (A loop that merged each
        // group cost a sixth of this pass: llvmpipe runs a loop's body once more,
        // masked, after every lane has left, so once per layer for nothing.) For the
        // same reason this loop never tests at its top, where the first fragment is
        // certain (count > 0): it leaves after compositing the last layer.
        // `nearest` is the group's depth; `best` its representative so far, the lowest
        // id (packed ids order as `precedes`: mesh, then primitive).
        var rest = count;
        var nearest = k0;
        var best = slot_fragments[slot_index(pixel, s0)];
        loop {
            k0 = k1; k1 = k2; k2 = k3; k3 = k4; k4 = k5; k5 = k6; k6 = k7; k7 = AFTER_ALL;
            s0 = s1; s1 = s2; s2 = s3; s3 = s4; s4 = s5; s5 = s6; s6 = s7;
            rest -= 1u;
            // The group ends unless the next fragment lies within EPS of its depth.
            let ends = rest == 0u || !(k0 <= nearest + list.eps);
            if ends {
                if layers < composite.budget {
                    var next = -1.0;
// #if NEXT
                    if rest > 0u {
                        next = k0 - nearest;
                    }
// #endif
                    acc = composite_layer(acc, gid.xy, unpack_slot(best, nearest), nearest, next);
                }
                layers += 1u;
            }
            if rest == 0u {
                break;
            }
            let fragment = slot_fragments[slot_index(pixel, s0)];
            if ends {
                nearest = k0;
                best = fragment;
            } else if slot_id(fragment) < slot_id(best) {
                best = fragment;
            }
        }
    }
// #endif
// #if LISTS
    // Depths and node indices only: sorting 8 bytes per fragment instead of a node's 32.
    var depth: array<f32, MAX_PER_PIXEL>;
    var index: array<u32, MAX_PER_PIXEL>;
    var n = 0u;
    var count = 0u;
    var link = atomicLoad(&heads[pixel]);
    // As in list.wgsl: the bound only guards against a pool the collect pass never wrote.
    while link != 0u && count < list.capacity {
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
        count += 1u;
        link = nodes[i].next;
    }
    if count > MAX_PER_PIXEL {
        out_rgba8[pixel] = 0u;
        return vec4<u32>(count, 0u, 0u, 1u);
    }
    // One iteration per fragment, as in the slots' loop above (and for its reason): a
    // group is merged across iterations, and its layer composited in the iteration of
    // its last member.
    if n > 0u {
        var i = 0u;
        var nearest = depth[0];
        var best = nodes[index[0]];
        loop {
            i += 1u;
            // The group ends unless the next fragment lies within EPS of its depth.
            let ends = i == n || !(depth[i] <= nearest + list.eps);
            if ends {
                if layers < composite.budget {
                    var next = -1.0;
// #if NEXT
                    if i < n {
                        next = depth[i] - nearest;
                    }
// #endif
                    acc = composite_layer(acc, gid.xy, best, nearest, next);
                }
                layers += 1u;
            }
            if i == n {
                break;
            }
            let fragment = nodes[index[i]];
            if ends {
                nearest = depth[i];
                best = fragment;
            } else if precedes(fragment, best) {
                best = fragment;
            }
        }
    }
// #endif
    let c = over_background(acc, composite.background);
    out_rgba8[pixel] = pack4x8unorm(c);
    if CAPTURE {
        out_f32[pixel] = c;
    }
    return vec4<u32>(count, layers, 0u, 0u);
}
