//! The CPU frame with and without two-phase occlusion culling (crowd-cpu/src/frame/occlusion.rs),
//! frame after frame as an app draws it (scene time advancing 1/60 s per frame), for the default
//! scene at 20,000 and 100,000 instances, `screen:1`, 1280x720. Figures in crowd-cpu/CULLING.md.
//!
//! Three figures per scene, from the frame's own stage timings (`CpuCrowd::timings`), so that the
//! draws inside an occlusion-culled `update` can be left out:
//! - `off`: `update` with occlusion off (cull, select, allocate, generate, skin: no raster);
//! - `two-phase`: `update` with occlusion and triangle culling on, less its raster and its
//!   triangle culling (the rasterizer's setup run ahead of the draw): cull, select, allocate, the
//!   occlusion split, pyramid, tests and visibility scan, generate, skin;
//! - `two-phase+triangles`: the same plus triangle culling;
//! - `two-phase-cpu-time`: the `two-phase` frame's process CPU time (all threads,
//!   `CpuCrowd::cpu_time`) instead of its wall time: on two cores the wall time is at least half
//!   of it, and it moves much less than the wall time when the host lends this machine's cores
//!   to others.
//!
//! And a peer, `write-floor`: the bytes of the `off` frame's vertex and index buffers written once
//! on every thread by `fill` (plain stores, nothing read), the least memory traffic that frame can
//! make. Its ratio to `off` says how far the frame is from the machine's store bandwidth.
//!
//! `cargo bench -p crowd-cpu --bench occlusion`. Under `cargo test` only 20,000 runs, briefly.

use criterion::{criterion_group, criterion_main, Criterion};
use crowd_core::occlusion::OcclusionSettings;
use crowd_core::scene::Scene;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions};
use crowd_cpu::frame::{CpuConfig, CpuCrowd, StageTimings};
use rayon::prelude::*;
use std::time::{Duration, Instant};

fn benching() -> bool {
    std::env::args().any(|a| a == "--bench")
}

/// The milliseconds of a frame that a figure counts.
type Count = fn(&CpuCrowd) -> f64;

fn without_raster(c: &CpuCrowd) -> f64 {
    let t: &StageTimings = c.timings();
    t.total - t.raster - t.triangles
}

fn without_raster_with_triangles(c: &CpuCrowd) -> f64 {
    c.timings().total - c.timings().raster
}

fn cpu_without_raster(c: &CpuCrowd) -> f64 {
    c.cpu_time().without_raster
}

/// The `write-floor` peer: `vertex_bytes + index_bytes` written by `fill` in 256 KiB chunks over
/// the rayon pool, into buffers kept from run to run (touched once first, so that no page fault is
/// timed).
fn write_floor(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    bytes: usize,
) {
    let mut buf = vec![0u8; bytes];
    let mut value = 0u8;
    g.bench_function("write-floor", |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                value = value.wrapping_add(1);
                buf.par_chunks_mut(1 << 18).for_each(|c| c.fill(value));
                std::hint::black_box(&mut buf);
            }
            t.elapsed()
        })
    });
}

