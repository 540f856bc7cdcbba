//! The reference software rasterizer: draws a frame's vertex and index buffers (and the ground) into
//! colour, depth and instance-id images with the rules a Vulkan/D3D GPU follows (DESIGN.md
//! "Conventions", METHODS.md "Rasterization rules to match a GPU"), so that the wgpu backend's image
//! can be compared with it pixel for pixel.
//!
//! ```no_run
//! # use crowd_cpu::raster::*;
//! # fn demo(vertices: &[crowd_core::frame::FrameVertex], indices: &[u32],
//! #         pool: &crowd_core::CharacterPool, tints: &[[f32; 4]], view_proj: glam::Mat4,
//! #         camera: glam::Vec3) -> Result<(), RasterError> {
//! let mut target = RenderTarget::new(1280, 720)?;
//! let ground = GroundMesh::around_camera(camera, &Ground::default());
//! let mut input = FrameInput::new(vertices, indices, &pool.materials, &pool.textures, tints, view_proj);
//! input.ground = Some(&ground);
//! target.clear_to(&input.lighting);
//! let stats = Rasterizer::new().draw(&mut target, &input)?;
//! target.save_png(std::path::Path::new("frame.png"))?;
//! # let _ = stats; Ok(()) }
//! ```
//!
//! The stages, each in its own module:
//! 1. transform every vertex by `view_proj` (rayon over vertices);
//! 2. per triangle (rayon over fixed chunks): check the input, clip in homogeneous space
//!    ([`clip`](self) module `clip.rs`), project, snap and set up edge functions, cull back faces
//!    (`setup.rs`);
//! 3. bin the triangles into tiles, rows of 16 pixels (`tiles.rs`);
//! 4. per tile (rayon over tiles): depth test every covered pixel centre in primitive order, keeping
//!    the winning triangle per pixel, then shade each visible pixel once (`shade.rs`).
//!
//! Rules both backends follow, beyond DESIGN.md:
//! - per-triangle values (material, slot, flags) come from the triangle's first index (the provoking
//!   vertex); `FrameVertex::_pad[0]` holds the flags (see `crowd_core::shading`);
//! - back faces are culled per triangle from the sign of the snapped area unless the material is
//!   double-sided (the GPU: cull mode none, and `discard` back faces of single-sided materials in the
//!   fragment shader, which covers the same pixels); a back face is lit with its normal negated;
//! - the ground (vertices flagged `VERTEX_GROUND`) is drawn before the crowd, single-sided, with the
//!   checker colours of [`Lighting`] chosen by `floor(u) + floor(v)` parity, id `GROUND_ID`;
//! - with [`TintMode::Replace`] (`--debug lod`), the slot's tint replaces the base colour and texture.
//!
//! The result does not depend on the number of threads: see `tiles.rs`.

mod clip;
mod png;
mod setup;
mod shade;
mod target;
mod tiles;
mod triangle_cull;

pub use crowd_core::shading::{
    Ground, GroundMesh, Lighting, EMPTY_ID, GROUND_ID, VERTEX_FLAT, VERTEX_GROUND,
};
pub use png::{decode_png, encode_png, load_png, save_png};
pub use setup::SUBPIXEL_BITS;
pub use shade::{encode_pixel, sample_bilinear, srgb_decode, srgb_encode};
pub use target::{depth_rgba8, ids_rgba8, RenderTarget, MAX_TARGET_SIZE};
pub use tiles::TILE_ROWS;
pub use triangle_cull::{Projection, TriangleCullStats, TriangleCuller};

use clip::{clip_triangle, outcode, ClipVertex};
use crowd_core::frame::FrameVertex;
use crowd_core::material::Texture;
use crowd_core::pool::MaterialRecord;
use glam::{Mat4, Vec2, Vec3};
use rayon::prelude::*;
use setup::{guard_band, SetupOutcome, SetupTri, Viewport, EXTRA};
use shade::ShadeContext;
use std::path::PathBuf;

