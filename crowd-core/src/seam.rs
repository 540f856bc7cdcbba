//! UV-guided mesh rebuilding (PAPER.md, "Algorithm 1"): turn per-corner attributes into a vertex list
//! where every vertex has exactly one position, normal, UV, material and skin, plus the seam table that
//! ties back together the vertices that are one point of the surface.
//!
//! Importers and the procedural generator describe a mesh corner by corner (corner `3t + k` is corner `k`
//! of triangle `t`), each corner with the attributes it has in that triangle. [`rebuild`] gives each
//! distinct combination of attributes its own vertex (so a texture seam, a hard edge or a material border
//! splits a vertex in two), and [`seam_table`] groups the resulting vertices by identical position AND
//! identical skin weights. LOD welds a group for topology, so a seam stays closed and a triangle soup
//! (glTF without indices, flat-shaded meshes) is still one connected surface.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

use crate::error::{CoreError, Result};
use crate::mesh::{SeamTable, SourceMesh, MAX_INFLUENCES};

/// The attributes of one triangle corner, as the file (or generator) gives them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corner {
    /// Position in model space.
    pub position: Vec3,
    /// Unit normal.
    pub normal: Vec3,
    /// Texture coordinate (zero when there is none).
    pub uv: Vec2,
    /// Material index.
    pub material: u32,
    /// Joint indices of the skin; slots with weight 0 are unused.
    pub joints: [u16; MAX_INFLUENCES],
    /// Skin weights, normalized, largest first.
    pub weights: [f32; MAX_INFLUENCES],
    /// The vertex of the file this corner uses (its index before rebuilding). Corners with different
    /// sources are never merged into one vertex, so `SourceMesh::source_index` stays exact.
    pub source: u32,
}

/// Builds a [`SourceMesh`] from a triangle list given corner by corner.
///
/// Two corners become the same vertex exactly when every attribute (bit for bit, with -0.0 equal to
/// 0.0) and the source vertex agree; vertices are numbered in order of first use and triangles keep the
/// order and winding of the corners. The seam table comes from [`seam_table`]. `flat_shaded` and
/// `has_uvs` are left false for the caller to set.
///
/// Fails when the number of corners is not a multiple of three or does not fit `u32` indices.
pub fn rebuild(corners: &[Corner]) -> Result<SourceMesh> {
    if corners.len() % 3 != 0 {
        return Err(CoreError::invalid(
            "mesh rebuild",
            format!("{} corners do not make whole triangles", corners.len()),
        ));
    }
    if corners.len() > u32::MAX as usize / 2 {
        return Err(CoreError::Limit {
            context: "mesh rebuild".into(),
            what: format!("{} corners", corners.len()),
            limit: u32::MAX as u64 / 2,
        });
    }
    let mut mesh = SourceMesh::default();
    let mut index: HashMap<CornerKey, u32> = HashMap::with_capacity(corners.len() / 2);
    let mut triangles = Vec::with_capacity(corners.len() / 3);
    let mut tri = [0u32; 3];
    for (i, c) in corners.iter().enumerate() {
        let next = mesh.positions.len() as u32;
        let v = *index.entry(CornerKey::of(c)).or_insert_with(|| {
            mesh.positions.push(c.position);
            mesh.normals.push(c.normal);
            mesh.uvs.push(c.uv);
            mesh.joints.push(c.joints);
            mesh.weights.push(c.weights);
            mesh.vertex_materials.push(c.material);
            mesh.source_index.push(c.source);
            next
        });
        tri[i % 3] = v;
        if i % 3 == 2 {
            triangles.push(tri);
        }
    }
    mesh.triangles = triangles;
    mesh.seams = seam_table(&mesh.positions, &mesh.joints, &mesh.weights);
    Ok(mesh)
}

/// Groups vertices that stand for one surface point: identical position and identical skin (the same
/// set of (joint, weight) pairs with non-zero weight, in any slot order). Groups are numbered in order of
/// their first vertex.
///
/// The slices must have one entry per vertex; extra entries of the longer ones are ignored.
pub fn seam_table(
    positions: &[Vec3],
    joints: &[[u16; MAX_INFLUENCES]],
    weights: &[[f32; MAX_INFLUENCES]],
) -> SeamTable {
    let n = positions.len().min(joints.len()).min(weights.len());
    let mut groups: HashMap<([u32; 3], SkinKey), u32> = HashMap::new();
    let ids: Vec<u32> = (0..n)
        .map(|v| {
            let key = (vec3_bits(positions[v]), skin_key(&joints[v], &weights[v]));
            let next = groups.len() as u32;
            *groups.entry(key).or_insert(next)
        })
        .collect();
    SeamTable::from_groups(&ids)
}

/// A skin as sorted (joint, weight bits) pairs.
type SkinKey = [(u16, u32); MAX_INFLUENCES];

/// Everything that makes a corner distinct, as hashable bits.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
struct CornerKey {
    source: u32,
    material: u32,
    position: [u32; 3],
    normal: [u32; 3],
    uv: [u32; 2],
    skin: SkinKey,
}

