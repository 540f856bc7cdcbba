//! `crowd bench`: draws a scene frame after frame on the CPU backend, as an app does (scene time
//! 1/60 s further each frame), and prints each stage's wall-clock times over the frames (minimum,
//! median, 90th percentile, maximum), the frame's CPU time beside its wall time, and how many
//! frames made a time limit. On a shared machine the wall times also hold time its cores spent
//! on others' work, so the report says how many cores the run got on average (its CPU time over
//! its wall time) and the frame's CPU time without raster, which such sharing moves much less
//! (crowd-cpu/FRAME.md, "Session 8").

use super::render::{OcclusionFlags, Switch};
use anyhow::bail;
use crowd_cpu::frame::cpu_time::process_cpu_ms;
use crowd_cpu::frame::{CpuCrowd, RenderOptions, StageTimings};
use crowd_cpu::raster::RenderTarget;
use serde::Serialize;
use serde_json::json;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `crowd bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The scene and its image size.
    #[command(flatten)]
    pub input: super::scene_args::SceneFlags,
    /// The LOD policy and budget.
    #[command(flatten)]
    pub lod: super::scene_args::LodFlags,
    /// Occlusion and triangle culling (as `crowd render`'s).
    #[command(flatten)]
    pub culling: OcclusionFlags,
    /// Frames measured.
    #[arg(long, default_value_t = 120, value_parser = clap::value_parser!(u32).range(1..))]
    pub frames: u32,
    /// Frames made first and not measured (buffers grow, occlusion learns what is visible).
    #[arg(long, default_value_t = 3)]
    pub warm_up_frames: u32,
    /// Scene time of the first measured frame, seconds.
    #[arg(long, default_value_t = 1.0)]
    pub start: f32,
    /// The time limit, ms, that frames without raster are counted against.
    #[arg(long, default_value_t = 10.0)]
    pub under_ms: f64,
    /// Print the figures as JSON on stdout instead of a table on stderr.
    #[arg(long)]
    pub json: bool,
}

/// Minimum, median, 90th percentile and maximum of one figure over the frames, ms.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Spread {
    /// Least.
    pub min: f64,
    /// Middle (the upper one of an even count).
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
    /// Greatest.
    pub max: f64,
}

impl Spread {
    /// The spread of `values` (not empty; NaN sorts last).
    fn of(values: &[f64]) -> Spread {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Spread {
            min: v[0],
            median: v[v.len() / 2],
            p90: rank(0.9),
            max: v[v.len() - 1],
        }
    }
}

/// The per-frame figures `crowd bench` spreads, in its report's order.
const FIGURES: [&str; 9] = [
    "without_raster",
    "cpu_without_raster",
    "cull",
    "occlusion",
    "generate",
    "skin",
    "triangles",
    "raster",
    "total",
];

/// One frame's figures in [`FIGURES`]' order.
fn figures(t: &StageTimings, cpu: f64) -> [f64; 9] {
    [
        t.total - t.raster - t.triangles,
        cpu,
        // The fused pass times cull, select and allocate together as `cull`.
        t.cull + t.select + t.allocate,
        t.occlusion,
        t.generate,
        t.skin,
        t.triangles,
        t.raster,
        t.total,
    ]
}

/// Runs `crowd bench`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.start.is_finite() {
        bail!("--start {} is not a finite number of seconds", args.start);
    }
    if !(args.under_ms > 0.0 && args.under_ms.is_finite()) {
        bail!(
            "--under-ms {} is not a positive number of milliseconds",
            args.under_ms
        );
    }
    let scene = args.input.load()?;
    let (policy, budget) = args.lod.for_scene(&scene);
    let (pool, _) = super::scene_args::prepare(&scene)?;
    let options = RenderOptions::default();
    let mut crowd = args.culling.cpu_crowd(pool, policy, budget, options)?;
    let mut target = RenderTarget::new(scene.camera.width, scene.camera.height)?;
    let mut time = args.start - args.warm_up_frames as f32 / 60.0;
    let mut frame = |crowd: &mut CpuCrowd, time: f32| -> anyhow::Result<()> {
        crowd.update(&scene.instances, &scene.camera, time)?;
        crowd.render(&mut target, &options)?;
        Ok(())
    };
    for _ in 0..args.warm_up_frames {
        frame(&mut crowd, time)?;
        time += 1.0 / 60.0;
    }
    let mut rows: Vec<[f64; 9]> = Vec::with_capacity(args.frames as usize);
    let (wall, cpu) = (Instant::now(), process_cpu_ms());
    for _ in 0..args.frames {
        frame(&mut crowd, time)?;
        rows.push(figures(crowd.timings(), crowd.cpu_time().without_raster));
        time += 1.0 / 60.0;
    }
    let wall_ms = wall.elapsed().as_secs_f64() * 1e3;
    // The cores the run had on average: its CPU time (all threads) over its wall time.
    let cores = (process_cpu_ms() - cpu) / wall_ms;
    let spreads: Vec<(&str, Spread)> = FIGURES
        .iter()
        .enumerate()
        .map(|(k, name)| {
            (
                *name,
                Spread::of(&rows.iter().map(|r| r[k]).collect::<Vec<_>>()),
            )
        })
        .collect();
    let under = rows.iter().filter(|r| r[0] < args.under_ms).count();
    let load = std::fs::read_to_string("/proc/loadavg").ok();
    let load = load
        .as_deref()
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    if args.json {
        let ms: serde_json::Map<String, serde_json::Value> = spreads
            .iter()
            .map(|(n, s)| (n.to_string(), json!(s)))
            .collect();
        let report = json!({
            "backend": "cpu",
            "scene": args.input.name(),
            "instances": scene.instances.len(),
            "width": scene.camera.width,
            "height": scene.camera.height,
            "policy": policy.to_string(),
            "budget": budget,
            "occlusion": args.culling.occlusion == Switch::On,
            "frames": args.frames,
            "warm_up_frames": args.warm_up_frames,
            "start": args.start,
            "ms": ms,
            "under_ms": args.under_ms,
            "frames_under": under,
            "cores_used": cores,
            "load_average": load,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        eprintln!(
            "{} frames of {} instances at {}x{} ({policy}, occlusion {}), ms per frame; {:.2} cores used on average (load average {}):",
            args.frames,
            scene.instances.len(),
            scene.camera.width,
            scene.camera.height,
            if args.culling.occlusion == Switch::On { "on" } else { "off" },
            cores,
            load.as_deref().unwrap_or("unknown"),
        );
        eprintln!(
            "{:>20} {:>9} {:>9} {:>9} {:>9}",
            "", "min", "median", "p90", "max"
        );
        for (name, s) in &spreads {
            eprintln!(
                "{name:>20} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
                s.min, s.median, s.p90, s.max
            );
        }
        eprintln!(
            "frames without raster under {} ms: {under} of {}",
            args.under_ms, args.frames
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::Spread;

    #[test]
    fn spreads_take_their_ranks() {
        let v: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        let s = Spread::of(&v);
        assert_eq!((s.min, s.median, s.p90, s.max), (1.0, 6.0, 9.0, 10.0));
        let s = Spread::of(&[3.0]);
        assert_eq!((s.min, s.median, s.p90, s.max), (3.0, 3.0, 3.0, 3.0));
        // A frame whose CPU time was not measured (NaN) sorts last.
        let s = Spread::of(&[2.0, f64::NAN, 1.0]);
        assert_eq!((s.min, s.median), (1.0, 2.0));
        assert!(s.max.is_nan());
    }
}
