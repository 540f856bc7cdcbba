//! `crowd validate`: draws one frame of a scene with both backends (and the independent reference)
//! and compares them as DESIGN.md "Agreement between the backends" says; prints a report and exits
//! 1 when they disagree, 2 when they agree on what was compared but a backend clamped the frame to
//! its capacities (so part of it was not compared), 0 when the whole frames agree.

use anyhow::bail;
use crowd::validate::{
    cpu::Cpu, gpu::gpu_backend, reference::Reference, run_pair, Backend, FrameRequest, Report,
    Tolerances,
};
use crowd_core::anim::SkinMethod;
use std::process::ExitCode;

/// Skinning methods to compare.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Skin {
    /// Linear blend skinning.
    Lbs,
    /// Dual-quaternion skinning.
    Dqs,
    /// Both, one after the other.
    Both,
}

/// Arguments of `crowd validate`.
#[derive(clap::Args)]
pub struct Args {
    /// The scene and its image size.
    #[command(flatten)]
    pub input: super::scene_args::SceneFlags,
    /// The LOD policy and budget.
    #[command(flatten)]
    pub lod: super::scene_args::LodFlags,
    /// The moment compared, seconds of scene time.
    #[arg(long, default_value_t = 1.0)]
    pub time: f32,
    /// Skinning methods to compare.
    #[arg(long, value_enum, default_value = "both")]
    pub skin: Skin,
    /// Skip the images (plans and buffers only).
    #[arg(long)]
    pub no_image: bool,
    /// Fail when no GPU backend can run (instead of comparing the CPU with the reference only).
    #[arg(long)]
    pub require_gpu: bool,
    /// Print the reports as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `crowd validate`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.time.is_finite() {
        bail!("--time {} is not a finite number of seconds", args.time);
    }
    let scene = args.input.load()?;
    let (pool, _) = super::scene_args::prepare(&scene)?;
    let (policy, budget) = args.lod.for_scene(&scene);
    let methods: &[SkinMethod] = match args.skin {
        Skin::Lbs => &[SkinMethod::Linear],
        Skin::Dqs => &[SkinMethod::DualQuat],
        Skin::Both => &[SkinMethod::Linear, SkinMethod::DualQuat],
    };
    let tol = Tolerances::default();
    let mut reference = Reference::new(pool.clone());
    let mut cpu = Cpu::new(pool.clone())?;
    let mut gpu = match gpu_backend(&pool)? {
        Ok(g) => Some(g),
        Err(why) => {
            if args.require_gpu {
                bail!("no GPU backend: {}", why.0);
            }
            eprintln!("NOTE: no GPU backend: {}", why.0);
            None
        }
    };
    let mut reports: Vec<(String, Report)> = Vec::new();
    for &method in methods {
        let request = FrameRequest {
            instances: &scene.instances,
            camera: scene.camera,
            time: args.time,
            policy,
            budget,
            method,
            image: !args.no_image,
        };
        let label = match method {
            SkinMethod::Linear => "LBS",
            SkinMethod::DualQuat => "DQS",
        };
        let r = run_pair(&pool, &request, &mut reference, &mut cpu, &tol)?;
        reports.push((format!("cpu vs reference, {label}"), r));
        if let Some(g) = gpu.as_deref_mut() {
            let r = run_pair(&pool, &request, &mut cpu, g as &mut dyn Backend, &tol)?;
            reports.push((format!("gpu vs cpu, {label}"), r));
        }
    }
    let ok = reports.iter().all(|(_, r)| r.ok);
    let clamped = reports.iter().any(|(_, r)| !r.clamped.is_empty());
    if args.json {
        let v: Vec<_> = reports
            .iter()
            .map(|(what, r)| serde_json::json!({"comparison": what, "report": r}))
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"ok": ok, "clamped": clamped, "comparisons": v})
            )?
        );
    } else {
        for (what, r) in &reports {
            println!("== {what}\n{r}\n");
        }
        println!(
            "{}",
            if ok && clamped {
                "validate: agree on what was compared, but a frame was CLAMPED to a backend's \
                 capacities (partial comparison; lower --budget or --instances)"
            } else if ok {
                "validate: all comparisons agree"
            } else {
                "validate: DISAGREEMENT (see above)"
            }
        );
    }
    Ok(if !ok {
        ExitCode::from(1)
    } else if clamped {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    })
}
