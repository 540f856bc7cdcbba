//! The stored error: tracked distances between the full and the simplified surface, replayed over the
//! collapse order, kept as a running maximum so that it never grows with n (METHODS.md, "Error that
//! can be trusted"; Garland's thesis 1999).
//!
//! Two directions, as the symmetric Hausdorff distance has:
//! - full to simplified: sample points of the full surface (every point, and four points inside every
//!   face) stay attached to a face of the simplified mesh; when a collapse removes or changes that
//!   face, each of its points is re-attached to the nearest face of the new fan around the target and
//!   its distance to that face is taken. A point's distance to its face is at least its distance to the
//!   simplified surface, so this side over-estimates at the samples;
//! - simplified to full: every face a collapse changes is sampled (edge midpoints, centroid, points
//!   halfway to the corners; its corners are full-mesh points, at distance 0) and each sample's distance
//!   to the nearest full-mesh face among those whose points it carries is taken.
//!
//! Between samples the true distance can exceed the samples' maximum by a little: an independent
//! dense measurement ([`super::measure`], 20,000 to 200,000 random points) found it up to 1% above the
//! tracked maximum on spot.obj and on procedural meshes. The builder stores the tracked maximum times
//! `1 + SAMPLING_ALLOWANCE`, plus `ROUNDING_ULPS` float steps of the mesh's extent for the rounding of
//! f32 distances, and the tests check that against the measurement.

use super::geom::{point_triangle_dist2, Bvh};
use super::topology::{Live, Welded};
use glam::Vec3;

/// Relative allowance for the distance between samples (see the module comment).
pub const SAMPLING_ALLOWANCE: f32 = 0.05;
/// Float steps of the mesh's largest coordinate added for rounding.
pub const ROUNDING_ULPS: f32 = 64.0;

/// Grid points whose distance is at least this fraction of the bound so far are looked at more
/// closely (the points halfway to their grid neighbours).
const REFINE: f32 = 0.5;

/// Grid points per mean full-mesh edge length on a changed face.
const GRID: f32 = 2.0;

