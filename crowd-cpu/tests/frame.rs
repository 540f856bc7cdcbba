//! The CPU frame: plan offsets are prefix sums, every index stays in its own instance's vertex range,
//! the same scene gives the same bytes twice (and on any number of threads), culling and selection
//! agree with crowd-core's reference functions, vertices are skinned as the reference says, and the
//! screen policy never draws a level coarser than its error allows.

use crowd_core::cull::{cull_instance, Frustum};
use crowd_core::frame::{FramePlan, InstanceRecord};
use crowd_core::policy::{screen, Candidate, PolicySpec, SelectInput, Sequential, View};
use crowd_core::scene::{Camera, Scene};
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::{CpuConfig, CpuCrowd, FrameError};
use glam::Vec3;
use proptest::prelude::*;
use std::sync::OnceLock;

/// The default scene and its pool, prepared once for every test of this file.
fn default_scene() -> &'static (Scene, CharacterPool) {
    static S: OnceLock<(Scene, CharacterPool)> = OnceLock::new();
    S.get_or_init(|| {
        let scene = Scene::default_scene().expect("default scene");
        let (pool, _) = prepare_pool(&scene.characters, &PrepareOptions::default()).expect("pool");
        (scene, pool)
    })
}

fn crowd(spec: PolicySpec, budget: Option<u64>) -> CpuCrowd {
    let config = CpuConfig {
        policy: spec,
        budget,
        ..CpuConfig::default()
    };
    CpuCrowd::new(default_scene().1.clone(), config).unwrap()
}

fn check_plan(plan: &FramePlan, instances: usize) {
    let (mut v, mut i) = (0u64, 0u64);
    let mut last = None;
    for e in &plan.instances {
        assert_eq!(
            e.vertex_offset as u64, v,
            "vertex offset of instance {}",
            e.id
        );
        assert_eq!(
            e.index_offset as u64, i,
            "index offset of instance {}",
            e.id
        );
        assert!(last < Some(e.id), "plan not in instance order");
        last = Some(e.id);
        v += e.n as u64;
        i += 3 * e.t as u64;
    }
    assert_eq!(plan.vertices, v);
    assert_eq!(3 * plan.triangles, i);
    assert_eq!(plan.instances.len() + plan.culled as usize, instances);
}

fn check_indices(plan: &FramePlan, indices: &[u32]) {
    assert_eq!(indices.len() as u64, 3 * plan.triangles);
    for e in &plan.instances {
        let range = e.vertex_offset..e.vertex_offset + e.n;
        let idx = &indices[e.index_offset as usize..(e.index_offset + 3 * e.t) as usize];
        for &k in idx {
            assert!(
                range.contains(&k),
                "index {k} outside {range:?} of instance {}",
                e.id
            );
        }
    }
}

/// Culling and selection redone with crowd-core's functions, one instance at a time.
fn reference_levels(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    camera: &Camera,
    time: f32,
    spec: PolicySpec,
    budget: Option<u64>,
) -> Vec<(u32, u32)> {
    let f = Frustum::from_view_proj(&camera.view_proj_relative());
    let mut cands = Vec::new();
    for (id, inst) in instances.iter().enumerate() {
        let rec = &pool.characters[inst.character as usize];
        let b = pool.clips[(rec.clip_offset + inst.clip) as usize].bounds;
        let (s, m) = cull_instance(&f, inst, b, camera.position, time);
        if Frustum::keeps(m) {
            cands.push(Candidate {
                id: id as u32,
                character: inst.character,
                distance: s.center.length(),
                radius: s.radius,
                scale: inst.scale,
            });
        }
    }
    let view = View {
        projection_scale: camera.projection_scale(),
        near: camera.near,
    };
    let input = SelectInput::new(pool, view, &cands);
    let mut out = vec![0; cands.len()];
    spec.build(budget).select(&input, &Sequential, &mut out);
    cands.iter().map(|c| c.id).zip(out).collect()
}