/// How the per-slot tints colour an instance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TintMode {
    /// Base colour (material colour times texture) times the tint: the instance's own tint.
    #[default]
    Multiply,
    /// The tint replaces the base colour and texture (still lit): `--debug lod` colours by level.
    Replace,
}

/// One draw's input: the frame's buffers (crowd_core::frame), the pool's materials and textures, the
/// per-slot tints, the camera and the light.
#[derive(Clone, Copy, Debug)]
pub struct FrameInput<'a> {
    /// Frame vertices, camera-relative.
    pub vertices: &'a [FrameVertex],
    /// Triangle list into `vertices`, three per triangle.
    pub indices: &'a [u32],
    /// Materials, indexed by `FrameVertex::material`.
    pub materials: &'a [MaterialRecord],
    /// Textures, indexed by `MaterialRecord::texture_layer`.
    pub textures: &'a [Texture],
    /// Linear RGBA tint per slot (the frame plan's entries), indexed by `FrameVertex::slot`.
    pub tints: &'a [[f32; 4]],
    /// How `tints` apply.
    pub tint_mode: TintMode,
    /// The ground, drawn before the frame's triangles; `None` draws none.
    pub ground: Option<&'a GroundMesh>,
    /// Camera-relative position to wgpu clip space (x, y in [-w, w], z in [0, w]): projection times
    /// the view's rotation (no translation: positions are already relative to the camera).
    pub view_proj: Mat4,
    /// The light.
    pub lighting: Lighting,
    /// Per slot, the instance's place in instance order (its id): exact depth ties between
    /// instances go to the one first in that order, whatever order the draws come in (see
    /// `tiles::raster_triangle`). `None`: ties go to the first drawn (Less).
    pub slot_order: Option<&'a [u32]>,
    /// These vertices already projected for this matrix and target size by triangle culling
    /// ([`TriangleCuller::projection`]); the draw then does not project them again. A projection
    /// of other vertices is ignored.
    pub projection: Option<Projection<'a>>,
    /// Called on the band's thread as each band of [`TILE_ROWS`] rows is finished, with the
    /// band's index and its depth and instance-id pixels (the last band may be shorter): work
    /// over the finished image done while the band is in cache (the occlusion stage builds its
    /// pyramid's first levels and finds the visible instances this way). `None`: nothing.
    pub after_band: Option<AfterBand<'a>>,
}

/// A finished band's work: band index, depth pixels, instance-id pixels.
pub type BandFn<'a> = dyn Fn(usize, &[f32], &[u32]) + Sync + 'a;

/// What [`FrameInput::after_band`] calls ([`BandFn`]).
#[derive(Clone, Copy)]
pub struct AfterBand<'a>(pub &'a BandFn<'a>);

impl std::fmt::Debug for AfterBand<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AfterBand(..)")
    }
}

impl<'a> FrameInput<'a> {
    /// An input with the default light, tints multiplied, and no ground.
    pub fn new(
        vertices: &'a [FrameVertex],
        indices: &'a [u32],
        materials: &'a [MaterialRecord],
        textures: &'a [Texture],
        tints: &'a [[f32; 4]],
        view_proj: Mat4,
    ) -> Self {
        FrameInput {
            vertices,
            indices,
            materials,
            textures,
            tints,
            tint_mode: TintMode::Multiply,
            ground: None,
            view_proj,
            lighting: Lighting::default(),
            slot_order: None,
            projection: None,
            after_band: None,
        }
    }
}

/// What a draw did. Counts of source triangles (`triangles`, `rejected`, `clipped`) and of the pieces
/// set up for rasterization (the rest; clipping can make several pieces of one triangle).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RasterStats {
    /// Source triangles (frame and ground).
    pub triangles: u64,
    /// Source triangles entirely outside one clip plane, or with a non-finite clip position.
    pub rejected: u64,
    /// Source triangles that crossed the near, far or guard-band planes and were clipped.
    pub clipped: u64,
    /// Pieces culled as back faces.
    pub culled: u64,
    /// Pieces of zero area after snapping.
    pub degenerate: u64,
    /// Pieces whose bounds hold no pixel centre of the target.
    pub offscreen: u64,
    /// Pieces rasterized.
    pub drawn: u64,
    /// Covered pixel centres depth-tested.
    pub fragments: u64,
    /// Pixels this draw left covered by a character.
    pub covered_pixels: u64,
    /// Pixels this draw left covered by the ground.
    pub ground_pixels: u64,
}

