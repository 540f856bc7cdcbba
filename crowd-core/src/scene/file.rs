//! The TOML scene file. Every key is checked: an unknown key, a missing file or a name that refers to
//! nothing is an error that gives the file and the line.
//!
//! ```toml
//! seed = 7                        # layouts' generator seed (default 1)
//!
//! [camera]                        # all optional
//! position = [0.0, 1.7, -12.0]
//! target = [0.0, 1.2, 0.0]
//! fov_y = 60.0                    # vertical, degrees
//! near = 0.1
//! far = 500.0
//! width = 1280
//! height = 720
//!
//! [lod]                           # optional; the command line overrides
//! policy = "screen:1"             # screen:PIXELS, paper:N:ALPHA, fixed:RATIO, full
//! budget = 2000000                # frame vertices
//!
//! [[character]]
//! name = "man"
//! file = "people/man.glb"         # relative to this file; or
//! # asset = "CesiumMan.glb"       # from the shared fixtures ($CROWD_ASSETS or ../shared/fixtures); or
//! # procedural = "humanoid"      # humanoid, child, quadruped
//! # detail = 5000                 # procedural: triangles
//!
//! [[instance]]
//! character = "man"
//! position = [0.0, 0.0, 0.0]
//! heading = 90.0                  # degrees, 0 faces +Z
//! scale = 1.0
//! clip = "walk"                   # default: the first clip
//! time_offset = 0.0               # seconds into the clip at scene time 0
//! speed = 1.0                     # playback rate
//! walk = true                     # move along the heading at the speed the clip's feet show
//! # walk_speed = 1.4              # or this speed, metres per second
//! tint = [1.0, 0.8, 0.8]          # linear RGB or RGBA
//!
//! [[layout]]
//! kind = "plaza"                  # grid, random, columns, plaza
//! characters = ["man"]            # default: all; repeat a name to weight it
//! clips = ["walk", "walk", "idle"]
//! center = [0.0, 0.0]
//! radius = 30.0
//! count = 2000
//! ring = 150                      # plaza: onlookers on the edge, facing in
//! ring_clips = ["idle"]
//! clear = [0.0, -25.0, 3.0]       # plaza: x, z, radius kept empty
//! scale = [0.9, 1.1]              # range
//! speed = [0.9, 1.1]              # range
//! walk = true
//! # heading = 0.0                 # degrees; default random (grid, columns: 0)
//! # tint = [1.0, 1.0, 1.0]        # default varied
//! ```
//!
//! Layout keys by kind: grid `center rows columns spacing jitter`; random `min max count`; columns
//! `center rows columns spacing row_spacing` (walkers in step, `walk` defaults to true); plaza
//! `center radius count ring ring_clips clear`.

