//! The source mesh of a character, after import and seam splitting.

use glam::{Vec2, Vec3};

/// Most joints that influence one vertex.
pub const MAX_INFLUENCES: usize = 4;

/// A character's triangle mesh in model space (DESIGN.md: for glTF the scene's root space).
///
/// After import every vertex has exactly one position, normal, UV and material ("UV-guided mesh
/// rebuilding"); vertices that were one vertex of the file, or that share a position and skin weights,
/// are tied together by [`SeamTable`] so that LOD can weld them for topology.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceMesh {
    /// Vertex positions, model space.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals. For a flat-shaded mesh these are the face normals of the vertex's triangle.
    pub normals: Vec<Vec3>,
    /// Texture coordinates (zero where the file had none; see `has_uvs`).
    pub uvs: Vec<Vec2>,
    /// Up to four joint indices per vertex (into the skeleton); unused slots have weight 0.
    pub joints: Vec<[u16; MAX_INFLUENCES]>,
    /// Skin weights per vertex, summing to 1, sorted largest first.
    pub weights: Vec<[f32; MAX_INFLUENCES]>,
    /// Counter-clockwise triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Material index of each vertex (every vertex belongs to exactly one material, so each triangle does).
    pub vertex_materials: Vec<u32>,
    /// For each vertex, the vertex of the file it came from (before seam splitting; for several
    /// primitives counted through them in file order).
    pub source_index: Vec<u32>,
    /// Which vertices share a position and skin weights.
    pub seams: SeamTable,
    /// True when the file gave no normals and the mesh is shaded by each triangle's own normal.
    pub flat_shaded: bool,
    /// True when the file gave texture coordinates.
    pub has_uvs: bool,
}

impl SourceMesh {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Material of a triangle: that of its first vertex (all three agree after seam splitting).
    pub fn triangle_material(&self, t: usize) -> u32 {
        self.vertex_materials[self.triangles[t][0] as usize]
    }

    /// Axis-aligned bounds of the positions, `(min, max)`; zero for an empty mesh.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        if self.positions.is_empty() {
            return (Vec3::ZERO, Vec3::ZERO);
        }
        self.positions.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        )
    }
}

/// Groups of vertices that stand for one point of the surface: the same position and the same skin
/// weights (split apart only because their UVs, normals or materials differ, or because the file was a
/// triangle soup). Stored as compressed rows so that both "my group" and "my partners" are O(1).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SeamTable {
    /// Group of each vertex, `0..group_count()`.
    pub group_of: Vec<u32>,
    /// Start of each group's members in `members`; `group_count() + 1` entries.
    pub group_start: Vec<u32>,
    /// Vertices of every group, group after group, ascending within a group.
    pub members: Vec<u32>,
}

impl SeamTable {
    /// Builds the table from each vertex's group id (ids need not be dense or sorted).
    pub fn from_groups(ids: &[u32]) -> Self {
        let mut remap = std::collections::HashMap::new();
        let mut group_of = Vec::with_capacity(ids.len());
        for &id in ids {
            let next = remap.len() as u32;
            group_of.push(*remap.entry(id).or_insert(next));
        }
        let count = remap.len();
        let mut group_start = vec![0u32; count + 1];
        for &g in &group_of {
            group_start[g as usize + 1] += 1;
        }
        for i in 0..count {
            group_start[i + 1] += group_start[i];
        }
        let mut fill = group_start.clone();
        let mut members = vec![0u32; ids.len()];
        for (v, &g) in group_of.iter().enumerate() {
            members[fill[g as usize] as usize] = v as u32;
            fill[g as usize] += 1;
        }
        SeamTable {
            group_of,
            group_start,
            members,
        }
    }

    /// A table where every vertex is its own group.
    pub fn identity(vertex_count: usize) -> Self {
        let ids: Vec<u32> = (0..vertex_count as u32).collect();
        Self::from_groups(&ids)
    }

    /// Number of groups (distinct surface points).
    pub fn group_count(&self) -> usize {
        self.group_start.len().saturating_sub(1)
    }

    /// The vertices of group `g`.
    pub fn group(&self, g: u32) -> &[u32] {
        let g = g as usize;
        &self.members[self.group_start[g] as usize..self.group_start[g + 1] as usize]
    }

    /// The vertices that share `v`'s surface point, `v` included.
    pub fn partners(&self, v: u32) -> &[u32] {
        self.group(self.group_of[v as usize])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seam_table_groups_and_partners() {
        let t = SeamTable::from_groups(&[7, 3, 7, 9, 3]);
        assert_eq!(t.group_count(), 3);
        assert_eq!(t.partners(0), &[0, 2]);
        assert_eq!(t.partners(4), &[1, 4]);
        assert_eq!(t.partners(3), &[3]);
    }
}