#[test]
fn default_scene_plan_is_prefix_sums_and_indices_stay_in_their_instance() {
    let (scene, pool) = default_scene();
    let mut c = crowd(PolicySpec::default(), None);
    for t in [0.0, 1.0, 7.5] {
        c.update(&scene.instances, &scene.camera, t).unwrap();
        check_plan(c.plan(), scene.instances.len());
        check_indices(c.plan(), c.indices());
        assert_eq!(c.vertices().len() as u64, c.plan().vertices);
        // Indices are the collapse-map walk of the instance's level, plus its offset.
        for e in c.plan().instances.iter().step_by(97) {
            let ch = scene.instances[e.id as usize].character as usize;
            let (tris, collapse) = (pool.triangles_of(ch), pool.collapse_of(ch));
            let got = &c.indices()[e.index_offset as usize..(e.index_offset + 3 * e.t) as usize];
            for (tri, g) in tris[..e.t as usize].iter().zip(got.chunks_exact(3)) {
                for k in 0..3 {
                    let want = crowd_core::lod::walk(collapse, tri[k], e.n) + e.vertex_offset;
                    assert_eq!(g[k], want, "instance {}", e.id);
                }
            }
        }
        for (k, v) in c.vertices().iter().enumerate().step_by(997) {
            let e = c.plan().instances[v.slot as usize];
            assert!((e.vertex_offset..e.vertex_offset + e.n).contains(&(k as u32)));
        }
    }
    assert!(
        c.plan().instances.len() > 1000,
        "the default view shows a crowd"
    );
}

#[test]
fn culling_and_selection_match_the_reference() {
    let (scene, pool) = default_scene();
    for spec in [
        PolicySpec::default(),
        PolicySpec::Paper {
            n: 2_000_000,
            alpha: 3.0,
        },
        PolicySpec::Fixed { ratio: 0.3 },
    ] {
        let mut c = crowd(spec, Some(1_500_000));
        c.update(&scene.instances, &scene.camera, 1.0).unwrap();
        let got: Vec<(u32, u32)> = c.plan().instances.iter().map(|e| (e.id, e.n)).collect();
        let want = reference_levels(
            pool,
            &scene.instances,
            &scene.camera,
            1.0,
            spec,
            Some(1_500_000),
        );
        assert_eq!(got, want, "{spec}");
    }
}

#[test]
fn screen_policy_never_draws_a_level_coarser_than_its_error_allows() {
    let (scene, pool) = default_scene();
    let mut c = crowd(PolicySpec::Screen { pixels: 1.0 }, None);
    c.update(&scene.instances, &scene.camera, 1.0).unwrap();
    let f = Frustum::from_view_proj(&scene.camera.view_proj_relative());
    let view = View {
        projection_scale: scene.camera.projection_scale(),
        near: scene.camera.near,
    };
    let mut checked = 0;
    for e in &c.plan().instances {
        let inst = &scene.instances[e.id as usize];
        let rec = &pool.characters[inst.character as usize];
        let b = pool.clips[(rec.clip_offset + inst.clip) as usize].bounds;
        let (s, _) = cull_instance(&f, inst, b, scene.camera.position, 1.0);
        let cand = Candidate {
            id: e.id,
            character: inst.character,
            distance: s.center.length(),
            radius: s.radius,
            scale: inst.scale,
        };
        let (_, err, _) = pool.lod_tables_of(inst.character as usize);
        let px = screen::projected_error(err[e.n as usize], &cand, &view);
        assert!(
            px <= 1.0 + 1e-5,
            "instance {} at level {} projects {px} px",
            e.id,
            e.n
        );
        checked += 1;
    }
    assert!(checked > 1000);
}

#[test]
fn same_scene_gives_the_same_bytes_twice_and_on_one_thread() {
    let (scene, _) = default_scene();
    let again = Scene::default_scene().unwrap();
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&scene.instances),
        bytemuck::cast_slice::<_, u8>(&again.instances)
    );
    let run = || {
        let mut c = crowd(PolicySpec::default(), None);
        c.update(&scene.instances, &scene.camera, 1.0).unwrap();
        (
            c.plan().clone(),
            bytemuck::cast_slice::<_, u8>(c.vertices()).to_vec(),
            c.indices().to_vec(),
        )
    };
    let a = run();
    let b = run();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = one.install(run);
    assert!(a == b, "two runs differ");
    assert!(a == c, "one thread differs from many");
}

