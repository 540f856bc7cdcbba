//! The character pool on the GPU: every array of `crowd_core::pool::CharacterPool` uploaded once into
//! its own storage buffer (the LOD tables interleaved into one), and every base-colour texture in one
//! texture array of a common size (`crowd_core::material::resize_to_common`).

use crate::error::{GpuError, Result};
use crate::layout::{CharSelect, DqsEntry, LodEntry};
use crowd_core::material::resize_to_common;
use crowd_core::policy::levels::min_level;
use crowd_core::CharacterPool;
use wgpu::util::DeviceExt;

/// The pool's buffers and texture array.
pub struct PoolBuffers {
    /// `CharacterRecord` per character.
    pub characters: wgpu::Buffer,
    /// `PoolVertex` array.
    pub vertices: wgpu::Buffer,
    /// Collapse maps (u32).
    pub collapse: wgpu::Buffer,
    /// Triangles, three u32 each.
    pub triangles: wgpu::Buffer,
    /// `LodEntry` per (character, n).
    pub lod: wgpu::Buffer,
    /// `ClipRecord` array.
    pub clips: wgpu::Buffer,
    /// `PaletteMatrix` array.
    pub palettes: wgpu::Buffer,
    /// `MaterialRecord` array.
    pub materials: wgpu::Buffer,
    /// The texture array (one layer per pool texture; a 1x1 white layer when there is none).
    pub texture: wgpu::Texture,
    /// Its view.
    pub texture_view: wgpu::TextureView,
    /// Per character: its LOD facts for the policies (`tri_factor` filled per frame).
    pub char_select: Vec<CharSelect>,
    /// Per character: triangles at full detail (the paper policy's P_i).
    pub triangle_counts: Vec<u32>,
    /// Per character: its number of clips (to check instances as the CPU does).
    pub clip_counts: Vec<u32>,
    /// Largest `tri_count[n] / n` of any character: frame triangles per frame vertex at most.
    pub max_triangles_per_vertex: f64,
    /// Largest `min_level` of any character: what the policies give an instance at the least.
    pub max_min_level: u32,
    /// Largest vertex count of any character.
    pub max_vertex_count: u32,
    /// Bytes uploaded.
    pub bytes: u64,
}

/// A storage buffer holding `data` (at least 16 bytes, so that an empty array still binds).
fn storage(
    device: &wgpu::Device,
    label: &str,
    data: &[u8],
    max_binding: u64,
    bytes: &mut u64,
) -> Result<wgpu::Buffer> {
    if data.len() as u64 > max_binding {
        return Err(GpuError::TooLarge {
            what: format!("character pool array {label}"),
            need: data.len() as u64,
            limit: "max_storage_buffer_binding_size",
            have: max_binding,
        });
    }
    *bytes += data.len() as u64;
    let mut padded;
    let contents = if data.len() < 16 {
        padded = data.to_vec();
        padded.resize(16, 0);
        &padded[..]
    } else {
        data
    };
    Ok(
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        }),
    )
}

impl PoolBuffers {
    /// Uploads `pool`. Fails, naming the array and the limit, when an array is larger than one
    /// storage binding or there are more textures than array layers.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, pool: &CharacterPool) -> Result<Self> {
        let limits = device.limits();
        let max = limits.max_storage_buffer_binding_size;
        let mut bytes = 0;
        let lod: Vec<LodEntry> = pool
            .tri_count
            .iter()
            .zip(&pool.level_up)
            .zip(&pool.lod_error)
            .map(|((&tri_count, &level_up), &error)| LodEntry {
                tri_count,
                level_up,
                error,
                _pad: 0,
            })
            .collect();
        let mut char_select = Vec::with_capacity(pool.characters.len());
        let mut max_ratio = 0.0f64;
        let mut max_min_level = 0;
        for (i, r) in pool.characters.iter().enumerate() {
            let (tri_count, _, level_up) = pool.lod_tables_of(i);
            let min = min_level(tri_count, level_up);
            max_min_level = max_min_level.max(min);
            for (n, &t) in tri_count.iter().enumerate().skip(1) {
                max_ratio = max_ratio.max(t as f64 / n as f64);
            }
            char_select.push(CharSelect {
                lod_offset: r.lod_offset,
                vertex_count: r.vertex_count,
                triangle_count: r.triangle_count,
                min_level: min,
                ..Default::default()
            });
        }
        let characters = storage(
            device,
            "characters",
            bytemuck::cast_slice(&pool.characters),
            max,
            &mut bytes,
        )?;
        let vertices = storage(
            device,
            "vertices",
            bytemuck::cast_slice(&pool.vertices),
            max,
            &mut bytes,
        )?;
        let collapse = storage(
            device,
            "collapse",
            bytemuck::cast_slice(&pool.collapse),
            max,
            &mut bytes,
        )?;
        let triangles = storage(
            device,
            "triangles",
            bytemuck::cast_slice(&pool.triangles),
            max,
            &mut bytes,
        )?;
        let lod = storage(
            device,
            "lod tables",
            bytemuck::cast_slice(&lod),
            max,
            &mut bytes,
        )?;
        let clips = storage(
            device,
            "clips",
            bytemuck::cast_slice(&pool.clips),
            max,
            &mut bytes,
        )?;
        let palettes = storage(
            device,
            "palettes",
            bytemuck::cast_slice(&pool.palettes),
            max,
            &mut bytes,
        )?;
        let materials = storage(
            device,
            "materials",
            bytemuck::cast_slice(&pool.materials),
            max,
            &mut bytes,
        )?;
        let (texture, texture_view) = upload_textures(device, queue, pool, &limits, &mut bytes)?;
        Ok(PoolBuffers {
            characters,
            vertices,
            collapse,
            triangles,
            lod,
            clips,
            palettes,
            materials,
            texture,
            texture_view,
            char_select,
            triangle_counts: pool.characters.iter().map(|r| r.triangle_count).collect(),
            clip_counts: pool.characters.iter().map(|r| r.clip_count).collect(),
            max_triangles_per_vertex: max_ratio,
            max_min_level,
            max_vertex_count: pool
                .characters
                .iter()
                .map(|r| r.vertex_count)
                .max()
                .unwrap_or(0),
            bytes,
        })
    }
}

