//! Each stage of the CPU frame (cull, select, allocate, generate, skin), the whole frame without
//! rasterization (`update`), and rasterization, for the default scene at 20,000, 100,000 and
//! 1,000,000 instances and for a crowd of the shared real characters (CesiumMan, Fox, greenman),
//! with the `screen:1` policy. Figures in crowd-cpu/FRAME.md.
//!
//! `cargo bench -p crowd-cpu --bench frame`. Under `cargo test` (no `--bench`) only the 20,000
//! scene runs, once per stage, to keep the test run short.

use criterion::{criterion_group, criterion_main, Criterion};
use crowd_core::cull::Frustum;
use crowd_core::frame::FramePlan;
use crowd_core::policy::{screen, Candidate, Exec, PolicySpec, SelectInput, View};
use crowd_core::scene::Scene;
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::stages;
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RayonExec, RenderOptions};
use crowd_cpu::raster::RenderTarget;
use crowd_cpu::skin::SkinMethod;
use std::hint::black_box;
use std::path::Path;

const TIME: f32 = 1.0;

fn benching() -> bool {
    std::env::args().any(|a| a == "--bench")
}

fn stage_group(c: &mut Criterion, name: &str, scene: &Scene, pool: &CharacterPool, raster: bool) {
    let cam = scene.camera;
    let eye = cam.position;
    let frustum = Frustum::from_view_proj(&cam.view_proj_relative());
    let view = View {
        projection_scale: cam.projection_scale(),
        near: cam.near,
    };
    let policy = PolicySpec::default().build(None);
    let inst = &scene.instances;
    let (mut margins, mut counts, mut cands) = (Vec::new(), Vec::new(), Vec::<Candidate>::new());
    let mut scratch = Vec::new();
    stages::cull(
        pool,
        inst,
        &frustum,
        eye,
        TIME,
        &mut margins,
        &mut counts,
        &mut scratch,
        &mut cands,
    );
    let mut levels = vec![0u32; cands.len()];
    let input = SelectInput::new(pool, view, &cands);
    policy.select(&input, &RayonExec, &mut levels);
    // The prepared search must give the binary search's levels (crowd_core::policy::search).
    let bsearch = |levels: &mut [u32]| {
        let inp = &input;
        RayonExec.for_chunks(levels, &|start, out| {
            for (o, c) in out.iter_mut().zip(&inp.candidates[start..]) {
                *o = screen::level(inp, c, 1.0);
            }
        })
    };
    let mut want = vec![0u32; cands.len()];
    bsearch(&mut want);
    assert_eq!(
        want, levels,
        "searched levels differ from the binary search"
    );
    let mut plan = FramePlan::default();
    crowd_core::plan::allocate(&input, &levels, inst.len(), u64::MAX, &mut plan).unwrap();
    let (mut indices, mut vertices) = (Vec::new(), Vec::new());
    eprintln!(
        "{name}: {} instances, {} visible, {} vertices, {} triangles",
        inst.len(),
        plan.instances.len(),
        plan.vertices,
        plan.triangles
    );

    let mut g = c.benchmark_group(format!("frame/{name}"));
    g.sample_size(10);
    g.bench_function("cull", |b| {
        let mut cands = Vec::new();
        b.iter(|| {
            stages::cull(
                pool,
                inst,
                &frustum,
                eye,
                TIME,
                &mut margins,
                &mut counts,
                &mut scratch,
                &mut cands,
            )
        })
    });
    g.bench_function("select", |b| {
        b.iter(|| policy.select(&input, &RayonExec, black_box(&mut levels)))
    });
    // The peer: the same selection by the plain binary search of levels::level_for_error.
    g.bench_function("select-bsearch", |b| {
        b.iter(|| bsearch(black_box(&mut want)))
    });
    g.bench_function("cull+select", |b| {
        let mut cands = Vec::new();
        let mut levels = Vec::new();
        b.iter(|| {
            stages::cull(
                pool,
                inst,
                &frustum,
                eye,
                TIME,
                &mut margins,
                &mut counts,
                &mut scratch,
                &mut cands,
            );
            let input = SelectInput::new(pool, view, &cands);
            levels.resize(cands.len(), 0);
            policy.select(&input, &RayonExec, &mut levels);
        })
    });
    g.bench_function("allocate", |b| {
        b.iter(|| crowd_core::plan::allocate(&input, &levels, inst.len(), u64::MAX, &mut plan))
    });
    g.bench_function("generate", |b| {
        let mut cache = stages::LevelCache::default();
        b.iter(|| stages::generate(pool, inst, &plan, &mut cache, &mut indices))
    });
    g.bench_function("skin", |b| {
        b.iter(|| {
            stages::skin(
                pool,
                None,
                SkinMethod::Linear,
                inst,
                &plan,
                eye,
                TIME,
                &mut vertices,
            )
        })
    });
    let config = CpuConfig {
        max_vertices: u64::MAX,
        ..CpuConfig::default()
    };
    let mut crowd = CpuCrowd::new(pool.clone(), config).unwrap();
    g.bench_function("update", |b| {
        b.iter(|| {
            crowd.update(inst, &cam, TIME).unwrap();
        })
    });
    if raster {
        let mut target = RenderTarget::new(cam.width, cam.height).unwrap();
        g.bench_function("raster", |b| {
            b.iter(|| {
                crowd
                    .render(&mut target, &RenderOptions::default())
                    .unwrap()
            })
        });
    }
    g.finish();
}

fn default_scene(c: &mut Criterion) {
    let sizes: &[u32] = if benching() {
        &[20_000, 100_000, 1_000_000]
    } else {
        &[20_000]
    };
    let mut pool = None;
    for &n in sizes {
        let scene = Scene::default_crowd(n).unwrap();
        let pool = pool.get_or_insert_with(|| {
            prepare_pool(&scene.characters, &PrepareOptions::default())
                .unwrap()
                .0
        });
        stage_group(c, &format!("default-{n}"), &scene, pool, n == 20_000);
    }
}

fn fixture_crowd(c: &mut Criterion) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/scenes/fixture-characters.toml");
    if crowd_core::assets::fixtures_dir().is_none() || !benching() {
        eprintln!("SKIPPED: the fixture crowd (needs the shared fixtures and --bench)");
        return;
    }
    let scene = Scene::from_file(&path).unwrap();
    let (pool, _) = prepare_pool(&scene.characters, &PrepareOptions::default()).unwrap();
    stage_group(c, "fixture-characters", &scene, &pool, true);
}

criterion_group!(benches, default_scene, fixture_crowd);
criterion_main!(benches);
