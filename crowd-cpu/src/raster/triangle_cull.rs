//! Triangle culling before the draw: the frame's triangles that cannot change the image are left out
//! of the list that is drawn, the way a GPU-driven renderer culls triangles in a compute pass before
//! its indirect draw (Wihlidal, "Optimizing the Graphics Pipeline with Compute", GDC 2016).
//!
//! A triangle is left out when the rasterizer's own setup (the same projection, snapping and rules,
//! so the same decision) finds it back-facing, of zero area, outside the guard-band planes, or
//! covering no pixel centre; or when a depth pyramid of what the frame has already drawn (the
//! occlusion's phase-1 image, `crowd_core::occlusion`) shows it strictly behind that depth over its
//! whole pixel bounding box. The last rule is exact because that depth is in the final image: no
//! pixel ends deeper, so a left-out triangle's fragments, all farther (pulled nearer by a pad
//! first), would have lost the depth test, ties included. Triangles that need clipping are always
//! kept.

use super::{
    check_indices, clip, project_vertex, setup, triangle_material, FrameInput, Projected,
    RasterError, SetupContext, Source, Viewport, SETUP_CHUNK, VERTEX_GROUND,
};
use crate::raster::setup::{guard_band, SetupOutcome};
use crowd_core::frame::FrameVertex;
use crowd_core::occlusion::{DepthPyramid, PixelRect};
use rayon::prelude::*;
use serde::Serialize;

/// Depth-buffer units a triangle's nearest vertex depth is pulled nearer before the pyramid test:
/// covers the rounding of interpolated fragment depths.
const DEPTH_PAD: f32 = 1e-6;

/// What triangle culling did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TriangleCullStats {
    /// Triangles of the frame.
    pub triangles: u64,
    /// Left out as back faces.
    pub back_faces: u64,
    /// Left out: zero area after snapping, outside a clip plane, or no pixel centre covered.
    pub no_pixels: u64,
    /// Left out: behind the already-drawn depth over their whole bounding box.
    pub occluded: u64,
    /// Kept: the triangles drawn.
    pub kept: u64,
}

impl TriangleCullStats {
    /// Adds another draw's counts (the two phases of an occlusion-culled frame).
    pub fn add(&mut self, o: &TriangleCullStats) {
        self.triangles += o.triangles;
        self.back_faces += o.back_faces;
        self.no_pixels += o.no_pixels;
        self.occluded += o.occluded;
        self.kept += o.kept;
    }
}

/// Per-vertex bits the triangle loop needs from a provoking vertex, gathered in the projection pass
/// (which reads every vertex in order anyway): reading the 48-byte vertex again per triangle was a
/// cache miss on a buffer of millions of vertices, a third of the pass.
const META_DOUBLE_SIDED: u8 = 1;
/// The vertex's material or slot is out of range: the triangle loop reports the draw's error.
const META_BAD: u8 = 2;

/// The triangle culling pass, holding buffers reused from frame to frame.
#[derive(Debug, Default)]
pub struct TriangleCuller {
    projected: Vec<Projected>,
    meta: Vec<u8>,
    /// What the projection was made for: the vertex buffer's address and length, the matrix and
    /// the viewport (see [`Self::projection`]).
    made_for: Option<(usize, usize, [f32; 16], u32, u32)>,
    chunks: Vec<(Vec<u32>, TriangleCullStats, Option<RasterError>)>,
}

