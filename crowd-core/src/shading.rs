//! What both backends must draw identically beyond the frame buffers: the per-vertex flags packed
//! into [`FrameVertex`], the ids written to the instance-id image, the light ([`Lighting`], a GPU
//! uniform) and the ground ([`GroundMesh`], a few triangles of [`FrameVertex`] drawn before the crowd).
//!
//! Conventions the GPU shaders mirror:
//! - `FrameVertex::_pad[0]` holds the vertex flags ([`VERTEX_FLAT`], [`VERTEX_GROUND`]); `_pad[1]` is 0.
//!   In WGSL the last two words are `flags: u32, _pad: u32`.
//! - Per-triangle values (flags, material, slot) are taken from the triangle's first vertex (the
//!   provoking vertex of Vulkan/WGSL `@interpolate(flat)`), never blended.
//! - The instance-id image holds the slot of the instance that owns the pixel, [`GROUND_ID`] for the
//!   ground and [`EMPTY_ID`] where nothing was drawn. A pixel "covered by a character" has an id below
//!   [`GROUND_ID`].

use crate::frame::FrameVertex;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// Vertex flag: the triangle is lit by its own geometric normal, not the interpolated one.
pub const VERTEX_FLAT: u32 = 1;
/// Vertex flag: the triangle belongs to the ground (checker colour from the UVs, no material).
pub const VERTEX_GROUND: u32 = 2;
/// The slot of ground vertices, and the id the ground writes into the instance-id image.
pub const GROUND_ID: u32 = u32::MAX - 1;
/// The id of a pixel nothing was drawn on.
pub const EMPTY_ID: u32 = u32::MAX;

impl FrameVertex {
    /// The vertex flags ([`VERTEX_FLAT`], [`VERTEX_GROUND`]), stored in `_pad[0]`.
    pub fn flags(&self) -> u32 {
        self._pad[0]
    }

    /// Sets the vertex flags (see [`FrameVertex::flags`]).
    pub fn set_flags(&mut self, flags: u32) {
        self._pad[0] = flags;
    }
}

/// One directional light, ambient light, the clear colour and the ground's colours (96 bytes, a GPU
/// uniform: six `vec4<f32>`). All colours are linear RGB; the fourth component is unused (0 or 1).
///
/// The lit colour of a surface with base colour `c` and unit normal `n` is
/// `c * (ambient + sun_color * max(dot(n, sun_direction), 0))`, then sRGB-encoded.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Lighting {
    /// Unit vector from the surface towards the sun, world space (w = 0).
    pub sun_direction: [f32; 4],
    /// Sun radiance, linear RGB.
    pub sun_color: [f32; 4],
    /// Ambient light, linear RGB.
    pub ambient: [f32; 4],
    /// Background where nothing is drawn, linear RGB (alpha 1).
    pub clear_color: [f32; 4],
    /// Ground checker colour where `floor(u) + floor(v)` is even, linear RGB.
    pub ground_color_a: [f32; 4],
    /// Ground checker colour where `floor(u) + floor(v)` is odd, linear RGB.
    pub ground_color_b: [f32; 4],
}

impl Default for Lighting {
    /// A late-morning sun from the front left, a bluish sky light and a subtle grey-green checker.
    fn default() -> Self {
        let d = Vec3::new(-0.35, 0.8, 0.45).normalize();
        Lighting {
            sun_direction: [d.x, d.y, d.z, 0.0],
            sun_color: [1.0, 0.95, 0.85, 0.0],
            ambient: [0.28, 0.31, 0.36, 0.0],
            clear_color: [0.42, 0.58, 0.80, 1.0],
            ground_color_a: [0.33, 0.34, 0.30, 1.0],
            ground_color_b: [0.29, 0.30, 0.265, 1.0],
        }
    }
}

impl Lighting {
    /// A copy with the sun direction normalised (a zero vector becomes straight up), so a hand-made
    /// light cannot make the two backends light differently.
    pub fn normalized(&self) -> Lighting {
        let d = Vec3::new(
            self.sun_direction[0],
            self.sun_direction[1],
            self.sun_direction[2],
        )
        .try_normalize()
        .unwrap_or(Vec3::Y);
        Lighting {
            sun_direction: [d.x, d.y, d.z, 0.0],
            ..*self
        }
    }
}

