//! Real characters on the GPU against the CPU: CesiumMan (textured, 16-bit joints) and Fox (no
//! normals: flat-shaded; its own texture of another size, so the texture array resizes one of them).
//! Both backends get the pool with its textures at the array's common size
//! (`crowd_core::material::resize_to_common`), as the GPU samples them. Skips when the shared fixtures
//! or an adapter are missing (fails under CI / CROWD_REQUIRE_GPU=1).

mod common;

use crowd_core::anim::SkinMethod;
use crowd_core::assets::fixture_for_test;
use crowd_core::frame::InstanceRecord;
use crowd_core::material::resize_to_common;
use crowd_core::policy::PolicySpec;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_gpu::device::test_context;
use crowd_gpu::{GpuCrowdConfig, Headless, Readback};
use glam::Vec3;

#[test]
fn textured_and_flat_shaded_fixtures_match_the_cpu() {
    let (Some(cesium), Some(fox)) = (
        fixture_for_test("CesiumMan.glb"),
        fixture_for_test("Fox.glb"),
    ) else {
        return;
    };
    let Some(ctx) = test_context("textured_and_flat_shaded_fixtures_match_the_cpu") else {
        return;
    };
    let chars = vec![
        crowd_core::import::load(&cesium).expect("CesiumMan"),
        crowd_core::import::load(&fox).expect("Fox"),
    ];
    let options = PrepareOptions {
        no_cache: true,
        ..Default::default()
    };
    let mut pool = prepare_pool(&chars, &options).expect("pool").0;
    let sizes: Vec<(u32, u32)> = pool.textures.iter().map(|t| (t.width, t.height)).collect();
    pool.textures = resize_to_common(&pool.textures, 8192);
    eprintln!(
        "textures {sizes:?} -> {:?}",
        (pool.textures[0].width, pool.textures[0].height)
    );
    // heights: CesiumMan about 1.5, Fox about 79 units: scale the fox to about 1 m
    let fox_scale = 1.0 / pool.characters[1].height;
    let instances: Vec<InstanceRecord> = (0..10)
        .map(|i| {
            let fox = i % 2 == 1;
            InstanceRecord {
                position: [(i as f32 - 4.5) * 0.9, 0.0, 2.0 + (i % 3) as f32 * 1.5],
                heading: 2.6 + 0.4 * i as f32,
                scale: if fox { fox_scale } else { 1.0 },
                character: u32::from(fox),
                clip: 0,
                time_offset: 0.17 * i as f32,
                speed: 1.0,
                walk_speed: 0.0,
                _pad: [0.0; 2],
                tint: [1.0, 0.95, 0.9, 1.0],
            }
        })
        .collect();
    let camera = crowd_core::scene::Camera {
        position: Vec3::new(0.0, 1.2, -4.0),
        target: Vec3::new(0.0, 0.7, 2.0),
        width: 320,
        height: 240,
        ..Default::default()
    };
    let config = GpuCrowdConfig {
        max_instances: 16,
        ..GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT)
    };
    let mut gpu = Headless::new(ctx, &pool, &config).expect("headless");
    for (policy, skin) in [
        ("full", SkinMethod::Linear),
        ("screen:2", SkinMethod::DualQuat),
    ] {
        let spec: PolicySpec = policy.parse().unwrap();
        gpu.crowd.set_policy(spec, None);
        gpu.crowd.set_skin(&pool, skin).unwrap();
        let g = gpu
            .render(&instances, &camera, 0.8, Readback::ALL)
            .expect("gpu frame");
        let cpu = common::cpu_frame(&pool, &instances, &camera, 0.8, spec, None, skin, true);
        let what = format!("{policy} {skin:?}");
        common::assert_same_plan(&g.plan, &cpu.plan, &what);
        let b = common::assert_same_buffers(
            &pool,
            &instances,
            &g.plan,
            &g.vertices,
            &g.indices,
            &cpu,
            &what,
        );
        let (covered, same, ids) =
            common::image_agreement(&g.rgba, &g.ids, cpu.target.as_ref().unwrap());
        eprintln!(
            "{what}: {} planned, {} vertices; worst position {:.1e} of height; image {same}/{covered} \
             covered pixels agree ({:.2}%), {ids} ids differ",
            g.plan.instances.len(),
            g.plan.vertices,
            b.worst,
            100.0 * same as f64 / covered.max(1) as f64
        );
        assert!(
            covered > 2000,
            "{what}: the characters cover {covered} pixels"
        );
        assert!(
            same as f64 >= 0.995 * covered as f64,
            "{what}: {same}/{covered}"
        );
    }
}