/// Why a draw or an image operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// The target size is zero or too large.
    #[error("render target {width}x{height}: sizes must be 1..={MAX_TARGET_SIZE}")]
    TargetSize {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// An index buffer's length is not a multiple of three.
    #[error("{buffer} index buffer: {len} indices is not a multiple of 3")]
    IndexCount {
        /// "frame" or "ground".
        buffer: &'static str,
        /// Its length.
        len: usize,
    },
    /// A vertex buffer has too many vertices for the 31-bit vertex references.
    #[error("{buffer} vertex buffer: {len} vertices exceeds the limit of 2^31 - 1")]
    TooManyVertices {
        /// "frame" or "ground".
        buffer: &'static str,
        /// Its length.
        len: usize,
    },
    /// A draw has more triangles than the visibility buffer can name.
    #[error("frame index buffer: {triangles} triangles exceeds the limit of about 500 million")]
    TooManyTriangles {
        /// Triangle count.
        triangles: usize,
    },
    /// An index points past the vertex buffer.
    #[error("{buffer} triangle {triangle}: index {index} is out of range ({vertices} vertices)")]
    IndexOutOfRange {
        /// "frame" or "ground".
        buffer: &'static str,
        /// Triangle number in that buffer.
        triangle: usize,
        /// The bad index.
        index: u32,
        /// Vertex count.
        vertices: usize,
    },
    /// A triangle's material is not in the material table.
    #[error(
        "frame triangle {triangle}: material {material} is out of range ({materials} materials)"
    )]
    Material {
        /// Triangle number.
        triangle: usize,
        /// The bad material index.
        material: u32,
        /// Material count.
        materials: usize,
    },
    /// A triangle's slot has no tint.
    #[error("frame triangle {triangle}: slot {slot} is out of range ({tints} tints)")]
    Slot {
        /// Triangle number.
        triangle: usize,
        /// The bad slot.
        slot: u32,
        /// Tint count.
        tints: usize,
    },
    /// A material names a texture that is missing or malformed.
    #[error("material {material}: texture layer {layer}: {what}")]
    Texture {
        /// Material index.
        material: usize,
        /// Its texture layer.
        layer: i32,
        /// What is wrong.
        what: String,
    },
    /// PNG encoding or decoding failed.
    #[error("PNG: {0}")]
    Png(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
}

/// Source triangles per setup chunk (fixed, so the result does not depend on the thread count).
/// Clipping makes at most 7 pieces of a triangle, so a chunk's pieces fit `tiles::LOCAL_BITS`.
const SETUP_CHUNK: usize = 4096;

/// The most chunks a draw may have: chunk indices sit above `LOCAL_BITS` in a visibility value.
const MAX_CHUNKS: usize = (1 << (32 - tiles::LOCAL_BITS)) - 1;

/// A vertex transformed once per draw (20 bytes: it is read by the ~6 triangles around it in a mesh,
/// and a frame holds millions): its outcode and, when inside every plane, its snapped screen position.
/// Clipping, which is rare, recomputes the clip position from the vertex.
#[derive(Clone, Copy, Debug, Default)]
struct Projected {
    /// Outcode (bits 0..6), or [`NO_SCREEN`] when it is inside the planes but cannot be projected.
    code: u32,
    x: i32,
    y: i32,
    z: f32,
    inv_w: f32,
}

impl Projected {
    #[inline]
    fn screen(&self, v: u32) -> setup::ScreenVertex {
        setup::ScreenVertex {
            x: self.x,
            y: self.y,
            z: self.z,
            inv_w: self.inv_w,
            v,
        }
    }
}

