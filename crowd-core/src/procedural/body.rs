//! A body made of tubes joined into one closed surface: a trunk, and limbs that grow out of it.
//!
//! A limb grows either from a *patch* of the trunk (a block of the trunk's quads is left out and its
//! boundary loop becomes the limb's first ring, box-modelling's extrusion) or, for legs under a
//! trunk that starts with a crotch, from half of the trunk's bottom ring plus a line of crotch points
//! shared by both legs. Either way every edge keeps exactly two triangles, so the surface is closed and
//! consistently wound without any boolean operation. Ends are poles (a fan around one point).
//!
//! Resolution: the trunk has `columns` vertices around; rings are about `h` apart along every tube;
//! a patch is as many columns and rings as make the limb's width, so its loop has `2 (ac + ar)`
//! vertices. [`Body::plan`] counts the triangles of a resolution without building it, which is how
//! [`Body::plan_for`] finds the resolution nearest a triangle budget.

use super::skin::{smoothstep, Chain, Skin};
use super::surface::{Corner, Surface};
use super::tube::{Curve, Frame, Station};
use crate::error::{CoreError, Result};
use glam::{Vec2, Vec3};
use std::f32::consts::TAU;

/// Largest trunk column count a plan may use.
const MAX_COLUMNS: usize = 512;

/// One tube: stations, the first frame axis, which joint drives which stretch, and the material of
/// each segment.
#[derive(Clone, Debug)]
pub(crate) struct TubeSpec {
    /// Name in errors.
    pub name: &'static str,
    /// Control points, start to end; the last is the pole of the end cap.
    pub stations: Vec<Station>,
    /// First cross-section axis (made perpendicular to the start tangent).
    pub u0: Vec3,
    /// `(station, joint)`: the joint drives the tube from that station on; first station 0.
    pub chain: Vec<(usize, u16)>,
    /// Material of each segment (stations minus one entries).
    pub materials: Vec<u32>,
    /// Stations that shape the silhouette and must get a ring even at the lowest detail (the ends,
    /// the chain's borders and the material borders always do).
    pub keep: Vec<usize>,
}

/// Which side a patch is on; a right patch is the exact mirror (x to -x) of the left one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Side {
    /// +X, the character's left.
    Left,
    /// -X, mirrored from the left.
    Right,
    /// On the mirror plane (a tail).
    Centre,
}

/// Where a limb joins the trunk.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Attach {
    /// One leg under a trunk that starts with a crotch (`Left` or `Right`).
    Pants(Side),
    /// A patch of the trunk centred near `frac` of the way through trunk segment `station`, at angle
    /// `phi` around the trunk (the left side's angle for a right patch), `width` by `height` metres.
    Patch {
        /// Trunk segment.
        station: usize,
        /// Fraction through it.
        frac: f32,
        /// Angle around the trunk, from its `u` axis towards `v`.
        phi: f32,
        /// Size around the trunk.
        width: f32,
        /// Size along the trunk.
        height: f32,
        /// Side.
        side: Side,
    },
}

/// A limb: its tube, where it joins, and over what length (from the join) its skin passes from the
/// trunk's weights to its own.
#[derive(Clone, Debug)]
pub(crate) struct LimbSpec {
    /// The tube; station 0 is the centre of the join.
    pub tube: TubeSpec,
    /// The join.
    pub attach: Attach,
    /// Blend length of the skin from the trunk's to the limb's, metres.
    pub blend: f32,
}

/// How the trunk starts.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Start {
    /// With a pole at its first station.
    Pole,
    /// With an open ring that two legs close; the crotch dips `dip` metres below it.
    Pants {
        /// Depth of the crotch line below the bottom ring.
        dip: f32,
    },
}

/// A whole body.
#[derive(Clone, Debug)]
pub(crate) struct BodySpec {
    /// The main tube.
    pub trunk: TubeSpec,
    /// How it starts (it ends with a pole).
    pub start: Start,
    /// The limbs.
    pub limbs: Vec<LimbSpec>,
    /// A typical trunk perimeter: with `columns` around it, `perimeter / columns` is a square quad.
    pub perimeter: f32,
}

#[derive(Clone, Debug)]
struct Tube {
    curve: Curve,
    chain: Chain,
    materials: Vec<u32>,
    /// Stations that always get a ring: the ends, the chain's borders and the material borders.
    keys: Vec<usize>,
}