fn frames(c: &mut Criterion) {
    let sizes: &[u32] = if benching() {
        &[20_000, 100_000]
    } else {
        &[20_000]
    };
    for &n in sizes {
        let scene = Scene::default_crowd(n).expect("default scene");
        let (pool, _) = prepare_pool(&scene.characters, &PrepareOptions::default()).expect("pool");
        let off = CpuConfig {
            max_vertices: u64::MAX,
            ..CpuConfig::default()
        };
        let on = CpuConfig {
            occlusion: Some(OcclusionSettings::default()),
            triangle_culling: true,
            ..off.clone()
        };
        let runs: [(&str, &CpuConfig, Count); 4] = [
            ("off", &off, without_raster),
            ("two-phase", &on, without_raster),
            ("two-phase+triangles", &on, without_raster_with_triangles),
            ("two-phase-cpu-time", &on, cpu_without_raster),
        ];
        let mut g = c.benchmark_group(format!("occlusion-{n}"));
        g.sample_size(10);
        if !benching() {
            g.warm_up_time(Duration::from_millis(1));
            g.measurement_time(Duration::from_millis(1));
        }
        let mut floor_bytes = 0usize;
        for (name, config, count) in runs {
            let mut crowd = CpuCrowd::new(pool.clone(), config.clone()).expect("crowd");
            let mut time = 1.0f32;
            // One frame first, so that the first measured one has a last frame to remember.
            crowd
                .update(&scene.instances, &scene.camera, time)
                .expect("frame");
            g.bench_function(name, |b| {
                b.iter_custom(|iters| {
                    let mut ms = 0.0;
                    for _ in 0..iters {
                        time += 1.0 / 60.0;
                        crowd
                            .update(&scene.instances, &scene.camera, time)
                            .expect("frame");
                        ms += count(&crowd);
                    }
                    Duration::from_secs_f64(ms * 1e-3)
                })
            });
            if name == "off" {
                floor_bytes = std::mem::size_of_val(crowd.vertices())
                    + std::mem::size_of_val(crowd.indices());
            }
            let (t, s) = (crowd.timings(), crowd.occlusion_stats());
            eprintln!(
                "{n} {name}: last frame {} vertices, {} triangles drawn; occluded {} of {} tested; \
                 stages ms: cull {:.2} select {:.2} occlusion {:.2} allocate {:.2} generate {:.2} \
                 skin {:.2} triangles {:.2} raster {:.2}; CPU ms without raster {:.2}",
                crowd.plan().vertices,
                crowd.drawn_triangles(),
                s.occluded,
                s.tested,
                t.cull,
                t.select,
                t.occlusion,
                t.allocate,
                t.generate,
                t.skin,
                t.triangles,
                t.raster,
                crowd.cpu_time().without_raster
            );
        }
        if n == 20_000 {
            footprint_tests(&mut g, &scene, &pool, &on);
            instance_tests(&mut g, &scene, &pool, &on);
        }
        eprintln!(
            "{n} write-floor: {:.1} MB (the off frame's vertex and index buffers)",
            floor_bytes as f64 * 1e-6
        );
        write_floor(&mut g, floor_bytes);
        g.finish();
    }
}

/// A crowd after its second frame (a steady one: the first frame's visible instances drawn
/// first), that frame's phase-1 pyramid and its scene time.
fn steady_frame(
    scene: &Scene,
    pool: &crowd_core::CharacterPool,
    config: &CpuConfig,
) -> (CpuCrowd, crowd_core::occlusion::DepthPyramid, f32) {
    let mut crowd = CpuCrowd::new(pool.clone(), config.clone()).expect("crowd");
    let time = 1.0 + 1.0 / 60.0;
    for t in [1.0, time] {
        crowd
            .update(&scene.instances, &scene.camera, t)
            .expect("frame");
    }
    let pyramid = crowd.occlusion_pyramid().expect("a pyramid").clone();
    (crowd, pyramid, time)
}

