//! Continuous LOD: the collapse map of a character and the runtime that extracts any level as a prefix
//! (PAPER.md "Continuous LOD"; METHODS.md "Progressive meshes and the collapse map").

use crate::mesh::SourceMesh;

/// A character's progressive mesh. Vertices are renumbered in reverse order of removal, so every level
/// n is the first n vertices, and triangles are sorted so that every level is a prefix of `triangles`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LodMesh {
    /// For each new vertex index, the vertex of the [`SourceMesh`] it is.
    pub vertex_order: Vec<u32>,
    /// `collapse[i] < i` for i > 0 (and `collapse[0] == 0`): where vertex i goes when it is removed.
    pub collapse: Vec<u32>,
    /// Triangles in new vertex numbering at full detail, those removed first last.
    pub triangles: Vec<[u32; 3]>,
    /// `tri_count[n]` for `n` in `0..=V`: how many leading triangles survive with n vertices.
    pub tri_count: Vec<u32>,
    /// `error[n]` for `n` in `0..=V`: an upper bound, in model units, of the distance between the full
    /// mesh and the mesh at level `level_at_least(n)`; non-increasing in n, 0 at V.
    pub error: Vec<f32>,
    /// `level_up[n]` for `n` in `0..=V`: the smallest offered level >= n (a level that splits no seam
    /// group). `level_up[V] == V`.
    pub level_up: Vec<u32>,
}

impl LodMesh {
    /// The trivial progressive mesh: the full mesh is the only level offered.
    pub fn full_only(mesh: &SourceMesh) -> LodMesh {
        let v = mesh.vertex_count();
        let t = mesh.triangle_count() as u32;
        LodMesh {
            vertex_order: (0..v as u32).collect(),
            collapse: (0..v as u32).map(|i| i.saturating_sub(1)).collect(),
            triangles: mesh.triangles.clone(),
            tri_count: (0..=v).map(|n| if n == v { t } else { 0 }).collect(),
            error: (0..=v)
                .map(|n| if n == v { 0.0 } else { f32::INFINITY })
                .collect(),
            level_up: vec![v as u32; v + 1],
        }
    }

    /// Number of vertices at full detail.
    pub fn vertex_count(&self) -> u32 {
        self.vertex_order.len() as u32
    }

    /// The nearest offered level at or above `n` (clamped to the full mesh).
    pub fn level_at_least(&self, n: u32) -> u32 {
        self.level_up[(n as usize).min(self.level_up.len() - 1)]
    }

    /// The offered levels, ascending.
    pub fn offered_levels(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self.level_up.clone();
        v.dedup();
        v
    }

    /// The smallest offered level whose bound is at most `e` (the full mesh when none coarser is).
    pub fn level_for_error(&self, e: f32) -> u32 {
        // error is non-increasing in n: binary search for the first n with error[n] <= e.
        let first = self.error.partition_point(|&x| x > e) as u32;
        self.level_at_least(first)
    }

    /// Writes the triangles of level `level_at_least(n)` into `out` (cleared first), every index below
    /// that level; returns the level used. This is the loop the GPU runs one triangle a thread.
    pub fn extract(&self, n: u32, out: &mut Vec<[u32; 3]>) -> u32 {
        let n = self.level_at_least(n);
        out.clear();
        let t = self.tri_count[n as usize] as usize;
        out.extend(
            self.triangles[..t]
                .iter()
                .map(|tri| tri.map(|i| walk(&self.collapse, i, n))),
        );
        n
    }
}

/// Follows the collapse map from `i` until the index is below `n`.
#[inline]
pub fn walk(collapse: &[u32], mut i: u32, n: u32) -> u32 {
    while i >= n {
        i = collapse[i as usize];
    }
    i
}