#[test]
fn vertices_are_skinned_as_the_reference_says() {
    let (scene, pool) = default_scene();
    let mut c = crowd(PolicySpec::Fixed { ratio: 0.5 }, None);
    c.update(&scene.instances, &scene.camera, 1.3).unwrap();
    let eye = scene.camera.position;
    for e in c.plan().instances.iter().step_by(501) {
        let inst = &scene.instances[e.id as usize];
        let ch = inst.character as usize;
        let rec = &pool.characters[ch];
        let clip = &pool.clips[(rec.clip_offset + inst.clip) as usize];
        let (f0, f1, w) = crowd_core::anim::frame_blend(
            clip.rate_hz,
            clip.frame_count,
            clip.duration,
            clip.flags & 1 != 0,
            crowd_core::scene::instance::clip_time(inst, 1.3),
        );
        let model = crowd_core::scene::instance::model_relative(inst, eye, 1.3);
        let pal: Vec<glam::Mat4> = pool
            .palette_frame(clip, f0)
            .iter()
            .zip(pool.palette_frame(clip, f1))
            .map(|(a, b)| model * (a.to_mat4() * (1.0 - w) + b.to_mat4() * w))
            .collect();
        let src = &pool.vertices_of(ch)[..e.n as usize];
        let out = &c.vertices()[e.vertex_offset as usize..(e.vertex_offset + e.n) as usize];
        for (s, v) in src.iter().zip(out).step_by(7) {
            let j = [s.joint(0), s.joint(1), s.joint(2), s.joint(3)];
            let (p, n) = crowd_core::anim::lbs_vertex(
                &pal,
                j,
                s.weights,
                Vec3::from(s.position),
                Vec3::from(s.normal),
            );
            let tol = 1e-5 * rec.height * inst.scale * (1.0 + p.length() / rec.height);
            assert!(
                Vec3::from(v.position).distance(p) <= tol,
                "{p} vs {:?}",
                v.position
            );
            assert!(
                Vec3::from(v.normal).distance(n) <= 1e-4,
                "{n} vs {:?}",
                v.normal
            );
            assert_eq!(v.uv, s.uv);
            assert_eq!(v.material, s.material);
            assert_eq!(c.plan().instances[v.slot as usize].id, e.id);
        }
    }
}

#[test]
fn bad_instances_and_cameras_are_errors_not_panics() {
    let (scene, _) = default_scene();
    let mut c = crowd(PolicySpec::default(), None);
    let mut inst = scene.instances[..100].to_vec();
    inst[42].character = 99;
    match c.update(&inst, &scene.camera, 1.0) {
        Err(FrameError::BadInstance { index: 42, .. }) => {}
        other => panic!("{other:?}"),
    }
    let mut inst = scene.instances[..100].to_vec();
    inst[7].clip = 1000;
    assert!(matches!(
        c.update(&inst, &scene.camera, 1.0),
        Err(FrameError::BadInstance { index: 7, .. })
    ));
    let mut cam = scene.camera;
    cam.target = cam.position;
    assert!(matches!(
        c.update(&scene.instances, &cam, 1.0),
        Err(FrameError::BadCamera(_))
    ));
    // Non-finite instance data is culled, not a panic.
    let mut inst = scene.instances[..100].to_vec();
    inst[3].position = [f32::NAN; 3];
    inst[4].scale = f32::INFINITY;
    c.update(&inst, &scene.camera, f32::NAN).unwrap();
    let mut small = CpuCrowd::new(
        default_scene().1.clone(),
        CpuConfig {
            policy: PolicySpec::Full,
            max_vertices: 1000,
            ..CpuConfig::default()
        },
    )
    .unwrap();
    let e = small
        .update(&scene.instances, &scene.camera, 1.0)
        .unwrap_err();
    assert!(e.to_string().contains("budget"), "{e}");
}

