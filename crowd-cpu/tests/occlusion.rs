//! Occlusion culling (crowd_core::occlusion, crowd_cpu::frame::occlusion) and triangle culling
//! (crowd_cpu::raster::TriangleCuller) remove instances and triangles without changing the image:
//! colour, depth and the instance seen at every pixel are the same with them on and off, on the
//! default plaza and on random cameras in and around it, with LBS and DQS and budgeted policies;
//! occlusion removes only instances (every kept one keeps its level and triangles), and both do
//! remove some.

use crowd_core::frame::InstanceRecord;
use crowd_core::occlusion::{OcclusionBoxes, OcclusionSettings};
use crowd_core::policy::PolicySpec;
use crowd_core::scene::{Camera, Scene};
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RenderOptions};
use crowd_cpu::raster::{RenderTarget, EMPTY_ID, GROUND_ID};
use crowd_cpu::skin::SkinMethod;
use glam::Vec3;
use proptest::prelude::*;
use std::sync::OnceLock;

/// The default plaza (20,000 instances) at 480x270 and its pool, prepared once.
fn plaza() -> &'static (Scene, CharacterPool) {
    static S: OnceLock<(Scene, CharacterPool)> = OnceLock::new();
    S.get_or_init(|| {
        let mut scene = Scene::default_scene().expect("default scene");
        scene.camera.width = 480;
        scene.camera.height = 270;
        let (pool, _) = prepare_pool(&scene.characters, &PrepareOptions::default()).expect("pool");
        (scene, pool)
    })
}

/// A smaller plaza (3,000 instances) for the random cameras.
fn small_plaza() -> &'static Scene {
    static S: OnceLock<Scene> = OnceLock::new();
    S.get_or_init(|| Scene::default_crowd(3_000).expect("default scene"))
}

/// One rendered frame: colour, depth, and the instance id (not the slot) at every pixel.
struct Frame {
    color: Vec<[u8; 4]>,
    /// Depth bits.
    depth: Vec<u32>,
    instance: Vec<u32>,
    covered: u64,
    plan: crowd_core::frame::FramePlan,
    occluded: u32,
    drawn: u64,
}

fn render(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    camera: &Camera,
    config: CpuConfig,
) -> Frame {
    let mut crowd = CpuCrowd::new(pool.clone(), config).unwrap();
    crowd.update(instances, camera, 1.0).unwrap();
    let mut target = RenderTarget::new(camera.width, camera.height).unwrap();
    let stats = crowd
        .render(&mut target, &RenderOptions::default())
        .unwrap();
    let (color, depth, instance) = image_of(&crowd, &target);
    Frame {
        color,
        depth,
        instance,
        covered: stats.covered_pixels,
        plan: crowd.plan().clone(),
        occluded: crowd.occlusion_stats().occluded,
        drawn: crowd.drawn_triangles(),
    }
}

/// What [`check_same_image`] saw.
struct Removed {
    /// Instances occluded.
    occluded: u32,
    /// Instances in the frustum.
    visible: usize,
    /// Triangles drawn with culling on, and in the plan without.
    drawn: u64,
    planned: u64,
}

/// Renders with `config` (occlusion and triangle culling off) and with `settings` occlusion (if
/// any) and triangle culling (if asked); asserts the images agree and the plan only lost instances.
fn check_same_image(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    camera: &Camera,
    config: CpuConfig,
    settings: Option<OcclusionSettings>,
    triangle_culling: bool,
) -> Removed {
    let off = render(pool, instances, camera, config.clone());
    let on = render(
        pool,
        instances,
        camera,
        CpuConfig {
            occlusion: settings,
            triangle_culling,
            ..config
        },
    );
    assert_eq!(on.covered, off.covered, "covered pixels");
    let differ = (0..off.color.len())
        .filter(|&i| {
            off.color[i] != on.color[i]
                || off.depth[i] != on.depth[i]
                || off.instance[i] != on.instance[i]
        })
        .count();
    assert_eq!(differ, 0, "{differ} pixels differ with occlusion culling");
    // Every kept instance keeps its level; every removed one was counted as occluded. (With
    // occlusion the plan lists the first phase, then the second, each in instance order.)
    let mut kept = on.plan.instances.clone();
    kept.sort_by_key(|e| e.id);
    let mut all = off.plan.instances.iter().peekable();
    for e in &kept {
        while all.peek().is_some_and(|a| a.id < e.id) {
            all.next();
        }
        let a = all
            .next()
            .expect("an occlusion plan entry the full plan lacks");
        assert_eq!((a.id, a.n, a.t), (e.id, e.n, e.t));
    }
    assert_eq!(
        off.plan.instances.len() - on.plan.instances.len(),
        on.occluded as usize
    );
    assert!(on.drawn <= off.drawn);
    Removed {
        occluded: on.occluded,
        visible: off.plan.instances.len(),
        drawn: on.drawn,
        planned: off.plan.triangles,
    }
}