impl Tube {
    fn new(spec: &TubeSpec) -> Result<Tube> {
        let curve = Curve::new(spec.name, &spec.stations, spec.u0)?;
        if spec.materials.len() != curve.segments() {
            return Err(CoreError::invalid(
                spec.name,
                format!(
                    "{} segment materials for {} segments",
                    spec.materials.len(),
                    curve.segments()
                ),
            ));
        }
        let chain = Chain::new(spec.name, &curve, &spec.stations, &spec.chain)?;
        let mut keys: Vec<usize> = spec.chain.iter().map(|c| c.0).collect();
        keys.push(0);
        keys.push(curve.segments());
        keys.extend(spec.keep.iter().copied().filter(|&k| k < curve.segments()));
        keys.extend((1..curve.segments()).filter(|&k| spec.materials[k] != spec.materials[k - 1]));
        keys.sort_unstable();
        keys.dedup();
        Ok(Tube {
            curve,
            chain,
            materials: spec.materials.clone(),
            keys,
        })
    }

    fn ring_counts(&self, h: f32) -> Vec<u32> {
        self.curve.ring_counts(&self.keys, h)
    }

    fn rings(&self, counts: &[u32]) -> Vec<(usize, Frame)> {
        self.curve.rings(&self.keys, counts)
    }
}

/// A body with its curves sampled, ready to plan and build at any resolution.
#[derive(Clone, Debug)]
pub(crate) struct Body {
    start: Start,
    perimeter: f32,
    trunk: Tube,
    limbs: Vec<(LimbSpec, Tube)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Patch {
    /// First trunk ring of the block (absolute ring index).
    r0: usize,
    /// Rings spanned.
    ar: usize,
    /// First column.
    c0: usize,
    /// Columns spanned.
    ac: usize,
}

/// The integer layout of a body at one resolution.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Plan {
    /// Vertices around the trunk.
    pub columns: usize,
    /// Ring spacing, metres.
    pub h: f32,
    trunk_counts: Vec<u32>,
    patches: Vec<Option<Patch>>,
    limb_counts: Vec<Vec<u32>>,
    /// Triangles the build will make.
    pub triangles: usize,
}

/// Crotch points between the front and the back of the bottom ring, for `columns` around the trunk:
/// enough that a leg has about three quarters of the trunk's columns.
fn crotch_points(columns: usize) -> usize {
    (columns / 4).saturating_sub(1).max(1)
}

fn wrap_angle(a: f32) -> f32 {
    let mut a = a % TAU;
    if a > std::f32::consts::PI {
        a -= TAU;
    } else if a <= -std::f32::consts::PI {
        a += TAU;
    }
    a
}

fn corner(point: u32, u: f32, v: f32, material: u32) -> Corner {
    Corner {
        point,
        uv: Vec2::new(u, v),
        material,
    }
}

impl Body {
    /// Samples the curves of `spec`.
    pub fn new(spec: BodySpec) -> Result<Body> {
        let trunk = Tube::new(&spec.trunk)?;
        let mut limbs = Vec::with_capacity(spec.limbs.len());
        for l in spec.limbs {
            if matches!(l.attach, Attach::Pants(_)) && !matches!(spec.start, Start::Pants { .. }) {
                return Err(CoreError::invalid(
                    l.tube.name,
                    "a leg joins a crotch but the trunk starts with a pole",
                ));
            }
            let t = Tube::new(&l.tube)?;
            limbs.push((l, t));
        }
        Ok(Body {
            start: spec.start,
            perimeter: spec.perimeter,
            trunk,
            limbs,
        })
    }

    fn trunk_full_rings(&self, ring_count: usize) -> (usize, usize) {
        let first = usize::from(matches!(self.start, Start::Pole));
        (first, ring_count - 2)
    }