#[test]
fn debug_lod_colours_every_instance_by_its_level() {
    let (scene, _) = default_scene();
    let mut c = crowd(PolicySpec::default(), None);
    c.update(&scene.instances[..2000], &scene.camera, 1.0)
        .unwrap();
    let mut target = crowd_cpu::raster::RenderTarget::new(320, 180).unwrap();
    let options = crowd_cpu::frame::RenderOptions {
        debug_lod: true,
        ..Default::default()
    };
    let stats = c.render(&mut target, &options).unwrap();
    assert!(stats.covered_pixels > 0);
    assert!(c.timings().raster > 0.0);
    let (coarse, full) = (
        crowd_cpu::frame::lod_color(0.0),
        crowd_cpu::frame::lod_color(1.0),
    );
    assert!(coarse[2] > 0.9 && coarse[0] < 0.1 && full[0] > 0.9 && full[2] < 0.1);
}

#[test]
fn a_budget_caps_the_frame() {
    let (scene, _) = default_scene();
    for spec in [
        PolicySpec::default(),
        PolicySpec::Full,
        PolicySpec::Fixed { ratio: 0.8 },
    ] {
        let mut c = crowd(spec, Some(300_000));
        c.update(&scene.instances, &scene.camera, 1.0).unwrap();
        assert!(
            c.plan().vertices <= 300_000,
            "{spec}: {}",
            c.plan().vertices
        );
    }
}

/// Model no more than the scene needs (issue 5): with `screen:1`, the default scene at 1280x720
/// draws fewer triangles than it covers pixels. The LOD levels alone give about 7 triangles per
/// covered pixel (most of the crowd is hidden behind its first rows, and half of every character
/// faces away); occlusion and triangle culling, which leave the image unchanged
/// (tests/occlusion.rs), bring what is drawn under one.
#[test]
fn screen_one_draws_fewer_triangles_than_covered_pixels() {
    let (scene, _) = default_scene();
    let config = CpuConfig {
        policy: PolicySpec::Screen { pixels: 1.0 },
        occlusion: Some(crowd_core::occlusion::OcclusionSettings::default()),
        triangle_culling: true,
        ..CpuConfig::default()
    };
    let mut c = CpuCrowd::new(default_scene().1.clone(), config).unwrap();
    c.update(&scene.instances, &scene.camera, 1.0).unwrap();
    let mut target = crowd_cpu::raster::RenderTarget::new(1280, 720).unwrap();
    let stats = c.render(&mut target, &Default::default()).unwrap();
    let drawn = c.drawn_triangles();
    eprintln!(
        "{drawn} triangles drawn ({} in the plan) for {} covered pixels",
        c.plan().triangles,
        stats.covered_pixels
    );
    assert!(
        c.plan().triangles > stats.covered_pixels,
        "the culling is what makes the difference"
    );
    assert!(
        drawn < stats.covered_pixels,
        "{drawn} triangles for {} covered pixels",
        stats.covered_pixels
    );
}

fn camera_strategy() -> impl Strategy<Value = Camera> {
    (
        prop::array::uniform3(-60.0f32..60.0),
        0.3f32..40.0,
        prop::array::uniform3(-30.0f32..30.0),
        20.0f32..100.0,
        (64u32..800, 64u32..600),
    )
        .prop_map(|(p, y, t, fov, (w, h))| Camera {
            position: Vec3::new(p[0], y, p[2]),
            target: Vec3::new(t[0], t[1] * 0.1, t[2]),
            fov_y: fov.to_radians(),
            near: 0.1,
            far: 300.0,
            width: w,
            height: h,
        })
        .prop_filter("position and target apart", |c| c.problem().is_none())
}

fn instances_strategy(characters: u32) -> impl Strategy<Value = Vec<InstanceRecord>> {
    proptest::collection::vec(
        (
            0..characters,
            0u32..3,
            prop::array::uniform2(-80.0f32..80.0),
            -3.2f32..3.2,
            0.5f32..2.0,
            0.0f32..3.0,
            0.0f32..2.0,
        ),
        0..400,
    )
    .prop_map(|v| {
        v.into_iter()
            .map(
                |(character, clip, p, heading, scale, offset, walk)| InstanceRecord {
                    position: [p[0], 0.0, p[1]],
                    heading,
                    scale,
                    character,
                    clip,
                    time_offset: offset,
                    speed: 1.0,
                    walk_speed: walk,
                    tint: [1.0; 4],
                    ..Default::default()
                },
            )
            .collect()
    })
}

