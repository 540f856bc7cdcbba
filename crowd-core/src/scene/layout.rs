//! Procedural layouts: many instances from a few numbers, seeded. Each layout places points on the
//! ground (y = 0) with headings, then gives each a character, a clip, a scale, a playback rate, a
//! time offset and a tint drawn from the layout's own sub-stream of the scene's generator, so adding
//! a layout never changes the crowd of the layouts before it.

use super::rng::SplitMix64;
use super::{matched_walk_speed, GaitTable};
use crate::character::Character;
use crate::frame::InstanceRecord;
use glam::Vec2;
use std::f32::consts::TAU;

/// Where a layout puts its instances.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// `rows x columns` points `spacing` apart, centred on `center`, each moved by up to `jitter`.
    Grid {
        /// Centre (x, z).
        center: Vec2,
        /// Rows (along z).
        rows: u32,
        /// Columns (along x).
        columns: u32,
        /// Distance between neighbours, metres.
        spacing: f32,
        /// Largest random offset in x and z, metres.
        jitter: f32,
    },
    /// `count` points uniformly in the rectangle `min..max` (x, z).
    Random {
        /// One corner.
        min: Vec2,
        /// The opposite corner.
        max: Vec2,
        /// Instances.
        count: u32,
    },
    /// Marching columns: `rows x columns` walkers in step, all facing the layout's heading,
    /// `spacing` apart across and `row_spacing` apart along the march, centred on `center`.
    Columns {
        /// Centre of the block (x, z).
        center: Vec2,
        /// Ranks, one behind the other.
        rows: u32,
        /// Files, side by side.
        columns: u32,
        /// Distance between files, metres.
        spacing: f32,
        /// Distance between ranks, metres.
        row_spacing: f32,
    },
    /// A round plaza: `count` people uniformly inside `radius` of `center` with random headings,
    /// and `ring` onlookers evenly spaced on a circle just outside it, facing the centre. No one is
    /// put inside the `clear` circle (centre x, z and radius), where the camera stands.
    Plaza {
        /// Centre (x, z).
        center: Vec2,
        /// Radius, metres.
        radius: f32,
        /// People inside.
        count: u32,
        /// People on the ring.
        ring: u32,
        /// A circle kept empty.
        clear: Option<(Vec2, f32)>,
    },
}

impl Shape {
    /// How many instances the shape makes.
    pub fn count(&self) -> u64 {
        match *self {
            Shape::Grid { rows, columns, .. } | Shape::Columns { rows, columns, .. } => {
                rows as u64 * columns as u64
            }
            Shape::Random { count, .. } => count as u64,
            Shape::Plaza { count, ring, .. } => count as u64 + ring as u64,
        }
    }
}

/// A layout: a shape and how its instances are dressed.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Where the instances stand.
    pub shape: Shape,
    /// Characters to draw from (indices into the scene's characters; repeat one to weight it).
    pub characters: Vec<usize>,
    /// Clip names to draw from (repeat one to weight it); an instance takes one its character has.
    /// Empty: each character's first clip.
    pub clips: Vec<String>,
    /// Clip names for a plaza's ring (default: `clips`).
    pub ring_clips: Vec<String>,
    /// Scale range, drawn uniformly.
    pub scale: (f32, f32),
    /// Playback rate range, drawn uniformly.
    pub speed: (f32, f32),
    /// One heading for all (radians); `None`: random (grid and columns face +Z).
    pub heading: Option<f32>,
    /// Whether instances walk at the speed their clip shows (a plaza's ring never walks).
    pub walk: bool,
    /// One tint for all (linear RGB); `None`: varied clothing colours.
    pub tint: Option<[f32; 3]>,
}

impl Layout {
    /// A layout of `shape` over `characters` with the defaults: first clips, scale 1, rate 1,
    /// standing, varied tints.
    pub fn new(shape: Shape, characters: Vec<usize>) -> Self {
        Layout {
            shape,
            characters,
            clips: Vec::new(),
            ring_clips: Vec::new(),
            scale: (1.0, 1.0),
            speed: (1.0, 1.0),
            heading: None,
            walk: false,
            tint: None,
        }
    }
}

/// Linear tints that read as clothing: mostly muted, a few bright.
const TINTS: [[f32; 3]; 10] = [
    [1.0, 1.0, 1.0],
    [0.85, 0.30, 0.25],
    [0.25, 0.40, 0.80],
    [0.30, 0.60, 0.35],
    [0.90, 0.75, 0.30],
    [0.55, 0.35, 0.70],
    [0.35, 0.35, 0.38],
    [0.80, 0.55, 0.40],
    [0.40, 0.70, 0.75],
    [0.95, 0.60, 0.70],
];

/// A point of a shape: position (x, z), heading, whether it is a plaza ring onlooker.
struct Spot {
    at: Vec2,
    heading: f32,
    ring: bool,
}

