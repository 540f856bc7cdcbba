//! `screen:PIXELS`: the fewest vertices whose stored error bound projects to at most `PIXELS` on
//! screen (METHODS.md "LOD selection"). With a budget, the threshold is raised uniformly (one new
//! threshold for every instance) to the smallest value at which the frame fits.

use super::{
    levels, smallest_fitting, total, Candidate, ErrorSearch, Exec, LodPolicy, PolicySpec,
    SelectInput, View,
};

/// The distance used for projecting: to the nearest point of the bounding sphere,
/// `max(distance - radius, near)`, so that the bound stays conservative and a camera inside the
/// sphere asks for full detail rather than dividing by zero.
#[inline]
pub fn near_distance(c: &Candidate, view: &View) -> f32 {
    (c.distance - c.radius).max(view.near)
}

/// The largest object-space error that projects to at most `pixels`:
/// `(pixels * near_distance) / (projection_scale * scale)`.
#[inline]
pub fn error_threshold(pixels: f32, c: &Candidate, view: &View) -> f32 {
    (pixels * near_distance(c, view)) / (view.projection_scale * c.scale)
}

/// The on-screen size in pixels of an object-space error `e` of candidate `c`:
/// `e * scale * projection_scale / near_distance`.
#[inline]
pub fn projected_error(e: f32, c: &Candidate, view: &View) -> f32 {
    e * c.scale * view.projection_scale / near_distance(c, view)
}

/// The level of one candidate at threshold `pixels`: [`levels::level_for_error`] of
/// [`error_threshold`], raised to the character's `min_level`.
#[inline]
pub fn level(input: &SelectInput<'_>, c: &Candidate, pixels: f32) -> u32 {
    let lod = input.lod(c);
    let e = error_threshold(pixels, c, &input.view);
    levels::level_for_error(lod.error, lod.level_up, e).max(lod.min_level)
}

/// [`level`] through the prepared tables of [`SelectInput::searches`] (the same result, found
/// without a binary search; see [`ErrorSearch`]).
#[inline(always)]
pub fn level_searched(
    input: &SelectInput<'_>,
    search: &[ErrorSearch],
    c: &Candidate,
    pixels: f32,
) -> u32 {
    let lod = input.lod(c);
    let e = error_threshold(pixels, c, &input.view);
    search[c.character as usize]
        .level(lod.error, lod.level_up, e)
        .max(lod.min_level)
}

/// The screen-space error policy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Screen {
    /// Largest projected error allowed, pixels (>= 0).
    pub pixels: f32,
    /// Frame vertex budget.
    pub budget: Option<u64>,
}

impl Screen {
    fn fill(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32], pixels: f32) {
        exec.for_chunks(out, &|start, chunk| {
            let cands = &input.candidates[start..start + chunk.len()];
            let pairs = chunk.iter_mut().zip(cands);
            match input.searches() {
                Some(s) => pairs.for_each(|(o, c)| *o = level_searched(input, s, c, pixels)),
                None => pairs.for_each(|(o, c)| *o = level(input, c, pixels)),
            }
        });
    }

    /// The frame's vertices at threshold `pixels`.
    pub fn total_at(&self, input: &SelectInput<'_>, exec: &dyn Exec, pixels: f32) -> u64 {
        exec.sum(input.candidates.len(), &|r| {
            let cands = input.candidates[r].iter();
            match input.searches() {
                Some(s) => cands
                    .map(|c| level_searched(input, s, c, pixels) as u64)
                    .sum(),
                None => cands.map(|c| level(input, c, pixels) as u64).sum(),
            }
        })
    }

    /// The threshold actually used: `pixels`, or with a budget that the frame exceeds, the smallest
    /// `f32` at or above it at which the frame fits (+infinity, every instance at its minimum, when
    /// none does).
    pub fn effective_pixels(&self, input: &SelectInput<'_>, exec: &dyn Exec) -> f32 {
        match self.budget {
            None => self.pixels,
            Some(b) => smallest_fitting(self.pixels, f32::INFINITY, |p| {
                self.total_at(input, exec, p) <= b || p == f32::INFINITY
            }),
        }
    }
}

impl LodPolicy for Screen {
    fn select(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32]) {
        self.fill(input, exec, out, self.pixels);
        if let Some(b) = self.budget {
            if total(exec, out) > b {
                let p = self.effective_pixels(input, exec);
                self.fill(input, exec, out, p);
            }
        }
    }

    fn spec(&self) -> PolicySpec {
        PolicySpec::Screen {
            pixels: self.pixels,
        }
    }

    fn budget(&self) -> Option<u64> {
        self.budget
    }

    fn per_instance(&self) -> Option<super::PerInstance> {
        Some(super::PerInstance::Screen {
            pixels: self.pixels,
        })
    }
}