fn policy_strategy() -> impl Strategy<Value = (PolicySpec, Option<u64>)> {
    (
        prop_oneof![
            (0.0f32..5.0).prop_map(|pixels| PolicySpec::Screen { pixels }),
            (1u64..200_000, 1.5f32..5.0).prop_map(|(n, alpha)| PolicySpec::Paper { n, alpha }),
            (0.0f32..=1.0).prop_map(|ratio| PolicySpec::Fixed { ratio }),
            Just(PolicySpec::Full),
        ],
        proptest::option::of(0u64..200_000),
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn random_scenes_and_cameras_keep_every_invariant(
        mut instances in instances_strategy(3),
        camera in camera_strategy(),
        (spec, budget) in policy_strategy(),
        time in 0.0f32..10.0,
    ) {
        let (_, pool) = default_scene();
        // Clip indices within each character's clips.
        for i in &mut instances {
            i.clip %= pool.characters[i.character as usize].clip_count;
        }
        let mut c = crowd(spec, budget);
        c.update(&instances, &camera, time).unwrap();
        check_plan(c.plan(), instances.len());
        check_indices(c.plan(), c.indices());
        let got: Vec<(u32, u32)> = c.plan().instances.iter().map(|e| (e.id, e.n)).collect();
        prop_assert_eq!(got, reference_levels(pool, &instances, &camera, time, spec, budget));
        if let Some(b) = budget {
            let min: u64 = c.plan().instances.iter().map(|e| {
                let (tri, _, up) = pool.lod_tables_of(instances[e.id as usize].character as usize);
                crowd_core::policy::levels::min_level(tri, up) as u64
            }).sum();
            prop_assert!(c.plan().vertices <= b.max(min));
        }
        // Every instance the plan leaves out is outside the frustum (or degenerate).
        let f = Frustum::from_view_proj(&camera.view_proj_relative());
        for (k, m) in c.margins().iter().enumerate() {
            let rec = &pool.characters[instances[k].character as usize];
            let b = pool.clips[(rec.clip_offset + instances[k].clip) as usize].bounds;
            let (_, want) = cull_instance(&f, &instances[k], b, camera.position, time);
            prop_assert_eq!(m.to_bits(), want.to_bits());
        }
    }
}

/// The generate stage keeps its (character, level) lists from call to call: frame after frame, and
/// after a switch to another pool of the same shape (the full-mesh-only pool has the same records),
/// its indices are a fresh cache's; a frame whose levels were all seen makes no list.
#[test]
fn a_level_cache_kept_across_frames_and_pools_gives_a_fresh_caches_indices() {
    use crowd_cpu::frame::stages::{generate, LevelCache};
    let (scene, pool) = default_scene();
    let full_only = PrepareOptions {
        full_only: true,
        ..PrepareOptions::default()
    };
    let (flat, _) = prepare_pool(&scene.characters, &full_only).expect("pool");
    let mut kept = LevelCache::default();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let frames = [
        (pool, 0.0),
        (pool, 1.0),
        (pool, 7.5),
        (pool, 1.0),
        (&flat, 1.0),
        (pool, 1.0),
    ];
    for (k, &(p, t)) in frames.iter().enumerate() {
        let mut c = CpuCrowd::new(p.clone(), CpuConfig::default()).unwrap();
        c.update(&scene.instances, &scene.camera, t).unwrap();
        generate(p, &scene.instances, c.plan(), &mut kept, &mut a);
        generate(
            p,
            &scene.instances,
            c.plan(),
            &mut LevelCache::default(),
            &mut b,
        );
        assert_eq!(a, b, "frame {k}");
        assert_eq!(a, c.indices(), "frame {k}");
        match k {
            // The levels of frame 1 again: all kept.
            3 => assert_eq!(kept.made(), 0),
            // Another pool, then back: every list made afresh.
            4 | 5 => assert_eq!(kept.made(), kept.levels(), "frame {k}"),
            _ => assert!(kept.made() > 0, "frame {k}"),
        }
    }
    assert!(kept.levels() > 10);
}
