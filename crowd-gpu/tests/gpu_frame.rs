//! The GPU frame against the CPU reference (crowd-cpu) on small crowds: the plan (culled set, n_i,
//! t_i, offsets) identical, instance-local indices identical, skinned vertices within 1e-5 of the
//! character's height, and the image (within 1/255 on 99.5% of the pixels a character covers), for
//! every LOD policy, with and without a budget, LBS and DQS. Skips without an adapter (fails under
//! CROWD_REQUIRE_GPU=1). Lavapipe is slow: the crowds are small and few.

mod common;

use crowd_core::anim::SkinMethod;
use crowd_core::policy::PolicySpec;
use crowd_gpu::device::test_context;
use crowd_gpu::{GpuCrowdConfig, Headless, Readback};

struct Case {
    policy: &'static str,
    budget: Option<u64>,
    skin: SkinMethod,
    image: bool,
}

fn run(test: &str, cases: &[Case], instances: usize, seed: u64) {
    let Some(ctx) = test_context(test) else {
        return;
    };
    let pool = common::pool();
    let crowd = common::crowd(pool, instances, 24.0, seed);
    let camera = common::camera(320, 240);
    let config = GpuCrowdConfig {
        max_instances: instances as u32,
        skin: SkinMethod::DualQuat,
        ..GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT)
    };
    let mut gpu = Headless::new(ctx, pool, &config).expect("headless");
    for case in cases {
        let policy: PolicySpec = case.policy.parse().unwrap();
        let what = format!("{} budget {:?} {:?}", case.policy, case.budget, case.skin);
        gpu.crowd.set_policy(policy, case.budget);
        gpu.crowd.set_skin(pool, case.skin).unwrap();
        let what_back = Readback {
            images: case.image,
            buffers: true,
        };
        let g = gpu
            .render(&crowd, &camera, 1.0, what_back)
            .expect("gpu frame");
        let cpu = common::cpu_frame(
            pool,
            &crowd,
            &camera,
            1.0,
            policy,
            case.budget,
            case.skin,
            case.image,
        );
        common::assert_same_plan(&g.plan, &cpu.plan, &what);
        assert_eq!(g.stats.overflow, 0, "{what}");
        let b = common::assert_same_buffers(
            pool,
            &crowd,
            &g.plan,
            &g.vertices,
            &g.indices,
            &cpu,
            &what,
        );
        let mut line = format!(
            "{what}: {} planned, {} vertices, {} triangles; worst position {:.1e} of height, \
             {} of {} vertices over 1e-5 of height (within {} ulps)",
            g.plan.instances.len(),
            g.plan.vertices,
            g.plan.triangles,
            b.worst,
            b.over_height_within_ulps,
            b.vertices,
            common::ULPS
        );
        if let Some(target) = &cpu.target {
            let (covered, same, ids) = common::image_agreement(&g.rgba, &g.ids, target);
            line += &format!("; image {same}/{covered} covered pixels agree, {ids} ids differ");
            assert!(covered > 100, "{what}: the crowd covers {covered} pixels");
            assert!(
                same as f64 >= 0.995 * covered as f64,
                "{what}: {same}/{covered}"
            );
        }
        eprintln!("{line}");
    }
}

#[test]
fn policies_without_budget_match_the_cpu() {
    run(
        "policies_without_budget_match_the_cpu",
        &[
            Case {
                policy: "screen:1",
                budget: None,
                skin: SkinMethod::Linear,
                image: true,
            },
            Case {
                policy: "full",
                budget: None,
                skin: SkinMethod::Linear,
                image: false,
            },
            Case {
                policy: "fixed:0.3",
                budget: None,
                skin: SkinMethod::DualQuat,
                image: true,
            },
            Case {
                policy: "screen:4",
                budget: None,
                skin: SkinMethod::DualQuat,
                image: false,
            },
        ],
        60,
        7,
    );
}

#[test]
fn budget_searches_match_the_cpu() {
    run(
        "budget_searches_match_the_cpu",
        &[
            Case {
                policy: "paper:4000:3",
                budget: None,
                skin: SkinMethod::Linear,
                image: false,
            },
            Case {
                policy: "paper:20000:2.5",
                budget: Some(9000),
                skin: SkinMethod::Linear,
                image: false,
            },
            Case {
                policy: "screen:0.5",
                budget: Some(3000),
                skin: SkinMethod::Linear,
                image: false,
            },
            Case {
                policy: "fixed:0.8",
                budget: Some(2500),
                skin: SkinMethod::Linear,
                image: false,
            },
            Case {
                policy: "full",
                budget: Some(5000),
                skin: SkinMethod::Linear,
                image: false,
            },
            // a budget below what the visible instances need at their coarsest
            Case {
                policy: "screen:1",
                budget: Some(10),
                skin: SkinMethod::Linear,
                image: false,
            },
        ],
        80,
        11,
    );
}

#[test]
fn empty_frames_and_bad_input() {
    let Some(ctx) = test_context("empty_frames_and_bad_input") else {
        return;
    };
    let pool = common::pool();
    let config = GpuCrowdConfig {
        max_instances: 8,
        ..GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT)
    };
    let mut gpu = Headless::new(ctx, pool, &config).expect("headless");
    let camera = common::camera(64, 48);
    // no instances
    let g = gpu
        .render(&[], &camera, 1.0, Readback::ALL)
        .expect("empty frame");
    assert!(g.plan.instances.is_empty() && g.stats.visible == 0);
    assert!(g.ids.iter().all(|&i| i >= crowd_core::shading::GROUND_ID));
    // every instance behind the camera
    let mut crowd = common::crowd(pool, 8, 4.0, 3);
    for i in &mut crowd {
        i.position[2] -= 60.0;
    }
    let g = gpu
        .render(&crowd, &camera, 1.0, Readback::ALL)
        .expect("culled frame");
    assert_eq!((g.plan.instances.len(), g.plan.culled), (0, 8));
    // more instances than the configured capacity: the buffers grow
    let many = common::crowd(pool, 40, 24.0, 4);
    let g = gpu
        .render(&many, &camera, 1.0, Readback::ALL)
        .expect("grown frame");
    let cpu = common::cpu_frame(
        pool,
        &many,
        &camera,
        1.0,
        PolicySpec::default(),
        None,
        SkinMethod::Linear,
        false,
    );
    common::assert_same_plan(&g.plan, &cpu.plan, "grown");
    // an instance naming a clip the pool lacks is refused, as on the CPU
    let mut bad = many.clone();
    bad[5].clip = 99;
    let e = gpu.render(&bad, &camera, 1.0, Readback::ALL).unwrap_err();
    assert!(e.to_string().contains("instance 5"), "{e}");
    let mut bad = many;
    bad[0].character = 7;
    assert!(gpu.render(&bad, &camera, 1.0, Readback::ALL).is_err());
    // a camera that cannot make an image
    let mut cam = camera;
    cam.fov_y = 0.0;
    assert!(gpu.render(&[], &cam, 1.0, Readback::ALL).is_err());
}