    /// The layout at `columns` around the trunk and ring spacing `h`, or `None` when it does not fit
    /// (patches that overlap or run off the trunk).
    pub fn plan(&self, columns: usize, h: f32) -> Option<Plan> {
        let s = columns;
        if s < 8 || s % 4 != 0 || s > MAX_COLUMNS || h.is_nan() || h <= 0.0 {
            return None;
        }
        let trunk_counts = self.trunk.ring_counts(h);
        let rings = self.trunk.rings(&trunk_counts);
        let (first, last) = self.trunk_full_rings(rings.len());
        if last <= first + 1 {
            return None;
        }
        let mut used = vec![false; rings.len() * s];
        let mut patches = Vec::with_capacity(self.limbs.len());
        let mut limb_counts = Vec::with_capacity(self.limbs.len());
        let full = last - first + 1;
        let mut triangles = 2 * s * (full - 1) + s + if first == 1 { s } else { 0 };
        for (spec, tube) in &self.limbs {
            let n = match spec.attach {
                Attach::Pants(_) => {
                    patches.push(None);
                    s / 2 + 1 + crotch_points(s)
                }
                Attach::Patch {
                    station,
                    frac,
                    phi,
                    width,
                    height,
                    side,
                } => {
                    let c = &self.trunk.curve;
                    let next = (station + 1).min(c.segments());
                    let target =
                        c.station_s(station) + frac * (c.station_s(next) - c.station_s(station));
                    let rc = (first..=last).min_by(|&a, &b| {
                        (rings[a].1.s - target)
                            .abs()
                            .total_cmp(&(rings[b].1.s - target).abs())
                    })?;
                    let nb = if rc < last { rc + 1 } else { rc - 1 };
                    let h_loc = rings[rc].1.pos.distance(rings[nb].1.pos).max(1e-6);
                    let ar = ((height / h_loc).round() as usize).max(1);
                    let f = rings[rc].1;
                    let col = (f.ru * phi.sin()).hypot(f.rv * phi.cos()) * TAU / s as f32;
                    let ac = ((width / col.max(1e-6)).round() as usize).max(1);
                    if ac + 1 >= s / 2 {
                        return None;
                    }
                    let lo = first + usize::from(matches!(self.start, Start::Pants { .. }));
                    if lo + ar > last {
                        return None;
                    }
                    let r0 = (rc as isize - (ar / 2) as isize)
                        .clamp(lo as isize, (last - ar) as isize)
                        as usize;
                    let c0_left = (phi * s as f32 / TAU - ac as f32 / 2.0).round() as isize;
                    let c0 = match side {
                        Side::Left | Side::Centre => c0_left,
                        Side::Right => (s / 2) as isize - c0_left - ac as isize,
                    }
                    .rem_euclid(s as isize) as usize;
                    for r in r0..r0 + ar {
                        for k in 0..ac {
                            let cell = &mut used[r * s + (c0 + k) % s];
                            if *cell {
                                return None;
                            }
                            *cell = true;
                        }
                    }
                    triangles -= 2 * ac * ar;
                    patches.push(Some(Patch { r0, ar, c0, ac }));
                    2 * (ac + ar)
                }
            };
            let counts = tube.ring_counts(h);
            let rings = counts.iter().sum::<u32>() as usize + 1;
            if rings < 3 {
                return None;
            }
            triangles += 2 * n * (rings - 2) + n;
            limb_counts.push(counts);
        }
        Some(Plan {
            columns: s,
            h,
            trunk_counts,
            patches,
            limb_counts,
            triangles,
        })
    }

    /// The plan whose triangle count is nearest `target`, preferring square quads among those within
    /// 2% of it. `what` names the character in errors.
    pub fn plan_for(&self, what: &str, target: u32) -> Result<Plan> {
        let fail = |why: String| CoreError::invalid(what, why);
        let probe = self
            .plan(32, self.perimeter / 32.0)
            .ok_or_else(|| fail("no layout at 32 columns".into()))?;
        let est = 32.0 * (target as f32 / probe.triangles as f32).sqrt();
        let m_est = (est / 4.0).round() as i64;
        let mut best: Option<((u8, f32), Plan)> = None;
        for m in (m_est - 2).max(2)..=(m_est + 2).min((MAX_COLUMNS / 4) as i64) {
            let cols = 4 * m as usize;
            for i in 0..48 {
                let alpha = 0.45 * 5.0f32.powf(i as f32 / 47.0);
                let Some(p) = self.plan(cols, alpha * self.perimeter / cols as f32) else {
                    continue;
                };
                let err = (p.triangles as f32 - target as f32).abs() / target as f32;
                let key = if err <= 0.02 {
                    (0, alpha.ln().abs())
                } else {
                    (1, err)
                };
                if best
                    .as_ref()
                    .is_none_or(|(k, _)| key.0 < k.0 || (key.0 == k.0 && key.1 < k.1))
                {
                    best = Some((key, p));
                }
            }
        }
        let (_, plan) = best.ok_or_else(|| fail(format!("no layout near {target} triangles")))?;
        let err = (plan.triangles as f32 - target as f32).abs() / target as f32;
        if err > 0.2 {
            return Err(fail(format!(
                "the nearest layout has {} triangles, more than 20% from the {target} asked for",
                plan.triangles
            )));
        }
        Ok(plan)
    }

