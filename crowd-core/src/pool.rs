//! The character pool (DESIGN.md "Data layout"): every character of a scene in one array per kind of
//! data, and one [`CharacterRecord`] per character with its offsets and counts. Every array is
//! `bytemuck::Pod` and uploads as it is; the WGSL structs of the same names match these layouts.

use crate::anim::BakedClip;
use crate::character::Character;
use crate::error::{CoreError, Result};
use crate::lod::LodMesh;
use crate::material::{Texture, WrapMode};
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};

/// One vertex of a character in the pool (64 bytes), in LOD order.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PoolVertex {
    /// Model-space position.
    pub position: [f32; 3],
    /// Global material index (into [`CharacterPool::materials`]).
    pub material: u32,
    /// Unit normal.
    pub normal: [f32; 3],
    /// Bit 0: the character is flat-shaded.
    pub flags: u32,
    /// Texture coordinates.
    pub uv: [f32; 2],
    /// Four `u16` joint indices, two per word, low half first (character-local joints).
    pub joints: [u32; 2],
    /// Skin weights, summing to 1.
    pub weights: [f32; 4],
}

impl PoolVertex {
    /// Joint index `k` of the four.
    pub fn joint(&self, k: usize) -> u32 {
        (self.joints[k / 2] >> (16 * (k % 2))) & 0xffff
    }
}

/// Where a character's data lies in the pool's arrays (64 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CharacterRecord {
    /// First vertex in `vertices` and `collapse`.
    pub vertex_offset: u32,
    /// Vertices at full detail.
    pub vertex_count: u32,
    /// First triangle in `triangles`.
    pub triangle_offset: u32,
    /// Triangles at full detail.
    pub triangle_count: u32,
    /// First entry in `tri_count`, `lod_error` and `level_up` (each has `vertex_count + 1` entries).
    pub lod_offset: u32,
    /// Joints of the skeleton.
    pub joint_count: u32,
    /// First entry in `clips`.
    pub clip_offset: u32,
    /// Number of clips.
    pub clip_count: u32,
    /// First entry in `materials`.
    pub material_offset: u32,
    /// Number of materials.
    pub material_count: u32,
    /// Bit 0: flat-shaded.
    pub flags: u32,
    /// Largest extent of the rest-pose bounds (for tolerances and the screen policy).
    pub height: f32,
    /// Rest-pose bounding sphere: centre xyz and radius.
    pub rest_bounds: [f32; 4],
}

/// One baked clip of a character (48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ClipRecord {
    /// First matrix in `palettes`.
    pub palette_offset: u32,
    /// Baked frames.
    pub frame_count: u32,
    /// Joints per frame.
    pub joint_count: u32,
    /// Bit 0: looping.
    pub flags: u32,
    /// Frames per second of the bake.
    pub rate_hz: f32,
    /// Duration in seconds.
    pub duration: f32,
    /// Measured error of the bake against exact sampling, model units.
    pub bake_error: f32,
    /// Padding.
    pub _pad: f32,
    /// Animated bounding sphere (holding every baked frame): centre xyz and radius, model space.
    pub bounds: [f32; 4],
}

/// An affine skinning matrix as three rows (48 bytes): `p' = (row0 . p1, row1 . p1, row2 . p1)`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PaletteMatrix {
    /// Rows of the upper 3x4 of the matrix.
    pub rows: [[f32; 4]; 3],
}

impl PaletteMatrix {
    /// The upper three rows of `m` (its last row is taken to be 0 0 0 1).
    pub fn from_mat4(m: &Mat4) -> Self {
        let r = |i: usize| m.row(i).to_array();
        PaletteMatrix {
            rows: [r(0), r(1), r(2)],
        }
    }

    /// Back to a 4x4 matrix.
    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_cols_array_2d(&[
            self.rows[0],
            self.rows[1],
            self.rows[2],
            [0.0, 0.0, 0.0, 1.0],
        ])
        .transpose()
    }
}

