//! Frame buffers larger than one storage binding are written in chunks, and a frame larger than the
//! capacities is clamped on the GPU and counted, never written out of bounds. Both on a device whose
//! limits are lowered on purpose, so that lavapipe exercises them with small crowds.

mod common;

use crowd_core::anim::SkinMethod;
use crowd_core::policy::PolicySpec;
use crowd_gpu::device::test_context_with_limits;
use crowd_gpu::{GpuCrowdConfig, Headless, Readback};

const BINDING: u64 = 256 << 10;

fn config(instances: usize) -> GpuCrowdConfig {
    GpuCrowdConfig {
        max_instances: instances as u32,
        policy: PolicySpec::Full,
        ..GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT)
    }
}

/// The CPU's frame of the same scene, as `config` draws it on the GPU (full detail, LBS, no budget).
fn cpu_frame(
    pool: &crowd_core::CharacterPool,
    instances: &[crowd_core::frame::InstanceRecord],
    camera: &crowd_core::scene::Camera,
) -> common::CpuFrame {
    common::cpu_frame(
        pool,
        instances,
        camera,
        1.0,
        PolicySpec::Full,
        None,
        SkinMethod::Linear,
        false,
    )
}

#[test]
fn frame_buffers_split_into_bindings_match_the_cpu() {
    let pool = common::pool();
    let largest = [
        std::mem::size_of_val(&pool.palettes[..]),
        std::mem::size_of_val(&pool.vertices[..]),
    ]
    .into_iter()
    .max()
    .unwrap() as u64;
    let binding = BINDING.max(largest.next_power_of_two());
    let Some(ctx) = test_context_with_limits("frame_buffers_split_into_bindings", |l| {
        l.max_storage_buffer_binding_size = binding;
    }) else {
        return;
    };
    let instances = common::crowd(pool, 80, 24.0, 11);
    let camera = common::camera(64, 48);
    let mut gpu = Headless::new(ctx, pool, &config(instances.len())).expect("headless");
    let caps = gpu.crowd.capacities().clone();
    let g = gpu
        .render(
            &instances,
            &camera,
            1.0,
            Readback {
                images: false,
                buffers: true,
            },
        )
        .expect("gpu frame");
    let cpu = cpu_frame(pool, &instances, &camera);
    let vertex_chunks = g.stats.vertices.div_ceil(caps.vertex_chunk);
    let triangle_chunks = g.stats.triangles.div_ceil(caps.triangle_chunk);
    eprintln!(
        "binding {binding} bytes: {} vertices in {vertex_chunks} chunks of {}, {} triangles in \
         {triangle_chunks} chunks of {}",
        g.stats.vertices, caps.vertex_chunk, g.stats.triangles, caps.triangle_chunk
    );
    assert!(
        vertex_chunks >= 2,
        "the test needs a frame over one binding"
    );
    common::assert_same_plan(&g.plan, &cpu.plan, "split");
    common::assert_same_buffers(
        pool,
        &instances,
        &g.plan,
        &g.vertices,
        &g.indices,
        &cpu,
        "split",
    );
    assert_eq!(g.stats.overflow, 0);
}

#[test]
fn overflow_is_clamped_counted_and_reported_a_frame_late() {
    let pool = common::pool();
    let max_buffer = 1u64 << 20;
    let Some(ctx) = test_context_with_limits("overflow_is_clamped", |l| {
        l.max_buffer_size = max_buffer;
        l.max_storage_buffer_binding_size = l.max_storage_buffer_binding_size.min(max_buffer);
    }) else {
        return;
    };
    let instances = common::crowd(pool, 80, 24.0, 11);
    let camera = common::camera(64, 48);
    let mut gpu = Headless::new(ctx, pool, &config(instances.len())).expect("headless");
    let caps = gpu.crowd.capacities().clone();
    assert!(!caps.capped.is_empty(), "the cap is reported");
    eprintln!("capped: {:?}", caps.capped);
    let what = Readback {
        images: false,
        buffers: true,
    };
    let g = gpu
        .render(&instances, &camera, 1.0, what)
        .expect("gpu frame");
    let cpu = cpu_frame(pool, &instances, &camera);
    assert!(
        cpu.plan.vertices > caps.vertices as u64,
        "the frame must overflow"
    );
    // what was drawn is the prefix of the CPU's plan that fits, and it is drawn exactly
    let drawn = g.plan.instances.len();
    assert!(drawn > 0 && drawn < cpu.plan.instances.len());
    assert_eq!(g.plan.instances[..], cpu.plan.instances[..drawn]);
    let next = &cpu.plan.instances[drawn];
    assert!(
        next.vertex_offset + next.n > caps.vertices
            || next.index_offset + 3 * next.t > caps.indices
    );
    assert_eq!(g.stats.overflow as usize, cpu.plan.instances.len() - drawn);
    assert_eq!(g.stats.vertices as u64, g.plan.vertices);
    let ends = g.plan.vertices as usize;
    let iend = 3 * g.plan.triangles as usize;
    assert_eq!(g.indices[..], cpu.indices[..iend]);
    for k in 0..ends {
        let d =
            glam::Vec3::from(g.vertices[k].position) - glam::Vec3::from(cpu.vertices[k].position);
        assert!(d.length() < 1e-4, "vertex {k}");
    }
    // the stats ring: a later frame's stats arrive without a blocking read of their own
    gpu.render(&instances, &camera, 1.0, what)
        .expect("second frame");
    let mut got = None;
    for _ in 0..100 {
        if let Some(s) = gpu.crowd.stats() {
            got = Some(s);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let (frame, stats) = got.expect("stats arrive");
    eprintln!("stats of frame {frame}: {stats:?}");
    assert_eq!(stats, g.stats);
}
