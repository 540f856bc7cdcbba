//! Point-to-triangle distance and a bounding-volume hierarchy for nearest-surface queries.

use glam::Vec3;

/// Squared distance from `p` to the triangle `a b c` (Ericson, "Real-Time Collision Detection" 5.1.5;
/// a degenerate triangle is handled as its closest edge or point).
pub fn point_triangle_dist2(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.length_squared();
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return bp.length_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (ap - ab * v).length_squared();
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return cp.length_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (ap - ac * w).length_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (bp - (c - b) * w).length_squared();
    }
    let sum = va + vb + vc;
    if sum.abs() <= f32::MIN_POSITIVE || !sum.is_finite() {
        // Degenerate (collinear) triangle: nearest of its edges.
        return seg_dist2(p, a, b)
            .min(seg_dist2(p, b, c))
            .min(seg_dist2(p, a, c));
    }
    let denom = 1.0 / sum;
    let v = vb * denom;
    let w = vc * denom;
    (p - (a + ab * v + ac * w)).length_squared()
}

fn seg_dist2(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let l = ab.length_squared();
    let t = if l > 0.0 {
        ((p - a).dot(ab) / l).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).length_squared()
}

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Leaf: first triangle in `order`; inner: index of the left child (right is `left + 1`).
    first: u32,
    /// Triangles in a leaf, 0 for an inner node.
    count: u32,
}

/// A bounding-volume hierarchy over triangles for nearest-point queries.
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    tris: Vec<[Vec3; 3]>,
}

impl Bvh {
    /// Builds the hierarchy over `triangles` of `positions` (median splits on the longest axis).
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bvh {
        let tris: Vec<[Vec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|i| positions[i as usize]))
            .collect();
        let centres: Vec<Vec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len().max(1));
        nodes.push(Node {
            lo: Vec3::ZERO,
            hi: Vec3::ZERO,
            first: 0,
            count: tris.len() as u32,
        });
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let (first, count) = (nodes[n].first as usize, nodes[n].count as usize);
            let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
            for &t in &order[first..first + count] {
                for p in tris[t as usize] {
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            nodes[n].lo = lo;
            nodes[n].hi = hi;
            if count <= 4 {
                continue;
            }
            let ext = hi - lo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = count / 2;
            order[first..first + count].select_nth_unstable_by(mid, |&a, &b| {
                centres[a as usize][axis].total_cmp(&centres[b as usize][axis])
            });
            let left = nodes.len();
            nodes.push(Node {
                lo,
                hi,
                first: first as u32,
                count: mid as u32,
            });
            nodes.push(Node {
                lo,
                hi,
                first: (first + mid) as u32,
                count: (count - mid) as u32,
            });
            nodes[n].first = left as u32;
            nodes[n].count = 0;
            stack.push(left);
            stack.push(left + 1);
        }
        Bvh { nodes, order, tris }
    }

    /// Distance from `p` to the nearest triangle (infinite when there is none).
    pub fn nearest(&self, p: Vec3) -> f32 {
        self.nearest_within(p, f32::INFINITY).sqrt()
    }

    /// Squared distance from `p` to the nearest triangle, searching only closer than `limit2`.
    pub fn nearest_within(&self, p: Vec3, limit2: f32) -> f32 {
        self.nearest_until(p, limit2, -1.0)
    }

    /// As [`Bvh::nearest_within`], but may stop as soon as some triangle is within `stop2` (squared):
    /// the answer is then some value `<= stop2`. A Hausdorff maximum needs no more than that.
    pub fn nearest_until(&self, p: Vec3, limit2: f32, stop2: f32) -> f32 {
        if self.tris.is_empty() {
            return f32::INFINITY;
        }
        let mut best = limit2;
        let box_d2 = |n: &Node| {
            let d = (n.lo - p).max(p - n.hi).max(Vec3::ZERO);
            d.length_squared()
        };
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let n = &self.nodes[i as usize];
            if box_d2(n) >= best {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.first as usize..(n.first + n.count) as usize] {
                    let [a, b, c] = self.tris[t as usize];
                    best = best.min(point_triangle_dist2(p, a, b, c));
                }
                if best <= stop2 {
                    return best;
                }
            } else {
                let (l, r) = (n.first, n.first + 1);
                let (dl, dr) = (
                    box_d2(&self.nodes[l as usize]),
                    box_d2(&self.nodes[r as usize]),
                );
                // Nearer child last, so it is searched first.
                if dl < dr {
                    stack.push(r);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(r);
                }
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        assert!((point_triangle_dist2(Vec3::new(0.2, 0.2, 1.0), a, b, c) - 1.0).abs() < 1e-6);
        assert!((point_triangle_dist2(Vec3::new(-1.0, 0.0, 0.0), a, b, c) - 1.0).abs() < 1e-6);
        assert!((point_triangle_dist2(Vec3::new(1.0, 1.0, 0.0), a, b, c) - 0.5).abs() < 1e-6);
        // Degenerate triangle: a segment.
        assert!((point_triangle_dist2(Vec3::new(0.5, 1.0, 0.0), a, b, b) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn bvh_matches_brute_force() {
        let mut pos = Vec::new();
        let mut tris = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pos.push(Vec3::new(i as f32, j as f32, ((i * j) % 7) as f32 * 0.1));
            }
        }
        for i in 0..19u32 {
            for j in 0..19u32 {
                let a = i * 20 + j;
                tris.push([a, a + 20, a + 1]);
                tris.push([a + 1, a + 20, a + 21]);
            }
        }
        let bvh = Bvh::new(&pos, &tris);
        for k in 0..50 {
            let p = Vec3::new(
                k as f32 * 0.37 % 21.0,
                k as f32 * 0.71 % 19.0,
                (k % 5) as f32,
            );
            let brute = tris
                .iter()
                .map(|t| {
                    point_triangle_dist2(
                        p,
                        pos[t[0] as usize],
                        pos[t[1] as usize],
                        pos[t[2] as usize],
                    )
                })
                .fold(f32::MAX, f32::min)
                .sqrt();
            assert!((bvh.nearest(p) - brute).abs() < 1e-5);
        }
    }
}