#[test]
fn occlusion_and_triangle_culling_leave_the_default_plaza_image_unchanged() {
    let (scene, pool) = plaza();
    let r = check_same_image(
        pool,
        &scene.instances,
        &scene.camera,
        CpuConfig::default(),
        Some(OcclusionSettings::default()),
        true,
    );
    eprintln!(
        "occluded {} of {} instances in the frustum; {} of {} triangles drawn",
        r.occluded, r.visible, r.drawn, r.planned
    );
    assert!(
        r.occluded > 0,
        "no instance occluded at eye height in a crowd"
    );
    assert!(
        r.drawn * 4 < r.planned,
        "{} of {} triangles drawn",
        r.drawn,
        r.planned
    );
}

/// The interval boxes (the default) hide every instance the clip's boxes hide and more, on the
/// default plaza frame after frame (the walkers' poses move), and the image stays the same.
#[test]
fn interval_boxes_hide_more_than_clip_boxes() {
    let (scene, pool) = plaza();
    let crowd_with = |boxes| {
        let config = CpuConfig {
            occlusion: Some(OcclusionSettings {
                boxes,
                ..OcclusionSettings::default()
            }),
            ..CpuConfig::default()
        };
        CpuCrowd::new(pool.clone(), config).unwrap()
    };
    let mut interval = crowd_with(OcclusionBoxes::Interval);
    let mut clip = crowd_with(OcclusionBoxes::Clip);
    let mut more = 0u32;
    for k in 0..4 {
        let t = 1.0 + k as f32 / 60.0;
        interval.update(&scene.instances, &scene.camera, t).unwrap();
        clip.update(&scene.instances, &scene.camera, t).unwrap();
        let (a, b) = (interval.occlusion_margins(), clip.occlusion_margins());
        // Both draw the same image, so they remember the same visible instances and test the
        // same ones.
        for (i, (&mi, &mc)) in a.iter().zip(b).enumerate() {
            if mc > 0.0 && !mi.is_nan() {
                assert!(
                    mi > 0.0,
                    "frame {k}: instance {i} hidden by its clip's box only"
                );
            }
        }
        let (si, sc) = (interval.occlusion_stats(), clip.occlusion_stats());
        assert_eq!(si.tested, sc.tested, "frame {k}");
        more += si.occluded - sc.occluded;
        let (w, h) = (scene.camera.width, scene.camera.height);
        let mut images = [
            RenderTarget::new(w, h).unwrap(),
            RenderTarget::new(w, h).unwrap(),
        ];
        interval
            .render(&mut images[0], &RenderOptions::default())
            .unwrap();
        clip.render(&mut images[1], &RenderOptions::default())
            .unwrap();
        assert!(
            images[0].color() == images[1].color(),
            "frame {k}: the images differ"
        );
    }
    assert!(more > 0, "no more hidden over 4 frames");
}

#[test]
fn triangle_culling_alone_leaves_the_image_unchanged() {
    let (scene, pool) = plaza();
    let r = check_same_image(
        pool,
        &scene.instances,
        &scene.camera,
        CpuConfig::default(),
        None,
        true,
    );
    // Back faces alone are about half of a closed mesh's triangles.
    assert!(r.drawn * 2 < r.planned + r.planned / 10);
}

#[test]
fn occlusion_is_exact_with_dqs_and_a_budget() {
    let (scene, pool) = plaza();
    let config = CpuConfig {
        policy: PolicySpec::Paper {
            n: 1_500_000,
            alpha: 0.5,
        },
        budget: Some(1_000_000),
        skin: SkinMethod::DualQuat,
        ..CpuConfig::default()
    };
    let settings = OcclusionSettings {
        occluder_min_radius_px: 12.0,
        // The widest span tested: the most texels read, the tightest answers.
        test_span: 32,
        ..OcclusionSettings::default()
    };
    let r = check_same_image(
        pool,
        &scene.instances,
        &scene.camera,
        config.clone(),
        Some(settings),
        false,
    );
    assert!(r.occluded > 0);
    check_same_image(
        pool,
        &scene.instances,
        &scene.camera,
        config,
        Some(settings),
        true,
    );
}

