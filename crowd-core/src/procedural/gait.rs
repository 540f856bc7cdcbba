//! How fast a clip walks: the ground speed at which its planted feet do not slide, measured from the
//! clip itself so that the crowd can move an instance at the speed its legs show.

use crate::anim::pose::Poser;
use crate::anim::skin::{blend_matrices, skin_positions_lbs};
use crate::character::Character;
use crate::error::{CoreError, Result};

/// The ground motion of one looping clip.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gait {
    /// Seconds per cycle (the clip's duration).
    pub cycle_s: f32,
    /// Metres per second, along the character's facing (+Z of model space), at which the planted foot
    /// stays still on the ground when the clip plays at rate 1. About 0 for an idle.
    pub ground_speed: f32,
    /// Metres covered per cycle, `ground_speed * cycle_s` (two steps for a biped).
    pub stride_length: f32,
}

/// Samples per cycle of the measurement.
const SAMPLES: usize = 120;

/// Measures the gait of clip `clip` of `character` on its skinned mesh (linear blend skinning). At
/// each of 120 samples over the cycle the lowest vertex is the planted one, as long as it is within 1%
/// of the character's height of the lowest any vertex gets (so a run's flight does not count); the
/// median of its backward speed along -Z (over a quarter of a sample) is the ground speed. Any in-place clip of any character works, imported or generated.
pub fn gait(character: &Character, clip: usize) -> Result<Gait> {
    let c = character.clips.get(clip).ok_or_else(|| {
        CoreError::invalid(
            &character.name,
            format!("no clip {clip} (it has {})", character.clips.len()),
        )
    })?;
    let d = c.duration;
    let mesh = &character.mesh;
    let none = Gait {
        cycle_s: d.max(0.0),
        ground_speed: 0.0,
        stride_length: 0.0,
    };
    if d.is_nan() || d <= 0.0 || mesh.positions.is_empty() {
        return Ok(none);
    }
    let mut poser = Poser::new(&character.skeleton);
    let dt = d / SAMPLES as f32;
    let (mut mats, mut pos) = (Vec::new(), Vec::new());
    let skin_one = |mats: &[glam::Mat4], v: usize| {
        blend_matrices(mats, mesh.joints[v].map(u32::from), mesh.weights[v])
            .transform_point3(mesh.positions[v])
    };
    // (time, lowest vertex, its position)
    let mut lowest = Vec::with_capacity(SAMPLES);
    for i in 0..SAMPLES {
        let t = i as f32 * dt;
        poser.skinning_at_clip_time(Some(c), t, &mut mats);
        skin_positions_lbs(mesh, &mats, &mut pos);
        let Some((v, p)) = pos
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.y.total_cmp(&b.1.y))
        else {
            return Ok(none);
        };
        lowest.push((t, v, *p));
    }
    let floor = lowest.iter().map(|l| l.2.y).fold(f32::INFINITY, f32::min);
    let tol = 0.01 * character.height();
    let step = 0.25 * dt;
    let mut speeds = Vec::with_capacity(SAMPLES);
    for &(t, v, p) in &lowest {
        if p.y > floor + tol {
            continue;
        }
        poser.skinning_at_clip_time(Some(c), t + step, &mut mats);
        speeds.push(-(skin_one(&mats, v).z - p.z) / step);
    }
    // The median: a foot leaving or reaching the ground near the floor does not pull it.
    speeds.sort_by(f32::total_cmp);
    let ground_speed = match speeds.len() {
        0 => 0.0,
        n if n % 2 == 1 => speeds[n / 2],
        n => 0.5 * (speeds[n / 2 - 1] + speeds[n / 2]),
    };
    Ok(Gait {
        cycle_s: d,
        ground_speed,
        stride_length: ground_speed * d,
    })
}

/// The gait of the clip called `name`, if the character has one.
pub fn gait_of(character: &Character, name: &str) -> Option<Gait> {
    character
        .clip_index(name)
        .and_then(|i| gait(character, i).ok())
}
