// The fragment lists' node pool and per-pixel heads (group 1): what list.wgsl's passes
// and the one-pass composite (onepass.wgsl) share.
//
// On the one-pass path a pixel may instead own `list.slots` fragment slots in a
// contiguous array, found by the pixel's own counter. A slot costs one atomic add on
// that counter and no pointer to follow; the pool's append costs two atomics, one of
// them on a counter every fragment of the frame contends for (docs/peeling.md).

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
    // Slots per pixel (0: the fragments go to the pool).
    slots: u32,
    // Meshes from this id on are labels (the model's meshes come first).
    first_label: u32,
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
    // Pixels with more fragments than slots (slots only).
    beyond_slots: atomic<u32>,
}

// Fragments one invocation sorts in its private memory.
const MAX_PER_PIXEL: u32 = 64u;

@group(1) @binding(0) var<uniform> list: ListParams;
@group(1) @binding(1) var<storage, read_write> heads: array<atomic<u32>>;
@group(1) @binding(2) var<storage, read_write> nodes: array<Node>;
@group(1) @binding(3) var<storage, read_write> summary: Summary;
// Layers per pixel, written by sort_pixels.
@group(1) @binding(4) var<storage, read_write> layer_counts: array<u32>;
// Binding 5 is the pixels' fragment counters: atomic in the collect pass (list.wgsl),
// read plainly by the one-pass composite (onepass.wgsl).
// Pixel p's slots are [p * list.slots ..][.. list.slots] (4 or 8 of them) of two
// arrays: depths (binding 6: scalars here, vectors of four in the composite) and
// fragments (binding 7, `pack_slot`), split so that each stays within an adapter's
// largest storage binding (lavapipe's is 128 MiB) and the sort reads depths alone.
//
// Why so few stores: llvmpipe runs each storage access as a loop over the lanes (and
// in it, component by component, each with a bounds check), and each such loop cost
// the collect about 2 ms per 0.7 M fragments (a third of the pass for the bunny at
// 1024² when a slot took seven stores).
@group(1) @binding(7) var<storage, read_write> slot_fragments: array<vec4<u32>>;

const PRIMITIVE_BITS: u32 = 24u;

// A slot's fragment in one vector: its id in w, packing the mesh (< 256) above the
// primitive (< 2^24) so that one comparison orders fragments as `precedes` does (the
// host sends larger scenes to the lists); in xyz the bits of its normal, or on a label
// (`is_label_mesh`) its glyph coverage in x. A model's coverage is 1, and a label's normal
// never affects its sample: sample.wgsl gives a label its colour as is and its opacity
// times the coverage. Bits, not floats, so that no value is ever canonicalised on the way.
fn pack_slot(s: Node) -> vec4<u32> {
    let normal = bitcast<vec3<u32>>(vec3<f32>(s.nx, s.ny, s.nz));
    let coverage = vec3<u32>(bitcast<u32>(s.coverage), 0u, 0u);
    return vec4<u32>(select(normal, coverage, is_label_mesh(s.mesh)), (s.mesh << PRIMITIVE_BITS) | s.primitive);
}

// The id of a packed slot (ordered as `precedes` orders fragments).
fn slot_id(f: vec4<u32>) -> u32 {
    return f.w;
}

// Whether mesh id `mesh` is a label's: the one rule that both the collect pass, packing
// a slot, and the composite, unpacking it, apply.
fn is_label_mesh(mesh: u32) -> bool {
    return LABELS && mesh >= list.first_label;
}

// The 8×8 tiles of the image, where fragments are in slots: [0, T) whether tile t has a
// fragment (set by the collect pass), [T, 2T) the tiles that have, [2T, 3T) those that
// have not (listed by compact_tiles), then the two counts, then (at 3T + BACKGROUND_AT)
// the background as a packed pixel and as four f32 bits. The composite runs over the
// first list; the host reads [2T, 3T + BACKGROUND_AT + 5) back and writes the
// background over the second (FragmentLists::fill_empty_tiles).
@group(1) @binding(8) var<storage, read_write> tiles: array<u32>;

const TILE: u32 = 8u;
// Where the background follows the two counts (gpu::list::TILE_TAIL_WORDS: 2 + 5).
const BACKGROUND_AT: u32 = 2u;
// Workgroups per row of a tile dispatch (rows: dispatch_tiles).
const TILE_ROW: u32 = 32u;

fn tiles_across() -> u32 {
    return (list.width + TILE - 1u) / TILE;
}

fn tile_total() -> u32 {
    return tiles_across() * ((list.height + TILE - 1u) / TILE);
}

// Where slot k of a pixel is in the fragments: slot-major, so that the fragments of
// neighbouring pixels (a triangle's) share cache lines.
fn slot_index(pixel: u32, k: u32) -> u32 {
    return k * list.width * list.height + pixel;
}

// A packed slot's fragment at `depth` (its layer's) as a node without a link.
fn unpack_slot(f: vec4<u32>, depth: f32) -> Node {
    let mesh = f.w >> PRIMITIVE_BITS;
    let n = bitcast<vec3<f32>>(f.xyz);
    let coverage = select(1.0, n.x, is_label_mesh(mesh));
    return Node(depth, mesh, f.w & ((1u << PRIMITIVE_BITS) - 1u), coverage, n.x, n.y, n.z, 0u);
}

// Whether fragment a represents a layer before b: lowest mesh, then first primitive.
fn precedes(a: Node, b: Node) -> bool {
    return a.mesh < b.mesh || (a.mesh == b.mesh && a.primitive < b.primitive);
}


