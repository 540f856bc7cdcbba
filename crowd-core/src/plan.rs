//! Allocation (DESIGN.md "One frame", step 4): exclusive prefix sums, in instance order, of each
//! visible instance's vertex count `n_i` and index count `3 * tri_count[n_i]`, giving its range in the
//! frame's one vertex buffer and one index buffer. Integer sums in a fixed order: deterministic.

use crate::error::{CoreError, Result};
use crate::frame::{FramePlan, PlannedInstance};
use crate::policy::SelectInput;

/// Fills `plan` (its buffers reused) from the candidates of `input` and their chosen `levels`.
/// Candidates given no vertices are left out and counted as culled, with the `instance_count -
/// candidates` the frustum culled. Fails, leaving the plan empty, when the frame's vertices or
/// indices exceed `max_vertices` or `u32` offsets.
pub fn allocate(
    input: &SelectInput<'_>,
    levels: &[u32],
    instance_count: usize,
    max_vertices: u64,
    plan: &mut FramePlan,
) -> Result<()> {
    plan.instances.clear();
    plan.vertices = 0;
    plan.triangles = 0;
    plan.culled = instance_count.saturating_sub(input.candidates.len()) as u32;
    let mut v: u64 = 0;
    let mut t: u64 = 0;
    for (c, &n) in input.candidates.iter().zip(levels) {
        if n == 0 {
            plan.culled += 1;
            continue;
        }
        let lod = input.lod(c);
        let tris = lod.tri_count[(n as usize).min(lod.tri_count.len() - 1)];
        plan.instances.push(PlannedInstance {
            id: c.id,
            n,
            t: tris,
            // Checked below: the totals bound every offset.
            vertex_offset: v as u32,
            index_offset: (3 * t) as u32,
        });
        v += n as u64;
        t += tris as u64;
    }
    let limit = max_vertices.min(u32::MAX as u64);
    if v > limit || 3 * t > u32::MAX as u64 {
        plan.instances.clear();
        let (what, limit) = if v > limit {
            (format!("{v} frame vertices"), limit)
        } else {
            (format!("{} frame indices", 3 * t), u32::MAX as u64)
        };
        return Err(CoreError::Limit {
            context: "frame plan".into(),
            what: format!("{what} (lower the detail or set a --budget)"),
            limit,
        });
    }
    plan.vertices = v;
    plan.triangles = t;
    Ok(())
}
