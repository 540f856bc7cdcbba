//! Each stage of the CPU frame (cull, select, allocate, generate, skin), the whole frame without
//! rasterization (`update`), and rasterization, for the default scene at 20,000, 100,000 and
//! 1,000,000 instances and for a crowd of the shared real characters (CesiumMan, Fox, greenman),
//! with the `screen:1` policy. Figures in crowd-cpu/FRAME.md.
//!
//! `cargo bench -p crowd-cpu --bench frame`. Under `cargo test` (no `--bench`) only the 20,000
//! scene runs, once per stage, to keep the test run short.

use criterion::{criterion_group, criterion_main, Criterion};
use crowd_core::cull::{cull_instance, Frustum};
use crowd_core::frame::{FramePlan, InstanceRecord};
use crowd_core::occlusion::OcclusionSettings;
use crowd_core::policy::{screen, Candidate, Exec, PolicySpec, SelectInput, View};
use crowd_core::scene::Scene;
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::{fused, stages};
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RayonExec, RenderOptions};
use crowd_cpu::raster::RenderTarget;
use crowd_cpu::skin::SkinMethod;
use rayon::prelude::*;
use std::hint::black_box;
use std::path::Path;

const TIME: f32 = 1.0;

fn benching() -> bool {
    std::env::args().any(|a| a == "--bench")
}

/// The peer of the cull stage: the stage as it was before `Frustum::cull_lanes`, one
/// `cull_instance` per instance with a branch per kept one, into the same scratch blocks and the
/// same packing, to show what the lanes bought in the same run.
#[allow(clippy::too_many_arguments)]
fn cull_per_instance(
    pool: &CharacterPool,
    instances: &[InstanceRecord],
    frustum: &Frustum,
    eye: glam::Vec3,
    margins: &mut Vec<f32>,
    counts: &mut Vec<u32>,
    scratch: &mut Vec<Candidate>,
    candidates: &mut Vec<Candidate>,
) {
    const CHUNK: usize = stages::CULL_CHUNK;
    margins.resize(instances.len(), 0.0);
    scratch.resize(instances.len(), Candidate::default());
    let chunks = instances.len().div_ceil(CHUNK);
    counts.resize(chunks + 1, 0);
    margins
        .par_chunks_mut(CHUNK)
        .zip(instances.par_chunks(CHUNK))
        .zip(scratch.par_chunks_mut(CHUNK))
        .zip(counts[..chunks].par_iter_mut())
        .enumerate()
        .for_each(|(k, (((m, inst), out), count))| {
            let mut kept = 0usize;
            for (j, (m, i)) in m.iter_mut().zip(inst).enumerate() {
                let b = stages::clip_bounds(pool, i).unwrap();
                let (s, margin) = cull_instance(frustum, i, b, eye, TIME);
                *m = margin;
                if Frustum::keeps(margin) {
                    out[kept] = Candidate {
                        id: (k * CHUNK + j) as u32,
                        character: i.character,
                        distance: s.center.length(),
                        radius: s.radius,
                        scale: i.scale,
                    };
                    kept += 1;
                }
            }
            *count = kept as u32;
        });
    stages::pack_blocks(counts, scratch, candidates);
}

/// Runs each stage as a criterion benchmark or, with `CROWD_FRAME_CPU=SECONDS` set, for about
/// that long and prints its CPU time per run (all threads, from `/proc/self/stat`) beside its wall
/// time: on the loaded shared machine CPU time moves much less than wall time. With
/// `CROWD_FRAME_ONLY=id,id` (ids as `default-20000/cull`) only those run, in either mode.
struct Stages<'a> {
    group: Option<criterion::BenchmarkGroup<'a, criterion::measurement::WallTime>>,
    name: String,
    cpu_secs: Option<f64>,
    only: Option<Vec<String>>,
}

impl<'a> Stages<'a> {
    fn new(c: &'a mut Criterion, name: &str) -> Self {
        let cpu_secs = std::env::var("CROWD_FRAME_CPU")
            .ok()
            .and_then(|s| s.parse().ok());
        let only = std::env::var("CROWD_FRAME_ONLY")
            .ok()
            .map(|s| s.split(',').map(String::from).collect());
        let group = cpu_secs.is_none().then(|| {
            let mut g = c.benchmark_group(format!("frame/{name}"));
            g.sample_size(10);
            g
        });
        Stages {
            group,
            name: name.to_string(),
            cpu_secs,
            only,
        }
    }

