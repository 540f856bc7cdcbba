//! `crowd render --backend gpu` (crowd-gpu, issue 7): the scene set up as for the CPU, then drawn by
//! crowd-gpu's headless renderer on the first wgpu adapter (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`
//! choose). `--json` adds the adapter and the GPU time of every stage from timestamp queries (null
//! where the adapter has none); `--frame-plan` writes the plan read back from the GPU, in the CPU's
//! format. Figures from a software adapter (lavapipe) are marked as such: correctness runs, not GPU
//! performance.

use super::render::{Args, Debug};
use anyhow::{bail, Context};
use crowd_gpu::headless::HeadlessFrame;
use crowd_gpu::{GpuContext, GpuCrowdConfig, Headless, Readback};
use serde_json::json;
use std::process::ExitCode;
use std::time::Instant;

/// Runs `crowd render --backend gpu`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.time.is_finite() {
        bail!("--time {} is not a finite number of seconds", args.time);
    }
    let t_scene = Instant::now();
    let scene = args.input.load()?;
    let scene_ms = t_scene.elapsed().as_secs_f64() * 1e3;
    let (policy, budget) = args.lod.for_scene(&scene);
    let (pool, prep) = super::scene_args::prepare(&scene)?;
    let t_gpu = Instant::now();
    let ctx = GpuContext::new().context("setting up the GPU (crowd render --backend gpu)")?;
    let adapter = ctx.describe();
    let software = ctx.is_software();
    let config = GpuCrowdConfig {
        policy,
        budget,
        max_instances: scene.instances.len().max(1) as u32,
        ..GpuCrowdConfig::new(crowd_gpu::headless::COLOR_FORMAT)
    };
    let mut gpu = Headless::new(ctx, &pool, &config).context("uploading the pool to the GPU")?;
    for cap in &gpu.crowd.capacities().capped {
        eprintln!("warning: {cap}");
    }
    gpu.crowd.set_debug_lod(args.debug == Some(Debug::Lod));
    let setup_ms = t_gpu.elapsed().as_secs_f64() * 1e3;
    let what = Readback {
        images: true,
        buffers: false,
    };
    // The first frame compiles the pipelines in the driver; the second is the one reported.
    let t_first = Instant::now();
    gpu.render(&scene.instances, &scene.camera, args.time, what)?;
    let first_ms = t_first.elapsed().as_secs_f64() * 1e3;
    let t_frame = Instant::now();
    let frame: HeadlessFrame = gpu.render(&scene.instances, &scene.camera, args.time, what)?;
    let frame_ms = t_frame.elapsed().as_secs_f64() * 1e3;
    let (w, h) = (frame.width, frame.height);
    crowd_cpu::raster::save_png(&args.out, w, h, &frame.rgba)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(p) = &args.depth_out {
        crowd_cpu::raster::save_png(p, w, h, &crowd_cpu::raster::depth_rgba8(&frame.depth))?;
    }
    if let Some(p) = &args.ids_out {
        crowd_cpu::raster::save_png(p, w, h, &crowd_cpu::raster::ids_rgba8(&frame.ids))?;
    }
    let plan = &frame.plan;
    if let Some(p) = &args.frame_plan {
        let text = serde_json::to_string_pretty(plan)?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    if frame.stats.overflow > 0 {
        eprintln!(
            "warning: {} visible instances did not fit the GPU's frame buffers and were not drawn",
            frame.stats.overflow
        );
    }
    let covered = frame
        .ids
        .iter()
        .filter(|&&i| i < crowd_core::shading::GROUND_ID)
        .count() as u64;
    let tpp = if covered > 0 {
        plan.triangles as f64 / covered as f64
    } else {
        0.0
    };
    let stage = |s: &str| frame.timings.as_ref().and_then(|t| t.get(s));
    let ms = json!({
        "cull": stage("cull"),
        "select": stage("select"),
        "allocate": stage("allocate"),
        "generate": stage("generate"),
        "skin": stage("skin"),
        "raster": stage("raster"),
        "total": frame.timings.as_ref().map(|t| t.total()),
    });
    if args.json {
        let report = json!({
            "backend": "gpu",
            "adapter": adapter,
            "software_adapter": software,
            "timestamps": frame.timings.is_some(),
            "scene": args.input.name(),
            "instances": scene.instances.len(),
            "width": w,
            "height": h,
            "time": args.time,
            "policy": policy.to_string(),
            "budget": budget,
            "visible": plan.instances.len(),
            "culled": plan.culled,
            "vertices": plan.vertices,
            "triangles": plan.triangles,
            "overflow": frame.stats.overflow,
            "covered_pixels": covered,
            "triangles_per_pixel": tpp,
            "ms": ms,
            "wall_ms": { "first_frame": first_ms, "frame": frame_ms },
            "capped": gpu.crowd.capacities().capped,
            "startup_ms": {
                "scene": scene_ms,
                "lod": prep.lod_ms,
                "bake": prep.bake_ms,
                "pool": prep.pool_ms,
                "gpu_setup": setup_ms,
                "lod_cache_hits": prep.cache_hits,
                "bake_cache_hits": prep.bake_cache_hits,
            },
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprintln!(
            "{}: {} of {} instances visible, {} vertices, {} triangles, {} covered pixels ({:.2} triangles per pixel); GPU {} ms on {adapter}{}",
            args.out.display(),
            plan.instances.len(),
            scene.instances.len(),
            plan.vertices,
            plan.triangles,
            covered,
            tpp,
            frame
                .timings
                .as_ref()
                .map_or("(no timestamps)".to_string(), |t| format!("{:.2}", t.total())),
            if software { " (software adapter: not GPU performance)" } else { "" }
        );
    }
    Ok(ExitCode::SUCCESS)
}
