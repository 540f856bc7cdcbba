//! `fixed:RATIO` (that fraction of each character's triangles) and `full`. With a budget the ratio is
//! lowered uniformly to the largest value at which the frame fits.

use super::{largest_fitting, levels, total, Candidate, Exec, LodPolicy, PolicySpec, SelectInput};

/// The level of one candidate at `ratio`: the fewest vertices with at least
/// `ceil(ratio * triangle_count)` triangles, raised to `min_level`.
#[inline]
pub fn level(input: &SelectInput<'_>, c: &Candidate, ratio: f32) -> u32 {
    let lod = input.lod(c);
    let t = (ratio * lod.triangle_count as f32).ceil();
    let t = if t >= lod.triangle_count as f32 {
        lod.triangle_count
    } else {
        t.max(0.0) as u32
    };
    levels::level_for_triangles(lod.tri_count, lod.level_up, t).max(lod.min_level)
}

/// A fixed fraction of every character's triangles (`full` is ratio 1 shown as `full`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed {
    /// Fraction of the triangles, in [0, 1].
    pub ratio: f32,
    /// Whether this is the `full` policy (ratio 1; without a budget every instance is drawn whole).
    pub full: bool,
    /// Frame vertex budget.
    pub budget: Option<u64>,
}

impl Fixed {
    fn fill(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32], ratio: f32) {
        let full = self.full && ratio >= 1.0;
        exec.for_chunks(out, &|start, chunk| {
            let cands = &input.candidates[start..start + chunk.len()];
            for (o, c) in chunk.iter_mut().zip(cands) {
                *o = if full {
                    input.lod(c).vertex_count
                } else {
                    level(input, c, ratio)
                };
            }
        });
    }

    fn total_at(&self, input: &SelectInput<'_>, exec: &dyn Exec, ratio: f32) -> u64 {
        exec.sum(input.candidates.len(), &|r| {
            input.candidates[r]
                .iter()
                .map(|c| level(input, c, ratio) as u64)
                .sum()
        })
    }
}

impl LodPolicy for Fixed {
    fn select(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32]) {
        self.fill(input, exec, out, self.ratio);
        if let Some(b) = self.budget {
            if total(exec, out) > b {
                let r = largest_fitting(0.0, self.ratio, |r| {
                    r == 0.0 || self.total_at(input, exec, r) <= b
                });
                self.fill(input, exec, out, r);
            }
        }
    }

    fn spec(&self) -> PolicySpec {
        if self.full {
            PolicySpec::Full
        } else {
            PolicySpec::Fixed { ratio: self.ratio }
        }
    }

    fn budget(&self) -> Option<u64> {
        self.budget
    }

    fn per_instance(&self) -> Option<super::PerInstance> {
        Some(super::PerInstance::Fixed {
            ratio: self.ratio,
            full: self.full,
        })
    }
}