/// The occlusion test's pyramid reads on the default frame's own data: the sphere footprints of
/// every instance against a steady two-phase frame's phase-1 pyramid: the rows read
/// (`PyramidRead::best`, what the frame does) against its peers, the refinement to the pixels
/// (`occlusion_max`, session 6's read), the flat read of every pixel (`max_over_span` without a
/// limit; all three decide alike, checked before timing) and session 5's flat read of 2 x 2
/// texels (`max_over`: fewer instances hidden).
fn footprint_tests(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    scene: &Scene,
    pool: &crowd_core::CharacterPool,
    config: &CpuConfig,
) {
    use crowd_core::occlusion::DEFAULT_TEST_SPAN;
    use crowd_core::occlusion::{sphere_footprint, FootprintView};
    use crowd_core::scene::instance::sphere_relative;
    // A steady frame (the second) and its own moment's footprints.
    let (_, pyramid, time) = steady_frame(scene, pool, config);
    let view = FootprintView::new(&scene.camera);
    let eye = scene.camera.position;
    let footprints: Vec<_> = scene
        .instances
        .iter()
        .filter_map(|inst| {
            let bounds = crowd_cpu::frame::stages::clip_bounds(pool, inst)?;
            let s = sphere_relative(inst, bounds, eye, time);
            sphere_footprint(&view, s.center, s.radius)
        })
        .collect();
    let hidden = |f: &dyn Fn(&crowd_core::occlusion::SphereFootprint) -> f32| {
        footprints.iter().filter(|fp| fp.depth > f(fp)).count()
    };
    let refined = hidden(&|fp| pyramid.occlusion_max(fp.rect, fp.depth, DEFAULT_TEST_SPAN));
    let flat = hidden(&|fp| pyramid.max_over_span(fp.rect, DEFAULT_TEST_SPAN));
    let coarse = hidden(&|fp| pyramid.max_over(fp.rect));
    let rows = crowd_cpu::frame::occlusion_scan::PyramidRead::best();
    assert_eq!(refined, flat, "the refined test decides as the flat read");
    let by_rows = hidden(&|fp| rows.occlusion_max(&pyramid, fp.rect, fp.depth, DEFAULT_TEST_SPAN));
    assert_eq!(by_rows, flat, "the rows read decides as the flat read");
    eprintln!(
        "footprint tests: {} sphere footprints, hidden {refined} refined or flat, {coarse} at 2 x 2",
        footprints.len()
    );
    let bench = |g: &mut criterion::BenchmarkGroup<'_, _>,
                 name: &str,
                 f: &dyn Fn(&crowd_core::occlusion::SphereFootprint) -> f32| {
        g.bench_function(name, |b| {
            b.iter(|| {
                footprints
                    .iter()
                    .map(f)
                    .fold(0.0f32, |a, m| a.max(std::hint::black_box(m)))
            })
        });
    };
    bench(g, "footprints-refined", &|fp| {
        pyramid.occlusion_max(fp.rect, fp.depth, DEFAULT_TEST_SPAN)
    });
    bench(g, "footprints-flat-pixels", &|fp| {
        pyramid.max_over_span(fp.rect, DEFAULT_TEST_SPAN)
    });
    bench(g, "footprints-flat-2x2", &|fp| pyramid.max_over(fp.rect));
    bench(g, "footprints-rows", &|fp| {
        rows.occlusion_max(&pyramid, fp.rect, fp.depth, DEFAULT_TEST_SPAN)
    });
}

/// Phase 2's whole per-instance test (`InstanceTest::margin`: footprints and pyramid reads) on
/// the instances a steady default frame tested, against its own pyramid, on one thread: with
/// each interval's box and the pyramid read in rows where it can be, the spheres' footprints
/// eight at a time (`-lanes`, what the frame does) or one at a time, the
/// same refined throughout (session 6's read), with the clip's box (session 6's box), and with
/// the box alone. The hidden counts are printed; the interval boxes hide a superset.
fn instance_tests(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    scene: &Scene,
    pool: &crowd_core::CharacterPool,
    config: &CpuConfig,
) {
    use crowd_core::occlusion::{FootprintView, OcclusionBoxes, DEFAULT_TEST_SPAN};
    use crowd_cpu::frame::occlusion::InstanceTest;
    use crowd_cpu::frame::occlusion_scan::PyramidRead;
    let (crowd, pyramid, time) = steady_frame(scene, pool, config);
    // The instances the frame tested: those with a margin.
    let tested: Vec<_> = scene
        .instances
        .iter()
        .zip(crowd.occlusion_margins())
        .filter(|(_, m)| !m.is_nan())
        .map(|(i, _)| *i)
        .collect();
    let test = |boxes, read| InstanceTest {
        pool,
        view: FootprintView::new(&scene.camera),
        eye: scene.camera.position,
        time,
        pyramid: &pyramid,
        span: DEFAULT_TEST_SPAN,
        boxes,
        read,
    };
    let hidden = |t: &InstanceTest| tested.iter().filter(|i| t.margin(i) > 0.0).count();
    let best = PyramidRead::best();
    let (interval, clip) = (
        test(OcclusionBoxes::Interval, best),
        test(OcclusionBoxes::Clip, best),
    );
    let refine = test(OcclusionBoxes::Interval, PyramidRead::Refine);
    let frame_hidden = crowd.occlusion_stats().occluded as usize;
    assert_eq!(hidden(&interval), frame_hidden, "the frame's own test");
    assert_eq!(
        hidden(&refine),
        frame_hidden,
        "the refinement decides alike"
    );
    eprintln!(
        "instance tests: {} tested, hidden {} with interval boxes, {} with clip boxes",
        tested.len(),
        frame_hidden,
        hidden(&clip)
    );
    // The box first, the sphere only where the box cannot be tested: the box's footprint is
    // smaller, so its pyramid reads are fewer, but it costs eight corners.
    let box_first = |i: &crowd_core::frame::InstanceRecord| {
        let sc = crowd_core::scene::instance::heading_sin_cos(i);
        let m = interval.box_margin(i, sc);
        if m.is_nan() {
            interval.sphere_margin(i, sc)
        } else {
            m
        }
    };
    let box_first_hidden = tested.iter().filter(|i| box_first(i) > 0.0).count();
    eprintln!("instance tests: {box_first_hidden} hidden by the box alone");
    g.bench_function("tests-box-only", |b| {
        b.iter(|| {
            tested
                .iter()
                .map(box_first)
                .fold(0.0f32, |a, m| a.max(std::hint::black_box(m)))
        })
    });
    // The frame's form: the spheres' footprints eight at a time, the same margins bit for bit.
    let lanes: Vec<_> = tested.iter().map(Some).collect();
    let mut out = vec![f32::NAN; lanes.len()];
    interval.margins(&lanes, &mut out);
    for (i, m) in tested.iter().zip(&out) {
        assert_eq!(
            interval.margin(i).to_bits(),
            m.to_bits(),
            "lanes against one by one"
        );
    }
    g.bench_function("tests-interval-boxes-lanes", |b| {
        b.iter(|| {
            interval.margins(&lanes, &mut out);
            out.iter()
                .fold(0.0f32, |a, &m| a.max(std::hint::black_box(m)))
        })
    });
    for (name, t) in [
        ("tests-interval-boxes", interval),
        ("tests-interval-boxes-refined", refine),
        ("tests-clip-boxes", clip),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                tested
                    .iter()
                    .map(|i| t.margin(i))
                    .fold(0.0f32, |a, m| a.max(std::hint::black_box(m)))
            })
        });
    }
}