/// The bound after every step of `steps` (`(group, onto)` pairs), with the welded points at
/// `positions`, as a running maximum.
pub fn track(w: &Welded, positions: &[Vec3], steps: &[(u32, u32)]) -> Vec<f32> {
    let faces = &w.faces;
    let corner = |f: usize, k: usize| positions[faces[f][k] as usize];
    // Samples: each point (attached to one of its faces), then four inside each face.
    let mut pts: Vec<Vec3> = Vec::with_capacity(w.group_count() + 7 * faces.len());
    let mut home: Vec<u32> = Vec::with_capacity(pts.capacity());
    let mut attach: Vec<u32> = Vec::with_capacity(pts.capacity());
    for g in 0..w.group_count() as u32 {
        if let Some(&f) = w.group_faces.row(g).first() {
            pts.push(positions[g as usize]);
            home.push(f);
            attach.push(f);
        }
    }
    for f in 0..faces.len() {
        let (a, b, c) = (corner(f, 0), corner(f, 1), corner(f, 2));
        let m = (a + b + c) / 3.0;
        for p in [
            m,
            (m + a) * 0.5,
            (m + b) * 0.5,
            (m + c) * 0.5,
            (a + b) * 0.5,
            (b + c) * 0.5,
            (c + a) * 0.5,
        ] {
            pts.push(p);
            home.push(f as u32);
            attach.push(f as u32);
        }
    }
    let mut face_samples: Vec<Vec<u32>> = vec![Vec::new(); faces.len()];
    for (s, &f) in attach.iter().enumerate() {
        face_samples[f as usize].push(s as u32);
    }
    let mut live = Live::new(w, positions.to_vec());
    let (mut dead, mut changed) = (Vec::new(), Vec::new());
    let mut fan: Vec<u32> = Vec::new();
    let mut orphans: Vec<u32> = Vec::new();
    let full = Bvh::new(positions, faces);
    // Grid spacing on changed faces: the full mesh's mean edge length.
    let spacing = {
        let total: f32 = (0..faces.len())
            .map(|f| (corner(f, 1) - corner(f, 0)).length())
            .sum();
        (total / faces.len().max(1) as f32).max(f32::MIN_POSITIVE)
    };
    let mut hints: Vec<u32> = Vec::new();
    let mut running = 0.0f32;
    let mut out = Vec::with_capacity(steps.len());
    let tri = |live: &Live, f: u32| live.faces[f as usize].map(|g| live.positions[g as usize]);
    for &(u, v) in steps {
        live.collapse(u, v, &mut dead, &mut changed);
        live.tidy(v);
        fan.clear();
        fan.extend(live.faces_of(v));
        orphans.clear();
        for &f in dead.iter().chain(changed.iter()) {
            orphans.append(&mut face_samples[f as usize]);
        }
        let mut worst = 0.0f32;
        if !fan.is_empty() {
            let fan_tris: Vec<[Vec3; 3]> = fan.iter().map(|&f| tri(&live, f)).collect();
            for &s in &orphans {
                let p = pts[s as usize];
                // A sample within the bound so far changes nothing: keep the first face that holds
                // it that close (its own face first, when that only changed shape), else the nearest.
                let floor2 = running * running;
                let own = attach[s as usize];
                let (mut bi, mut bd) = (usize::MAX, f32::INFINITY);
                if live.face_alive[own as usize] {
                    let t = tri(&live, own);
                    bd = point_triangle_dist2(p, t[0], t[1], t[2]);
                    bi = fan.iter().position(|&f| f == own).unwrap_or(usize::MAX);
                }
                if bd > floor2 || bi == usize::MAX {
                    for (i, t) in fan_tris.iter().enumerate() {
                        let d = point_triangle_dist2(p, t[0], t[1], t[2]);
                        if d < bd || bi == usize::MAX {
                            bd = d;
                            bi = i;
                            if d <= floor2 {
                                break;
                            }
                        }
                    }
                }
                worst = worst.max(bd);
                let f = fan[bi];
                attach[s as usize] = f;
                face_samples[f as usize].push(s);
            }
        }
        // Simplified to full, on the faces whose shape changed: a grid of points as fine as the
        // full mesh's edges, each point's exact distance to the full surface.
        for &f in &changed {
            let [a, b, c] = tri(&live, f);
            let longest = (b - a).length().max((c - b).length()).max((a - c).length());
            let s = ((GRID * longest / spacing).ceil() as usize).clamp(3, 16);
            let inv = 1.0 / s as f32;
            // Hints: full-mesh faces under this face (homes of a spread of its samples), tried before
            // the hierarchy; a hint within the bound so far settles a point.
            hints.clear();
            let own = &face_samples[f as usize];
            let stride = (own.len() / 12).max(1);
            hints.push(f);
            for &smp in own.iter().step_by(stride) {
                let h = home[smp as usize];
                if !hints.contains(&h) {
                    hints.push(h);
                }
            }
            for i in 0..=s {
                for j in 0..=s - i {
                    if (i == 0 && j == 0) || (i == s) || (j == s) {
                        continue; // corners: full-mesh points
                    }
                    let q = a + (b - a) * (i as f32 * inv) + (c - a) * (j as f32 * inv);
                    let floor2 = running * running;
                    let near = hints
                        .iter()
                        .map(|&h| {
                            let h = h as usize;
                            point_triangle_dist2(q, corner(h, 0), corner(h, 1), corner(h, 2))
                        })
                        .fold(f32::INFINITY, f32::min);
                    if near <= floor2.max(worst) {
                        continue;
                    }
                    let floor = running.max(worst.sqrt());
                    let d = full.nearest_until(q, near, floor * floor).min(near);
                    worst = worst.max(d);
                    if d < REFINE * REFINE * (running * running).max(worst) {
                        continue;
                    }
                    // Near the maximum: also the points halfway to the grid neighbours.
                    let (fi, fj) = (i as f32, j as f32);
                    for (di, dj) in [
                        (0.5, 0.0),
                        (-0.5, 0.0),
                        (0.0, 0.5),
                        (0.0, -0.5),
                        (0.5, -0.5),
                        (-0.5, 0.5),
                    ] {
                        let (ni, nj) = (fi + di, fj + dj);
                        if ni < 0.0 || nj < 0.0 || ni + nj > s as f32 {
                            continue;
                        }
                        let q = a + (b - a) * (ni * inv) + (c - a) * (nj * inv);
                        let floor = running.max(worst.sqrt());
                        worst = worst.max(full.nearest_until(q, f32::INFINITY, floor * floor));
                    }
                }
            }
        }
        running = running.max(worst.sqrt());
        out.push(running);
    }
    out
}