/// Outcode bit of a vertex inside every plane that still has no screen position (w = 0).
const NO_SCREEN: u32 = 1 << 7;

/// One chunk of source triangles, set up and binned by one rayon task; buffers reused from draw to draw.
#[derive(Debug, Default)]
pub(crate) struct Chunk {
    /// Triangles (pieces) ready to rasterize, in primitive order.
    pub(crate) tris: Vec<SetupTri>,
    /// Vertices referenced with `EXTRA`: the ground's own, and those clipping made.
    pub(crate) extra: Vec<FrameVertex>,
    /// `tris` sorted by tile (see `tiles::bin_chunk`).
    offsets: Vec<u32>,
    items: Vec<u16>,
    stats: RasterStats,
    error: Option<RasterError>,
}

impl Chunk {
    fn reset(&mut self) {
        self.tris.clear();
        self.extra.clear();
        self.stats = RasterStats::default();
        self.error = None;
    }

    fn tile(&self, tile: usize) -> &[u16] {
        &self.items[self.offsets[tile] as usize..self.offsets[tile + 1] as usize]
    }
}

/// The rasterizer, holding buffers reused from draw to draw.
#[derive(Debug, Default)]
pub struct Rasterizer {
    projected: Vec<Projected>,
    ground_projected: Vec<Projected>,
    /// Chunk 0 holds the ground, the others the frame's triangles.
    chunks: Vec<Chunk>,
    vis: Vec<u32>,
}

/// One vertex and index buffer to set up.
struct Source<'a> {
    buffer: &'static str,
    vertices: &'a [FrameVertex],
    projected: &'a [Projected],
    /// OR-ed into references to `vertices`: 0 for the frame, `EXTRA` for the ground, whose vertices
    /// are copied to the front of its chunk's extra vertices.
    reference: u32,
    ground: bool,
}

/// What triangle setup checks against and projects with.
struct SetupContext<'a> {
    viewport: Viewport,
    guard_x: f32,
    guard_y: f32,
    materials: &'a [MaterialRecord],
    tints: usize,
    tiles: usize,
    view_proj: Mat4,
}

