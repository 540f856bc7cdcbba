//! A surface under construction: shared points (one per place on the surface, with its skin) and
//! triangles whose corners carry their own UV and material. Turning it into a [`SourceMesh`] splits a
//! point into one vertex per distinct (UV, material) it is seen with, and the seam table ties them
//! back together: a procedural mesh has real UV seams, like an imported one.

use super::skin::Skin;
use crate::error::Result;
use crate::mesh::SourceMesh;
use crate::seam;
use glam::{Vec2, Vec3};

/// One corner of a triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Corner {
    /// The surface point.
    pub point: u32,
    /// Texture coordinates at this corner.
    pub uv: Vec2,
    /// Material of the triangle.
    pub material: u32,
}

/// Points and triangles of a procedural character before seam splitting.
#[derive(Clone, Debug, Default)]
pub(crate) struct Surface {
    /// Positions of the surface points.
    pub points: Vec<Vec3>,
    /// Skin of each point.
    pub skins: Vec<Skin>,
    /// Counter-clockwise triangles, seen from outside.
    pub faces: Vec<[Corner; 3]>,
}

impl Surface {
    /// Adds a point and returns its index.
    pub fn point(&mut self, p: Vec3, skin: Skin) -> u32 {
        self.points.push(p);
        self.skins.push(skin);
        (self.points.len() - 1) as u32
    }

    /// Adds a triangle.
    pub fn tri(&mut self, c: [Corner; 3]) {
        self.faces.push(c);
    }

    /// Adds a quad `a b c d`, counter-clockwise from outside, as two triangles split along its
    /// shorter diagonal (better-shaped triangles where a tube bends).
    pub fn quad(&mut self, [a, b, c, d]: [Corner; 4]) {
        let p = |c: Corner| self.points[c.point as usize];
        if p(a).distance_squared(p(c)) <= p(b).distance_squared(p(d)) {
            self.faces.push([a, b, c]);
            self.faces.push([a, c, d]);
        } else {
            self.faces.push([a, b, d]);
            self.faces.push([b, c, d]);
        }
    }

    /// Moves every point by `d`.
    pub fn translate(&mut self, d: Vec3) {
        for p in &mut self.points {
            *p += d;
        }
    }

    /// Smooth normals per point: the area-weighted sum of the normals of the triangles around it.
    fn point_normals(&self) -> Vec<Vec3> {
        let mut n = vec![Vec3::ZERO; self.points.len()];
        for f in &self.faces {
            let [a, b, c] = f.map(|c| self.points[c.point as usize]);
            let fn_ = (b - a).cross(c - a);
            for c in f {
                n[c.point as usize] += fn_;
            }
        }
        n.into_iter()
            .map(|v| v.try_normalize().unwrap_or(Vec3::Y))
            .collect()
    }

    /// The mesh: one vertex per distinct (point, UV, material), through the importers' UV-guided
    /// rebuilding ([`crate::seam::rebuild`]), so the seam table groups the vertices of each point exactly
    /// as it does for a file. Normals are the point's, so seams do not show in shading.
    pub fn into_mesh(self) -> Result<SourceMesh> {
        let normals = self.point_normals();
        let corners: Vec<seam::Corner> = self
            .faces
            .iter()
            .flatten()
            .map(|c| {
                let p = c.point as usize;
                seam::Corner {
                    position: self.points[p],
                    normal: normals[p],
                    uv: c.uv,
                    material: c.material,
                    joints: self.skins[p].joints,
                    weights: self.skins[p].weights,
                    source: c.point,
                }
            })
            .collect();
        let mut m = seam::rebuild(&corners)?;
        m.flat_shaded = false;
        m.has_uvs = true;
        Ok(m)
    }
}