fn spots(shape: &Shape, fixed_heading: Option<f32>, g: &mut SplitMix64, out: &mut Vec<Spot>) {
    let heading =
        |g: &mut SplitMix64| fixed_heading.unwrap_or_else(|| g.range(-TAU / 2.0, TAU / 2.0));
    match *shape {
        Shape::Grid {
            center,
            rows,
            columns,
            spacing,
            jitter,
        } => {
            for r in 0..rows {
                for c in 0..columns {
                    let x = (c as f32 - (columns as f32 - 1.0) * 0.5) * spacing;
                    let z = (r as f32 - (rows as f32 - 1.0) * 0.5) * spacing;
                    let j = Vec2::new(g.range(-jitter, jitter), g.range(-jitter, jitter));
                    out.push(Spot {
                        at: center + Vec2::new(x, z) + j,
                        heading: fixed_heading.unwrap_or(0.0),
                        ring: false,
                    });
                }
            }
        }
        Shape::Random { min, max, count } => {
            for _ in 0..count {
                let at = Vec2::new(g.range(min.x, max.x), g.range(min.y, max.y));
                let h = heading(g);
                out.push(Spot {
                    at,
                    heading: h,
                    ring: false,
                });
            }
        }
        Shape::Columns {
            center,
            rows,
            columns,
            spacing,
            row_spacing,
        } => {
            let h = fixed_heading.unwrap_or(0.0);
            let (s, c) = h.sin_cos();
            let along = Vec2::new(s, c);
            let across = Vec2::new(c, -s);
            for r in 0..rows {
                for k in 0..columns {
                    let a = (k as f32 - (columns as f32 - 1.0) * 0.5) * spacing;
                    let b = ((rows as f32 - 1.0) * 0.5 - r as f32) * row_spacing;
                    out.push(Spot {
                        at: center + across * a + along * b,
                        heading: h,
                        ring: false,
                    });
                }
            }
        }
        Shape::Plaza {
            center,
            radius,
            count,
            ring,
            clear,
        } => {
            for _ in 0..count {
                // Uniform in the disc; a few tries to stay out of the clear circle.
                let mut at = center;
                for _ in 0..16 {
                    let r = radius * g.next_f32().sqrt();
                    let (s, c) = (g.next_f32() * TAU).sin_cos();
                    at = center + Vec2::new(c, s) * r;
                    match clear {
                        Some((cc, cr)) if at.distance(cc) < cr => continue,
                        _ => break,
                    }
                }
                if let Some((cc, cr)) = clear {
                    if at.distance(cc) < cr {
                        // Pushed to the clear circle's edge: still inside the plaza's crowd.
                        at = cc + (at - cc).normalize_or(Vec2::Y) * cr;
                    }
                }
                let h = heading(g);
                out.push(Spot {
                    at,
                    heading: h,
                    ring: false,
                });
            }
            for k in 0..ring {
                let a = k as f32 / ring.max(1) as f32 * TAU;
                let (s, c) = a.sin_cos();
                let d = Vec2::new(c, s);
                let at = center + d * (radius + 0.8);
                // Facing the centre: heading h faces (sin h, cos h) = -d.
                let h = (-d.x).atan2(-d.y);
                out.push(Spot {
                    at,
                    heading: h,
                    ring: true,
                });
            }
        }
    }
}

/// The clip of `character` for one instance: one of `names` it has, drawn with `g`; its first clip
/// when `names` is empty. `None` when it has none of them.
fn pick_clip(character: &Character, names: &[String], g: &mut SplitMix64) -> Option<usize> {
    if names.is_empty() {
        return (!character.clips.is_empty()).then_some(0);
    }
    let start = g.below(names.len());
    (0..names.len()).find_map(|k| character.clip_index(&names[(start + k) % names.len()]))
}

/// Appends the layout's instances to `out`. Fails with a message when a character has none of the
/// layout's clips.
pub fn generate(
    layout: &Layout,
    characters: &[Character],
    gaits: &mut GaitTable,
    seed: &SplitMix64,
    out: &mut Vec<InstanceRecord>,
) -> Result<(), String> {
    if layout.characters.is_empty() {
        return Err("the layout has no characters".into());
    }
    let mut g = seed.fork(1);
    let mut places = Vec::with_capacity(layout.shape.count().min(1 << 24) as usize);
    spots(&layout.shape, layout.heading, &mut g, &mut places);
    let marching = matches!(layout.shape, Shape::Columns { .. });
    let mut g = seed.fork(2);
    out.reserve(places.len());
    for spot in places {
        let ci = layout.characters[g.below(layout.characters.len())];
        let ch = &characters[ci];
        let names = if spot.ring && !layout.ring_clips.is_empty() {
            &layout.ring_clips
        } else {
            &layout.clips
        };
        let clip = pick_clip(ch, names, &mut g)
            .ok_or_else(|| format!("character {:?} has none of the clips {names:?}", ch.name))?;
        let scale = g.range(layout.scale.0, layout.scale.1);
        let speed = g.range(layout.speed.0, layout.speed.1);
        let duration = ch.clips.get(clip).map_or(0.0, |c| c.duration);
        // Marching columns step together; everyone else is somewhere in their cycle.
        let time_offset = if marching {
            0.0
        } else {
            g.next_f32() * duration
        };
        let walk_speed = if layout.walk && !spot.ring {
            matched_walk_speed(gaits.ground_speed(characters, ci, clip), speed, scale)
        } else {
            0.0
        };
        let tint = layout.tint.unwrap_or_else(|| {
            let t = TINTS[g.below(TINTS.len())];
            // A little per-person variation in brightness.
            let k = g.range(0.85, 1.1);
            [t[0] * k, t[1] * k, t[2] * k]
        });
        out.push(InstanceRecord {
            position: [spot.at.x, 0.0, spot.at.y],
            heading: spot.heading,
            scale,
            character: ci as u32,
            clip: clip as u32,
            time_offset,
            speed,
            walk_speed,
            _pad: [0.0; 2],
            tint: [tint[0], tint[1], tint[2], 1.0],
        });
    }
    Ok(())
}
