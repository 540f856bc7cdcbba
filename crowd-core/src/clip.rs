//! Animation clips as glTF defines them: per-joint TRS channels with key times and a sampler.

/// How a channel's value is interpolated between keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Interpolation {
    /// Hold each key's value until the next key.
    Step,
    /// Linear for translation and scale; shortest-path slerp for rotation.
    Linear,
    /// Hermite spline; each key stores in-tangent, value, out-tangent.
    CubicSpline,
}

/// Which part of a joint's local transform a channel drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ChannelTarget {
    /// `xyz` of the values.
    Translation,
    /// Quaternion `xyzw`.
    Rotation,
    /// `xyz` of the values.
    Scale,
}

/// One animated property of one joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// Joint index in the skeleton.
    pub joint: u32,
    /// The property.
    pub target: ChannelTarget,
    /// The sampler's interpolation.
    pub interpolation: Interpolation,
    /// Key times in seconds, strictly increasing (may start after 0).
    pub times: Vec<f32>,
    /// One value per key (`xyz` or `xyzw`), or three per key for [`Interpolation::CubicSpline`]
    /// (in-tangent, value, out-tangent).
    pub values: Vec<[f32; 4]>,
}

/// A named animation of a character.
#[derive(Clone, Debug, PartialEq)]
pub struct Clip {
    /// Name from the file, or `animation_N` (N its index in the file).
    pub name: String,
    /// The largest key time of any channel, in seconds.
    pub duration: f32,
    /// The channels; a joint without a channel keeps its rest transform.
    pub channels: Vec<Channel>,
    /// Whether playback repeats with period `duration` (glTF clips are played looping).
    pub looping: bool,
}

impl Clip {
    /// The largest number of keys of any channel.
    pub fn keys(&self) -> usize {
        self.channels
            .iter()
            .map(|c| c.times.len())
            .max()
            .unwrap_or(0)
    }

    /// The key rate of the densest channel (keys per second), 0 for a clip without keys.
    pub fn key_rate_hz(&self) -> f32 {
        self.channels
            .iter()
            .filter(|c| c.times.len() > 1)
            .map(|c| {
                let span = c.times[c.times.len() - 1] - c.times[0];
                if span > 0.0 {
                    (c.times.len() - 1) as f32 / span
                } else {
                    0.0
                }
            })
            .fold(0.0, f32::max)
    }
}
