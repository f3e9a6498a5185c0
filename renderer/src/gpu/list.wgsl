// Per-pixel fragment lists: exact layers from one geometry pass (see docs/peeling.md).
//
// `fs_collect` (the only geometry pass) appends every fragment that depth peeling would
// see to its pixel's linked list in a node pool of declared size. `sort_pixels` sorts
// each pixel's list by depth and merges coincident fragments by the same rules as
// peel.wgsl: a layer's depth is its nearest fragment, its members lie within EPS of it,
// and its representative has the lowest mesh index, then the lowest primitive index.
// Layer c is written into the c-th node of the pixel's list. Then, per layer, two
// full-screen passes write exactly what peel.wgsl's passes write: `fs_layer_depth` the
// layer's depth (as fs_peel), `fs_layer_surface` its normal and mesh (as fs_resolve),
// so the shade pass is the same for both strategies.
//
// Nothing is dropped silently: a fragment that finds the pool full is still counted in
// `summary.offered`, a pixel with more fragments than one invocation can sort is
// counted in `summary.overflowed`, and the host turns either into an error (or, when
// the strategy is `auto`, into a fallback to depth peeling).
//
// raster.wgsl and list_nodes.wgsl are prepended (and `enable primitive_index;` before them).

@group(1) @binding(5) var<storage, read_write> counts: array<atomic<u32>>;
@group(1) @binding(6) var<storage, read_write> slot_depths: array<f32>;

// Two stores per fragment (see list_nodes.wgsl).
fn store_slot(pixel: u32, k: u32, s: Node) {
    slot_depths[pixel * list.slots + k] = s.depth;
    slot_fragments[slot_index(pixel, k)] = pack_slot(s);
}

// The fragment as depth peeling sees it (`next` 0), or depth 2 where peeling would not
// see it: fs_peel's depth test against the cleared value 1 keeps only d < 1, and a
// label's fragment exists only where its glyph has ink. `towards_eye` must come from
// derivatives taken before any branch that depends on the fragment.
fn seen_fragment(in: VsOut, towards_eye: vec3<f32>, front: bool, primitive: u32) -> Node {
    let d = fragment_depth(in);
    let cov = coverage(in);
    if !(d < 1.0) || !(cov > 0.0) {
        return Node(2.0, 0u, 0u, 0.0, 0.0, 0.0, 0.0, 0u);
    }
    let n = surface_normal(in.view_normal, towards_eye, front);
    return Node(d, in.mesh, primitive, cov, n.x, n.y, n.z, 0u);
}

// Links the fragment into its pixel's list in the pool (or counts it as offered to a
// full pool).
fn append_to_pool(pixel: u32, fragment: Node) {
    let i = atomicAdd(&summary.offered, 1u);
    if i >= list.capacity {
        return;
    }
    var node = fragment;
    node.next = atomicExchange(&heads[pixel], i + 1u);
    nodes[i] = node;
}

// The per-layer path's collect: every fragment into the pool.
@fragment
fn fs_collect(in: VsOut, @builtin(front_facing) front: bool, @builtin(primitive_index) primitive: u32) {
    let towards_eye = -cross(dpdx(in.view_pos), dpdy(in.view_pos));
    let fragment = seen_fragment(in, towards_eye, front, primitive);
    if fragment.depth > 1.0 {
        return;
    }
    append_to_pool(u32(in.clip.y) * list.width + u32(in.clip.x), fragment);
}

// The one-pass path's collect into slots: a pixel's first `list.slots` fragments into
// its slots. The counter counts every fragment, so that the composite knows when a
// pixel had more (it then counts the pixel in `summary.beyond_slots`, and the host
// renders again). Nothing goes to the pool: llvmpipe would run the pool's atomics,
// masked, for every fragment (see onepass.wgsl).
@fragment
fn fs_collect_slots(in: VsOut, @builtin(front_facing) front: bool, @builtin(primitive_index) primitive: u32) {
    let towards_eye = -cross(dpdx(in.view_pos), dpdy(in.view_pos));
    let fragment = seen_fragment(in, towards_eye, front, primitive);
    if fragment.depth > 1.0 {
        return;
    }
    let pixel = u32(in.clip.y) * list.width + u32(in.clip.x);
    let slot = atomicAdd(&counts[pixel], 1u);
    if slot < list.slots {
        store_slot(pixel, slot, fragment);
    }
    if slot == 0u {
        tiles[(u32(in.clip.y) / TILE) * tiles_across() + u32(in.clip.x) / TILE] = 1u;
    }
}

// The tile counts as compact_tiles counts them: [0] the tiles with fragments (then
// x, y, z of the composite's dispatch over them, from dispatch_tiles), [3] those
// without (group 2: bound apart, because a dispatch cannot read its own indirect
// arguments as storage).
@group(2) @binding(0) var<storage, read_write> tile_dispatch: array<atomic<u32>, 6>;

