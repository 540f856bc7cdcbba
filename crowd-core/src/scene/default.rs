//! The built-in default scene: a crowd of procedural people and dogs on a round plaza, walking,
//! running and standing about, with onlookers in a ring at its edge, seen from a person's eye height
//! near the plaza's edge, the way a game shows a crowd. It needs no files.
//!
//! `instances` scales it (1,000 to 1,000,000 and beyond): the same plaza, wider and denser. The
//! radius grows as `70 m * (instances / 20,000)^0.4`, so the density grows as `instances^0.2`; the
//! camera stays 6 m inside the southern edge, looking north across the plaza.

use super::file::builtin_path;
use super::layout::{generate, Layout, Shape};
use super::rng::SplitMix64;
use super::{CharacterSource, GaitTable, LodSettings, Scene, SceneError, MAX_INSTANCES};
use crate::procedural::ProceduralKind;
use crate::scene::Camera;
use glam::{Vec2, Vec3};

/// Instances of the default scene.
pub const DEFAULT_INSTANCES: u32 = 20_000;
/// Seed of the default scene.
pub const DEFAULT_SEED: u64 = 2019;

/// The default scene's characters: kind and triangles.
pub const DEFAULT_CHARACTERS: [(ProceduralKind, u32); 3] = [
    (ProceduralKind::Humanoid, 5_000),
    (ProceduralKind::Child, 3_500),
    (ProceduralKind::Quadruped, 3_000),
];

/// The plaza radius for `instances`, metres.
pub fn plaza_radius(instances: u32) -> f32 {
    70.0 * (instances.max(1) as f32 / DEFAULT_INSTANCES as f32).powf(0.4)
}

/// The default scene's camera for `instances`: eye height 1.7 m, 6 m inside the southern edge,
/// looking north across the plaza, 60 degrees, 1280x720.
pub fn default_camera(instances: u32) -> Camera {
    let r = plaza_radius(instances);
    Camera {
        position: Vec3::new(0.0, 1.7, -(r - 6.0)),
        target: Vec3::new(0.0, 1.3, 0.0),
        fov_y: 60f32.to_radians(),
        near: 0.1,
        far: 2.0 * r + 100.0,
        width: 1280,
        height: 720,
    }
}

/// The layout of the default crowd over the scene's characters 0 (adult), 1 (child), 2 (dog).
pub fn default_layout(instances: u32) -> Layout {
    let r = plaza_radius(instances);
    let ring = ((std::f32::consts::TAU * (r + 0.8) / 0.9) as u32).min(instances / 10);
    let cam = default_camera(instances).position;
    let mut l = Layout::new(
        Shape::Plaza {
            center: Vec2::ZERO,
            radius: r,
            count: instances - ring,
            ring,
            clear: Some((Vec2::new(cam.x, cam.z), 2.5)),
        },
        // Adults four times in seven, children twice, dogs once.
        vec![0, 0, 0, 0, 1, 1, 2],
    );
    l.clips = ["walk", "walk", "walk", "walk", "idle", "idle", "run"]
        .map(String::from)
        .to_vec();
    l.ring_clips = vec!["idle".into()];
    l.scale = (0.9, 1.1);
    l.speed = (0.9, 1.1);
    l.walk = true;
    l
}

impl Scene {
    /// The built-in default scene with [`DEFAULT_INSTANCES`] people.
    pub fn default_scene() -> Result<Scene, SceneError> {
        Scene::default_crowd(DEFAULT_INSTANCES)
    }

    /// The built-in default scene with `instances` people (at least 1).
    pub fn default_crowd(instances: u32) -> Result<Scene, SceneError> {
        let instances = instances.max(1);
        if instances as usize > MAX_INSTANCES {
            return Err(SceneError::at(
                builtin_path(),
                None,
                format!("{instances} instances is more than {MAX_INSTANCES}"),
            ));
        }
        let mut characters = Vec::new();
        let mut sources = Vec::new();
        for (kind, detail) in DEFAULT_CHARACTERS {
            let s = CharacterSource::Procedural { kind, detail };
            characters.push(
                s.load(kind.name())
                    .map_err(|e| SceneError::at(builtin_path(), None, e.to_string()))?,
            );
            sources.push(s);
        }
        let mut gaits = GaitTable::new(&characters);
        let mut out = Vec::with_capacity(instances as usize);
        let root = SplitMix64::new(DEFAULT_SEED);
        generate(
            &default_layout(instances),
            &characters,
            &mut gaits,
            &root.fork(0),
            &mut out,
        )
        .map_err(|e| SceneError::at(builtin_path(), None, e))?;
        Ok(Scene {
            characters,
            sources,
            instances: out,
            camera: default_camera(instances),
            lod: LodSettings::default(),
            seed: DEFAULT_SEED,
        })
    }
}
