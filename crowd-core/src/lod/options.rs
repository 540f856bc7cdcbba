//! What the builder is asked to do, and what it reports back.

use glam::Vec3;

/// Which [`super::cost::CollapseCost`] orders the collapses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CostKind {
    /// Garland-Heckbert quadric error metric (the default).
    #[default]
    Quadric,
    /// Melax 1998, the paper's citation.
    Melax,
    /// Quadrics summed over the bind pose and the poses in [`LodOptions::poses`].
    Pose,
}

impl CostKind {
    /// The CLI name: `qem`, `melax` or `pose`.
    pub fn name(self) -> &'static str {
        match self {
            CostKind::Quadric => "qem",
            CostKind::Melax => "melax",
            CostKind::Pose => "pose",
        }
    }

    /// Parses a CLI name (see [`CostKind::name`]).
    pub fn parse(s: &str) -> Option<CostKind> {
        match s {
            "qem" | "quadric" => Some(CostKind::Quadric),
            "melax" => Some(CostKind::Melax),
            "pose" => Some(CostKind::Pose),
            _ => None,
        }
    }
}

/// How the builder schedules its collapses (see [`LodOptions::schedule`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Schedule {
    /// The cheapest legal collapse at every step, from a heap (`builder::order`; the default).
    #[default]
    Greedy,
    /// meshoptimizer's passes (`builder::passes`): each pass ranks one collapse per edge,
    /// performs them in that order with both ends of each locked for the pass, and stops at an
    /// error goal; a research option, to compare the two schedules under the same constraints.
    Passes(PassOptions),
}

/// The parameters of [`Schedule::Passes`] (the defaults are meshoptimizer's, with the coarsest
/// level as the target).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassOptions {
    /// Each pass aims at this fraction of its starting triangles (0.5: half), or, at 0, at none
    /// (the coarsest level, as meshoptimizer asked for the coarsest level aims).
    pub keep: f32,
    /// Sort the candidates by meshoptimizer's 12 bits of the error (8 of exponent, 4 of
    /// mantissa: errors within about 6% tie and keep their edge order) instead of exactly.
    pub coarse_sort: bool,
    /// A pass stops at a candidate whose error is over this times the error of the candidate at
    /// the pass's edge goal (and over the largest error so far), once it has removed a sixth of
    /// its triangle goal (meshoptimizer: 1.5).
    pub goal_factor: f32,
    /// The passes aim at this many triangles (as meshoptimizer asked for one level would) until
    /// they have reached it, then at the coarsest level; 0 (the default): the coarsest from the
    /// start. For comparing one level with meshoptimizer's result at the same target.
    pub aim: u32,
}

impl Default for PassOptions {
    fn default() -> Self {
        PassOptions {
            keep: 0.0,
            coarse_sort: true,
            goal_factor: 1.5,
            aim: 0,
        }
    }
}

impl Schedule {
    /// The CLI name: `greedy` or `passes`.
    pub fn name(self) -> &'static str {
        match self {
            Schedule::Greedy => "greedy",
            Schedule::Passes(_) => "passes",
        }
    }

    /// Parses a CLI name (see [`Schedule::name`]; `passes` with the default [`PassOptions`]).
    pub fn parse(s: &str) -> Option<Schedule> {
        match s {
            "greedy" => Some(Schedule::Greedy),
            "passes" => Some(Schedule::Passes(PassOptions::default())),
            _ => None,
        }
    }
}

/// Options of [`super::build`].
#[derive(Clone, Debug, PartialEq)]
pub struct LodOptions {
    /// The collapse cost.
    pub cost: CostKind,
    /// A point does not collapse onto one whose skin weights differ by more than this (half the L1
    /// distance of the joint-weight maps: 0 same weights, 1 no joint in common) while other collapses
    /// remain.
    pub weight_threshold: f32,
    /// A collapse that leaves a seam (a copy of a point moves onto a copy of its target with other
    /// UVs or normals) costs more (plus the cost of a deviation of a quarter of the mean edge), so
    /// seams wait for the cheap clean collapses. Off, or for a flat-shaded mesh (a triangle
    /// soup, where every point is a seam): seams are ignored by the order. Either way they never
    /// crack.
    pub keep_seams: bool,
    /// Skinned poses, each with one position per source vertex: the stored bound is taken over the
    /// bind pose and all of them, and the `pose` cost sums quadrics over them.
    pub poses: Vec<Vec<Vec3>>,
    /// The schedule of the collapses: the greedy heap (default) or meshoptimizer's passes.
    pub schedule: Schedule,
}

impl Default for LodOptions {
    fn default() -> Self {
        LodOptions {
            cost: CostKind::Quadric,
            weight_threshold: 0.8,
            keep_seams: true,
            poses: Vec::new(),
            schedule: Schedule::Greedy,
        }
    }
}

/// Why the coarsest level is not coarser: the welded points left, by what stopped each.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StopReasons {
    /// Points that never move (non-manifold edge, bow-tie, more than two border edges).
    pub locked: usize,
    /// Border points with no legal collapse along their border.
    pub border: usize,
    /// Collapses rejected because they would change the topology (link condition) or leave two
    /// faces on one triangle of positions.
    pub topology: usize,
    /// Collapses rejected because a triangle would flip.
    pub flip: usize,
    /// Collapses rejected because a copy of the point has no copy of the target with its material.
    pub material: usize,
    /// Collapses rejected because they would remove the last face of a component.
    pub last_face: usize,
}

impl std::fmt::Display for StopReasons {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts = [
            (self.locked, "locked (non-manifold or bow-tie)"),
            (self.border, "border points with no border collapse"),
            (self.topology, "topology (link condition, coincident faces)"),
            (self.flip, "would flip a triangle"),
            (self.material, "material boundary"),
            (self.last_face, "last face of a component"),
        ];
        let s: Vec<String> = parts
            .iter()
            .filter(|(n, _)| *n > 0)
            .map(|(n, what)| format!("{n} {what}"))
            .collect();
        if s.is_empty() {
            write!(f, "nothing left to collapse")
        } else {
            write!(f, "{}", s.join(", "))
        }
    }
}

/// What [`super::build_with_report`] did besides the [`super::LodMesh`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LodReport {
    /// Triangles dropped before simplification because two corners are one surface point.
    pub dropped_triangles: usize,
    /// Vertices no triangle uses (they go last and are removed first).
    pub unused_vertices: usize,
    /// Collapse steps (one welded point each).
    pub steps: usize,
    /// Collapses made while the skin-weight limit was broken (no other collapse remained).
    pub weight_limit_broken: usize,
    /// Collapses that left a seam (UVs or normals no longer continuous across it).
    pub seam_breaks: usize,
    /// Vertices and triangles of the coarsest level.
    pub coarsest: (u32, u32),
    /// Why the coarsest level stops there.
    pub stop: StopReasons,
    /// Milliseconds spent ordering the collapses.
    pub order_ms: f64,
    /// Milliseconds spent tracking the error bound.
    pub bound_ms: f64,
}