// Lists the tiles with fragments and those without (their order does not matter: a
// tile with fragments is composited by one workgroup, one without is filled by the host).
@compute @workgroup_size(64)
fn compact_tiles(@builtin(global_invocation_id) id: vec3<u32>) {
    let total = tile_total();
    if id.x >= total {
        return;
    }
    if tiles[id.x] != 0u {
        tiles[total + atomicAdd(&tile_dispatch[0], 1u)] = id.x;
    } else {
        tiles[2u * total + atomicAdd(&tile_dispatch[3], 1u)] = id.x;
    }
}

// Leaves the two counts where the composite and the host read them, and turns the
// first into the composite's dispatch, TILE_ROW workgroups per row (a dispatch has at
// most 65535 per dimension).
@compute @workgroup_size(1)
fn dispatch_tiles() {
    let total = tile_total();
    let n = atomicLoad(&tile_dispatch[0]);
    tiles[3u * total] = n;
    tiles[3u * total + 1u] = atomicLoad(&tile_dispatch[3]);
    atomicStore(&tile_dispatch[0], min(n, TILE_ROW));
    atomicStore(&tile_dispatch[1], (n + TILE_ROW - 1u) / TILE_ROW);
    atomicStore(&tile_dispatch[2], 1u);
}

@compute @workgroup_size(8, 8)
fn sort_pixels(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= list.width || id.y >= list.height {
        return;
    }
    let pixel = id.y * list.width + id.x;
    var local: array<Node, MAX_PER_PIXEL>;
    var n = 0u;
    var total = 0u;
    var link = atomicLoad(&heads[pixel]);
    // A list is a chain in the order its nodes were linked, so it ends; the bound on
    // the walk only guards against a pool the collect pass never wrote.
    while link != 0u && total < list.capacity {
        let node = nodes[link - 1u];
        if n < MAX_PER_PIXEL {
            // Insertion sort by depth as the list is read.
            var j = n;
            while j > 0u && local[j - 1u].depth > node.depth {
                local[j] = local[j - 1u];
                j -= 1u;
            }
            local[j] = node;
            n += 1u;
        }
        total += 1u;
        link = node.next;
    }
    atomicMax(&summary.longest, total);
    if total > MAX_PER_PIXEL {
        atomicAdd(&summary.overflowed, 1u);
        layer_counts[pixel] = 0u;
        return;
    }
    // Merge coincident fragments as depth peeling does, layer c into the c-th node.
    var layers = 0u;
    var i = 0u;
    link = atomicLoad(&heads[pixel]);
    while i < n {
        let nearest = local[i].depth;
        var best = i;
        var j = i + 1u;
        while j < n && local[j].depth <= nearest + list.eps {
            if precedes(local[j], local[best]) {
                best = j;
            }
            j += 1u;
        }
        var layer = local[best];
        layer.depth = nearest;
        layer.next = nodes[link - 1u].next;
        nodes[link - 1u] = layer;
        link = layer.next;
        layers += 1u;
        i = j;
    }
    layer_counts[pixel] = layers;
    atomicMax(&summary.layers, layers);
}

// A full-screen triangle.
@vertex
fn vs_fullscreen(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
    let xy = vec2<f32>(f32((v << 1u) & 2u), f32(v & 2u));
    return vec4<f32>(xy * 2.0 - 1.0, 0.0, 1.0);
}

// Index of the node holding layer k at the pixel, or -1 when it has fewer layers.
fn layer_node(position: vec4<f32>, k: u32) -> i32 {
    let pixel = u32(position.y) * list.width + u32(position.x);
    if k >= layer_counts[pixel] {
        return -1;
    }
    var link = atomicLoad(&heads[pixel]);
    for (var s = 0u; s < k; s += 1u) {
        link = nodes[link - 1u].next;
    }
    return i32(link) - 1;
}

@fragment
fn fs_layer_depth(@builtin(position) position: vec4<f32>) -> @builtin(frag_depth) f32 {
    let i = layer_node(position, list.depth_layer);
    if i < 0 {
        discard;
    }
    return nodes[i].depth;
}

struct Surface {
    @location(0) normal: vec4<f32>,
    @location(1) mesh: u32,
}

@fragment
fn fs_layer_surface(@builtin(position) position: vec4<f32>) -> Surface {
    let i = layer_node(position, list.surface_layer);
    if i < 0 {
        discard;
    }
    let node = nodes[i];
    var out: Surface;
    out.normal = vec4<f32>(node.nx, node.ny, node.nz, node.coverage);
    out.mesh = node.mesh + 1u;
    return out;
}