/// The pool's textures at their common size in one `Rgba8Unorm` array texture (the shader decodes
/// sRGB with the CPU's formula, so that no driver's decoding table can differ from it).
fn upload_textures(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    pool: &CharacterPool,
    limits: &wgpu::Limits,
    bytes: &mut u64,
) -> Result<(wgpu::Texture, wgpu::TextureView)> {
    let layers = pool.textures.len().max(1) as u32;
    if layers > limits.max_texture_array_layers {
        return Err(GpuError::MissingLimit {
            adapter: "the device".into(),
            limit: "max_texture_array_layers",
            have: limits.max_texture_array_layers as u64,
            need: layers as u64,
        });
    }
    let textures = resize_to_common(&pool.textures, limits.max_texture_dimension_2d);
    let (w, h) = textures.first().map_or((1, 1), |t| (t.width, t.height));
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("character textures"),
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: layers,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    let white = [255u8; 4];
    for layer in 0..layers {
        let data = textures
            .get(layer as usize)
            .map_or(&white[..], |t| &t.rgba8[..]);
        *bytes += data.len() as u64;
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: 0,
                    y: 0,
                    z: layer,
                },
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * w),
                rows_per_image: Some(h),
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }
    let view = texture.create_view(&wgpu::TextureViewDescriptor {
        label: Some("character textures"),
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    Ok((texture, view))
}

/// The DQS table of `pool`: every palette matrix decomposed as crowd-cpu's `DqsTable` does
/// (`crowd_core::anim::dq::decompose`), with each joint's rigid flag and each frame's all-rigid flag.
pub fn dqs_table(pool: &CharacterPool) -> Vec<DqsEntry> {
    let mut out: Vec<DqsEntry> = pool
        .palettes
        .iter()
        .map(|m| {
            let j = crowd_core::anim::dq::decompose(&m.to_mat4());
            let s = j.stretch;
            DqsEntry {
                real: j.dq.real.to_array(),
                dual: j.dq.dual.to_array(),
                stretch: [
                    s.x_axis.extend(if j.rigid { 1.0 } else { 0.0 }).to_array(),
                    s.y_axis.extend(0.0).to_array(),
                    s.z_axis.extend(0.0).to_array(),
                ],
            }
        })
        .collect();
    for clip in &pool.clips {
        let j = clip.joint_count as usize;
        for f in 0..clip.frame_count as usize {
            let start = clip.palette_offset as usize + f * j;
            let Some(frame) = out.get_mut(start..start + j) else {
                continue;
            };
            let all = frame.iter().all(|e| e.stretch[0][3] != 0.0);
            for e in frame {
                e.stretch[1][3] = if all { 1.0 } else { 0.0 };
            }
        }
    }
    out
}

/// The DQS table uploaded (at least one entry, so that it binds).
pub fn upload_dqs(device: &wgpu::Device, pool: &CharacterPool) -> Result<wgpu::Buffer> {
    let mut table = dqs_table(pool);
    if table.is_empty() {
        table.push(DqsEntry::default());
    }
    let mut bytes = 0;
    storage(
        device,
        "DQS table",
        bytemuck::cast_slice(&table),
        device.limits().max_storage_buffer_binding_size,
        &mut bytes,
    )
}