fn camera_strategy() -> impl Strategy<Value = Camera> {
    (
        prop::array::uniform2(-40.0f32..40.0),
        0.5f32..12.0,
        prop::array::uniform2(-40.0f32..40.0),
        (15.0f32..110.0, 0.05f32..2.0),
    )
        .prop_map(|(p, y, t, (fov, near))| Camera {
            position: Vec3::new(p[0], y, p[1]),
            target: Vec3::new(t[0], 1.0, t[1]),
            fov_y: fov.to_radians(),
            near,
            far: 400.0,
            width: 200,
            height: 120,
        })
        .prop_filter("position and target apart", |c| c.problem().is_none())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// Random cameras inside and around the plaza (inside instances' spheres too), any occluder
    /// threshold, test span and boxes: the image never changes.
    #[test]
    fn occlusion_never_changes_the_image(
        camera in camera_strategy(),
        px in 2.0f32..80.0,
        span in prop::sample::select(vec![2u32, 3, 8, 64, u32::MAX]),
        boxes in prop::sample::select(vec![OcclusionBoxes::Interval, OcclusionBoxes::Clip]),
    ) {
        let (scene, pool) = (small_plaza(), &plaza().1);
        let settings = OcclusionSettings {
            occluder_min_radius_px: px,
            test_span: span,
            boxes,
        };
        check_same_image(pool, &scene.instances, &camera, CpuConfig::default(), Some(settings), true);
    }
}

#[test]
fn a_target_of_another_size_than_the_camera_is_refused_when_culling() {
    let (scene, pool) = plaza();
    let config = CpuConfig {
        occlusion: Some(OcclusionSettings::default()),
        triangle_culling: true,
        ..CpuConfig::default()
    };
    let mut crowd = CpuCrowd::new(pool.clone(), config).unwrap();
    let cam = scene.camera;
    crowd.update(&scene.instances[..500], &cam, 1.0).unwrap();
    let mut target = RenderTarget::new(cam.width + 1, cam.height).unwrap();
    let e = crowd
        .render(&mut target, &RenderOptions::default())
        .unwrap_err();
    assert!(e.to_string().contains("culled for the camera"), "{e}");
}

/// An image's colour, depth bits and instance ids, for comparing frames.
fn image_of(crowd: &CpuCrowd, target: &RenderTarget) -> (Vec<[u8; 4]>, Vec<u32>, Vec<u32>) {
    let plan = crowd.plan();
    let ids = target
        .ids()
        .iter()
        .map(|&s| match s {
            EMPTY_ID | GROUND_ID => s,
            s => plan.instances[s as usize].id,
        })
        .collect();
    let depth = target.depth().iter().map(|d| d.to_bits()).collect();
    (target.color().to_vec(), depth, ids)
}

/// Frame after frame, with the crowd walking and the camera moving, the first phase comes from the
/// last frame's visibility and the image stays exactly that of drawing every instance, including
/// frames drawn again with other options than `update` drew them with.
#[test]
fn two_phase_occlusion_is_exact_frame_after_frame() {
    let (scene, pool) = plaza();
    let culled = CpuConfig {
        occlusion: Some(OcclusionSettings::default()),
        triangle_culling: true,
        ..CpuConfig::default()
    };
    let mut on = CpuCrowd::new(pool.clone(), culled).unwrap();
    let mut off = CpuCrowd::new(pool.clone(), CpuConfig::default()).unwrap();
    let (mut a, mut b) = (
        RenderTarget::new(scene.camera.width, scene.camera.height).unwrap(),
        RenderTarget::new(scene.camera.width, scene.camera.height).unwrap(),
    );
    let mut remembered = 0;
    for frame in 0..6 {
        let mut cam = scene.camera;
        // Walk the camera forward and turn it a little: instances appear and disappear.
        let step = frame as f32;
        cam.position += Vec3::new(0.3 * step, 0.0, -0.8 * step);
        cam.target += Vec3::new(1.5 * step, 0.0, 0.0);
        let time = 1.0 + 0.25 * step;
        // Every other frame is drawn with other options than update's, so render draws it again.
        let options = RenderOptions {
            debug_lod: frame % 2 == 1,
            ..RenderOptions::default()
        };
        on.update(&scene.instances, &cam, time).unwrap();
        on.render(&mut a, &options).unwrap();
        off.update(&scene.instances, &cam, time).unwrap();
        off.render(&mut b, &options).unwrap();
        let (x, y) = (image_of(&on, &a), image_of(&off, &b));
        let differ = (0..x.0.len())
            .filter(|&i| x.0[i] != y.0[i] || x.1[i] != y.1[i] || x.2[i] != y.2[i])
            .count();
        assert_eq!(differ, 0, "frame {frame}: {differ} pixels differ");
        let s = on.occlusion_stats();
        if frame > 0 {
            assert!(s.remembered > 0, "frame {frame} has no history");
            assert_eq!(s.occluders, s.remembered, "frame {frame}");
        }
        remembered += s.remembered;
        assert_eq!(
            s.occluders + s.second_phase,
            on.plan().instances.len() as u32
        );
        // The buffers are only grown from frame to frame; what the frame hands out is its own.
        assert_eq!(on.indices().len() as u64, 3 * on.plan().triangles);
        assert_eq!(on.vertices().len() as u64, on.plan().vertices);
        // Tested and not hidden means drawn in phase 2 (with the untestable ones, near the eye).
        assert!(s.tested - s.occluded <= s.second_phase, "{s:?}");
    }
    assert!(remembered > 0);
}