impl Rasterizer {
    /// A rasterizer with empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// Draws `input` onto `target` (which is not cleared: call [`RenderTarget::clear_to`] first for a
    /// new frame), depth-testing against what it holds. Uses the current rayon thread pool.
    pub fn draw(
        &mut self,
        target: &mut RenderTarget,
        input: &FrameInput<'_>,
    ) -> Result<RasterStats, RasterError> {
        let (width, height) = (target.width(), target.height());
        check_buffers("frame", input.vertices, input.indices)?;
        if let Some(g) = input.ground {
            check_buffers("ground", &g.vertices, &g.indices)?;
        }
        check_textures(input.materials, input.textures)?;
        let frame_chunks = input.indices.len().div_ceil(3 * SETUP_CHUNK);
        if frame_chunks + 1 > MAX_CHUNKS {
            return Err(RasterError::TooManyTriangles {
                triangles: input.indices.len() / 3,
            });
        }
        let ctx = SetupContext {
            viewport: Viewport { width, height },
            guard_x: guard_band(width),
            guard_y: guard_band(height),
            materials: input.materials,
            tints: input.tints.len(),
            tiles: height.div_ceil(TILE_ROWS) as usize,
            view_proj: input.view_proj,
        };
        let project = |v: &FrameVertex| project_vertex(v, &ctx);
        // The culler's projection, if it is of these vertices (held borrowed, so unchanged) with
        // this matrix onto a target of this size.
        let reuse = input.projection.filter(|p| {
            std::ptr::eq(p.vertices, input.vertices)
                && p.projected.len() == input.vertices.len()
                && p.view_proj == input.view_proj
                && p.size == (width, height)
        });
        if reuse.is_none() {
            input
                .vertices
                .par_iter()
                .map(project)
                .collect_into_vec(&mut self.projected);
        }
        let projected: &[Projected] = match reuse {
            Some(p) => p.projected,
            None => &self.projected,
        };
        self.ground_projected.clear();
        if let Some(g) = input.ground {
            self.ground_projected.extend(g.vertices.iter().map(project));
        }

        self.chunks.resize_with(1 + frame_chunks, Chunk::default);
        let (ground_chunk, frame_chunks) = self.chunks.split_at_mut(1);
        let ground = &mut ground_chunk[0];
        ground.reset();
        if let Some(g) = input.ground {
            ground.extra.extend_from_slice(&g.vertices);
            let src = Source {
                buffer: "ground",
                vertices: &g.vertices,
                projected: &self.ground_projected,
                reference: EXTRA,
                ground: true,
            };
            setup_chunk(ground, &src, 0, &g.indices, &ctx);
        }
        tiles::bin_chunk(
            &ground.tris,
            ctx.tiles,
            &mut ground.offsets,
            &mut ground.items,
        );
        let src = Source {
            buffer: "frame",
            vertices: input.vertices,
            projected,
            reference: 0,
            ground: false,
        };
        frame_chunks
            .par_iter_mut()
            .zip(input.indices.par_chunks(3 * SETUP_CHUNK))
            .enumerate()
            .for_each(|(k, (chunk, indices))| {
                chunk.reset();
                setup_chunk(chunk, &src, k * SETUP_CHUNK, indices, &ctx);
                tiles::bin_chunk(&chunk.tris, ctx.tiles, &mut chunk.offsets, &mut chunk.items);
            });
        let mut stats = RasterStats::default();
        for chunk in &mut self.chunks {
            // The first error in primitive order, whatever the thread count.
            if let Some(e) = chunk.error.take() {
                return Err(e);
            }
            stats.add(&chunk.stats);
        }

        let shade = ShadeContext {
            chunks: &self.chunks,
            frame: input.vertices,
            materials: input.materials,
            textures: input.textures,
            tints: input.tints,
            tint_mode: input.tint_mode,
            lighting: input.lighting.normalized(),
        };
        let band = (TILE_ROWS * width) as usize;
        self.vis
            .resize(width as usize * height as usize, tiles::NO_TRIANGLE);
        let target::TargetBuffers {
            color,
            depth,
            ids,
            order,
        } = target.buffers_mut();
        let slot_order = input.slot_order;
        let rank_of = |tri: &setup::SetupTri| {
            if tri.slot == GROUND_ID {
                tiles::ORDER_GROUND
            } else {
                slot_order
                    .and_then(|o| o.get(tri.slot as usize))
                    .map_or(tiles::ORDER_UNRANKED, |&id| tiles::order_of_instance(id))
            }
        };
        let chunks = &self.chunks;
        let after_band = input.after_band;
        let (fragments, crowd, ground) = color
            .par_chunks_mut(band)
            .zip(depth.par_chunks_mut(band))
            .zip(ids.par_chunks_mut(band))
            .zip(order.par_chunks_mut(band))
            .zip(self.vis.par_chunks_mut(band))
            .enumerate()
            .map(|(b, ((((color, depth), ids), order), vis))| {
                vis.fill(tiles::NO_TRIANGLE);
                let y0 = b as u32 * TILE_ROWS;
                let mut fragments = 0;
                for (k, chunk) in chunks.iter().enumerate() {
                    let base = (k as u32) << tiles::LOCAL_BITS;
                    for &t in chunk.tile(b) {
                        let tri = &chunk.tris[t as usize];
                        fragments += tiles::raster_triangle(
                            tri,
                            base | t as u32,
                            rank_of(tri),
                            y0,
                            width,
                            depth,
                            order,
                            vis,
                        );
                    }
                }
                let (crowd, ground) = shade.shade_band(y0, width, vis, color, ids);
                if let Some(AfterBand(f)) = after_band {
                    f(b, depth, ids);
                }
                (fragments, crowd, ground)
            })
            .reduce(|| (0, 0, 0), |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2));
        stats.fragments = fragments;
        stats.covered_pixels = crowd;
        stats.ground_pixels = ground;
        Ok(stats)
    }
}