    /// Builds the surface of `plan` (a plan of this body).
    pub fn build(&self, plan: &Plan) -> Result<Surface> {
        let s = plan.columns;
        let mut surf = Surface::default();
        let curve = &self.trunk.curve;
        let len = curve.length();
        let rings = self.trunk.rings(&plan.trunk_counts);
        let (first, last) = self.trunk_full_rings(rings.len());
        let mut pts: Vec<Vec<u32>> = Vec::with_capacity(rings.len());
        for (r, (_, f)) in rings.iter().enumerate() {
            let skin = self.trunk.chain.at(f.s);
            if r < first || r > last {
                pts.push(vec![surf.point(f.pos, skin)]);
            } else {
                pts.push(
                    (0..s)
                        .map(|k| surf.point(f.point(TAU * k as f32 / s as f32, 1.0), skin))
                        .collect(),
                );
            }
        }
        let mut removed = vec![false; rings.len() * s];
        for p in plan.patches.iter().flatten() {
            for r in p.r0..p.r0 + p.ar {
                for k in 0..p.ac {
                    removed[r * s + (p.c0 + k) % s] = true;
                }
            }
        }
        let v_of = |r: usize| rings[r].1.s / len;
        for r in first..last {
            let mat = self.trunk.materials[rings[r].0];
            let (v0, v1) = (v_of(r), v_of(r + 1));
            for k in 0..s {
                if removed[r * s + k] {
                    continue;
                }
                let k1 = (k + 1) % s;
                let (u0, u1) = (k as f32 / s as f32, (k + 1) as f32 / s as f32);
                surf.quad([
                    corner(pts[r][k], u0, v0, mat),
                    corner(pts[r][k1], u1, v0, mat),
                    corner(pts[r + 1][k1], u1, v1, mat),
                    corner(pts[r + 1][k], u0, v1, mat),
                ]);
            }
        }
        if first == 1 {
            let mat = self.trunk.materials[rings[0].0];
            let (pole, v) = (pts[0][0], v_of(1));
            for k in 0..s {
                let (u0, u1) = (k as f32 / s as f32, (k + 1) as f32 / s as f32);
                surf.tri([
                    corner(pts[1][(k + 1) % s], u1, v, mat),
                    corner(pts[1][k], u0, v, mat),
                    corner(pole, 0.5, 0.0, mat),
                ]);
            }
        }
        {
            let end = rings.len() - 1;
            let mat = self.trunk.materials[rings[end - 1].0];
            let (pole, v) = (pts[end][0], v_of(end - 1));
            for k in 0..s {
                let (u0, u1) = (k as f32 / s as f32, (k + 1) as f32 / s as f32);
                surf.tri([
                    corner(pts[end - 1][k], u0, v, mat),
                    corner(pts[end - 1][(k + 1) % s], u1, v, mat),
                    corner(pole, 0.5, 1.0, mat),
                ]);
            }
        }
        // The crotch: points on the line from the back of the bottom ring to its front.
        let crotch: Vec<u32> = match self.start {
            Start::Pants { dip } => {
                let (back, front) = (pts[0][s / 4], pts[0][3 * s / 4]);
                let (pb, pf) = (surf.points[back as usize], surf.points[front as usize]);
                let skin = surf.skins[back as usize];
                let c = crotch_points(s);
                (1..=c)
                    .map(|i| {
                        let t = i as f32 / (c + 1) as f32;
                        let p = pb.lerp(pf, t) - Vec3::Y * (dip * 4.0 * t * (1.0 - t));
                        surf.point(p, skin)
                    })
                    .collect()
            }
            Start::Pole => Vec::new(),
        };
        for (i, (spec, tube)) in self.limbs.iter().enumerate() {
            let lp: Vec<u32> = match (spec.attach, plan.patches[i]) {
                (Attach::Pants(side), _) => {
                    let ring0 = &pts[0];
                    let (back, front) = (s / 4, 3 * s / 4);
                    if side == Side::Right {
                        (0..=s / 2)
                            .map(|j| ring0[front - j])
                            .chain(crotch.iter().copied())
                            .collect()
                    } else {
                        (0..=s / 2)
                            .map(|j| ring0[(back + s - j) % s])
                            .chain(crotch.iter().rev().copied())
                            .collect()
                    }
                }
                (Attach::Patch { .. }, Some(p)) => {
                    let col = |k: usize| (p.c0 + k) % s;
                    let mut lp = Vec::with_capacity(2 * (p.ac + p.ar));
                    lp.extend((0..=p.ac).map(|k| pts[p.r0][col(k)]));
                    lp.extend((p.r0 + 1..=p.r0 + p.ar).map(|r| pts[r][col(p.ac)]));
                    lp.extend((0..p.ac).rev().map(|k| pts[p.r0 + p.ar][col(k)]));
                    lp.extend((p.r0 + 1..p.r0 + p.ar).rev().map(|r| pts[r][col(0)]));
                    lp
                }
                (Attach::Patch { .. }, None) => {
                    return Err(CoreError::invalid(
                        spec.tube.name,
                        "plan has no patch for this limb",
                    ))
                }
            };
            build_limb(&mut surf, spec, tube, &lp, &plan.limb_counts[i]);
        }
        Ok(surf)
    }
}