/// The plan of a two-phase frame is well formed: offsets are the prefix sums of the counts in its
/// order, every index points into its own slot's vertex range, and each instance appears once.
#[test]
fn a_two_phase_plan_is_laid_out_in_its_order() {
    let (scene, pool) = plaza();
    let config = CpuConfig {
        occlusion: Some(OcclusionSettings::default()),
        ..CpuConfig::default()
    };
    let mut crowd = CpuCrowd::new(pool.clone(), config).unwrap();
    for time in [1.0, 1.1] {
        crowd.update(&scene.instances, &scene.camera, time).unwrap();
    }
    let plan = crowd.plan();
    let (mut v, mut t) = (0u64, 0u64);
    let mut ids: Vec<u32> = Vec::new();
    for (slot, e) in plan.instances.iter().enumerate() {
        assert_eq!((e.vertex_offset as u64, e.index_offset as u64), (v, 3 * t));
        let range = e.vertex_offset..e.vertex_offset + e.n;
        let idx = &crowd.indices()[e.index_offset as usize..][..3 * e.t as usize];
        assert!(idx.iter().all(|i| range.contains(i)), "slot {slot}");
        let verts = &crowd.vertices()[range.start as usize..range.end as usize];
        assert!(verts.iter().all(|x| x.slot == slot as u32), "slot {slot}");
        v += e.n as u64;
        t += e.t as u64;
        ids.push(e.id);
    }
    assert_eq!((plan.vertices, plan.triangles), (v, t));
    assert_eq!(crowd.indices().len() as u64, 3 * t);
    assert_eq!(crowd.vertices().len() as u64, v);
    let n = ids.len();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), n, "an instance planned twice");
    let s = crowd.occlusion_stats();
    assert!(s.remembered > 0 && s.occluded > 0, "{s:?}");
    // The margins say why: positive exactly for the instances the test removed, none of which is
    // planned; every planned instance was untested (NaN) or not hidden (<= 0).
    let margins = crowd.occlusion_margins();
    assert_eq!(margins.len(), scene.instances.len());
    let planned: std::collections::HashSet<u32> = ids.into_iter().collect();
    let (mut tested, mut hidden) = (0u32, 0u32);
    for (id, &m) in margins.iter().enumerate() {
        tested += u32::from(!m.is_nan());
        hidden += u32::from(m > 0.0);
        if planned.contains(&(id as u32)) {
            assert!(
                m.is_nan() || m <= 0.0,
                "instance {id} planned with margin {m}"
            );
        }
    }
    assert_eq!((tested, hidden), (s.tested, s.occluded), "{s:?}");
}

/// The frame's process CPU time without its draws is measured on both paths: more than nothing,
/// at most the CPU time of the whole `update` around it, and on the two-phase path (which draws
/// inside `update`) less than that by the draws' own time. (Other tests' threads count in the
/// process clock too, which only raises the outer figure.)
#[test]
fn the_frame_reports_its_cpu_time_without_the_draws() {
    use crowd_cpu::frame::cpu_time::process_cpu_ms;
    let (scene, pool) = plaza();
    for occlusion in [None, Some(OcclusionSettings::default())] {
        let config = CpuConfig {
            occlusion,
            triangle_culling: true,
            ..CpuConfig::default()
        };
        let mut crowd = CpuCrowd::new(pool.clone(), config).unwrap();
        let before = process_cpu_ms();
        crowd.update(&scene.instances, &scene.camera, 1.0).unwrap();
        let outer = process_cpu_ms() - before;
        let cpu = crowd.cpu_time().without_raster;
        if !cfg!(unix) {
            assert!(cpu.is_nan(), "no process clock, yet {cpu} ms");
            continue;
        }
        assert!(
            cpu > 0.0 && cpu <= outer,
            "{occlusion:?}: {cpu} of {outer} ms"
        );
        if occlusion.is_some() {
            assert!(
                cpu < outer,
                "the draws' CPU time was not taken out: {cpu} of {outer} ms"
            );
        }
    }
}
