//! LOD selection (DESIGN.md "One frame", step 3): how many vertices each visible instance gets.
//!
//! Every policy implements [`LodPolicy`] and writes one level per visible instance. A level is always
//! an offered one (from the character's `level_up` table) and never below the character's coarsest
//! drawable level ([`CharLod::min_level`]): every visible instance is drawn with something. The
//! command-line form (`screen:PIXELS`, `paper:N:ALPHA`, `fixed:RATIO`, `full`) parses into a
//! [`PolicySpec`], which builds the policy with an optional frame vertex budget.
//!
//! crowd-core knows no thread pool, so policies run their per-instance loops through an [`Exec`] that
//! the backend supplies (crowd-cpu's uses rayon; [`Sequential`] is the plain loop). Every reduction is
//! an integer sum, so the result does not depend on how the work is split. The per-instance maths are
//! plain public functions ([`levels`], [`screen::error_threshold`], [`paper::weight`]) for the GPU
//! backend to mirror.

pub mod fixed;
pub mod levels;
pub mod paper;
pub mod screen;
pub mod search;
pub mod spec;

pub use search::{ErrorSearch, SearchParts};
pub use spec::{PolicyParseError, PolicySpec};

use crate::pool::CharacterPool;
use bytemuck::{Pod, Zeroable};
use std::ops::Range;

/// A visible instance as the policies see it (20 bytes): what culling learnt about it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Candidate {
    /// Instance index in the scene.
    pub id: u32,
    /// Character index in the pool.
    pub character: u32,
    /// Distance from the eye to the centre of the instance's bounding sphere (`length(centre)`,
    /// camera-relative).
    pub distance: f32,
    /// Radius of the bounding sphere, world units (clip bounds times instance scale).
    pub radius: f32,
    /// Instance scale (object-space errors are multiplied by it).
    pub scale: f32,
}

/// What the policies need of the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// `height / (2 tan(fov_y / 2))`: pixels per world unit at distance 1
    /// (`Camera::projection_scale`).
    pub projection_scale: f32,
    /// Near plane distance: the smallest distance used for projecting (a camera inside a bounding
    /// sphere then asks for the most detail, not for an infinity).
    pub near: f32,
}

/// Runs a policy's per-instance loops: the backend's choice of threads.
pub trait Exec: Sync {
    /// Calls `f(start, chunk)` on disjoint chunks that cover `out`, `start` being the index of the
    /// chunk's first element.
    fn for_chunks(&self, out: &mut [u32], f: &(dyn Fn(usize, &mut [u32]) + Sync));
    /// The sum of `f(range)` over disjoint ranges that cover `0..n`.
    fn sum(&self, n: usize, f: &(dyn Fn(Range<usize>) -> u64 + Sync)) -> u64;
}

/// The plain single-threaded [`Exec`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl Exec for Sequential {
    fn for_chunks(&self, out: &mut [u32], f: &(dyn Fn(usize, &mut [u32]) + Sync)) {
        f(0, out)
    }
    fn sum(&self, n: usize, f: &(dyn Fn(Range<usize>) -> u64 + Sync)) -> u64 {
        f(0..n)
    }
}

/// One character's LOD tables as the policies read them.
#[derive(Clone, Copy, Debug)]
pub struct CharLod<'a> {
    /// `tri_count[n]`, `vertex_count + 1` entries.
    pub tri_count: &'a [u32],
    /// `error[n]`, object-space bound of level `level_up[n]`, non-increasing.
    pub error: &'a [f32],
    /// `level_up[n]`: the smallest offered level >= n.
    pub level_up: &'a [u32],
    /// Vertices at full detail.
    pub vertex_count: u32,
    /// Triangles at full detail (the paper's P_i).
    pub triangle_count: u32,
    /// The coarsest offered level that has a triangle (see [`levels::min_level`]).
    pub min_level: u32,
}

/// Everything a policy reads: the pool's LOD tables, the view and the visible instances.
#[derive(Clone, Debug)]
pub struct SelectInput<'a> {
    /// One entry per pool character.
    pub chars: Vec<CharLod<'a>>,
    /// The camera.
    pub view: View,
    /// Visible instances in instance order.
    pub candidates: &'a [Candidate],
    /// Per character, its error table prepared for [`ErrorSearch::level`] (built by [`Self::new`]
    /// from `chars`; see [`Self::searches`]).
    search: Vec<ErrorSearch>,
}

impl<'a> SelectInput<'a> {
    /// Reads the tables of every character of `pool`.
    pub fn new(pool: &'a CharacterPool, view: View, candidates: &'a [Candidate]) -> Self {
        let chars = (0..pool.characters.len())
            .map(|i| {
                let (tri_count, error, level_up) = pool.lod_tables_of(i);
                let r = &pool.characters[i];
                CharLod {
                    tri_count,
                    error,
                    level_up,
                    vertex_count: r.vertex_count,
                    triangle_count: r.triangle_count,
                    min_level: levels::min_level(tri_count, level_up),
                }
            })
            .collect::<Vec<CharLod<'a>>>();
        let search = chars
            .iter()
            .map(|c| ErrorSearch::new(c.error, c.level_up))
            .collect();
        SelectInput {
            chars,
            view,
            candidates,
            search,
        }
    }

    /// The prepared error tables, one per character, when they were made from the current `chars`
    /// (`None` if an `error` or `level_up` of `chars` was replaced since [`Self::new`]: callers
    /// then use [`levels::level_for_error`]).
    pub fn searches(&self) -> Option<&[ErrorSearch]> {
        (self.search.len() == self.chars.len()
            && self
                .search
                .iter()
                .zip(&self.chars)
                .all(|(s, c)| s.is_for(c.error, c.level_up)))
        .then_some(&self.search[..])
    }

