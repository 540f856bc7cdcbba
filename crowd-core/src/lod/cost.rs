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

/// [`Quadric::eval`]'s sum (before its clamp) on the lanes of SIMD registers, for the kernels
/// of [`Quadric::means`]: the same operations in the same order, so that every lane is `eval`'s
/// value bit for bit. `add` and `mul` are the lane operations, `a`, `b`, `c` the quadric's terms
/// and `two` the constant 2 in every lane, `x`, `y`, `z` the points' coordinates.
#[cfg(target_arch = "x86_64")]
macro_rules! eval_lanes {
    ($add:ident, $mul:ident, $a:expr, $b:expr, $c:expr, $two:expr, $x:expr, $y:expr, $z:expr) => {{
        let ([a0, a1, a2, a3, a4, a5], [b0, b1, b2]) = ($a, $b);
        let (c, two, x, y, z) = ($c, $two, $x, $y, $z);
        let squares = $add(
            $add($mul($mul(a0, x), x), $mul($mul(a3, y), y)),
            $mul($mul(a5, z), z),
        );
        let cross = $add(
            $add($mul($mul(a1, x), y), $mul($mul(a2, x), z)),
            $mul($mul(a4, y), z),
        );
        let linear = $add($add($mul(b0, x), $mul(b1, y)), $mul(b2, z));
        $add($add($add(squares, $mul(two, cross)), $mul(two, linear)), c)
    }};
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

    /// [`Quadric::mean`] at the points `positions[vs]`, appended to `out`: the same values, bit
    /// for bit (on x86_64 four points at a time in the lanes of AVX registers where the machine
    /// has AVX, else two at a time in SSE2's, with the same operations in the same order as
    /// [`Quadric::eval`]; the clamp and the division as there, per point). The evaluations'
    /// quadric means were a tenth of the collapse order's instructions.
    pub fn means(&self, positions: &[Vec3], vs: &[u32], out: &mut Vec<f64>) {
        #[cfg(target_arch = "x86_64")]
        let avx = std::arch::is_x86_feature_detected!("avx");
        #[cfg(not(target_arch = "x86_64"))]
        let avx = false;
        self.means_on(positions, vs, out, avx);
    }

    /// [`Quadric::means`], with AVX when `avx` (which the machine must then have).
    #[inline(always)]
    fn means_on(&self, positions: &[Vec3], vs: &[u32], out: &mut Vec<f64>, avx: bool) {
        let start = out.len();
        // As `mean`: 0 unless the weight is positive (NaN included).
        if self.w.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            out.resize(start + vs.len(), 0.0);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if avx {
            // Written in place, without zeroing the room first (for a few values the resize's
            // memset call cost as much as their arithmetic).
            out.reserve(vs.len());
            let room = &mut out.spare_capacity_mut()[..vs.len()];
            // SAFETY: the machine has AVX (the caller's word), the one requirement.
            unsafe { self.means_avx(positions, vs, room) };
            // SAFETY: `means_avx` wrote all of `room`, the `vs.len()` values after `start`.
            unsafe { out.set_len(start + vs.len()) };
            return;
        }
        let _ = avx;
        out.resize(start + vs.len(), 0.0);
        let out = &mut out[start..];
        #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
        // SAFETY: the build enables SSE2 (part of every x86_64 target), the one requirement.
        let (vs, out) = unsafe { self.means_sse2(positions, vs, out) };
        for (&v, o) in vs.iter().zip(out) {
            *o = self.eval(positions[v as usize]) / self.w;
        }
    }

    /// [`Quadric::means`] of the points of `vs` four by four into `out` (as long; every value
    /// written), the last four padded with the last point. `w` must be positive.
    ///
    /// # Safety
    /// The machine must have AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn means_avx(
        &self,
        positions: &[Vec3],
        vs: &[u32],
        out: &mut [std::mem::MaybeUninit<f64>],
    ) {
        use std::arch::x86_64::{_mm256_maskstore_pd, _mm256_set_epi64x, _mm256_storeu_pd};
        debug_assert_eq!(vs.len(), out.len());
        let q = avx::Splat::of(self);
        let at = |v: u32| &positions[v as usize];
        let quads = vs.chunks_exact(4);
        let rest = quads.remainder();
        let mut o = out.chunks_exact_mut(4);
        for (quad, o) in quads.zip(&mut o) {
            let m = avx::means(&q, [at(quad[0]), at(quad[1]), at(quad[2]), at(quad[3])]);
            // SAFETY: `o` has room for the four lanes (unaligned store).
            unsafe { _mm256_storeu_pd(o.as_mut_ptr().cast::<f64>(), m) };
        }
        if let Some(&last) = rest.last() {
            // The last point again in the lanes past the end, which are not stored.
            let pick = |k: usize| at(rest.get(k).copied().unwrap_or(last));
            let m = avx::means(&q, [pick(0), pick(1), pick(2), pick(3)]);
            let n = rest.len() as i64;
            // A lane is stored where its mask's top bit is set: the first `n`.
            let lane = |k: i64| -i64::from(k < n);
            let mask = _mm256_set_epi64x(lane(3), lane(2), lane(1), lane(0));
            let o = o.into_remainder();
            // SAFETY: `o` has room for the `n` lanes stored; the others are not touched.
            unsafe { _mm256_maskstore_pd(o.as_mut_ptr().cast::<f64>(), mask, m) };
        }
    }

    /// [`Quadric::means`] of the points of `vs` two by two into `out` (as long); returns the point
    /// left over and its place (both empty for an even count). `w` must be positive.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[target_feature(enable = "sse2")]
    fn means_sse2<'v, 'o>(
        &self,
        positions: &[Vec3],
        vs: &'v [u32],
        out: &'o mut [f64],
    ) -> (&'v [u32], &'o mut [f64]) {
        use std::arch::x86_64::{
            _mm_add_pd as add, _mm_cvtsd_f64, _mm_div_pd, _mm_max_pd, _mm_mul_pd as mul,
            _mm_set1_pd, _mm_set_pd, _mm_setzero_pd, _mm_unpackhi_pd,
        };
        let [a0, a1, a2, a3, a4, a5] = self.a;
        let (a0, a1, a2) = (_mm_set1_pd(a0), _mm_set1_pd(a1), _mm_set1_pd(a2));
        let (a3, a4, a5) = (_mm_set1_pd(a3), _mm_set1_pd(a4), _mm_set1_pd(a5));
        let [b0, b1, b2] = self.b;
        let (b0, b1, b2) = (_mm_set1_pd(b0), _mm_set1_pd(b1), _mm_set1_pd(b2));
        let (c, two, w) = (_mm_set1_pd(self.c), _mm_set1_pd(2.0), _mm_set1_pd(self.w));
        let pairs = vs.len() / 2;
        let (vs, rest) = vs.split_at(2 * pairs);
        let (out, out_rest) = out.split_at_mut(2 * pairs);
        for (pair, o) in vs.chunks_exact(2).zip(out.chunks_exact_mut(2)) {
            let (p, q) = (positions[pair[0] as usize], positions[pair[1] as usize]);
            // Lane 0 is the first point. The sums as `eval` groups them.
            let x = _mm_set_pd(f64::from(q.x), f64::from(p.x));
            let y = _mm_set_pd(f64::from(q.y), f64::from(p.y));
            let z = _mm_set_pd(f64::from(q.z), f64::from(p.z));
            let v = eval_lanes!(
                add,
                mul,
                [a0, a1, a2, a3, a4, a5],
                [b0, b1, b2],
                c,
                two,
                x,
                y,
                z
            );
            // `f64::max(v, 0.0)`: maxpd gives its second operand (0) when either is NaN, as
            // `max` does; the two differ only at v = -0, which `eval` never gives (c is a sum
            // of non-negative terms starting at +0, and x + (+0) is never -0).
            let m = _mm_div_pd(_mm_max_pd(v, _mm_setzero_pd()), w);
            o[0] = _mm_cvtsd_f64(m);
            o[1] = _mm_cvtsd_f64(_mm_unpackhi_pd(m, m));
        }
        (rest, out_rest)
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

/// The AVX lanes of [`Quadric::means`]: four points at a time.
#[cfg(target_arch = "x86_64")]
mod avx {
    use super::Quadric;
    use glam::Vec3;
    use std::arch::x86_64::{
        __m128, __m128i, __m256d, _mm256_add_pd as add, _mm256_broadcast_sd as splat,
        _mm256_cvtps_pd, _mm256_div_pd, _mm256_max_pd, _mm256_mul_pd as mul, _mm256_setzero_pd,
        _mm_castsi128_ps, _mm_load_ss, _mm_loadl_epi64, _mm_movelh_ps, _mm_shuffle_ps,
        _mm_unpacklo_ps,
    };

    /// A quadric's terms, each in every lane.
    pub(super) struct Splat {
        a: [__m256d; 6],
        b: [__m256d; 3],
        c: __m256d,
        w: __m256d,
        two: __m256d,
    }

    impl Splat {
        /// The terms of `q`.
        ///
        /// # Safety
        /// The machine must have AVX.
        #[inline]
        #[target_feature(enable = "avx")]
        pub(super) unsafe fn of(q: &Quadric) -> Splat {
            Splat {
                a: q.a.each_ref().map(|a| splat(a)),
                b: q.b.each_ref().map(|b| splat(b)),
                c: splat(&q.c),
                w: splat(&q.w),
                two: splat(&2.0),
            }
        }
    }

    /// x and y of a point in the two low lanes (one 8-byte load).
    #[inline(always)]
    fn xy(p: &Vec3) -> __m128 {
        // SAFETY: reads 8 of the point's 12 bytes (x and y), unaligned as the load allows.
        unsafe { _mm_castsi128_ps(_mm_loadl_epi64((p as *const Vec3).cast::<__m128i>())) }
    }

    /// [`Quadric::mean`] of `q` at the four points, lane k at `p[k]`: `eval`'s operations in its
    /// order, the clamp and the division as there.
    ///
    /// # Safety
    /// The machine must have AVX.
    #[inline]
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn means(q: &Splat, p: [&Vec3; 4]) -> __m256d {
        let (xy01, xy23) = (
            _mm_movelh_ps(xy(p[0]), xy(p[1])),
            _mm_movelh_ps(xy(p[2]), xy(p[3])),
        );
        let x = _mm256_cvtps_pd(_mm_shuffle_ps::<0b10_00_10_00>(xy01, xy23));
        let y = _mm256_cvtps_pd(_mm_shuffle_ps::<0b11_01_11_01>(xy01, xy23));
        let z = |k: usize| _mm_load_ss(&p[k].z);
        let z = _mm256_cvtps_pd(_mm_movelh_ps(
            _mm_unpacklo_ps(z(0), z(1)),
            _mm_unpacklo_ps(z(2), z(3)),
        ));
        let v = eval_lanes!(add, mul, q.a, q.b, q.c, q.two, x, y, z);
        // `f64::max(v, 0.0)` as in `Quadric::means_sse2`.
        _mm256_div_pd(_mm256_max_pd(v, _mm256_setzero_pd()), q.w)
    }
}

/// Per-group quadrics of the faces and border edges of `w` at `positions`, weighted as meshoptimizer
/// weights them: each face's plane by the square root of its area (so that the averaged error scales
/// linearly with size; area weights let big flat faces drown the small faces of a crease, and cost the
/// bunny 1.3 to 1.7 times meshoptimizer's measured error at 25% and 10% of its triangles), each border
/// edge's perpendicular plane by [`BORDER_WEIGHT`] times its length.
pub fn group_quadrics(w: &Welded, positions: &[Vec3]) -> Vec<Quadric> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the machine has AVX, the one requirement.
        return unsafe { group_quadrics_avx(w, positions) };
    }
    group_quadrics_in(w, positions)
}

