// The fragment lists' node pool and per-pixel heads (group 1): what list.wgsl's passes
// and the one-pass composite (onepass.wgsl) share.

struct Node {
    depth: f32,
    mesh: u32,
    primitive: u32,
    coverage: f32,
    nx: f32,
    ny: f32,
    nz: f32,
    // 1 + index of the next node of the pixel's list; 0 ends it.
    next: u32,
}

struct ListParams {
    width: u32,
    height: u32,
    // Nodes in the pool.
    capacity: u32,
    eps: f32,
    // The layer fs_layer_surface writes, and the one fs_layer_depth writes.
    surface_layer: u32,
    depth_layer: u32,
}

struct Summary {
    // Fragments offered to the pool, stored or not (> capacity: the pool overflowed).
    offered: atomic<u32>,
    // Most fragments at one pixel.
    longest: atomic<u32>,
    // Most layers at one pixel: the scene's depth complexity.
    layers: atomic<u32>,
    // Pixels with more than MAX_PER_PIXEL fragments.
    overflowed: atomic<u32>,
}

// Fragments one invocation sorts in its private memory.
const MAX_PER_PIXEL: u32 = 64u;

@group(1) @binding(0) var<uniform> list: ListParams;
@group(1) @binding(1) var<storage, read_write> heads: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> nodes: array<Node>;
@group(1) @binding(3) var<storage, read_write> summary: Summary;
// Layers per pixel, written by sort_pixels.
@group(1) @binding(4) var<storage, read_write> layer_counts: array<u32>;

// Whether fragment a represents a layer before b: lowest mesh, then first primitive.
fn precedes(a: Node, b: Node) -> bool {
    return a.mesh < b.mesh || (a.mesh == b.mesh && a.primitive < b.primitive);
}