    fn wanted(&self, id: &str) -> bool {
        let full = format!("{}/{id}", self.name);
        self.only.as_ref().is_none_or(|o| o.contains(&full))
    }

    fn run(&mut self, id: &str, mut f: impl FnMut()) {
        self.run_with_setup(id, &mut (), |_| {}, |_| f());
    }

    /// `setup` runs before each run of `f`, outside the measured time.
    fn run_with_setup<S>(
        &mut self,
        id: &str,
        state: &mut S,
        mut setup: impl FnMut(&mut S),
        mut f: impl FnMut(&mut S),
    ) {
        if !self.wanted(id) {
            return;
        }
        if let Some(secs) = self.cpu_secs {
            f(state); // warm-up
            let (mut cpu, mut wall, mut runs) = (0.0, 0.0, 0u32);
            while wall < secs || runs < 3 {
                setup(state);
                let (c0, t0) = (cpu_seconds(), std::time::Instant::now());
                f(state);
                wall += t0.elapsed().as_secs_f64();
                cpu += cpu_seconds() - c0;
                runs += 1;
            }
            let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
            let load = load.split(' ').next().unwrap_or("?");
            println!(
                "cpu-time frame/{}/{id}: cpu {:.3} ms, wall {:.3} ms per run ({runs} runs, load {load})",
                self.name,
                cpu / runs as f64 * 1e3,
                wall / runs as f64 * 1e3,
            );
        } else if let Some(g) = self.group.as_mut() {
            g.bench_function(id, |b| {
                b.iter_custom(|iters| {
                    let mut total = std::time::Duration::ZERO;
                    for _ in 0..iters {
                        setup(state);
                        let t = std::time::Instant::now();
                        f(state);
                        total += t.elapsed();
                    }
                    total
                })
            });
        }
    }
}