/// The shape of the ground: a horizontal square centred under the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    /// World height of the ground plane, metres.
    pub height: f32,
    /// How far the ground reaches from the camera, metres (give the far plane: the square's corners
    /// stay inside it).
    pub half_extent: f32,
    /// Side of one checker cell, metres.
    pub cell: f32,
}

impl Default for Ground {
    fn default() -> Self {
        Ground {
            height: 0.0,
            half_extent: 1000.0,
            cell: 2.0,
        }
    }
}

/// The ground as frame vertices and indices (a triangle list), drawn before the crowd on both backends.
/// Vertices carry [`VERTEX_GROUND`], slot [`GROUND_ID`], material 0 (unused), normal +Y, and UVs in
/// checker cells; triangles are counter-clockwise seen from above, so the ground is culled from below.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GroundMesh {
    /// Camera-relative vertices.
    pub vertices: Vec<FrameVertex>,
    /// Indices into `vertices`, three per triangle.
    pub indices: Vec<u32>,
}

impl GroundMesh {
    /// The ground both backends draw under `camera`: `ground` reaching the camera's far plane
    /// (its `half_extent` replaced by `camera.far`), around the camera's position.
    pub fn under_camera(camera: &crate::scene::Camera, ground: &Ground) -> GroundMesh {
        let g = Ground {
            half_extent: camera.far,
            ..*ground
        };
        Self::around_camera(camera.position, &g)
    }

    /// Most vertices [`GroundMesh::around_camera`] makes (the GPU backend sizes its buffers so).
    pub const MAX_VERTICES: usize = MAX_GRID_LINES * MAX_GRID_LINES;
    /// Most indices [`GroundMesh::around_camera`] makes.
    pub const MAX_INDICES: usize = (MAX_GRID_LINES - 1) * (MAX_GRID_LINES - 1) * 6;

    /// The ground square around `camera` (the camera's world position; vertices are camera-relative like
    /// the frame's). UVs are measured from a world point on a two-cell lattice near the camera, so they
    /// stay small far from the origin and the checker does not move as the camera does.
    ///
    /// The square is a grid whose lines lie at whole cells `0, 1, 2, 4, 8, ...` from the camera on
    /// each side, and its corners stay within `half_extent` of the camera. Why not two triangles:
    /// a square kilometres wide crosses the near plane under the camera and reaches past the far
    /// plane, and clipping it there in f32 moved its edges by many pixels (near the far plane the
    /// clip distances are rounding noise at 3e4 m), differently on each backend; a 161-degree camera
    /// lost a third of the CPU's ground. Graded cells keep every triangle that the near plane cuts
    /// small, and no triangle reaches the far plane.
    pub fn around_camera(camera: Vec3, ground: &Ground) -> GroundMesh {
        let cell = if ground.cell.is_finite() && ground.cell > 0.0 {
            ground.cell
        } else {
            Ground::default().cell
        };
        let half = if ground.half_extent.is_finite() && ground.half_extent > 0.0 {
            ground.half_extent
        } else {
            Ground::default().half_extent
        };
        // Origin of the UVs on the lattice of even cells, so checker parity is that of world space.
        let origin_x = (camera.x / (2.0 * cell)).floor() * 2.0 * cell;
        let origin_z = (camera.z / (2.0 * cell)).floor() * 2.0 * cell;
        let y = ground.height - camera.y;
        // Whole cells from the camera to the square's edge, its corners inside the disc `half`.
        let cells = ((half * std::f32::consts::FRAC_1_SQRT_2 * 0.999) / cell)
            .floor()
            .max(1.0);
        let mut lines = vec![0.0f32];
        let mut k = 1.0f32;
        // At most MAX_GRID_LINES / 2 entries with `cells`, so 2 * that - 1 offsets fit.
        while k < cells && lines.len() + 1 < MAX_GRID_LINES / 2 {
            lines.push(k);
            k *= 2.0;
        }
        lines.push(cells);
        let offsets: Vec<f32> = lines
            .iter()
            .rev()
            .map(|&c| -c * cell)
            .chain(lines[1..].iter().map(|&c| c * cell))
            .collect();
        let n = offsets.len();
        let mut vertices = Vec::with_capacity(n * n);
        for &dx in &offsets {
            for &dz in &offsets {
                let mut v = FrameVertex {
                    position: [dx, y, dz],
                    slot: GROUND_ID,
                    normal: [0.0, 1.0, 0.0],
                    material: 0,
                    uv: [
                        (camera.x + dx - origin_x) / cell,
                        (camera.z + dz - origin_z) / cell,
                    ],
                    _pad: [0; 2],
                };
                v.set_flags(VERTEX_GROUND);
                vertices.push(v);
            }
        }
        // Vertex (i, j) at x offset i, z offset j; each cell (-,-) (-,+) (+,+) (+,-):
        // counter-clockwise seen from +Y.
        let at = |i: usize, j: usize| (i * n + j) as u32;
        let mut indices = Vec::with_capacity((n - 1) * (n - 1) * 6);
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
                indices.extend_from_slice(&[a, b, c, a, c, d]);
            }
        }
        GroundMesh { vertices, indices }
    }
}