impl CornerKey {
    fn of(c: &Corner) -> Self {
        CornerKey {
            source: c.source,
            material: c.material,
            position: vec3_bits(c.position),
            normal: vec3_bits(c.normal),
            uv: [bits(c.uv.x), bits(c.uv.y)],
            skin: skin_key(&c.joints, &c.weights),
        }
    }
}

/// The bits of a float with -0.0 folded onto 0.0 (they are the same point).
fn bits(x: f32) -> u32 {
    if x == 0.0 {
        0
    } else {
        x.to_bits()
    }
}

fn vec3_bits(v: Vec3) -> [u32; 3] {
    [bits(v.x), bits(v.y), bits(v.z)]
}

/// The skin as a canonical list: non-zero (joint, weight) pairs sorted by joint, zero-padded. Slot order
/// and the joint named by an unused slot do not change the skin.
fn skin_key(joints: &[u16; MAX_INFLUENCES], weights: &[f32; MAX_INFLUENCES]) -> SkinKey {
    let mut key = [(0u16, 0u32); MAX_INFLUENCES];
    let mut n = 0;
    for k in 0..MAX_INFLUENCES {
        if weights[k] != 0.0 {
            key[n] = (joints[k], bits(weights[k]));
            n += 1;
        }
    }
    key[..n].sort_unstable();
    key
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corner(p: [f32; 3], uv: [f32; 2], source: u32) -> Corner {
        Corner {
            position: Vec3::from(p),
            normal: Vec3::Z,
            uv: Vec2::from(uv),
            material: 0,
            joints: [0; 4],
            weights: [1.0, 0.0, 0.0, 0.0],
            source,
        }
    }

    #[test]
    fn shared_corners_become_one_vertex() {
        // A quad as two triangles sharing the diagonal, same source vertices: 4 vertices.
        let c = [
            corner([0.0, 0.0, 0.0], [0.0, 0.0], 0),
            corner([1.0, 0.0, 0.0], [1.0, 0.0], 1),
            corner([1.0, 1.0, 0.0], [1.0, 1.0], 2),
            corner([0.0, 0.0, 0.0], [0.0, 0.0], 0),
            corner([1.0, 1.0, 0.0], [1.0, 1.0], 2),
            corner([0.0, 1.0, 0.0], [0.0, 1.0], 3),
        ];
        let m = rebuild(&c).unwrap();
        assert_eq!(m.vertex_count(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.seams.group_count(), 4);
        assert_eq!(m.source_index, vec![0, 1, 2, 3]);
    }

    #[test]
    fn uv_seam_splits_vertex_but_keeps_one_group() {
        // The same source vertex with two UVs (a texture seam) gives two vertices in one group.
        let c = [
            corner([0.0, 0.0, 0.0], [0.0, 0.0], 0),
            corner([1.0, 0.0, 0.0], [1.0, 0.0], 1),
            corner([1.0, 1.0, 0.0], [1.0, 1.0], 2),
            corner([0.0, 0.0, 0.0], [0.5, 0.5], 0),
            corner([1.0, 1.0, 0.0], [1.0, 1.0], 2),
            corner([0.0, 1.0, 0.0], [0.0, 1.0], 3),
        ];
        let m = rebuild(&c).unwrap();
        assert_eq!(m.vertex_count(), 5);
        assert_eq!(m.seams.group_count(), 4);
        assert_eq!(m.seams.partners(0), &[0, 3]);
        assert_eq!(m.source_index[3], 0);
    }

    #[test]
    fn soup_is_welded_by_position_and_skin_only() {
        // Two triangles of a soup (distinct sources) meeting at a position: one group there, unless
        // the skins differ.
        let mut c = vec![
            corner([0.0, 0.0, 0.0], [0.0, 0.0], 0),
            corner([1.0, 0.0, 0.0], [0.0, 0.0], 1),
            corner([0.0, 1.0, 0.0], [0.0, 0.0], 2),
            corner([-0.0, 0.0, 0.0], [0.0, 0.0], 3),
            corner([0.0, 1.0, 0.0], [0.0, 0.0], 4),
            corner([-1.0, 0.0, 0.0], [0.0, 0.0], 5),
        ];
        c[4].joints = [1, 0, 0, 0];
        let m = rebuild(&c).unwrap();
        assert_eq!(m.vertex_count(), 6);
        // Origin (0 and 3, -0.0 == 0.0) welded; (0,1,0) split because vertex 4 has another skin.
        assert_eq!(m.seams.group_count(), 5);
        assert_eq!(m.seams.partners(0), &[0, 3]);
        assert_eq!(m.seams.partners(2), &[2]);
    }

    #[test]
    fn skin_key_ignores_slot_order_and_unused_joints() {
        let a = skin_key(&[3, 5, 9, 0], &[0.5, 0.5, 0.0, 0.0]);
        let b = skin_key(&[5, 3, 0, 7], &[0.5, 0.5, 0.0, 0.0]);
        assert_eq!(a, b);
        let c = skin_key(&[5, 4, 0, 7], &[0.5, 0.5, 0.0, 0.0]);
        assert_ne!(a, c);
    }

    #[test]
    fn partial_triangle_is_an_error() {
        let c = [corner([0.0; 3], [0.0; 2], 0); 4];
        assert!(rebuild(&c).is_err());
    }
}