/// `DepthPyramid::max_over` on 10,000 random rectangles of 1 to 256 pixels a side over a
/// 1280x720 depth image, against its peer, the plain scan of the same rectangles' pixels at level
/// 0 (what the pyramid saves). The pyramid answers from at most 2 x 2 texels of one coarser level,
/// so its answer is at least the scan's: checked on the scanned rectangles before timing.
fn max_over(c: &mut Criterion) {
    use crowd_core::occlusion::{DepthPyramid, PixelRect};
    use crowd_core::scene::rng::SplitMix64;
    let (w, h) = (1280u32, 720u32);
    let mut rng = SplitMix64::new(7);
    let depth: Vec<f32> = (0..w * h).map(|_| rng.next_f32()).collect();
    let mut pyramid = DepthPyramid::new();
    assert!(pyramid.rebuild(w, h, &depth));
    let rects: Vec<PixelRect> = (0..10_000)
        .map(|_| {
            let side = 1 + rng.below(256) as u32;
            let x0 = rng.below((w - side) as usize) as u32;
            let y0 = rng.below((h - side.min(h - 1)) as usize) as u32;
            PixelRect {
                x0,
                y0,
                x1: x0 + side - 1,
                y1: (y0 + side - 1).min(h - 1),
            }
        })
        .collect();
    let mut g = c.benchmark_group("max_over-10000");
    g.throughput(criterion::Throughput::Elements(rects.len() as u64));
    g.bench_function("pyramid", |b| {
        b.iter(|| rects.iter().map(|&r| pyramid.max_over(r)).sum::<f32>())
    });
    // The scan takes 70 to 80 us a rectangle: the first 100 only, per-element throughput alike.
    // With no span limit the pyramid reads level 0, the image itself: the plain scan.
    let few = &rects[..100];
    let scan = |r: &PixelRect| pyramid.max_over_span(*r, u32::MAX);
    for r in few {
        assert!(pyramid.max_over(*r) >= scan(r), "{r:?}");
    }
    g.throughput(criterion::Throughput::Elements(few.len() as u64));
    g.bench_function("level-0-scan", |b| {
        b.iter(|| few.iter().map(scan).sum::<f32>())
    });
    g.finish();
}

criterion_group!(benches, frames, max_over);
criterion_main!(benches);