/// Most grid lines per axis of the ground (doublings from one cell: 31 reach 2^30 cells).
const MAX_GRID_LINES: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_faces_up() {
        let g = GroundMesh::around_camera(Vec3::new(3.0, 1.7, -5.0), &Ground::default());
        for t in g.indices.chunks(3) {
            let p = |i: u32| Vec3::from(g.vertices[i as usize].position);
            let n = (p(t[1]) - p(t[0])).cross(p(t[2]) - p(t[0]));
            assert!(n.y > 0.0 && n.x == 0.0 && n.z == 0.0);
        }
        assert!(g.vertices.iter().all(|v| v.position[1] == -1.7));
    }

    #[test]
    fn ground_is_a_graded_grid_inside_its_reach() {
        let g = GroundMesh::around_camera(
            Vec3::new(3.0, 1.7, -5.0),
            &Ground {
                half_extent: 30_000.0,
                ..Ground::default()
            },
        );
        assert!(g.vertices.len() <= GroundMesh::MAX_VERTICES);
        assert!(g.indices.len() <= GroundMesh::MAX_INDICES);
        // The limits hold for any reach, even absurd ones (the GPU sizes its buffers by them).
        let huge = GroundMesh::around_camera(
            Vec3::ZERO,
            &Ground {
                half_extent: 1e30,
                cell: 1e-3,
                ..Ground::default()
            },
        );
        assert!(
            huge.vertices.len() <= GroundMesh::MAX_VERTICES,
            "{}",
            huge.vertices.len()
        );
        assert!(huge.indices.len() <= GroundMesh::MAX_INDICES);
        let far = g
            .vertices
            .iter()
            .map(|v| (v.position[0].powi(2) + v.position[2].powi(2)).sqrt())
            .fold(0.0f32, f32::max);
        assert!(far <= 30_000.0 && far > 0.99 * 30_000.0, "{far}");
        // The cells around the camera are one cell wide.
        let near = g
            .indices
            .chunks(3)
            .map(|t| {
                let p = |i: u32| Vec3::from(g.vertices[i as usize].position);
                let c = (p(t[0]) + p(t[1]) + p(t[2])) / 3.0;
                let r = (0..3).map(|k| p(t[k]).distance(c)).fold(0.0, f32::max);
                (c.x * c.x + c.z * c.z, r)
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert!(near.1 < 2.0 * Ground::default().cell, "{near:?}");
        // Every index in range.
        assert!(g.indices.iter().all(|&i| (i as usize) < g.vertices.len()));
    }

    #[test]
    fn checker_parity_follows_world_space() {
        let cell = Ground::default().cell;
        for cam in [
            Vec3::ZERO,
            Vec3::new(5.3, 2.0, -7.9),
            Vec3::new(1e4, 2.0, 3e3),
        ] {
            let g = GroundMesh::around_camera(cam, &Ground::default());
            let v = g.vertices[0];
            let world_x = cam.x + v.position[0];
            let parity_uv = (v.uv[0].floor() as i64).rem_euclid(2);
            let parity_world = ((world_x / cell).floor() as i64).rem_euclid(2);
            assert_eq!(parity_uv, parity_world, "camera {cam}");
        }
    }

    #[test]
    fn flags_live_in_the_padding() {
        let mut v = FrameVertex::default();
        v.set_flags(VERTEX_FLAT);
        assert_eq!(v._pad, [VERTEX_FLAT, 0]);
        assert_eq!(std::mem::size_of::<Lighting>(), 96);
    }
}
