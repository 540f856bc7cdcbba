//! Shared pieces of the GPU tests: a small pool of procedural characters with real LOD, random
//! crowds, the CPU reference frame (crowd-cpu) and comparisons in the terms of DESIGN.md
//! "Agreement between the backends".
#![allow(dead_code, clippy::needless_range_loop)]

use crowd_core::anim::SkinMethod;
use crowd_core::frame::{FramePlan, FrameVertex, InstanceRecord};
use crowd_core::policy::PolicySpec;
use crowd_core::scene::rng::SplitMix64;
use crowd_core::scene::Camera;
use crowd_core::shading::GROUND_ID;
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RenderOptions};
use crowd_cpu::raster::RenderTarget;
use glam::Vec3;
use std::sync::OnceLock;

/// Two procedural characters (humanoid, quadruped) at low detail with their real progressive
/// meshes, built once per test binary.
pub fn pool() -> &'static CharacterPool {
    static POOL: OnceLock<CharacterPool> = OnceLock::new();
    POOL.get_or_init(|| {
        let chars = vec![
            crowd_core::procedural::humanoid(600).expect("humanoid"),
            crowd_core::procedural::quadruped(600).expect("quadruped"),
        ];
        let options = PrepareOptions {
            no_cache: true,
            ..Default::default()
        };
        prepare_pool(&chars, &options).expect("pool").0
    })
}

/// `count` instances scattered over a square of side `side` metres around the origin, with random
/// characters, clips, headings, scales, times and tints.
pub fn crowd(pool: &CharacterPool, count: usize, side: f32, seed: u64) -> Vec<InstanceRecord> {
    let mut rng = SplitMix64::new(seed);
    (0..count)
        .map(|_| {
            let character = rng.below(pool.characters.len()) as u32;
            let clips = pool.characters[character as usize].clip_count as usize;
            InstanceRecord {
                position: [
                    rng.range(-side, side) * 0.5,
                    0.0,
                    rng.range(-side, side) * 0.5,
                ],
                heading: rng.range(-std::f32::consts::PI, std::f32::consts::PI),
                scale: rng.range(0.8, 1.2),
                character,
                clip: rng.below(clips) as u32,
                time_offset: rng.range(0.0, 3.0),
                speed: rng.range(0.8, 1.2),
                walk_speed: rng.range(0.0, 1.5),
                _pad: [0.0; 2],
                tint: [
                    rng.range(0.5, 1.0),
                    rng.range(0.5, 1.0),
                    rng.range(0.5, 1.0),
                    1.0,
                ],
            }
        })
        .collect()
}

/// A camera above and behind the crowd, looking at its centre.
pub fn camera(width: u32, height: u32) -> Camera {
    Camera {
        position: Vec3::new(0.0, 6.0, -22.0),
        target: Vec3::new(0.0, 0.5, 0.0),
        width,
        height,
        ..Camera::default()
    }
}

/// The CPU reference frame: plan, buffers and (with `image`) the rendered target.
pub struct CpuFrame {
    pub plan: FramePlan,
    pub vertices: Vec<FrameVertex>,
    pub indices: Vec<u32>,
    pub target: Option<RenderTarget>,
}

#[allow(clippy::too_many_arguments)]
pub fn cpu_frame(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    camera: &Camera,
    time: f32,
    policy: PolicySpec,
    budget: Option<u64>,
    skin: SkinMethod,
    image: bool,
) -> CpuFrame {
    let mut crowd = CpuCrowd::new(
        pool.clone(),
        CpuConfig {
            policy,
            budget,
            skin,
            ..Default::default()
        },
    )
    .expect("cpu crowd");
    let plan = crowd
        .update(instances, camera, time)
        .expect("cpu frame")
        .clone();
    let target = image.then(|| {
        let mut t = RenderTarget::new(camera.width, camera.height).expect("target");
        crowd
            .render(&mut t, &RenderOptions::default())
            .expect("cpu render");
        t
    });
    CpuFrame {
        plan,
        vertices: crowd.vertices().to_vec(),
        indices: crowd.indices().to_vec(),
        target,
    }
}

/// Panics with the first differences when the plans differ.
pub fn assert_same_plan(gpu: &FramePlan, cpu: &FramePlan, what: &str) {
    if gpu == cpu {
        return;
    }
    let diffs: Vec<String> = gpu
        .instances
        .iter()
        .zip(&cpu.instances)
        .enumerate()
        .filter(|(_, (g, c))| g != c)
        .take(5)
        .map(|(i, (g, c))| format!("slot {i}: gpu {g:?} cpu {c:?}"))
        .collect();
    panic!(
        "{what}: plans differ: gpu {} instances {} vertices {} triangles {} culled, cpu {} {} {} {}; {}",
        gpu.instances.len(),
        gpu.vertices,
        gpu.triangles,
        gpu.culled,
        cpu.instances.len(),
        cpu.vertices,
        cpu.triangles,
        cpu.culled,
        diffs.join("; ")
    );
}