use super::layout::{Layout, Shape};
use super::rng::SplitMix64;
use super::{camera::Camera, matched_walk_speed};
use super::{CharacterSource, GaitTable, LodSettings, Scene, SceneError, MAX_INSTANCES};
use crate::frame::InstanceRecord;
use crate::procedural::ProceduralKind;
use glam::{Vec2, Vec3};
use serde::Deserialize;
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::Spanned;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileScene {
    seed: Option<u64>,
    camera: Option<FileCamera>,
    lod: Option<FileLod>,
    #[serde(default)]
    character: Vec<Spanned<FileCharacter>>,
    #[serde(default)]
    instance: Vec<Spanned<FileInstance>>,
    #[serde(default)]
    layout: Vec<Spanned<FileLayout>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCamera {
    position: Option<[f32; 3]>,
    target: Option<[f32; 3]>,
    fov_y: Option<f32>,
    near: Option<f32>,
    far: Option<f32>,
    width: Option<u32>,
    height: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLod {
    policy: Option<Spanned<String>>,
    budget: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCharacter {
    name: Spanned<String>,
    file: Option<Spanned<String>>,
    asset: Option<Spanned<String>>,
    procedural: Option<Spanned<String>>,
    detail: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileInstance {
    character: Spanned<String>,
    position: [f32; 3],
    heading: Option<f32>,
    scale: Option<f32>,
    clip: Option<Spanned<String>>,
    time_offset: Option<f32>,
    speed: Option<f32>,
    walk: Option<bool>,
    walk_speed: Option<f32>,
    tint: Option<Spanned<Vec<f32>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLayout {
    kind: Spanned<String>,
    characters: Option<Spanned<Vec<String>>>,
    clips: Option<Vec<String>>,
    ring_clips: Option<Vec<String>>,
    scale: Option<[f32; 2]>,
    speed: Option<[f32; 2]>,
    heading: Option<f32>,
    walk: Option<bool>,
    tint: Option<[f32; 3]>,
    center: Option<[f32; 2]>,
    min: Option<[f32; 2]>,
    max: Option<[f32; 2]>,
    count: Option<u32>,
    rows: Option<u32>,
    columns: Option<u32>,
    spacing: Option<f32>,
    row_spacing: Option<f32>,
    jitter: Option<f32>,
    radius: Option<f32>,
    ring: Option<u32>,
    clear: Option<[f32; 3]>,
}

/// Turns byte offsets into 1-based line numbers.
struct Lines<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Lines<'_> {
    fn line(&self, span: Range<usize>) -> usize {
        let end = span.start.min(self.text.len());
        self.text.as_bytes()[..end]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1
    }
    fn err(&self, span: Range<usize>, what: impl Into<String>) -> SceneError {
        SceneError::at(self.path, Some(self.line(span)), what)
    }
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scene {
    /// Reads a scene file: parses it, loads or generates its characters and lays out its crowd.
    pub fn from_file(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SceneError::at(path, None, format!("cannot read scene file: {e}")))?;
        let base = path.parent().unwrap_or(Path::new("."));
        Scene::from_toml(&text, path, base)
    }

    /// Parses scene text; `path` names it in errors and `base` is where relative character files
    /// are found.
    pub fn from_toml(text: &str, path: &Path, base: &Path) -> Result<Scene, SceneError> {
        let lines = Lines { text, path };
        let file: FileScene = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| lines.line(s));
            SceneError::at(path, line, e.message().trim().to_string())
        })?;
        let seed = file.seed.unwrap_or(1);

        // Characters.
        let mut names: Vec<String> = Vec::new();
        let mut sources = Vec::new();
        let mut characters = Vec::new();
        for c in &file.character {
            let span = c.span();
            let c = c.get_ref();
            let name = c.name.get_ref().clone();
            if names.contains(&name) {
                return Err(lines.err(
                    c.name.span(),
                    format!("character {name:?} is defined twice"),
                ));
            }
            let given = [c.file.is_some(), c.asset.is_some(), c.procedural.is_some()];
            if given.iter().filter(|&&g| g).count() != 1 {
                return Err(lines.err(
                    span,
                    format!("character {name:?} needs exactly one of file, asset or procedural"),
                ));
            }
            let source = if let Some(f) = &c.file {
                let p = base.join(f.get_ref());
                if !p.is_file() {
                    return Err(lines.err(
                        f.span(),
                        format!("character {name:?}: file {} not found", p.display()),
                    ));
                }
                CharacterSource::File(p)
            } else if let Some(a) = &c.asset {
                let dir = crate::assets::fixtures_dir();
                let p = dir.as_ref().map(|d| d.join(a.get_ref()));
                match p {
                    Some(p) if p.is_file() => CharacterSource::File(p),
                    _ => {
                        return Err(lines.err(
                            a.span(),
                            format!(
                                "character {name:?}: asset {:?} not found (set CROWD_ASSETS to the shared fixtures folder)",
                                a.get_ref()
                            ),
                        ))
                    }
                }
            } else {
                let p = c.procedural.as_ref().expect("one of three is given");
                let kind: ProceduralKind = p.get_ref().parse().map_err(|_| {
                    lines.err(
                        p.span(),
                        format!(
                            "unknown procedural kind {:?} (humanoid, child or quadruped)",
                            p.get_ref()
                        ),
                    )
                })?;
                CharacterSource::Procedural {
                    kind,
                    detail: c.detail.unwrap_or(crate::procedural::DEFAULT_DETAIL),
                }
            };
            if c.detail.is_some() && c.procedural.is_none() {
                return Err(lines.err(
                    span,
                    format!("character {name:?}: detail is only for procedural characters"),
                ));
            }
            let loaded = source
                .load(&name)
                .map_err(|e| lines.err(span.clone(), format!("character {name:?}: {e}")))?;
            names.push(name);
            sources.push(source);
            characters.push(loaded);
        }
        let find = |n: &Spanned<String>| -> Result<usize, SceneError> {
            names.iter().position(|x| x == n.get_ref()).ok_or_else(|| {
                lines.err(
                    n.span(),
                    format!(
                        "no character named {:?} (defined: {})",
                        n.get_ref(),
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    ),
                )
            })
        };

        // Camera and LOD.
        let mut camera = Camera::default();
        if let Some(c) = &file.camera {
            let v = |a: Option<[f32; 3]>, d: Vec3| a.map_or(d, Vec3::from);
            camera.position = v(c.position, camera.position);
            camera.target = v(c.target, camera.target);
            camera.fov_y = c.fov_y.map_or(camera.fov_y, f32::to_radians);
            camera.near = c.near.unwrap_or(camera.near);
            camera.far = c.far.unwrap_or(camera.far);
            camera.width = c.width.unwrap_or(camera.width);
            camera.height = c.height.unwrap_or(camera.height);
        }
        if let Some(p) = camera.problem() {
            return Err(SceneError::at(path, None, format!("[camera]: {p}")));
        }
        let mut lod = LodSettings::default();
        if let Some(l) = &file.lod {
            if let Some(p) = &l.policy {
                lod.policy = p
                    .get_ref()
                    .parse()
                    .map_err(|e| lines.err(p.span(), format!("{e}")))?;
            }
            lod.budget = l.budget;
        }

        // Instances.
        let mut gaits = GaitTable::new(&characters);
        let mut instances = Vec::new();
        for i in &file.instance {
            let span = i.span();
            let i = i.get_ref();
            let ci = find(&i.character)?;
            let ch = &characters[ci];
            let clip = match &i.clip {
                Some(c) => ch.clip_index(c.get_ref()).ok_or_else(|| {
                    let have: Vec<&str> = ch.clips.iter().map(|c| c.name.as_str()).collect();
                    lines.err(
                        c.span(),
                        format!(
                            "character {:?} has no clip {:?} (it has: {})",
                            ch.name,
                            c.get_ref(),
                            have.join(", ")
                        ),
                    )
                })?,
                None => 0,
            };
            let scale = i.scale.unwrap_or(1.0);
            let speed = i.speed.unwrap_or(1.0);
            let heading = i.heading.unwrap_or(0.0);
            let time_offset = i.time_offset.unwrap_or(0.0);
            if !(scale > 0.0 && scale.is_finite()) {
                return Err(lines.err(span, format!("scale {scale} must be finite and > 0")));
            }
            if !finite(&i.position) || !finite(&[heading, speed, time_offset]) {
                return Err(lines.err(
                    span,
                    "position, heading, speed and time_offset must be finite",
                ));
            }
            let walk_speed = match (i.walk_speed, i.walk.unwrap_or(false)) {
                (Some(w), _) if w.is_finite() => w,
                (Some(w), _) => {
                    return Err(lines.err(span, format!("walk_speed {w} is not finite")))
                }
                (None, true) => {
                    matched_walk_speed(gaits.ground_speed(&characters, ci, clip), speed, scale)
                }
                (None, false) => 0.0,
            };
            let tint = match &i.tint {
                None => [1.0; 4],
                Some(t) => match t.get_ref().as_slice() {
                    [r, g, b] if finite(&[*r, *g, *b]) => [*r, *g, *b, 1.0],
                    [r, g, b, a] if finite(&[*r, *g, *b, *a]) => [*r, *g, *b, *a],
                    _ => return Err(lines.err(t.span(), "tint must be 3 or 4 finite numbers")),
                },
            };
            instances.push(InstanceRecord {
                position: i.position,
                heading: heading.to_radians(),
                scale,
                character: ci as u32,
                clip: clip as u32,
                time_offset,
                speed,
                walk_speed,
                _pad: [0.0; 2],
                tint,
            });
        }

        // Layouts.
        let root = SplitMix64::new(seed);
        for (k, l) in file.layout.iter().enumerate() {
            let span = l.span();
            let layout = read_layout(l.get_ref(), &names, &lines, span.clone())?;
            if instances.len() as u64 + layout.shape.count() > MAX_INSTANCES as u64 {
                return Err(lines.err(
                    span,
                    format!("the scene would hold more than {MAX_INSTANCES} instances"),
                ));
            }
            super::layout::generate(
                &layout,
                &characters,
                &mut gaits,
                &root.fork(k as u64),
                &mut instances,
            )
            .map_err(|e| lines.err(span, e))?;
        }
        if characters.is_empty() {
            return Err(SceneError::at(path, None, "the scene has no [[character]]"));
        }
        Ok(Scene {
            characters,
            sources,
            instances,
            camera,
            lod,
            seed,
        })
    }
}

fn read_layout(
    l: &FileLayout,
    names: &[String],
    lines: &Lines<'_>,
    span: Range<usize>,
) -> Result<Layout, SceneError> {
    let kind = l.kind.get_ref().as_str();
    let err = |what: String| lines.err(span.clone(), what);
    let present: [(&str, bool); 11] = [
        ("center", l.center.is_some()),
        ("min", l.min.is_some()),
        ("max", l.max.is_some()),
        ("count", l.count.is_some()),
        ("rows", l.rows.is_some()),
        ("columns", l.columns.is_some()),
        ("spacing", l.spacing.is_some()),
        ("row_spacing", l.row_spacing.is_some()),
        ("jitter", l.jitter.is_some()),
        ("radius", l.radius.is_some()),
        (
            "ring",
            l.ring.is_some() || l.ring_clips.is_some() || l.clear.is_some(),
        ),
    ];
    let allowed: &[&str] = match kind {
        "grid" => &["center", "rows", "columns", "spacing", "jitter"],
        "random" => &["min", "max", "count"],
        "columns" => &["center", "rows", "columns", "spacing", "row_spacing"],
        "plaza" => &["center", "count", "radius", "ring"],
        _ => {
            return Err(lines.err(
                l.kind.span(),
                format!("unknown layout kind {kind:?} (grid, random, columns or plaza)"),
            ))
        }
    };
    for (key, given) in present {
        if given && !allowed.contains(&key) {
            let key = if key == "ring" {
                "ring, ring_clips or clear"
            } else {
                key
            };
            return Err(err(format!("layout kind {kind:?} takes no {key}")));
        }
    }
    let need =
        |v: Option<u32>, what: &str| v.ok_or_else(|| err(format!("layout {kind:?} needs {what}")));
    let pos = |v: f32, what: &str| -> Result<f32, SceneError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(err(format!("{what} {v} must be finite and > 0")))
        }
    };
    let center = Vec2::from(l.center.unwrap_or([0.0, 0.0]));
    let shape = match kind {
        "grid" => Shape::Grid {
            center,
            rows: need(l.rows, "rows")?,
            columns: need(l.columns, "columns")?,
            spacing: pos(l.spacing.unwrap_or(1.5), "spacing")?,
            jitter: l.jitter.unwrap_or(0.0).abs(),
        },
        "random" => Shape::Random {
            min: Vec2::from(
                l.min
                    .ok_or_else(|| err("layout \"random\" needs min".into()))?,
            ),
            max: Vec2::from(
                l.max
                    .ok_or_else(|| err("layout \"random\" needs max".into()))?,
            ),
            count: need(l.count, "count")?,
        },
        "columns" => Shape::Columns {
            center,
            rows: need(l.rows, "rows")?,
            columns: need(l.columns, "columns")?,
            spacing: pos(l.spacing.unwrap_or(1.2), "spacing")?,
            row_spacing: pos(l.row_spacing.unwrap_or(1.4), "row_spacing")?,
        },
        _ => Shape::Plaza {
            center,
            radius: pos(
                l.radius
                    .ok_or_else(|| err("layout \"plaza\" needs radius".into()))?,
                "radius",
            )?,
            count: need(l.count, "count")?,
            ring: l.ring.unwrap_or(0),
            clear: l.clear.map(|c| (Vec2::new(c[0], c[1]), c[2].abs())),
        },
    };
    let characters = match &l.characters {
        None => (0..names.len()).collect(),
        Some(list) => list
            .get_ref()
            .iter()
            .map(|n| {
                names.iter().position(|x| x == n).ok_or_else(|| {
                    lines.err(
                        list.span(),
                        format!("no character named {n:?} (defined: {})", names.join(", ")),
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?,
    };
    let range = |r: Option<[f32; 2]>, what: &str| -> Result<(f32, f32), SceneError> {
        let [a, b] = r.unwrap_or([1.0, 1.0]);
        if finite(&[a, b]) && a > 0.0 && b >= a {
            Ok((a, b))
        } else {
            Err(err(format!(
                "{what} range [{a}, {b}] must be finite, > 0 and ascending"
            )))
        }
    };
    let vals = [
        center.x,
        center.y,
        l.heading.unwrap_or(0.0),
        l.jitter.unwrap_or(0.0),
    ];
    if !finite(&vals) || !l.min.is_none_or(|m| finite(&m)) || !l.max.is_none_or(|m| finite(&m)) {
        return Err(err("layout numbers must be finite".into()));
    }
    Ok(Layout {
        shape,
        characters,
        clips: l.clips.clone().unwrap_or_default(),
        ring_clips: l.ring_clips.clone().unwrap_or_default(),
        scale: range(l.scale, "scale")?,
        speed: range(l.speed, "speed")?,
        heading: l.heading.map(f32::to_radians),
        walk: l.walk.unwrap_or(kind == "columns"),
        tint: l.tint,
    })
}

/// Where the default scene's errors point.
pub fn builtin_path() -> PathBuf {
    PathBuf::from("<built-in default scene>")
}