/// A material as the shaders read it (32 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct MaterialRecord {
    /// Linear RGBA base colour.
    pub base_color: [f32; 4],
    /// Layer in the texture array, or -1 for none.
    pub texture_layer: i32,
    /// Wrap along U: 0 repeat, 1 clamp, 2 mirrored repeat.
    pub wrap_u: u32,
    /// Wrap along V, as `wrap_u`.
    pub wrap_v: u32,
    /// 1 when back faces are drawn.
    pub double_sided: u32,
}

/// The numeric code of a wrap mode in [`MaterialRecord`].
pub fn wrap_code(w: WrapMode) -> u32 {
    match w {
        WrapMode::Repeat => 0,
        WrapMode::ClampToEdge => 1,
        WrapMode::MirroredRepeat => 2,
    }
}

/// One character ready for the pool: its data, its progressive mesh and its baked clips.
pub struct PoolEntry<'a> {
    /// The character.
    pub character: &'a Character,
    /// Its progressive mesh.
    pub lod: &'a LodMesh,
    /// One bake per clip, in the character's clip order.
    pub baked: &'a [BakedClip],
}

/// All characters of a scene, one array per kind of data.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CharacterPool {
    /// One record per character.
    pub characters: Vec<CharacterRecord>,
    /// Character names, parallel to `characters`.
    pub names: Vec<String>,
    /// Clip names per character, parallel to `characters`.
    pub clip_names: Vec<Vec<String>>,
    /// Vertices of every character, each in LOD order.
    pub vertices: Vec<PoolVertex>,
    /// Collapse maps, character-local indices.
    pub collapse: Vec<u32>,
    /// Triangles in LOD order, character-local indices.
    pub triangles: Vec<[u32; 3]>,
    /// `tri_count` tables.
    pub tri_count: Vec<u32>,
    /// LOD error bounds, model units.
    pub lod_error: Vec<f32>,
    /// Nearest offered level at or above each n.
    pub level_up: Vec<u32>,
    /// Baked clips.
    pub clips: Vec<ClipRecord>,
    /// Per clip (parallel to `clips`), the animated box: lowest corner xyz, highest corner xyz,
    /// model space (`BakedClip::bounds_box`). CPU-side only (occlusion culling); empty in pools
    /// made by hand, where the sphere alone is used.
    pub clip_boxes: Vec<[f32; 6]>,
    /// Per clip (parallel to `clips`), its first entry in `interval_boxes`; the clip has
    /// `max(frame_count - 1, 1)` entries there. CPU-side only; empty in pools made by hand.
    pub clip_interval_first: Vec<u32>,
    /// The animated box of each interval between two baked frames of every clip
    /// (`BakedClip::interval_boxes`, laid out as `clip_boxes`): the box of the poses shown
    /// between those frames. CPU-side only (occlusion culling).
    pub interval_boxes: Vec<[f32; 6]>,
    /// Skinning matrices of every baked frame of every clip.
    pub palettes: Vec<PaletteMatrix>,
    /// Materials of every character.
    pub materials: Vec<MaterialRecord>,
    /// Base-colour textures, indexed by `MaterialRecord::texture_layer` (sizes may differ; the GPU
    /// backend resizes them into one array).
    pub textures: Vec<Texture>,
}

fn to_u32(context: &str, what: &str, n: usize) -> Result<u32> {
    u32::try_from(n).map_err(|_| CoreError::Limit {
        context: context.into(),
        what: what.into(),
        limit: u32::MAX as u64,
    })
}

