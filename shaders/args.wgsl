// One-thread kernels that reset the frame's counters and turn GPU-computed counts into dispatch and
// draw arguments, so that no count ever goes back to the CPU within a frame.

@group(0) @binding(0) var<uniform> frame: FrameUniform;
@group(0) @binding(1) var<storage, read_write> state: array<u32>;
@group(1) @binding(0) var<storage, read_write> args: array<u32>;

fn write_grid(word: u32, threads: u32) {
    let g = grid_for(threads);
    args[word] = g.x;
    args[word + 1u] = g.y;
    args[word + 2u] = g.z;
}

// Clears every counter (the scans' totals included) and records the frame's instance count.
// (Dispatched with a bind group 1 like the others of this file, though it writes no arguments.)
@compute @workgroup_size(1)
fn begin() {
    for (var w = 0u; w < STATE_WORDS; w++) {
        state[w] = 0u;
    }
    state[S_INSTANCES] = min(frame.instance_count, frame.max_planned);
}

// After compaction: the dispatch over the visible list.
@compute @workgroup_size(1)
fn args_visible() {
    write_grid(A_VISIBLE, state[T_VISIBLE]);
}

// After allocation: the dispatches over the drawn triangles and vertices (one per chunk of the
// frame buffers), and the draw itself.
@compute @workgroup_size(1)
fn args_draw() {
    let indices = min(state[S_DRAWN_INDICES], frame.max_indices);
    let vertices = min(state[S_DRAWN_VERTICES], frame.max_vertices);
    let triangles = indices / 3u;
    for (var k = 0u; k < MAX_CHUNKS; k++) {
        let t0 = min(triangles, k * frame.triangle_chunk);
        write_grid(A_TRIANGLE_CHUNKS + 4u * k, min(triangles - t0, frame.triangle_chunk));
        let v0 = min(vertices, k * frame.vertex_chunk);
        write_grid(A_VERTEX_CHUNKS + 4u * k, min(vertices - v0, frame.vertex_chunk));
    }
    args[A_DRAW] = indices;        // index_count
    args[A_DRAW + 1u] = 1u;        // instance_count
    args[A_DRAW + 2u] = 0u;        // first_index
    args[A_DRAW + 3u] = 0u;        // base_vertex
    args[A_DRAW + 4u] = 0u;        // first_instance
    // the stats record the app reads a frame late (crowd_gpu::layout::FrameStats)
    state[S_STATS] = state[T_VISIBLE];
    state[S_STATS + 1u] = vertices;
    state[S_STATS + 2u] = indices / 3u;
    state[S_STATS + 3u] = state[S_OVERFLOW];
}