impl RasterStats {
    /// Adds another draw's counts (a frame drawn in several draws).
    pub fn add(&mut self, s: &RasterStats) {
        self.triangles += s.triangles;
        self.rejected += s.rejected;
        self.clipped += s.clipped;
        self.culled += s.culled;
        self.degenerate += s.degenerate;
        self.offscreen += s.offscreen;
        self.drawn += s.drawn;
        self.fragments += s.fragments;
    }
}

fn check_buffers(
    buffer: &'static str,
    vertices: &[FrameVertex],
    indices: &[u32],
) -> Result<(), RasterError> {
    if indices.len() % 3 != 0 {
        return Err(RasterError::IndexCount {
            buffer,
            len: indices.len(),
        });
    }
    if vertices.len() >= EXTRA as usize {
        return Err(RasterError::TooManyVertices {
            buffer,
            len: vertices.len(),
        });
    }
    Ok(())
}

fn check_textures(materials: &[MaterialRecord], textures: &[Texture]) -> Result<(), RasterError> {
    for (i, m) in materials.iter().enumerate() {
        if m.texture_layer < 0 {
            continue;
        }
        let err = |what: String| RasterError::Texture {
            material: i,
            layer: m.texture_layer,
            what,
        };
        let Some(t) = textures.get(m.texture_layer as usize) else {
            return Err(err(format!("only {} textures", textures.len())));
        };
        let want = t.width as u64 * t.height as u64 * 4;
        if t.width == 0 || t.height == 0 || t.rgba8.len() as u64 != want {
            return Err(err(format!(
                "{}x{} texture with {} bytes",
                t.width,
                t.height,
                t.rgba8.len()
            )));
        }
    }
    Ok(())
}

/// Sets up the triangles `indices` (source triangles `first..`) of `src` into `out`; the first bad
/// triangle stops the chunk with its error.
fn setup_chunk(
    out: &mut Chunk,
    src: &Source<'_>,
    first: usize,
    indices: &[u32],
    ctx: &SetupContext<'_>,
) {
    for (k, tri) in indices.chunks_exact(3).enumerate() {
        if let Err(e) = setup_triangle(out, src, first + k, [tri[0], tri[1], tri[2]], ctx) {
            out.error = Some(e);
            return;
        }
    }
}

/// Every index of triangle `idx` (number `triangle`) points into `src`'s vertices.
#[inline]
fn check_indices(src: &Source<'_>, triangle: usize, idx: [u32; 3]) -> Result<(), RasterError> {
    for &i in &idx {
        if i as usize >= src.vertices.len() {
            return Err(RasterError::IndexOutOfRange {
                buffer: src.buffer,
                triangle,
                index: i,
                vertices: src.vertices.len(),
            });
        }
    }
    Ok(())
}

/// The per-triangle state the provoking vertex gives (DESIGN.md: material, slot, flags), checked:
/// whether the triangle is double-sided and its flat attributes.
#[inline]
fn triangle_material(
    src: &Source<'_>,
    triangle: usize,
    idx: [u32; 3],
    ctx: &SetupContext<'_>,
) -> Result<(bool, setup::Flat), RasterError> {
    let pv = &src.vertices[idx[0] as usize];
    let flags = pv.flags() & 0xff;
    let ground = src.ground || flags & VERTEX_GROUND != 0;
    let double_sided = if ground {
        false
    } else {
        let m = ctx
            .materials
            .get(pv.material as usize)
            .ok_or(RasterError::Material {
                triangle,
                material: pv.material,
                materials: ctx.materials.len(),
            })?;
        if pv.slot as usize >= ctx.tints {
            return Err(RasterError::Slot {
                triangle,
                slot: pv.slot,
                tints: ctx.tints,
            });
        }
        m.double_sided != 0
    };
    let flat = setup::Flat {
        material: pv.material,
        slot: if ground { GROUND_ID } else { pv.slot },
        flags: if ground { flags | VERTEX_GROUND } else { flags },
    };
    Ok((double_sided, flat))
}

