//! Scenes (issue 5): characters (files or procedural), instances, a camera and LOD settings.
//!
//! A scene comes from a TOML file ([`Scene::from_file`], format in [`file`]), or is the built-in
//! default crowd ([`Scene::default_crowd`]). Big crowds are written as procedural [`layout`]s (grid,
//! random in a region, marching columns, a plaza with a ring of onlookers), seeded with a
//! self-contained generator ([`rng::SplitMix64`]) so the same file gives the same crowd, byte for
//! byte. Walkers move along their heading at the ground speed their clip's feet show
//! ([`crate::procedural::gait`]) times playback rate times scale, so feet do not slide.
//!
//! [`instance`] holds the per-instance maths both backends run (position at time t, model matrix,
//! clip time, bounding sphere).

pub mod camera;
pub mod default;
pub mod file;
pub mod instance;
pub mod layout;
pub mod rng;

pub use camera::Camera;
pub use layout::{Layout, Shape};

use crate::character::Character;
use crate::error::CoreError;
use crate::frame::InstanceRecord;
use crate::policy::PolicySpec;
use crate::procedural::ProceduralKind;
use std::path::PathBuf;

/// Most instances a scene may hold.
pub const MAX_INSTANCES: usize = 10_000_000;

/// Where a scene's character comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum CharacterSource {
    /// A glTF or OBJ file.
    File(PathBuf),
    /// A built-in procedural character of about `detail` triangles.
    Procedural {
        /// Which one.
        kind: ProceduralKind,
        /// Triangles asked for.
        detail: u32,
    },
}

impl CharacterSource {
    /// Loads or generates the character, named `name`.
    pub fn load(&self, name: &str) -> Result<Character, CoreError> {
        let mut c = match self {
            CharacterSource::File(p) => crate::import::load(p)?,
            CharacterSource::Procedural { kind, detail } => {
                crate::procedural::generate(*kind, *detail)?
            }
        };
        c.name = name.to_string();
        Ok(c)
    }
}

/// LOD settings of a scene (the command line may override them).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LodSettings {
    /// The policy.
    pub policy: PolicySpec,
    /// Frame vertex budget.
    pub budget: Option<u64>,
}

/// A scene ready to draw: loaded characters, instances referring to them, a camera.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The characters, in pool order (an instance's `character` indexes this).
    pub characters: Vec<Character>,
    /// Where each character came from.
    pub sources: Vec<CharacterSource>,
    /// The instances.
    pub instances: Vec<InstanceRecord>,
    /// The camera.
    pub camera: Camera,
    /// LOD settings.
    pub lod: LodSettings,
    /// The seed the layouts were generated with.
    pub seed: u64,
}

/// A problem with a scene, naming the file and the line where known.
#[derive(Debug, thiserror::Error)]
#[error("{}{}: {what}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct SceneError {
    /// The scene file (`<built-in>` for the default scene).
    pub path: PathBuf,
    /// 1-based line in the file.
    pub line: Option<usize>,
    /// What is wrong.
    pub what: String,
}

impl SceneError {
    /// An error at `line` of `path`.
    pub fn at(path: impl Into<PathBuf>, line: Option<usize>, what: impl Into<String>) -> Self {
        SceneError {
            path: path.into(),
            line,
            what: what.into(),
        }
    }
}

/// Ground speed of every (character, clip), measured once per scene.
#[derive(Clone, Debug, Default)]
pub struct GaitTable {
    speeds: Vec<Vec<Option<f32>>>,
}

impl GaitTable {
    /// An empty table for `characters`.
    pub fn new(characters: &[Character]) -> Self {
        GaitTable {
            speeds: characters
                .iter()
                .map(|c| vec![None; c.clips.len()])
                .collect(),
        }
    }

    /// Metres per second at playback rate 1 and scale 1 at which clip `clip`'s planted feet stay
    /// still (0 for a clip that does not walk or cannot be measured).
    pub fn ground_speed(&mut self, characters: &[Character], character: usize, clip: usize) -> f32 {
        let Some(slot) = self.speeds.get_mut(character).and_then(|s| s.get_mut(clip)) else {
            return 0.0;
        };
        *slot.get_or_insert_with(|| {
            crate::procedural::gait(&characters[character], clip)
                .map(|g| g.ground_speed)
                .ok()
                .filter(|s| s.is_finite())
                .unwrap_or(0.0)
        })
    }
}

/// Walking speed of an instance, metres per second of scene time: the clip's ground speed times
/// playback rate times scale (a bigger character's stride is longer in proportion).
pub fn matched_walk_speed(ground_speed: f32, speed: f32, scale: f32) -> f32 {
    ground_speed * speed * scale
}

impl Scene {
    /// Index of the character called `name`.
    pub fn character_index(&self, name: &str) -> Option<usize> {
        self.characters.iter().position(|c| c.name == name)
    }
}