impl TriangleCuller {
    /// A culler with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes into `out` the triangles of `input`'s frame buffers (its ground is ignored) that a
    /// `width` x `height` draw could see, in their order, and checks them as a draw would (the same
    /// errors for a bad index, material or slot). `occluders`: the depth pyramid of what the same
    /// frame has already drawn into its image, if any.
    pub fn run(
        &mut self,
        width: u32,
        height: u32,
        input: &FrameInput<'_>,
        occluders: Option<&DepthPyramid>,
        out: &mut Vec<u32>,
    ) -> Result<TriangleCullStats, RasterError> {
        out.clear();
        if input.indices.len() % 3 != 0 {
            return Err(RasterError::IndexCount {
                buffer: "frame",
                len: input.indices.len(),
            });
        }
        let ctx = SetupContext {
            viewport: Viewport { width, height },
            guard_x: guard_band(width),
            guard_y: guard_band(height),
            materials: input.materials,
            tints: input.tints.len(),
            tiles: 0,
            view_proj: input.view_proj,
        };
        let meta = |v: &FrameVertex| {
            let ground = v.flags() & VERTEX_GROUND != 0;
            match input.materials.get(v.material as usize) {
                _ if ground => 0,
                Some(_) if v.slot as usize >= ctx.tints => META_BAD,
                Some(m) if m.double_sided != 0 => META_DOUBLE_SIDED,
                Some(_) => 0,
                None => META_BAD,
            }
        };
        input
            .vertices
            .par_iter()
            .map(|v| (project_vertex(v, &ctx), meta(v)))
            .unzip_into_vecs(&mut self.projected, &mut self.meta);
        self.made_for = Some(fingerprint(input, width, height));
        let src = Source {
            buffer: "frame",
            vertices: input.vertices,
            projected: &[],
            reference: 0,
            ground: false,
        };
        let (projected, meta) = (&self.projected[..], &self.meta[..]);
        let chunks = input.indices.len().div_ceil(3 * SETUP_CHUNK);
        self.chunks.resize_with(chunks, Default::default);
        self.chunks
            .par_iter_mut()
            .zip(input.indices.par_chunks(3 * SETUP_CHUNK))
            .enumerate()
            .for_each(|(k, (chunk, indices))| {
                let (kept, stats, error) = chunk;
                kept.clear();
                *stats = TriangleCullStats::default();
                *error = None;
                for (j, tri) in indices.chunks_exact(3).enumerate() {
                    let idx = [tri[0], tri[1], tri[2]];
                    let t = k * SETUP_CHUNK + j;
                    match keep(&src, projected, meta, t, idx, &ctx, occluders, stats) {
                        Ok(true) => kept.extend_from_slice(tri),
                        Ok(false) => {}
                        Err(e) => {
                            *error = Some(e);
                            return;
                        }
                    }
                }
            });
        let mut stats = TriangleCullStats::default();
        for (kept, s, error) in &mut self.chunks {
            // The first error in primitive order, whatever the thread count.
            if let Some(e) = error.take() {
                out.clear();
                return Err(e);
            }
            out.extend_from_slice(kept);
            stats.add(s);
        }
        Ok(stats)
    }
}

/// The identity of a projection: vertex buffer address and length, matrix, viewport.
fn fingerprint(
    input: &FrameInput<'_>,
    width: u32,
    height: u32,
) -> (usize, usize, [f32; 16], u32, u32) {
    (
        input.vertices.as_ptr() as usize,
        input.vertices.len(),
        input.view_proj.to_cols_array(),
        width,
        height,
    )
}

impl TriangleCuller {
    /// The vertices the last [`Self::run`] projected, for a draw of the same `input` vertices with
    /// the same matrix onto a `width` x `height` target (put it in [`FrameInput::projection`]: the
    /// draw then skips its own projection pass); `None` when they are not the same. The borrow of
    /// `input`'s vertices keeps them from changing while it is held.
    pub fn projection<'a>(
        &'a self,
        input: &FrameInput<'a>,
        width: u32,
        height: u32,
    ) -> Option<Projection<'a>> {
        (self.made_for == Some(fingerprint(input, width, height))).then_some(Projection {
            vertices: input.vertices,
            projected: &self.projected,
            view_proj: input.view_proj,
            size: (width, height),
        })
    }
}

/// Vertices projected by a [`TriangleCuller`] for a draw of the same vertices (see
/// [`TriangleCuller::projection`]).
#[derive(Clone, Copy, Debug)]
pub struct Projection<'a> {
    pub(super) vertices: &'a [FrameVertex],
    pub(super) projected: &'a [Projected],
    pub(super) view_proj: glam::Mat4,
    pub(super) size: (u32, u32),
}

