//! `crowd render`: draws a scene (the built-in default without `--scene`) to a PNG, and on request
//! prints the frame's figures as JSON and writes its frame plan.

use anyhow::{bail, Context};
use crowd_core::occlusion::{OcclusionBoxes, OcclusionSettings};
use crowd_core::policy::PolicySpec;
use crowd_cpu::frame::{CpuConfig, CpuCrowd, RenderOptions};
use crowd_cpu::raster::RenderTarget;
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Which backend draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The reference: rayon and the software rasterizer.
    Cpu,
    /// wgpu.
    Gpu,
}

/// What `--debug` shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Debug {
    /// Colour each instance by its level: blue coarsest, green, red full detail.
    Lod,
}

/// Arguments of `crowd render`.
#[derive(clap::Args)]
pub struct Args {
    /// Which backend draws.
    #[arg(long, value_enum, default_value = "cpu")]
    pub backend: Backend,
    /// The scene and its image size.
    #[command(flatten)]
    pub input: super::scene_args::SceneFlags,
    /// The image to write.
    #[arg(long, default_value = "frame.png")]
    pub out: PathBuf,
    /// The LOD policy and budget.
    #[command(flatten)]
    pub lod: super::scene_args::LodFlags,
    /// The moment shown, seconds of scene time.
    #[arg(long, default_value_t = 1.0)]
    pub time: f32,
    /// Print the frame's figures as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the frame plan as JSON (DESIGN.md "Interfaces").
    #[arg(long)]
    pub frame_plan: Option<PathBuf>,
    /// Show a debug view instead of the materials.
    #[arg(long, value_enum)]
    pub debug: Option<Debug>,
    /// Also write the depth image (near bright) as PNG.
    #[arg(long)]
    pub depth_out: Option<PathBuf>,
    /// Also write the instance-id image (slot colours) as PNG.
    #[arg(long)]
    pub ids_out: Option<PathBuf>,
    /// Occlusion and triangle culling.
    #[command(flatten)]
    pub culling: OcclusionFlags,
    /// Frames made before the one shown, 1/60 s apart, as an app's previous frames (CPU backend):
    /// the shown frame's timings are a steady frame's (buffers already grown), and with occlusion
    /// the last frame's visible instances are drawn first and occlude the rest. 0 shows a first
    /// frame, where only the instances large on screen occlude.
    #[arg(long, default_value_t = 1)]
    pub warm_up_frames: u32,
}

/// The occlusion and triangle culling flags (`crowd render` and `crowd bench` take the same).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct OcclusionFlags {
    /// Occlusion culling of hidden instances and culling of triangles that cannot change the image
    /// (back faces, no pixel covered, behind the nearest instances): the image is the same either
    /// way, only the work differs. CPU backend only for now.
    #[arg(long, value_enum, default_value = "on")]
    pub occlusion: Switch,
    /// The most depth-pyramid texels an instance's footprint may span each way at the finest
    /// level its occlusion test refines to (at least 2; default: no limit, down to the pixels).
    /// Smaller finds fewer instances hidden. The image is the same at any.
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..))]
    pub occlusion_span: Option<u32>,
    /// The animated box an instance's occlusion test reads after its sphere: `interval` (the
    /// poses between the two baked frames its pose blends) or `clip` (every pose of its clip,
    /// looser; to compare). The image is the same with either.
    #[arg(long, value_enum, default_value = "interval")]
    pub occlusion_boxes: BoxChoice,
}

impl OcclusionFlags {
    /// The CPU backend's configuration with these flags and the LOD `policy` and `budget`.
    pub fn config(&self, policy: PolicySpec, budget: Option<u64>) -> CpuConfig {
        let culling = self.occlusion == Switch::On;
        CpuConfig {
            policy,
            budget,
            occlusion: culling.then_some(OcclusionSettings {
                test_span: self
                    .occlusion_span
                    .unwrap_or(crowd_core::occlusion::DEFAULT_TEST_SPAN),
                boxes: self.occlusion_boxes.into(),
                ..OcclusionSettings::default()
            }),
            triangle_culling: culling,
            ..CpuConfig::default()
        }
    }

    /// The CPU crowd of `pool` as `crowd render` and `crowd bench` draw it: [`Self::config`],
    /// no cull margins (near-tie checks are `crowd validate`'s own: 4 bytes per instance per
    /// frame saved), and `options` set before the first `update` (with occlusion on, `update`
    /// draws the frame with them and `render` hands it over).
    pub fn cpu_crowd(
        &self,
        pool: crowd_core::CharacterPool,
        policy: PolicySpec,
        budget: Option<u64>,
        options: RenderOptions,
    ) -> anyhow::Result<CpuCrowd> {
        let mut crowd = CpuCrowd::new(pool, self.config(policy, budget))?;
        crowd.set_margins(false);
        crowd.set_render_options(options);
        Ok(crowd)
    }
}