/// The tube of a limb whose first ring is the loop `lp` of existing points, in the order its first
/// strip must run to close the surface.
fn build_limb(surf: &mut Surface, spec: &LimbSpec, tube: &Tube, lp: &[u32], counts: &[u32]) {
    let n = lp.len();
    let curve = &tube.curve;
    let len = curve.length();
    let rings = tube.rings(counts);
    let f0 = rings[0].1;
    let centre = lp.iter().map(|&p| surf.points[p as usize]).sum::<Vec3>() / n as f32;
    let (u, v) = (f0.u, f0.v());
    let raw: Vec<f32> = lp
        .iter()
        .map(|&p| {
            let d = surf.points[p as usize] - centre;
            d.dot(v).atan2(d.dot(u))
        })
        .collect();
    let mut d: Vec<f32> = (0..n)
        .map(|k| wrap_angle(raw[(k + 1) % n] - raw[k]))
        .collect();
    // The loop's order is fixed by the trunk; the rings must turn the same way round the limb.
    let v_sign = if d.iter().sum::<f32>() < 0.0 {
        -1.0
    } else {
        1.0
    };
    let mut phi = Vec::with_capacity(n);
    let mut a = v_sign * raw[0];
    for dk in d.iter_mut() {
        phi.push(a);
        a += v_sign * *dk;
    }
    let offset = phi
        .iter()
        .enumerate()
        .map(|(k, p)| p - TAU * k as f32 / n as f32)
        .sum::<f32>()
        / n as f32;
    let s1 = curve.station_s(1).max(1e-6);
    let loop_skins: Vec<Skin> = lp.iter().map(|&p| surf.skins[p as usize]).collect();
    let mut pts: Vec<Vec<u32>> = Vec::with_capacity(rings.len());
    pts.push(lp.to_vec());
    let end = rings.len() - 1;
    for (_, f) in &rings[1..end] {
        let t = smoothstep(f.s / s1);
        let b = smoothstep(f.s / spec.blend.max(1e-6));
        let chain = tube.chain.at(f.s);
        let ring = (0..n)
            .map(|k| {
                let uni = offset + TAU * k as f32 / n as f32;
                let angle = phi[k] + (uni - phi[k]) * t;
                let skin = Skin::mix(&[(loop_skins[k], 1.0 - b), (chain, b)]);
                surf.point(f.point(angle, v_sign), skin)
            })
            .collect();
        pts.push(ring);
    }
    let tip: &Frame = &rings[end].1;
    let pole = surf.point(tip.pos, tube.chain.at(tip.s));
    for r in 0..end - 1 {
        let mat = tube.materials[rings[r].0];
        let (v0, v1) = (rings[r].1.s / len, rings[r + 1].1.s / len);
        for k in 0..n {
            let k1 = (k + 1) % n;
            let (u0, u1) = (k as f32 / n as f32, (k + 1) as f32 / n as f32);
            surf.quad([
                corner(pts[r][k], u0, v0, mat),
                corner(pts[r][k1], u1, v0, mat),
                corner(pts[r + 1][k1], u1, v1, mat),
                corner(pts[r + 1][k], u0, v1, mat),
            ]);
        }
    }
    let mat = tube.materials[rings[end - 1].0];
    let v = rings[end - 1].1.s / len;
    for k in 0..n {
        let (u0, u1) = (k as f32 / n as f32, (k + 1) as f32 / n as f32);
        surf.tri([
            corner(pts[end - 1][k], u0, v, mat),
            corner(pts[end - 1][(k + 1) % n], u1, v, mat),
            corner(pole, 0.5, 1.0, mat),
        ]);
    }
}