/// Whether triangle `idx` (number `triangle`) may change the image; counts why not in `stats`.
#[inline]
#[allow(clippy::too_many_arguments)]
fn keep(
    src: &Source<'_>,
    projected: &[Projected],
    meta: &[u8],
    triangle: usize,
    idx: [u32; 3],
    ctx: &SetupContext<'_>,
    occluders: Option<&DepthPyramid>,
    stats: &mut TriangleCullStats,
) -> Result<bool, RasterError> {
    stats.triangles += 1;
    check_indices(src, triangle, idx)?;
    let p = idx.map(|i| &projected[i as usize]);
    let meta = meta[idx[0] as usize];
    if meta & META_BAD != 0 {
        // The draw's own check names the problem.
        triangle_material(src, triangle, idx, ctx)?;
    }
    let double_sided = meta & META_DOUBLE_SIDED != 0;
    // Only the outcome and the bounds of the set-up triangle are read.
    let flat = setup::Flat {
        material: 0,
        slot: 0,
        flags: 0,
    };
    let any = p[0].code | p[1].code | p[2].code;
    if any != 0 {
        let outside = p[0].code & p[1].code & p[2].code != 0 || any & clip::ALL_PLANES == 0;
        if outside {
            stats.no_pixels += 1;
            return Ok(false);
        }
        // Clipped by the rasterizer: kept.
        stats.kept += 1;
        return Ok(true);
    }
    let sv = [0, 1, 2].map(|j| p[j].screen(idx[j]));
    match setup::setup(&ctx.viewport, sv, !double_sided, flat) {
        Ok(t) => {
            if let Some(pyramid) = occluders {
                let rect = PixelRect {
                    x0: t.bbox[0] as u32,
                    y0: t.bbox[1] as u32,
                    x1: t.bbox[2] as u32,
                    y1: t.bbox[3] as u32,
                };
                let nearest = t.z[0].min(t.z[1]).min(t.z[2]) - DEPTH_PAD;
                if nearest > pyramid.max_over(rect) {
                    stats.occluded += 1;
                    return Ok(false);
                }
            }
            stats.kept += 1;
            Ok(true)
        }
        Err(SetupOutcome::Culled) => {
            stats.back_faces += 1;
            Ok(false)
        }
        Err(SetupOutcome::Degenerate | SetupOutcome::Offscreen) => {
            stats.no_pixels += 1;
            Ok(false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::pool::MaterialRecord;
    use glam::Mat4;

    fn vertex(x: f32, y: f32, material: u32) -> FrameVertex {
        FrameVertex {
            position: [x, y, -5.0],
            material,
            ..FrameVertex::default()
        }
    }

    #[test]
    fn culls_back_faces_keeps_front_faces_and_reports_bad_triangles_like_the_draw() {
        let vs = [
            vertex(-1.0, -1.0, 0),
            vertex(1.0, -1.0, 0),
            vertex(0.0, 1.0, 0),
            vertex(0.0, 1.0, 7),
        ];
        let materials = [MaterialRecord::default()];
        let tints = [[1.0; 4]];
        let view_proj = crowd_core::scene::Camera {
            position: glam::Vec3::ZERO,
            target: glam::Vec3::NEG_Z,
            width: 64,
            height: 64,
            ..Default::default()
        }
        .view_proj_relative();
        let run = |indices: &[u32], vp: Mat4| {
            let input = FrameInput::new(&vs, indices, &materials, &[], &tints, vp);
            let mut out = Vec::new();
            TriangleCuller::new()
                .run(64, 64, &input, None, &mut out)
                .map(|s| (s, out))
        };
        // Counter-clockwise seen from the camera: front; the reverse: back.
        let (s, out) = run(&[0, 1, 2, 0, 2, 1], view_proj).unwrap();
        assert_eq!((s.kept, s.back_faces), (1, 1));
        assert_eq!(out, [0, 1, 2]);
        // A back face with a bad material is still an error, as in the draw.
        let e = run(&[3, 1, 0], view_proj).unwrap_err();
        assert!(
            matches!(e, RasterError::Material { material: 7, .. }),
            "{e}"
        );
        let e = run(&[0, 1, 9], view_proj).unwrap_err();
        assert!(
            matches!(e, RasterError::IndexOutOfRange { index: 9, .. }),
            "{e}"
        );
        assert!(run(&[0, 1], view_proj).is_err());
    }
}
