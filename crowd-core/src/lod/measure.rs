//! Measured error: the symmetric Hausdorff distance between two triangle surfaces, estimated by dense
//! sampling of both (every vertex plus area-weighted random points), each sample's distance to the
//! other surface found exactly with a [`Bvh`]. Independent of the builder's bound, so that tests can
//! check the bound against it.

use super::geom::Bvh;
use glam::Vec3;

/// A triangle surface: positions and triangles indexing them.
#[derive(Clone, Copy, Debug)]
pub struct Surface<'a> {
    /// Vertex positions.
    pub positions: &'a [Vec3],
    /// Triangles.
    pub triangles: &'a [[u32; 3]],
}

/// A small deterministic generator (SplitMix64), so that measurements repeat exactly.
struct SplitMix(u64);

impl SplitMix {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Every vertex that a triangle uses, plus `count` points spread over the triangles by area.
pub fn sample(s: Surface<'_>, count: usize, seed: u64) -> Vec<Vec3> {
    let mut used = vec![false; s.positions.len()];
    for t in s.triangles {
        for &i in t {
            used[i as usize] = true;
        }
    }
    let mut out: Vec<Vec3> = s
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(p, _)| *p)
        .collect();
    let mut cumulative = Vec::with_capacity(s.triangles.len());
    let mut total = 0.0f64;
    for t in s.triangles {
        let [a, b, c] = t.map(|i| s.positions[i as usize]);
        total += 0.5 * (b - a).cross(c - a).length() as f64;
        cumulative.push(total);
    }
    if total <= 0.0 {
        return out;
    }
    let mut rng = SplitMix(seed);
    out.reserve(count);
    for _ in 0..count {
        let x = rng.next_f32() as f64 * total;
        let t = cumulative
            .partition_point(|&c| c < x)
            .min(s.triangles.len() - 1);
        let [a, b, c] = s.triangles[t].map(|i| s.positions[i as usize]);
        let (r1, r2) = (rng.next_f32().sqrt(), rng.next_f32());
        out.push(a * (1.0 - r1) + b * (r1 * (1.0 - r2)) + c * (r1 * r2));
    }
    out
}

/// The largest distance from a point of `from` to the surface `to`, model units (infinite when `to`
/// is empty and `from` is not; 0 when `from` is empty).
pub fn one_sided(from: &[Vec3], to: &Bvh) -> f32 {
    let mut worst2 = 0.0f32;
    for &p in from {
        // Only a point farther than the worst so far can change it: search beyond it only.
        let d2 = to.nearest_until(p, f32::INFINITY, worst2);
        worst2 = worst2.max(d2);
    }
    worst2.sqrt()
}

/// The symmetric Hausdorff distance between `a` and `b`, model units, each sampled with `count` random
/// points besides its vertices.
pub fn hausdorff(a: Surface<'_>, b: Surface<'_>, count: usize) -> f32 {
    hausdorff_seeded(a, b, count, 0x0005_eeda)
}

/// [`hausdorff`] with the random samples drawn from `seed` (and `seed + 1` for `b`), so that the
/// spread of the estimate over draws can be measured.
pub fn hausdorff_seeded(a: Surface<'_>, b: Surface<'_>, count: usize, seed: u64) -> f32 {
    let sa = sample(a, count, seed);
    let sb = sample(b, count, seed.wrapping_add(1));
    let ba = Bvh::new(a.positions, a.triangles);
    let bb = Bvh::new(b.positions, b.triangles);
    one_sided(&sa, &bb).max(one_sided(&sb, &ba))
}

/// The diagonal of the bounding box of the positions that `s`'s triangles use (0 when none).
pub fn diagonal(s: Surface<'_>) -> f32 {
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for t in s.triangles {
        for &i in t {
            lo = lo.min(s.positions[i as usize]);
            hi = hi.max(s.positions[i as usize]);
        }
    }
    if lo.x > hi.x {
        0.0
    } else {
        (hi - lo).length()
    }
}
