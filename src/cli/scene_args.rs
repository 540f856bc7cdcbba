//! The scene the `render` and `validate` subcommands work on: `--scene FILE` or the built-in default
//! crowd (`--instances N`), with `--width`/`--height` applied and the camera checked. One function
//! so that both backends and `crowd validate` are sure to draw the same scene from the same flags.

use anyhow::{bail, Context};
use crowd_core::policy::PolicySpec;
use crowd_core::scene::Scene;
use crowd_core::CharacterPool;
use crowd_cpu::frame::prepare::{prepare_pool, PrepareOptions, PrepareTimings};
use std::path::{Path, PathBuf};

/// The flags that pick the scene and its image size (`crowd render`, `bench` and `validate`).
#[derive(clap::Args, Clone, Debug)]
pub struct SceneFlags {
    /// Scene file (TOML); without it, the built-in default scene.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The default scene with this many instances (the same plaza, denser and wider).
    #[arg(long)]
    pub instances: Option<u32>,
    /// Image width in pixels (default: the scene's, 1280 for the default scene).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height in pixels (default: the scene's, 720 for the default scene).
    #[arg(long)]
    pub height: Option<u32>,
}

/// The LOD flags (`crowd render`, `bench` and `validate`).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct LodFlags {
    /// LOD policy: screen:PIXELS, paper:N:ALPHA, fixed:RATIO or full (default: the scene's;
    /// screen:1 for the default scene).
    #[arg(long)]
    pub lod: Option<PolicySpec>,
    /// Most vertices a frame may use (any policy; default: the scene's).
    #[arg(long)]
    pub budget: Option<u64>,
}

impl LodFlags {
    /// The policy and budget for `scene`: these flags where given, else the scene's.
    pub fn for_scene(&self, scene: &Scene) -> (PolicySpec, Option<u64>) {
        (
            self.lod.unwrap_or(scene.lod.policy),
            self.budget.or(scene.lod.budget),
        )
    }
}

/// The pool of `scene`'s characters (LOD and bake caches as usual), each warning of the
/// preparation printed on stderr.
pub fn prepare(scene: &Scene) -> anyhow::Result<(CharacterPool, PrepareTimings)> {
    let (pool, prep) = prepare_pool(&scene.characters, &PrepareOptions::default())
        .context("preparing the characters")?;
    for w in &prep.warnings {
        eprintln!("warning: {w}");
    }
    Ok((pool, prep))
}

impl SceneFlags {
    /// The scene these flags name ([`load_scene`]).
    pub fn load(&self) -> anyhow::Result<Scene> {
        load_scene(
            self.scene.as_deref(),
            self.instances,
            self.width,
            self.height,
        )
    }

    /// The scene's name in reports: its file, or "default".
    pub fn name(&self) -> String {
        self.scene
            .as_ref()
            .map_or("default".to_string(), |p| p.display().to_string())
    }
}

/// Loads `scene` (or the default crowd of `instances`, default
/// `crowd_core::scene::default::DEFAULT_INSTANCES`), overrides the camera's size with `width` and
/// `height` where given, and rejects a camera that cannot be drawn. `--instances` with `--scene`
/// and `--instances 0` are errors.
pub fn load_scene(
    scene: Option<&Path>,
    instances: Option<u32>,
    width: Option<u32>,
    height: Option<u32>,
) -> anyhow::Result<Scene> {
    let mut scene = match (scene, instances) {
        (Some(_), Some(_)) => {
            bail!("--instances scales the built-in default scene; it cannot be used with --scene")
        }
        (Some(path), None) => Scene::from_file(path)?,
        (None, n) => {
            let n = n.unwrap_or(crowd_core::scene::default::DEFAULT_INSTANCES);
            if n == 0 {
                bail!("--instances must be at least 1");
            }
            Scene::default_crowd(n)?
        }
    };
    if let Some(w) = width {
        scene.camera.width = w;
    }
    if let Some(h) = height {
        scene.camera.height = h;
    }
    if let Some(p) = scene.camera.problem() {
        bail!("camera: {p}");
    }
    Ok(scene)
}