/// User plus system CPU time of this process (all threads), seconds, to the clock tick.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which is in parentheses): utime is the 12th, stime the 13th.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = [11, 12]
        .iter()
        .filter_map(|&k| f.get(k).and_then(|v| v.parse::<f64>().ok()))
        .sum();
    ticks / 100.0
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
    let mut scratch = stages::CullScratch::default();
    // The cull stage with this scene's arguments (the buffers are the caller's).
    let cull = |margins: &mut Vec<f32>,
                counts: &mut Vec<u32>,
                scratch: &mut stages::CullScratch,
                cands: &mut Vec<Candidate>| {
        stages::cull(
            pool, inst, &frustum, eye, TIME, margins, counts, scratch, cands,
        )
    };
    assert_eq!(
        cull(&mut margins, &mut counts, &mut scratch, &mut cands),
        None
    );
    // The lanes must give the per-instance test's bits (crowd_core::cull::Frustum::cull_lanes).
    let (mut peer_margins, mut peer_counts) = (Vec::new(), Vec::new());
    let (mut peer_scratch, mut peer_cands) = (Vec::new(), Vec::new());
    let mut peer = |m: &mut Vec<f32>, c: &mut Vec<Candidate>| {
        cull_per_instance(
            pool,
            inst,
            &frustum,
            eye,
            m,
            &mut peer_counts,
            &mut peer_scratch,
            c,
        )
    };
    peer(&mut peer_margins, &mut peer_cands);
    assert!(
        margins
            .iter()
            .zip(&peer_margins)
            .all(|(a, b)| a.to_bits() == b.to_bits()),
        "cull margins differ from cull_instance"
    );
    assert!(
        bytemuck::cast_slice::<_, u8>(&cands) == bytemuck::cast_slice::<_, u8>(&peer_cands),
        "candidates differ from cull_instance"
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

    let mut cands = cands.clone();
    let mut g = Stages::new(c, name);
    g.run("cull", || {
        cull(&mut margins, &mut counts, &mut scratch, &mut cands);
    });
    // Every heading changed since the last frame: every sin_cos computed.
    g.run_with_setup(
        "cull-new-headings",
        &mut scratch,
        |s| s.forget_headings(),
        |s| {
            cull(&mut margins, &mut counts, s, &mut cands);
        },
    );
    // The floor of any cull pass: reading every instance record once (a sum of their headings).
    g.run("read-instances", || {
        black_box(
            inst.par_chunks(stages::CULL_CHUNK)
                .map(|c| c.iter().map(|i| i.heading).sum::<f32>())
                .sum::<f32>(),
        );
    });
    g.run("cull-per-instance", || {
        peer(&mut peer_margins, &mut peer_cands)
    });
    g.run("select", || {
        policy.select(&input, &RayonExec, black_box(&mut levels))
    });
    // Reading the pool's tables and preparing the error searches, once per frame.
    g.run("select-input", || {
        black_box(SelectInput::new(pool, view, &cands));
    });
    // The peer: the same selection by the plain binary search of levels::level_for_error.
    g.run("select-bsearch", || bsearch(black_box(&mut want)));
    let mut levels2 = Vec::new();
    g.run("cull+select", || {
        cull(&mut margins, &mut counts, &mut scratch, &mut cands);
        let input = SelectInput::new(pool, view, &cands);
        levels2.resize(cands.len(), 0);
        policy.select(&input, &RayonExec, &mut levels2);
    });
    g.run("allocate", || {
        let _ = crowd_core::plan::allocate(&input, &levels, inst.len(), u64::MAX, &mut plan);
    });
    // The same plan on every thread (what `paper` and over-budget frames use from
    // `allocate::PARALLEL_FROM_THREADS` threads), beside the sequential one above.
    let mut allocate_scratch = crowd_cpu::frame::allocate::AllocateScratch::default();
    g.run("allocate-parallel", || {
        let _ = crowd_cpu::frame::allocate::allocate_parallel(
            &input,
            &levels,
            inst.len(),
            u64::MAX,
            &mut plan,
            &mut allocate_scratch,
        );
    });
    // The three stages one after the other (the peer of the fused pass below).
    g.run("cull+select+allocate", || {
        cull(&mut margins, &mut counts, &mut scratch, &mut cands);
        let input = SelectInput::new(pool, view, &cands);
        levels2.resize(cands.len(), 0);
        policy.select(&input, &RayonExec, &mut levels2);
        let _ = crowd_core::plan::allocate(&input, &levels2, inst.len(), u64::MAX, &mut plan);
    });
    // Cull, select and allocate in one pass (crowd_cpu::frame::fused), as CpuCrowd::update runs
    // them for screen, fixed and full; it must give the same plan and margins.
    let rule = policy.per_instance().unwrap();
    let mut fused_scratch = fused::FusedScratch::default();
    let (mut fused_margins, mut fused_plan) = (Vec::new(), FramePlan::default());
    let run_fused_with =
        |s: &mut fused::FusedScratch, m: Option<&mut Vec<f32>>, p: &mut FramePlan| {
            let input = SelectInput::new(pool, view, &[]);
            fused::cull_select_allocate(
                pool,
                inst,
                &frustum,
                eye,
                TIME,
                &input,
                rule,
                None,
                u64::MAX,
                m,
                s,
                p,
            )
            .unwrap()
        };
    let run_fused = |s: &mut fused::FusedScratch, m: &mut Vec<f32>, p: &mut FramePlan| {
        run_fused_with(s, Some(m), p)
    };
    use fused::Kernel;
    for kernel in [Kernel::Plain, Kernel::Avx2, Kernel::Avx512] {
        fused_scratch.set_kernel(kernel);
        assert_eq!(
            run_fused(&mut fused_scratch, &mut fused_margins, &mut fused_plan),
            fused::Fused::Planned
        );
        assert!(
            fused_plan == plan,
            "the fused plan differs from the stages'"
        );
        assert!(
            fused_margins
                .iter()
                .zip(&margins)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "fused margins differ"
        );
    }
    eprintln!("{name}: fused kernel {:?}", fused_scratch.last_kernel());
    g.run("cull+select+allocate-fused", || {
        run_fused(&mut fused_scratch, &mut fused_margins, &mut fused_plan);
    });
    // How often a chunk waited for its place (preempted threads make it common under load).
    let parked = |s: &fused::FusedScratch| {
        eprintln!(
            "{name}: {:?} kernel's last pass parked {} of {} chunks",
            s.last_kernel(),
            s.parked_chunks(),
            inst.len().div_ceil(stages::CULL_CHUNK)
        )
    };
    parked(&fused_scratch);
    // Without the margins (what `CpuCrowd::set_margins(false)` runs).
    g.run("cull+select+allocate-fused-no-margins", || {
        run_fused_with(&mut fused_scratch, None, &mut fused_plan);
    });
    assert!(fused_plan == plan, "the plan without margins differs");
    // The peer: session 3's eight-lane kernel (fused_avx2.rs), in the same run.
    fused_scratch.set_kernel(Kernel::Avx2);
    g.run("cull+select+allocate-fused-avx2", || {
        run_fused(&mut fused_scratch, &mut fused_margins, &mut fused_plan);
    });
    assert!(fused_plan == plan, "the AVX2 plan differs");
    parked(&fused_scratch);
    fused_scratch.set_kernel(Kernel::Avx512);
    // Every heading changed since the last frame (every sin_cos computed).
    g.run_with_setup(
        "cull+select+allocate-fused-new-headings",
        &mut fused_scratch,
        |s| s.forget_headings(),
        |s| {
            run_fused(s, &mut fused_margins, &mut fused_plan);
        },
    );
    // The same pass with every chunk's entries parked and placed after it (no look-back).
    fused_scratch.set_park_every_chunk(true);
    g.run("cull+select+allocate-fused-parked", || {
        run_fused(&mut fused_scratch, &mut fused_margins, &mut fused_plan);
    });
    assert!(
        fused_plan == plan,
        "the parked plan differs from the stages'"
    );
    fused_scratch.set_park_every_chunk(false);
    // The same pass without its SIMD kernel (the plain loop it falls back to).
    fused_scratch.set_simd(false);
    g.run("cull+select+allocate-fused-plain", || {
        run_fused(&mut fused_scratch, &mut fused_margins, &mut fused_plan);
    });
    let mut cache = stages::LevelCache::default();
    g.run("generate", || {
        stages::generate(pool, inst, &plan, &mut cache, &mut indices)
    });
    g.run("skin", || {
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
    });
    // Peer of `skin`: the same instances skinned on one thread into one reused block that stays in
    // the caches (each instance over the last), so the difference to `skin` on one thread
    // (RAYON_NUM_THREADS=1) is what writing the frame's vertices to memory costs.
    let mut block = vec![crowd_core::frame::FrameVertex::default(); 4096];
    let mut palette_scratch = crowd_cpu::skin::PaletteScratch::default();
    g.run("skin-in-cache-1-thread", || {
        for (slot, e) in plan.instances.iter().enumerate() {
            let n = (e.n as usize).min(block.len());
            stages::skin_instance(
                pool,
                None,
                SkinMethod::Linear,
                &inst[e.id as usize],
                &crowd_core::frame::PlannedInstance { n: n as u32, ..*e },
                slot as u32,
                eye,
                TIME,
                &mut palette_scratch,
                &mut block[..n],
            );
        }
        std::hint::black_box(&block);
    });
    let config = CpuConfig {
        max_vertices: u64::MAX,
        ..CpuConfig::default()
    };
    let mut crowd = CpuCrowd::new(pool.clone(), config.clone()).unwrap();
    g.run("update", || {
        crowd.update(inst, &cam, TIME).unwrap();
    });
    // The whole frame with the lead's occlusion stage on (crowd_core::occlusion; off by default).
    let mut occluded = CpuCrowd::new(
        pool.clone(),
        CpuConfig {
            occlusion: Some(OcclusionSettings::default()),
            ..config.clone()
        },
    )
    .unwrap();
    g.run("update-occlusion", || {
        occluded.update(inst, &cam, TIME).unwrap();
    });
    if raster {
        let mut target = RenderTarget::new(cam.width, cam.height).unwrap();
        g.run("raster", || {
            crowd
                .render(&mut target, &RenderOptions::default())
                .unwrap();
        });
    }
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