/// On or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    /// On.
    On,
    /// Off.
    Off,
}

/// `--occlusion-boxes`: [`OcclusionBoxes`] on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BoxChoice {
    /// `OcclusionBoxes::Interval`.
    Interval,
    /// `OcclusionBoxes::Clip`.
    Clip,
}

impl From<BoxChoice> for OcclusionBoxes {
    fn from(b: BoxChoice) -> Self {
        match b {
            BoxChoice::Interval => OcclusionBoxes::Interval,
            BoxChoice::Clip => OcclusionBoxes::Clip,
        }
    }
}

/// Runs `crowd render`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // The GPU branch lives in render_gpu.rs (crowd-gpu, issue 7).
    if args.backend == Backend::Gpu {
        return super::render_gpu::run(args);
    }
    if !args.time.is_finite() {
        bail!("--time {} is not a finite number of seconds", args.time);
    }
    let t_scene = Instant::now();
    let scene = args.input.load()?;
    let scene_ms = t_scene.elapsed().as_secs_f64() * 1e3;
    let (policy, budget) = args.lod.for_scene(&scene);

    let (pool, prep) = super::scene_args::prepare(&scene)?;
    let options = RenderOptions {
        debug_lod: args.debug == Some(Debug::Lod),
        ..RenderOptions::default()
    };
    let mut crowd = args.culling.cpu_crowd(pool, policy, budget, options)?;
    for k in (1..=args.warm_up_frames).rev() {
        crowd.update(&scene.instances, &scene.camera, args.time - k as f32 / 60.0)?;
    }
    crowd.update(&scene.instances, &scene.camera, args.time)?;
    let mut target = RenderTarget::new(scene.camera.width, scene.camera.height)?;
    let stats = crowd.render(&mut target, &options)?;
    target
        .save_png(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(p) = &args.depth_out {
        target.save_depth_png(p)?;
    }
    if let Some(p) = &args.ids_out {
        target.save_ids_png(p)?;
    }
    let plan = crowd.plan();
    if let Some(p) = &args.frame_plan {
        let text = serde_json::to_string_pretty(plan)?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    let covered = stats.covered_pixels;
    let drawn = crowd.drawn_triangles();
    let tpp = if covered > 0 {
        drawn as f64 / covered as f64
    } else {
        0.0
    };
    if args.json {
        let report = json!({
            "backend": "cpu",
            "scene": args.input.name(),
            "instances": scene.instances.len(),
            "width": scene.camera.width,
            "height": scene.camera.height,
            "time": args.time,
            "warm_up_frames": args.warm_up_frames,
            // What the occlusion counts were made with (null span: no limit, to the pixels).
            "occlusion_span": args.culling.occlusion_span,
            "occlusion_boxes": format!("{:?}", args.culling.occlusion_boxes).to_lowercase(),
            "policy": policy.to_string(),
            "budget": budget,
            "visible": plan.instances.len(),
            "culled": plan.culled,
            "vertices": plan.vertices,
            "triangles": plan.triangles,
            "drawn_triangles": drawn,
            "occlusion": crowd.occlusion_stats(),
            "triangle_culling": crowd.triangle_stats(),
            "covered_pixels": covered,
            "triangles_per_pixel": tpp,
            "ms": crowd.timings(),
            // Process CPU time of the frame (all threads; null where not measured): steadier
            // than the wall-clock "ms" on a shared machine.
            "cpu_ms": crowd.cpu_time(),
            "startup_ms": {
                "scene": scene_ms,
                "lod": prep.lod_ms,
                "bake": prep.bake_ms,
                "pool": prep.pool_ms,
                "lod_cache_hits": prep.cache_hits,
                "bake_cache_hits": prep.bake_cache_hits,
            },
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let t = crowd.timings();
        eprintln!(
            "{}: {} of {} instances visible, {} vertices, {} triangles ({} drawn), {} covered pixels ({:.2} drawn triangles per pixel); frame {:.1} ms (raster {:.1} ms)",
            args.out.display(),
            plan.instances.len(),
            scene.instances.len(),
            plan.vertices,
            plan.triangles,
            drawn,
            covered,
            tpp,
            t.total,
            t.raster
        );
    }
    Ok(ExitCode::SUCCESS)
}