    /// The tables of candidate `c`'s character.
    #[inline]
    pub fn lod(&self, c: &Candidate) -> &CharLod<'a> {
        &self.chars[c.character as usize]
    }

    /// Sum of the minimum levels of all candidates: the least any policy can draw.
    pub fn min_total(&self, exec: &dyn Exec) -> u64 {
        exec.sum(self.candidates.len(), &|r| {
            self.candidates[r]
                .iter()
                .map(|c| self.lod(c).min_level as u64)
                .sum()
        })
    }
}

/// A LOD policy: one level (vertex count) per visible instance.
pub trait LodPolicy: Send + Sync + std::fmt::Debug {
    /// Writes the level of `input.candidates[i]` into `out[i]` (`out.len()` equals the number of
    /// candidates). Every level is offered by its character and at least its `min_level`.
    fn select(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32]);

    /// The policy's command-line form.
    fn spec(&self) -> PolicySpec;

    /// The frame vertex budget, if any.
    fn budget(&self) -> Option<u64>;

    /// The rule of a policy that decides each instance alone (`screen`, `fixed`, `full`), for a
    /// backend that selects while culling: [`PerInstance::level`] gives, for every candidate,
    /// the level that [`Self::select`] would write when the frame's total stays within
    /// [`Self::budget`] (past it, `select` must run). `None` (the default) for policies that
    /// need every candidate first (`paper`).
    fn per_instance(&self) -> Option<PerInstance> {
        None
    }
}

/// A per-instance selection rule (see [`LodPolicy::per_instance`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PerInstance {
    /// `screen`: [`screen::level_searched`] (or [`screen::level`]) at this threshold.
    Screen {
        /// Largest projected error, pixels.
        pixels: f32,
    },
    /// `fixed` and `full`: one level per character, whatever the instance ([`fixed::level`]
    /// at `ratio`, or the full mesh for `full`).
    Fixed {
        /// Fraction of each character's triangles.
        ratio: f32,
        /// The `full` policy: every character's `vertex_count`.
        full: bool,
    },
}

impl PerInstance {
    /// Per character, the level of every candidate of that character when the rule ignores the
    /// instance (`Fixed`), written into `out` (resized); `false`, leaving `out` empty, for
    /// `Screen`, whose level depends on the candidate.
    pub fn character_levels(&self, input: &SelectInput<'_>, out: &mut Vec<u32>) -> bool {
        out.clear();
        let PerInstance::Fixed { ratio, full } = *self else {
            return false;
        };
        out.extend((0..input.chars.len()).map(|ch| {
            // The same functions as `Fixed::select`, on a candidate of that character (the
            // level reads nothing else of it).
            let c = Candidate {
                character: ch as u32,
                ..Candidate::default()
            };
            if full && ratio >= 1.0 {
                input.chars[ch].vertex_count
            } else {
                fixed::level(input, &c, ratio)
            }
        }));
        true
    }

    /// The level of candidate `c` under this rule, as the policy's `select` gives it (`search`:
    /// [`SelectInput::searches`] of `input`). For `Fixed`, prefer [`Self::character_levels`].
    #[inline(always)]
    pub fn level(
        &self,
        input: &SelectInput<'_>,
        search: Option<&[ErrorSearch]>,
        c: &Candidate,
    ) -> u32 {
        match *self {
            PerInstance::Screen { pixels } => match search {
                Some(s) => screen::level_searched(input, s, c, pixels),
                None => screen::level(input, c, pixels),
            },
            PerInstance::Fixed { ratio, full } => {
                if full && ratio >= 1.0 {
                    input.lod(c).vertex_count
                } else {
                    fixed::level(input, c, ratio)
                }
            }
        }
    }
}

/// The sum of `out` (a frame's vertices).
pub fn total(exec: &dyn Exec, out: &[u32]) -> u64 {
    exec.sum(out.len(), &|r| out[r].iter().map(|&n| n as u64).sum())
}

/// Bisection over the bit patterns of non-negative `f32`s (which order as the values do): the
/// smallest `x` in `[lo, hi]` with `fits(x)`, given that `fits` is monotone (false then true) and
/// `fits(hi)` holds. Exact: at most 32 steps, no tolerance to choose.
pub fn smallest_fitting(lo: f32, hi: f32, fits: impl Fn(f32) -> bool) -> f32 {
    let (mut a, mut b) = (lo.to_bits(), hi.to_bits());
    if fits(lo) {
        return lo;
    }
    // Invariant: !fits(a), fits(b).
    while b - a > 1 {
        let m = a + (b - a) / 2;
        if fits(f32::from_bits(m)) {
            b = m;
        } else {
            a = m;
        }
    }
    f32::from_bits(b)
}

/// As [`smallest_fitting`] but the largest `x` in `[lo, hi]` with `fits(x)`, `fits` monotone (true
/// then false) and `fits(lo)` holding.
pub fn largest_fitting(lo: f32, hi: f32, fits: impl Fn(f32) -> bool) -> f32 {
    let (mut a, mut b) = (lo.to_bits(), hi.to_bits());
    if fits(hi) {
        return hi;
    }
    // Invariant: fits(a), !fits(b).
    while b - a > 1 {
        let m = a + (b - a) / 2;
        if fits(f32::from_bits(m)) {
            a = m;
        } else {
            b = m;
        }
    }
    f32::from_bits(a)
}