impl CharacterPool {
    /// Packs `entries` into one pool. Fails when a character's LOD or bakes do not match its mesh, or
    /// when an array outgrows 32-bit offsets.
    pub fn build(entries: &[PoolEntry<'_>]) -> Result<CharacterPool> {
        let mut pool = CharacterPool::default();
        for e in entries {
            pool.push(e)?;
        }
        Ok(pool)
    }

    fn push(&mut self, e: &PoolEntry<'_>) -> Result<()> {
        let c = e.character;
        let m = &c.mesh;
        let name = c.name.as_str();
        let v = m.vertex_count();
        // Every table the pool slices per character must have its length (error and level_up too:
        // `lod_tables_of` reads `vertex_count + 1` entries of each).
        if e.lod.vertex_order.len() != v
            || e.lod.collapse.len() != v
            || e.lod.tri_count.len() != v + 1
            || e.lod.error.len() != v + 1
            || e.lod.level_up.len() != v + 1
        {
            return Err(CoreError::invalid(
                name,
                "LOD tables do not match the mesh's vertex count",
            ));
        }
        // A character without clips (OBJ) may come with the one bake of the rest clip that
        // `anim::bake_all` makes for it: it then gets that clip, named `rest`, so every instance can
        // play clip 0.
        let rest = [crate::anim::rest_clip()];
        let clips = if c.clips.is_empty() && e.baked.len() == 1 {
            &rest[..]
        } else {
            &c.clips[..]
        };
        if e.baked.len() != clips.len() {
            return Err(CoreError::invalid(
                name,
                format!("{} bakes for {} clips", e.baked.len(), clips.len()),
            ));
        }
        let joint_count = c.skeleton.joint_count();
        let material_offset = to_u32(name, "material count", self.materials.len())?;
        let flags = u32::from(m.flat_shaded);
        let rest = crate::math::Sphere::around(m.positions.iter().copied());
        let record = CharacterRecord {
            vertex_offset: to_u32(name, "pool vertex count", self.vertices.len())?,
            vertex_count: to_u32(name, "vertex count", v)?,
            triangle_offset: to_u32(name, "pool triangle count", self.triangles.len())?,
            triangle_count: to_u32(name, "triangle count", e.lod.triangles.len())?,
            lod_offset: to_u32(name, "pool LOD table size", self.tri_count.len())?,
            joint_count: to_u32(name, "joint count", joint_count)?,
            clip_offset: to_u32(name, "pool clip count", self.clips.len())?,
            clip_count: to_u32(name, "clip count", clips.len())?,
            material_offset,
            material_count: to_u32(name, "material count", c.materials.len())?,
            flags,
            height: c.height(),
            rest_bounds: [rest.center.x, rest.center.y, rest.center.z, rest.radius],
        };
        for &src in &e.lod.vertex_order {
            let s = src as usize;
            let j = m.joints[s];
            self.vertices.push(PoolVertex {
                position: m.positions[s].to_array(),
                material: material_offset + m.vertex_materials[s],
                normal: m.normals[s].to_array(),
                flags,
                uv: m.uvs[s].to_array(),
                joints: [
                    j[0] as u32 | (j[1] as u32) << 16,
                    j[2] as u32 | (j[3] as u32) << 16,
                ],
                weights: m.weights[s],
            });
        }
        self.collapse.extend_from_slice(&e.lod.collapse);
        self.triangles.extend_from_slice(&e.lod.triangles);
        self.tri_count.extend_from_slice(&e.lod.tri_count);
        self.lod_error.extend_from_slice(&e.lod.error);
        self.level_up.extend_from_slice(&e.lod.level_up);
        for (clip, baked) in clips.iter().zip(e.baked) {
            if baked.joint_count as usize != joint_count
                || baked.matrices.len() as u64
                    != u64::from(baked.frame_count) * u64::from(baked.joint_count)
            {
                return Err(CoreError::invalid(
                    name,
                    format!("bake of clip {} has the wrong size", clip.name),
                ));
            }
            let b = baked.bounds;
            let flat = |[lo, hi]: [Vec3; 2]| [lo.x, lo.y, lo.z, hi.x, hi.y, hi.z];
            self.clip_boxes.push(flat(baked.bounds_box));
            let intervals = baked.frame_count.saturating_sub(1).max(1) as usize;
            self.clip_interval_first.push(to_u32(
                name,
                "interval boxes",
                self.interval_boxes.len(),
            )?);
            match baked.interval_boxes.len() {
                n if n == intervals => self
                    .interval_boxes
                    .extend(baked.interval_boxes.iter().copied().map(flat)),
                // A bake made by hand without them: the clip's box holds every interval.
                0 => self
                    .interval_boxes
                    .extend(std::iter::repeat_n(flat(baked.bounds_box), intervals)),
                n => {
                    return Err(CoreError::invalid(
                        name,
                        format!(
                            "bake of clip {} has {n} interval boxes for {} frames",
                            clip.name, baked.frame_count
                        ),
                    ))
                }
            }
            self.clips.push(ClipRecord {
                palette_offset: to_u32(name, "palette size", self.palettes.len())?,
                frame_count: baked.frame_count,
                joint_count: baked.joint_count,
                flags: u32::from(clip.looping),
                rate_hz: baked.rate_hz,
                duration: clip.duration,
                bake_error: baked.max_error,
                _pad: 0.0,
                bounds: [b.center.x, b.center.y, b.center.z, b.radius],
            });
            self.palettes
                .extend(baked.matrices.iter().map(PaletteMatrix::from_mat4));
        }
        for mat in &c.materials {
            let layer = match &mat.texture {
                Some(t) => {
                    self.textures.push(t.clone());
                    self.textures.len() as i32 - 1
                }
                None => -1,
            };
            let (wu, wv) = mat
                .texture
                .as_ref()
                .map_or((0, 0), |t| (wrap_code(t.wrap_u), wrap_code(t.wrap_v)));
            self.materials.push(MaterialRecord {
                base_color: mat.base_color,
                texture_layer: layer,
                wrap_u: wu,
                wrap_v: wv,
                double_sided: u32::from(mat.double_sided),
            });
        }
        self.characters.push(record);
        self.names.push(c.name.clone());
        self.clip_names
            .push(clips.iter().map(|c| c.name.clone()).collect());
        Ok(())
    }

    /// Character `i`'s vertices.
    pub fn vertices_of(&self, i: usize) -> &[PoolVertex] {
        let r = &self.characters[i];
        &self.vertices[r.vertex_offset as usize..(r.vertex_offset + r.vertex_count) as usize]
    }

    /// Character `i`'s collapse map (character-local).
    pub fn collapse_of(&self, i: usize) -> &[u32] {
        let r = &self.characters[i];
        &self.collapse[r.vertex_offset as usize..(r.vertex_offset + r.vertex_count) as usize]
    }

    /// Character `i`'s triangles in LOD order (character-local).
    pub fn triangles_of(&self, i: usize) -> &[[u32; 3]] {
        let r = &self.characters[i];
        &self.triangles[r.triangle_offset as usize..(r.triangle_offset + r.triangle_count) as usize]
    }

    /// Character `i`'s LOD tables `(tri_count, error, level_up)`, `vertex_count + 1` entries each.
    pub fn lod_tables_of(&self, i: usize) -> (&[u32], &[f32], &[u32]) {
        let r = &self.characters[i];
        let range = r.lod_offset as usize..(r.lod_offset + r.vertex_count + 1) as usize;
        (
            &self.tri_count[range.clone()],
            &self.lod_error[range.clone()],
            &self.level_up[range],
        )
    }

    /// Character `i`'s clips.
    pub fn clips_of(&self, i: usize) -> &[ClipRecord] {
        let r = &self.characters[i];
        &self.clips[r.clip_offset as usize..(r.clip_offset + r.clip_count) as usize]
    }

    /// The skinning matrices of frame `frame` of clip record `clip`.
    pub fn palette_frame(&self, clip: &ClipRecord, frame: u32) -> &[PaletteMatrix] {
        let start = (clip.palette_offset
            + frame.min(clip.frame_count.saturating_sub(1)) * clip.joint_count)
            as usize;
        &self.palettes[start..start + clip.joint_count as usize]
    }

    /// Index of the character called `name`.
    pub fn character_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
}