/// What the buffer comparison found.
#[derive(Debug, Default)]
pub struct BufferAgreement {
    /// Largest position difference, as a fraction of the character's (scaled) height.
    pub worst: f32,
    /// Vertices over 1e-5 of height but within [`ULPS`] units in the last place of their distance
    /// from the camera (f32 rounding of camera-relative positions: see the note below).
    pub over_height_within_ulps: usize,
    /// Vertices compared.
    pub vertices: usize,
}

/// Rounding allowance, in units in the last place of a position's largest coordinate. Both backends
/// round camera-relative positions to f32 after a handful of operations on numbers of that size
/// (placement folded into the palette, dual-quaternion translation), in different orders and with
/// different fused multiply-adds; at 30 m one unit is 3.8e-6 m, so 1e-5 of a 1 m character is under
/// three of them. Near the camera the 1e-5 bound holds alone.
pub const ULPS: f32 = 8.0;

fn ulp(x: f32) -> f32 {
    let x = x.abs().max(f32::MIN_POSITIVE);
    f32::from_bits(x.to_bits() + 1) - x
}

/// Instance-local indices identical; positions within 1e-5 of the character's height (or, far from
/// the camera, within [`ULPS`] of their magnitude, counted); normals within 1e-4; the other
/// attributes identical.
pub fn assert_same_buffers(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    plan: &FramePlan,
    gpu_v: &[FrameVertex],
    gpu_i: &[u32],
    cpu: &CpuFrame,
    what: &str,
) -> BufferAgreement {
    assert_eq!(gpu_i.len(), cpu.indices.len(), "{what}: index counts");
    assert_eq!(gpu_v.len(), cpu.vertices.len(), "{what}: vertex counts");
    let mut out = BufferAgreement::default();
    for (slot, e) in plan.instances.iter().enumerate() {
        let io = e.index_offset as usize;
        for k in io..io + 3 * e.t as usize {
            assert_eq!(
                gpu_i[k] - e.vertex_offset,
                cpu.indices[k] - e.vertex_offset,
                "{what}: slot {slot} index {}",
                k - io
            );
        }
        let inst = &instances[e.id as usize];
        let height = pool.characters[inst.character as usize].height * inst.scale;
        for k in e.vertex_offset as usize..(e.vertex_offset + e.n) as usize {
            let (g, c) = (&gpu_v[k], &cpu.vertices[k]);
            let cp = Vec3::from(c.position);
            let dp = (Vec3::from(g.position) - cp).length();
            let rel = dp / height;
            out.vertices += 1;
            out.worst = out.worst.max(rel);
            if rel > 1e-5 {
                let allowance = ULPS * ulp(cp.abs().max_element());
                assert!(
                    dp <= allowance,
                    "{what}: slot {slot} vertex {}: gpu {:?} cpu {:?} ({rel:e} of height, {} ulps)",
                    k - e.vertex_offset as usize,
                    g.position,
                    c.position,
                    dp / ulp(cp.abs().max_element())
                );
                out.over_height_within_ulps += 1;
            }
            let dn = (Vec3::from(g.normal) - Vec3::from(c.normal)).length();
            assert!(
                dn <= 1e-4,
                "{what}: slot {slot} vertex {}: normal gpu {:?} cpu {:?}",
                k - e.vertex_offset as usize,
                g.normal,
                c.normal
            );
            assert_eq!(
                (g.slot, g.material, g.uv, g._pad),
                (c.slot, c.material, c.uv, c._pad),
                "{what}: vertex {k} attributes"
            );
        }
    }
    out
}

/// Image agreement: (pixels covered by a character in either image, of those how many agree within
/// 1/255 per channel, pixels whose ids differ).
pub fn image_agreement(
    gpu_rgba: &[u8],
    gpu_ids: &[u32],
    cpu: &RenderTarget,
) -> (usize, usize, usize) {
    let cpu_rgba = cpu.color_bytes();
    let cpu_ids = cpu.ids();
    let mut covered = 0;
    let mut same = 0;
    let mut id_diff = 0;
    for i in 0..cpu_ids.len() {
        let (g, c) = (gpu_ids[i], cpu_ids[i]);
        if g != c {
            id_diff += 1;
        }
        if g >= GROUND_ID && c >= GROUND_ID {
            continue;
        }
        covered += 1;
        let ok =
            (0..4).all(|k| (gpu_rgba[4 * i + k] as i32 - cpu_rgba[4 * i + k] as i32).abs() <= 1);
        same += usize::from(ok);
        if !ok && std::env::var("CROWD_GPU_DEBUG").is_ok() {
            let w = cpu.width() as usize;
            eprintln!(
                "pixel ({}, {}): gpu {:?} id {g}, cpu {:?} id {c}",
                i % w,
                i / w,
                &gpu_rgba[4 * i..4 * i + 4],
                &cpu_rgba[4 * i..4 * i + 4]
            );
        }
    }
    (covered, same, id_diff)
}
