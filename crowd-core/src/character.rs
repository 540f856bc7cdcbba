//! A character: mesh, skeleton, clips and materials, as imported or generated.

use crate::clip::Clip;
use crate::material::Material;
use crate::mesh::SourceMesh;
use crate::skeleton::Skeleton;

/// One source character that many instances share.
#[derive(Clone, Debug, PartialEq)]
pub struct Character {
    /// Name (the file stem, or the procedural kind).
    pub name: String,
    /// The mesh after seam splitting.
    pub mesh: SourceMesh,
    /// The skeleton; a static mesh has one identity joint.
    pub skeleton: Skeleton,
    /// Animation clips.
    pub clips: Vec<Clip>,
    /// Materials, indexed by `mesh.vertex_materials`.
    pub materials: Vec<Material>,
    /// Problems that import fixed, each with its count.
    pub warnings: Vec<String>,
    /// Vertex count of the file before seam splitting.
    pub source_vertices: usize,
}

impl Character {
    /// Index of the clip called `name`.
    pub fn clip_index(&self, name: &str) -> Option<usize> {
        self.clips.iter().position(|c| c.name == name)
    }

    /// Largest extent of the rest-pose bounds, used to scale agreement tolerances.
    pub fn height(&self) -> f32 {
        let (lo, hi) = self.mesh.bounds();
        (hi - lo).max_element().max(f32::EPSILON)
    }
}