/// Transforms one vertex for setup: its outcode and, inside every plane, its snapped screen position.
#[inline]
fn project_vertex(v: &FrameVertex, ctx: &SetupContext<'_>) -> Projected {
    let clip = ctx.view_proj * Vec3::from(v.position).extend(1.0);
    let code = outcode(clip, ctx.guard_x, ctx.guard_y);
    if code != 0 {
        return Projected {
            code,
            ..Projected::default()
        };
    }
    match ctx.viewport.project(clip, 0) {
        Some(s) => Projected {
            code: 0,
            x: s.x,
            y: s.y,
            z: s.z,
            inv_w: s.inv_w,
        },
        None => Projected {
            code: NO_SCREEN,
            ..Projected::default()
        },
    }
}

/// What a set-up attempt of one piece gave.
#[inline]
fn count(out: &mut Chunk, r: Result<SetupTri, SetupOutcome>) {
    match r {
        Ok(t) => {
            out.tris.push(t);
            out.stats.drawn += 1;
        }
        Err(SetupOutcome::Culled) => out.stats.culled += 1,
        Err(SetupOutcome::Degenerate) => out.stats.degenerate += 1,
        Err(SetupOutcome::Offscreen) => out.stats.offscreen += 1,
    }
}

#[inline]
fn setup_triangle(
    out: &mut Chunk,
    src: &Source<'_>,
    triangle: usize,
    idx: [u32; 3],
    ctx: &SetupContext<'_>,
) -> Result<(), RasterError> {
    out.stats.triangles += 1;
    check_indices(src, triangle, idx)?;
    let (double_sided, flat) = triangle_material(src, triangle, idx, ctx)?;
    let pv = &src.vertices[idx[0] as usize];
    let p = idx.map(|i| &src.projected[i as usize]);
    let codes = [p[0].code, p[1].code, p[2].code];
    let any = codes[0] | codes[1] | codes[2];
    if any == 0 {
        let sv = [0, 1, 2].map(|j| p[j].screen(src.reference | idx[j]));
        count(out, setup::setup(&ctx.viewport, sv, !double_sided, flat));
        return Ok(());
    }
    if codes[0] & codes[1] & codes[2] != 0 {
        out.stats.rejected += 1;
        return Ok(());
    }
    if any & clip::ALL_PLANES == 0 {
        // Inside every plane, but a vertex at w = 0 has no screen position.
        out.stats.offscreen += 1;
        return Ok(());
    }
    // The same product as the projection pass, so the same bits.
    let cv = idx.map(|i| {
        let v = &src.vertices[i as usize];
        let position = Vec3::from(v.position);
        ClipVertex {
            clip: ctx.view_proj * position.extend(1.0),
            position,
            normal: Vec3::from(v.normal),
            uv: Vec2::from(v.uv),
        }
    });
    if !cv.iter().all(|c| c.clip.is_finite()) {
        out.stats.rejected += 1;
        return Ok(());
    }
    out.stats.clipped += 1;
    let poly = clip_triangle(&cv, any & clip::ALL_PLANES, ctx.guard_x, ctx.guard_y);
    let base = out.extra.len() as u32;
    let mut screen = [setup::ScreenVertex::default(); clip::MAX_POLYGON];
    let mut ok = [false; clip::MAX_POLYGON];
    for (j, v) in poly.vertices[..poly.len].iter().enumerate() {
        let mut fv = *pv;
        fv.position = v.position.to_array();
        fv.normal = v.normal.to_array();
        fv.uv = v.uv.to_array();
        out.extra.push(fv);
        if let Some(s) = ctx.viewport.project(v.clip, EXTRA | (base + j as u32)) {
            screen[j] = s;
            ok[j] = true;
        }
    }
    for j in 1..poly.len.saturating_sub(1) {
        if ok[0] && ok[j] && ok[j + 1] {
            let sv = [screen[0], screen[j], screen[j + 1]];
            count(out, setup::setup(&ctx.viewport, sv, !double_sided, flat));
        } else {
            out.stats.offscreen += 1;
        }
    }
    Ok(())
}