/// [`group_quadrics`] compiled for AVX: the same operations (the compiler may not reorder
/// floating-point sums, and AVX has no fused multiply-add), in wider registers with
/// three-operand forms: the same quadrics bit for bit, in fewer instructions.
///
/// # Safety
/// The machine must have AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn group_quadrics_avx(w: &Welded, positions: &[Vec3]) -> Vec<Quadric> {
    group_quadrics_in(w, positions)
}

/// [`group_quadrics`] (inlined into each of its builds).
#[inline(always)]
fn group_quadrics_in(w: &Welded, positions: &[Vec3]) -> Vec<Quadric> {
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
    let manifold = |g: u32| w.kinds[g as usize] == super::topology::VertexKind::Manifold;
    for (f, &face) in w.faces.iter().enumerate() {
        // A face of three manifold points has no border edge (most faces): one test for the
        // face instead of one per edge.
        if manifold(face[0]) && manifold(face[1]) && manifold(face[2]) {
            continue;
        }
        for k in 0..3 {
            border_edge(w, positions, &mut q, f as u32, face[k], face[(k + 1) % 3]);
        }
    }
    q
}

/// Adds the planes of edge (a, b) of face `f` to the quadrics of a and b when it is a border edge
/// of a point that is not manifold ([`group_quadrics`]).
#[inline(always)]
fn border_edge(w: &Welded, positions: &[Vec3], q: &mut [Quadric], f: u32, a: u32, b: u32) {
    if w.kinds[a as usize] == super::topology::VertexKind::Manifold {
        // Every edge of a manifold point has two faces.
        return;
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
        return;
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
        self.quadrics[u as usize].means(&mesh.positions, vs, out);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX build of `group_quadrics` gives the plain build's quadrics bit for bit (the
    /// collapse order depends on every bit), on a bumpy open grid (faces and border edges).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn quadrics_of_the_avx_build_are_the_same() {
        use crate::mesh::SourceMesh;
        use glam::Vec2;
        if !std::arch::is_x86_feature_detected!("avx") {
            return;
        }
        let (nx, nz) = (13u32, 9u32);
        let mut positions = Vec::new();
        for j in 0..=nz {
            for i in 0..=nx {
                let (x, z) = (i as f32 * 0.37, j as f32 * 0.41);
                positions.push(Vec3::new(x, (x * 2.3).sin() * (z * 1.7).cos(), z));
            }
        }
        let mut triangles = Vec::new();
        for j in 0..nz {
            for i in 0..nx {
                let a = j * (nx + 1) + i;
                triangles.push([a, a + nx + 1, a + 1]);
                triangles.push([a + 1, a + nx + 1, a + nx + 2]);
            }
        }
        // Only the attribute counts matter to the weld (an empty seam table: no seams).
        let n = positions.len();
        let mut mesh = SourceMesh {
            positions,
            triangles,
            ..SourceMesh::default()
        };
        mesh.normals.resize(n, Vec3::Y);
        mesh.uvs.resize(n, Vec2::ZERO);
        mesh.joints.resize(n, [0; 4]);
        mesh.weights.resize(n, [1.0, 0.0, 0.0, 0.0]);
        mesh.vertex_materials.resize(n, 0);
        let w = Welded::new(&mesh, "grid").unwrap();
        let bits = |q: &[Quadric]| -> Vec<u64> {
            q.iter()
                .flat_map(|q| {
                    q.a.iter()
                        .chain(&q.b)
                        .chain([&q.c, &q.w])
                        .map(|x| x.to_bits())
                })
                .collect()
        };
        let plain = group_quadrics_in(&w, &w.positions);
        // SAFETY: the machine has AVX (checked above).
        let avx = unsafe { group_quadrics_avx(&w, &w.positions) };
        assert_eq!(bits(&plain), bits(&avx));
        assert!(plain.iter().any(|q| q.c != 0.0));
    }

    /// `Quadric::means` gives `Quadric::mean`'s values bit for bit (the collapse order depends on
    /// every bit), for every count up to 8 (full and short quads, pairs and a point left over),
    /// on sums of random planes, on the empty quadric and on points far outside them; with the
    /// SSE2 pairs and, where the machine has it, with AVX.
    #[test]
    fn means_are_mean_bit_for_bit() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let positions: Vec<Vec3> = (0..64)
            .map(|k| {
                let s = if k % 7 == 0 { 1e6 } else { 1.0 };
                Vec3::new(rnd() as f32, rnd() as f32, rnd() as f32) * s
            })
            .collect();
        for planes in 0..12 {
            let mut q = Quadric::default();
            for _ in 0..planes {
                let n = DVec3::new(rnd(), rnd(), rnd()).normalize_or_zero();
                q.add(&Quadric::plane(n, rnd(), rnd().abs()));
            }
            for len in 0..9 {
                let vs: Vec<u32> = (0..len)
                    .map(|k| ((k * 13 + planes * 5) % 64) as u32)
                    .collect();
                let want: Vec<u64> = std::iter::once(-1.0f64)
                    .chain(vs.iter().map(|&v| q.mean(positions[v as usize])))
                    .map(f64::to_bits)
                    .collect();
                #[cfg(target_arch = "x86_64")]
                let kernels = [false, std::arch::is_x86_feature_detected!("avx")];
                #[cfg(not(target_arch = "x86_64"))]
                let kernels = [false];
                for avx in kernels {
                    let mut out = vec![-1.0];
                    q.means_on(&positions, &vs, &mut out, avx);
                    let got: Vec<u64> = out.iter().map(|c| c.to_bits()).collect();
                    assert_eq!(got, want, "avx {avx}, {planes} planes, {len} points");
                }
            }
        }
    }
}
