//! `paper:N:ALPHA`: the budget formula of Dong and Peng (PAPER.md "LOD selection with a global
//! budget"),
//!
//! ```text
//! n_i = N * w_i^(1/alpha) / sum_k w_k^(1/alpha),   w_i = beta * (A_i / D_i) * P_i^beta,   beta = alpha - 1
//! ```
//!
//! with A_i the projected area in pixels of the instance's bounding sphere, D_i its distance (both with
//! the distance clamped to at least the radius, so a camera inside a sphere gives no infinity) and P_i
//! its character's triangle count. How it is computed here:
//!
//! 1. Each instance's share weight `q_i = w_i^(1/alpha)`, up to a factor common to all instances
//!    (which cancels in the ratio): `q_i = (A_i / D_i)^(1/alpha) * (P_i / P_max)^(beta/alpha)`, with
//!    P_max the largest triangle count in the pool, so nothing overflows for large alpha ([`weight`]).
//! 2. Clamping and the second pass: each share `lambda * q_i` is clamped to
//!    `[min_level_i, vertex_count_i]` and rounded down; `lambda` is the largest `f32` at which the sum
//!    of these fits in N (bisection over the bits of `lambda`). This is the fixed point of the paper's
//!    second pass, which hands what clamped instances leave to the others, repeated until no
//!    instance clamps (water filling); with nothing clamped it is the paper's `N / sum q`.
//! 3. Each share is rounded down to an offered level ([`super::levels::offered_at_most`]), never below
//!    the coarsest drawable level: every visible instance is drawn, so the frame uses at most
//!    `max(N, sum of the minima)`.
//! 4. The remainder `N - sum n_i` is handed out in instance order: each instance in turn goes up to its
//!    next offered level when the step fits in what is left, in passes until a pass raises none. So
//!    when demand exceeds N, less than the smallest remaining level step is left unspent.

use super::{largest_fitting, levels, Candidate, Exec, LodPolicy, PolicySpec, SelectInput, View};

/// An instance's share weight (see the module docs):
/// `D = max(distance, radius, near)`, `r_px = radius * projection_scale / D`, `A = pi * r_px^2`,
/// `q = (A / D)^(1/alpha) * tri_factor`, with `tri_factor = (P_i / P_max)^((alpha - 1) / alpha)`
/// precomputed per character. Zero for a zero radius.
#[inline]
pub fn weight(c: &Candidate, view: &View, alpha: f32, tri_factor: f32) -> f32 {
    let d = c.distance.max(c.radius).max(view.near);
    let r_px = c.radius * view.projection_scale / d;
    let area = std::f32::consts::PI * r_px * r_px;
    (area / d).powf(1.0 / alpha) * tri_factor
}

/// `(P_i / P_max)^((alpha - 1) / alpha)`, 0 for a character without triangles.
pub fn tri_factor(triangles: u32, max_triangles: u32, alpha: f32) -> f32 {
    if triangles == 0 || max_triangles == 0 {
        return 0.0;
    }
    (triangles as f32 / max_triangles as f32).powf((alpha - 1.0) / alpha)
}

/// `lambda * q` clamped to `[min, max]` and rounded down (a NaN share, from `inf * 0`, gives `min`).
#[inline]
pub fn share(lambda: f32, q: f32, min: u32, max: u32) -> u32 {
    let s = lambda * q;
    if s.is_nan() || s < min as f32 {
        min
    } else if s >= max as f32 {
        max
    } else {
        (s as u32).clamp(min, max)
    }
}

/// The budget-formula policy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paper {
    /// The budget N of the formula, vertices.
    pub n: u64,
    /// The exponent alpha (> 1).
    pub alpha: f32,
    /// A frame budget from `--budget`; the smaller of the two applies.
    pub budget: Option<u64>,
}

impl Paper {
    /// The budget the formula spreads: `min(N, budget)`.
    pub fn effective_budget(&self) -> u64 {
        self.budget.map_or(self.n, |b| b.min(self.n))
    }
}

impl LodPolicy for Paper {
    fn select(&self, input: &SelectInput<'_>, exec: &dyn Exec, out: &mut [u32]) {
        let n_budget = self.effective_budget();
        let alpha = self.alpha;
        let max_tris = input
            .chars
            .iter()
            .map(|c| c.triangle_count)
            .max()
            .unwrap_or(0);
        // Per-character factors: a handful of entries, once a frame.
        let factors: Vec<f32> = input
            .chars
            .iter()
            .map(|c| tri_factor(c.triangle_count, max_tris, alpha))
            .collect();
        // Step 1: q_i, kept in `out` as f32 bits until the levels overwrite them.
        exec.for_chunks(out, &|start, chunk| {
            let cands = &input.candidates[start..start + chunk.len()];
            for (o, c) in chunk.iter_mut().zip(cands) {
                *o = weight(c, &input.view, alpha, factors[c.character as usize]).to_bits();
            }
        });
        // Step 2: lambda.
        let q = &*out;
        let total_at = |lambda: f32| -> u64 {
            exec.sum(q.len(), &|r| {
                let start = r.start;
                q[r].iter()
                    .zip(&input.candidates[start..])
                    .map(|(&qb, c)| {
                        let lod = input.lod(c);
                        share(lambda, f32::from_bits(qb), lod.min_level, lod.vertex_count) as u64
                    })
                    .sum()
            })
        };
        let lambda = largest_fitting(0.0, f32::INFINITY, |l| l == 0.0 || total_at(l) <= n_budget);
        // Step 3: round down to offered levels.
        exec.for_chunks(out, &|start, chunk| {
            let cands = &input.candidates[start..start + chunk.len()];
            for (o, c) in chunk.iter_mut().zip(cands) {
                let lod = input.lod(c);
                let s = share(lambda, f32::from_bits(*o), lod.min_level, lod.vertex_count);
                *o = levels::offered_at_most(lod.level_up, s).max(lod.min_level);
            }
        });
        // Step 4: the remainder, in instance order.
        let used = super::total(exec, out);
        if used >= n_budget {
            return;
        }
        let mut left = n_budget - used;
        loop {
            let mut raised = false;
            for (o, c) in out.iter_mut().zip(input.candidates) {
                if let Some(next) = levels::next_offered(input.lod(c).level_up, *o) {
                    let step = (next - *o) as u64;
                    if step <= left {
                        *o = next;
                        left -= step;
                        raised = true;
                    }
                }
            }
            if !raised || left == 0 {
                break;
            }
        }
    }

    fn spec(&self) -> PolicySpec {
        PolicySpec::Paper {
            n: self.n,
            alpha: self.alpha,
        }
    }

    fn budget(&self) -> Option<u64> {
        self.budget
    }
}
