//! Collapse costs behind one trait, so that research can add more (issue 3, item 2): Garland-Heckbert
//! quadrics (the default), Melax 1998 (the paper's citation) and a deformation-sensitive cost that sums
//! quadrics over skinned poses (Mohr and Gleicher 2003).

use super::topology::{Live, Welded};
use glam::{DVec3, Vec3};

/// Weight of the plane through a border edge, perpendicular to its face (Garland and Heckbert): large
/// so that borders keep their shape while they slide.
const BORDER_WEIGHT: f64 = 10.0;

/// A cost for moving welded point `u` onto its neighbour `v`. Lower collapses first; only the order
/// matters (the stored error comes from [`super::bound`], not from the cost).
pub trait CollapseCost {
    /// The cost of collapsing `u` onto `v` in the current mesh.
    fn cost(&self, mesh: &Live, u: u32, v: u32) -> f64;
    /// The costs of collapsing `u` onto each of `vs`, appended to `out` (one call per evaluation
    /// instead of one per candidate; the same values as [`CollapseCost::cost`]).
    fn costs(&self, mesh: &Live, u: u32, vs: &[u32], out: &mut Vec<f64>) {
        out.extend(vs.iter().map(|&v| self.cost(mesh, u, v)));
    }
    /// Called once `u` has been collapsed onto `v` (the faces of `mesh` already updated).
    fn collapsed(&mut self, mesh: &Live, u: u32, v: u32);
    /// True when the cost of `a -> b` changes only when `a` or `b` takes part in a collapse (not when
    /// their fans change shape): the builder may then re-check a neighbour's best collapse lazily.
    fn pairwise(&self) -> bool {
        false
    }
}

/// A symmetric 4x4 quadric `p^T A p + 2 b.p + c` in double precision.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quadric {
    a: [f64; 6],
    b: [f64; 3],
    c: f64,
    /// Total weight (area) of the planes summed in.
    w: f64,
}

impl Quadric {
    /// The squared distance to the plane `n.p + d = 0` (n unit), times `weight`.
    pub fn plane(n: DVec3, d: f64, weight: f64) -> Quadric {
        let w = weight;
        Quadric {
            a: [
                w * n.x * n.x,
                w * n.x * n.y,
                w * n.x * n.z,
                w * n.y * n.y,
                w * n.y * n.z,
                w * n.z * n.z,
            ],
            b: [w * n.x * d, w * n.y * d, w * n.z * d],
            c: w * d * d,
            w,
        }
    }

    /// Adds `o`.
    pub fn add(&mut self, o: &Quadric) {
        for k in 0..6 {
            self.a[k] += o.a[k];
        }
        for k in 0..3 {
            self.b[k] += o.b[k];
        }
        self.c += o.c;
        self.w += o.w;
    }

    /// The weighted mean squared distance at `p`: [`Quadric::eval`] over the total weight, so that
    /// the cost is a distance (squared) and not a distance times an area (meshoptimizer does the same).
    pub fn mean(&self, p: Vec3) -> f64 {
        if self.w > 0.0 {
            self.eval(p) / self.w
        } else {
            0.0
        }
    }

    /// The quadric's value at `p` (clamped at 0 against rounding).
    pub fn eval(&self, p: Vec3) -> f64 {
        let p = p.as_dvec3();
        let a = &self.a;
        let v = a[0] * p.x * p.x
            + a[3] * p.y * p.y
            + a[5] * p.z * p.z
            + 2.0 * (a[1] * p.x * p.y + a[2] * p.x * p.z + a[4] * p.y * p.z)
            + 2.0 * (self.b[0] * p.x + self.b[1] * p.y + self.b[2] * p.z)
            + self.c;
        v.max(0.0)
    }
}

/// Per-group quadrics of the faces and border edges of `w` at `positions`, weighted as meshoptimizer
/// weights them: each face's plane by the square root of its area (so that the averaged error scales
/// linearly with size; area weights let big flat faces drown the small faces of a crease, and cost the
/// bunny 1.3 to 1.7 times meshoptimizer's measured error at 25% and 10% of its triangles), each border
/// edge's perpendicular plane by [`BORDER_WEIGHT`] times its length.
pub fn group_quadrics(w: &Welded, positions: &[Vec3]) -> Vec<Quadric> {
    let mut q = vec![Quadric::default(); w.group_count()];
    for face in &w.faces {
        let p = face.map(|g| positions[g as usize].as_dvec3());
        let n2 = (p[1] - p[0]).cross(p[2] - p[0]);
        let len = n2.length();
        if len > 0.0 {
            let n = n2 / len;
            let plane = Quadric::plane(n, -n.dot(p[0]), len.sqrt());
            for &g in face {
                q[g as usize].add(&plane);
            }
        }
    }
    // Border edges in face order, so that the sums, and so the order of the collapses, are the same
    // at every run.
    let border = w
        .faces
        .iter()
        .enumerate()
        .flat_map(|(f, face)| (0..3).map(move |k| (f as u32, face[k], face[(k + 1) % 3])));
    for (f, a, b) in border {
        if w.kinds[a as usize] == super::topology::VertexKind::Manifold {
            // Every edge of a manifold point has two faces.
            continue;
        }
        // A border edge has one face: the faces around `a` holding `b` (a short list; an edge map
        // was a tenth of the order's set-up).
        let on_edge = w
            .group_faces
            .row(a)
            .iter()
            .filter(|&&g| w.faces[g as usize].contains(&b))
            .count();
        if on_edge != 1 {
            continue;
        }
        let face = w.faces[f as usize];
        let p = face.map(|g| positions[g as usize].as_dvec3());
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        let (pa, pb) = (
            positions[a as usize].as_dvec3(),
            positions[b as usize].as_dvec3(),
        );
        let e = pb - pa;
        let side = e.cross(n);
        let len = side.length();
        if len > 0.0 {
            let s = side / len;
            let mut plane = Quadric::plane(s, -s.dot(pa), BORDER_WEIGHT * e.length());
            // The face's own plane, as heavy, so that the border point also stays on the surface
            // when it slides (added to the error, not to the weight that averages it).
            let nl = n.length();
            if nl > 0.0 {
                let nn = n / nl;
                let mut face = Quadric::plane(nn, -nn.dot(pa), BORDER_WEIGHT * nl.sqrt());
                face.w = 0.0;
                plane.add(&face);
            }
            q[a as usize].add(&plane);
            q[b as usize].add(&plane);
        }
    }
    q
}

