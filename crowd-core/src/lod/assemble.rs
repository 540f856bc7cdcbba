//! From a collapse order to the [`LodMesh`] tables: vertices renumbered in reverse order of removal,
//! triangles sorted so that those removed first go last, and the per-level tables.

use super::builder::Order;
use super::topology::Welded;
use super::LodMesh;
use crate::mesh::SourceMesh;

/// Builds the tables. `bounds[k]` is the error bound after step k (non-decreasing in k).
pub fn assemble(mesh: &SourceMesh, w: &Welded, order: &Order, bounds: &[f32]) -> LodMesh {
    let v = mesh.vertex_count();
    let mut removed = vec![false; w.group_count()];
    for s in &order.steps {
        removed[s.group as usize] = true;
    }
    // New order: points never removed, then the steps from last to first, then unused vertices.
    let mut vertex_order: Vec<u32> = Vec::with_capacity(v);
    for g in 0..w.group_count() as u32 {
        if !removed[g as usize] {
            vertex_order.extend_from_slice(w.members.row(g));
        }
    }
    let base = vertex_order.len();
    for s in order.steps.iter().rev() {
        vertex_order.extend(s.members.iter().map(|m| m.0));
    }
    vertex_order.extend_from_slice(&w.unused);
    let mut new_of = vec![0u32; v];
    for (i, &old) in vertex_order.iter().enumerate() {
        new_of[old as usize] = i as u32;
    }
    let mut collapse: Vec<u32> = (0..v as u32).map(|i| i.saturating_sub(1)).collect();
    for s in &order.steps {
        for &(a, target) in &s.members {
            collapse[new_of[a as usize] as usize] = new_of[target as usize];
        }
    }
    for &a in &w.unused {
        collapse[new_of[a as usize] as usize] = 0;
    }

    // Triangles: never removed first, then by step of death, last step first.
    let death = |t: usize| order.face_death[w.triangle_face[t] as usize];
    let mut kept: Vec<u32> = (0..mesh.triangles.len() as u32)
        .filter(|&t| w.triangle_face[t as usize] != u32::MAX)
        .collect();
    kept.sort_by_key(|&t| u32::MAX - death(t as usize));
    let triangles: Vec<[u32; 3]> = kept
        .iter()
        .map(|&t| mesh.triangles[t as usize].map(|i| new_of[i as usize]))
        .collect();
    let steps = order.steps.len();
    let mut deaths_at = vec![0u32; steps];
    for &t in &kept {
        let d = death(t as usize);
        if d != u32::MAX {
            deaths_at[d as usize] += 1;
        }
    }

    // Offered levels, finest first: (vertices, triangles, bound).
    let mut offered: Vec<(usize, u32, f32)> = Vec::with_capacity(steps + w.unused.len() + 1);
    let mut alive = triangles.len() as u32;
    for j in 0..=w.unused.len() {
        offered.push((v - j, alive, 0.0));
    }
    let mut n = v - w.unused.len();
    for (k, s) in order.steps.iter().enumerate() {
        n -= s.members.len();
        alive -= deaths_at[k];
        offered.push((n, alive, bounds[k]));
    }
    debug_assert_eq!(n, base);
    let mut tri_count = vec![0u32; v + 1];
    let mut error = vec![0f32; v + 1];
    let mut level_up = vec![0u32; v + 1];
    let mut next = 0usize;
    for n in (0..=v).rev() {
        while next + 1 < offered.len() && offered[next + 1].0 >= n {
            next += 1;
        }
        let (level, t, e) = offered[next];
        tri_count[n] = t;
        error[n] = e;
        level_up[n] = level as u32;
    }
    LodMesh {
        vertex_order,
        collapse,
        triangles,
        tri_count,
        error,
        level_up,
        extract_index: Default::default(),
    }
}