/// Garland and Heckbert's quadric error, as meshoptimizer evaluates it: `Q_u(v)` over the area of the
/// planes in `Q_u`, then `Q_v += Q_u`.
pub struct QuadricCost {
    quadrics: Vec<Quadric>,
}

impl QuadricCost {
    /// Quadrics of `w` at its bind positions.
    pub fn new(w: &Welded) -> Self {
        QuadricCost {
            quadrics: group_quadrics(w, &w.positions),
        }
    }
}

impl CollapseCost for QuadricCost {
    fn cost(&self, mesh: &Live, u: u32, v: u32) -> f64 {
        let p = mesh.positions[v as usize];
        // u's accumulated planes at v (meshoptimizer's choice; adding v's own accumulated error made
        // the measured Hausdorff distance worse on spot.obj).
        self.quadrics[u as usize].mean(p)
    }

    fn costs(&self, mesh: &Live, u: u32, vs: &[u32], out: &mut Vec<f64>) {
        let q = &self.quadrics[u as usize];
        out.extend(vs.iter().map(|&v| q.mean(mesh.positions[v as usize])));
    }

    fn collapsed(&mut self, _mesh: &Live, u: u32, v: u32) {
        let qu = self.quadrics[u as usize];
        self.quadrics[v as usize].add(&qu);
    }

    fn pairwise(&self) -> bool {
        true
    }
}

/// Melax 1998: `|v - u| * max over faces f at u of (min over faces s on edge uv of (1 - n_f.n_s) / 2)`,
/// with the same curvature term over border edges for a border point (so that a flat sheet's border
/// does not slide for free).
pub struct MelaxCost;

impl CollapseCost for MelaxCost {
    fn cost(&self, mesh: &Live, u: u32, v: u32) -> f64 {
        let pu = mesh.positions[u as usize];
        let pv = mesh.positions[v as usize];
        let len = (pv - pu).length() as f64;
        let unit = |f: u32| mesh.face_normal(f).normalize_or_zero();
        let sides: Vec<Vec3> = mesh
            .faces_of(u)
            .filter(|&f| mesh.faces[f as usize].contains(&v))
            .map(unit)
            .collect();
        let mut curvature = 0.0f64;
        for f in mesh.faces_of(u) {
            let nf = unit(f);
            let m = sides
                .iter()
                .map(|ns| (1.0 - nf.dot(*ns) as f64) * 0.5)
                .fold(f64::MAX, f64::min);
            if m < f64::MAX {
                curvature = curvature.max(m);
            }
        }
        if sides.len() == 1 {
            // Border edge: how much the border bends at u.
            let dir = (pv - pu).normalize_or_zero();
            for f in mesh.faces_of(u) {
                for &c in &mesh.faces[f as usize] {
                    if c != u && c != v {
                        let other = (pu - mesh.positions[c as usize]).normalize_or_zero();
                        curvature = curvature.max((1.0 - dir.dot(other) as f64) * 0.25);
                    }
                }
            }
        }
        // A tiny distance term breaks the ties of flat regions toward short edges.
        len * curvature + 1e-6 * len
    }

    fn collapsed(&mut self, _mesh: &Live, _u: u32, _v: u32) {}
}

/// Deformation-sensitive cost (Mohr and Gleicher 2003): the quadric error summed over poses, each pose's
/// quadrics built from and evaluated at that pose's positions. Pose 0 is the bind pose.
pub struct PoseCost {
    /// `poses[p][g]`: position of group g in pose p.
    poses: Vec<Vec<Vec3>>,
    /// `quadrics[p][g]`.
    quadrics: Vec<Vec<Quadric>>,
}

impl PoseCost {
    /// Quadrics of `w` in its bind pose and in every pose of `poses` (per-group positions).
    pub fn new(w: &Welded, poses: &[Vec<Vec3>]) -> Self {
        let mut all = vec![w.positions.clone()];
        all.extend(poses.iter().cloned());
        let quadrics = all.iter().map(|p| group_quadrics(w, p)).collect();
        PoseCost {
            poses: all,
            quadrics,
        }
    }
}

impl CollapseCost for PoseCost {
    fn cost(&self, _mesh: &Live, u: u32, v: u32) -> f64 {
        self.poses
            .iter()
            .zip(&self.quadrics)
            .map(|(pos, q)| q[u as usize].mean(pos[v as usize]))
            .sum()
    }

    fn collapsed(&mut self, _mesh: &Live, u: u32, v: u32) {
        for q in &mut self.quadrics {
            let qu = q[u as usize];
            q[v as usize].add(&qu);
        }
    }

    fn pairwise(&self) -> bool {
        true
    }
}
