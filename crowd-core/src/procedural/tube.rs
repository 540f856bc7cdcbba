//! Swept tubes: a smooth centre curve through stations, each station with an elliptical cross-section,
//! and the frames where rings of vertices are placed along it.
//!
//! The curve is a Catmull-Rom spline sampled densely; its frames are parallel-transported from a given
//! first axis, so a tube that bends in one plane keeps its cross-section axes (a leg bending forward at
//! the ankle keeps its width along X and turns its depth into the foot's height).

use crate::error::{CoreError, Result};
use glam::Vec3;

/// Dense samples per segment between two stations; rings are interpolated between them.
const SAMPLES: usize = 32;

/// A control point of a tube: centre and the two radii of its elliptical cross-section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Station {
    /// Centre, model space.
    pub pos: Vec3,
    /// Radius along the frame's first axis `u`.
    pub ru: f32,
    /// Radius along the frame's second axis `v = t x u`.
    pub rv: f32,
}

impl Station {
    /// A station at `pos` with radii `ru`, `rv`.
    pub fn new(pos: [f32; 3], ru: f32, rv: f32) -> Station {
        Station {
            pos: Vec3::from(pos),
            ru,
            rv,
        }
    }

    /// A station with a round cross-section.
    pub fn round(pos: [f32; 3], r: f32) -> Station {
        Station::new(pos, r, r)
    }
}

/// A point of the curve with its orthonormal frame and cross-section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Frame {
    /// Centre.
    pub pos: Vec3,
    /// Unit tangent.
    pub t: Vec3,
    /// Unit first cross-section axis, perpendicular to `t`.
    pub u: Vec3,
    /// Radius along `u`.
    pub ru: f32,
    /// Radius along `v`.
    pub rv: f32,
    /// Arc length of the centre curve from its start.
    pub s: f32,
}

impl Frame {
    /// The second cross-section axis, `t x u` (so `u x v = t`).
    pub fn v(&self) -> Vec3 {
        self.t.cross(self.u)
    }

    /// The point of the cross-section at angle `phi` from `u` towards `v_sign * v`.
    pub fn point(&self, phi: f32, v_sign: f32) -> Vec3 {
        self.pos + self.u * (self.ru * phi.cos()) + self.v() * (v_sign * self.rv * phi.sin())
    }
}

/// A sampled centre curve through a tube's stations.
#[derive(Clone, Debug)]
pub(crate) struct Curve {
    samples: Vec<Frame>,
    /// Cumulative surface length at each sample: the centre's arc length combined with the change of
    /// radius, so that rings spaced evenly in it make square-ish quads where a tube narrows quickly.
    surf: Vec<f32>,
    segments: usize,
}

fn catmull_rom(p: [Vec3; 4], t: f32) -> (Vec3, Vec3) {
    let [p0, p1, p2, p3] = p;
    let (t2, t3) = (t * t, t * t * t);
    let pos = 0.5
        * (2.0 * p1
            + (p2 - p0) * t
            + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
            + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3);
    let d = 0.5
        * ((p2 - p0)
            + 2.0 * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t
            + 3.0 * (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t2);
    (pos, d)
}

fn catmull_rom_scalar(r: [f32; 4], t: f32) -> f32 {
    let [r0, r1, r2, r3] = r;
    let v = 0.5
        * (2.0 * r1
            + (r2 - r0) * t
            + (2.0 * r0 - 5.0 * r1 + 4.0 * r2 - r3) * t * t
            + (-r0 + 3.0 * r1 - 3.0 * r2 + r3) * t * t * t);
    // Clamped to the segment's end values: smooth, but never overshooting into a bulge or a negative
    // radius where the profile changes quickly (a shoulder narrowing into the neck).
    v.clamp(r1.min(r2), r1.max(r2))
}

impl Curve {
    /// Samples the spline through `stations`, the first frame axis `u0` (made perpendicular to the
    /// first tangent). `what` names the tube in errors.
    pub fn new(what: &str, stations: &[Station], u0: Vec3) -> Result<Curve> {
        let n = stations.len();
        if n < 2 {
            return Err(CoreError::invalid(
                what,
                "a tube needs at least two stations",
            ));
        }
        if stations
            .windows(2)
            .any(|w| w[0].pos.distance(w[1].pos) < 1e-5)
        {
            return Err(CoreError::invalid(
                what,
                "two consecutive stations coincide",
            ));
        }
        // Phantom end points reflect the neighbours, so the curve starts and ends heading along
        // its first and last segments.
        let at = |i: isize| -> Station {
            if i < 0 {
                let (a, b) = (stations[0], stations[1]);
                Station {
                    pos: 2.0 * a.pos - b.pos,
                    ru: a.ru,
                    rv: a.rv,
                }
            } else if i as usize >= n {
                let (a, b) = (stations[n - 1], stations[n - 2]);
                Station {
                    pos: 2.0 * a.pos - b.pos,
                    ru: a.ru,
                    rv: a.rv,
                }
            } else {
                stations[i as usize]
            }
        };
        let segments = n - 1;
        let mut samples = Vec::with_capacity(segments * SAMPLES + 1);
        for seg in 0..segments {
            let q = [-1isize, 0, 1, 2].map(|o| at(seg as isize + o));
            let last = if seg + 1 == segments {
                SAMPLES
            } else {
                SAMPLES - 1
            };
            for j in 0..=last {
                let t = j as f32 / SAMPLES as f32;
                let (pos, d) = catmull_rom(q.map(|s| s.pos), t);
                let tangent = if d.length_squared() > 1e-12 {
                    d.normalize()
                } else {
                    (q[2].pos - q[1].pos).normalize()
                };
                samples.push(Frame {
                    pos,
                    t: tangent,
                    u: Vec3::ZERO,
                    ru: catmull_rom_scalar(q.map(|s| s.ru), t),
                    rv: catmull_rom_scalar(q.map(|s| s.rv), t),
                    s: 0.0,
                });
            }
        }
        // Parallel transport of the first axis, and the two arc lengths.
        let t0 = samples[0].t;
        let mut u = u0 - t0 * u0.dot(t0);
        if u.length_squared() < 1e-8 {
            return Err(CoreError::invalid(
                what,
                "the first frame axis is parallel to the tube's start",
            ));
        }
        u = u.normalize();
        let mut surf = Vec::with_capacity(samples.len());
        let (mut s, mut sf) = (0.0f32, 0.0f32);
        for i in 0..samples.len() {
            if i > 0 {
                let (a, b) = (samples[i - 1], samples[i]);
                let ds = a.pos.distance(b.pos);
                let dr = b.ru.max(b.rv) - a.ru.max(a.rv);
                s += ds;
                sf += (ds * ds + dr * dr).sqrt();
                let t = samples[i].t;
                let next = u - t * u.dot(t);
                // A tangent that turned by 90 degrees within one sample cannot carry the frame:
                // the stations make a kink the tube cannot follow.
                if next.length_squared() < 1e-8 {
                    return Err(CoreError::invalid(what, "the tube turns too sharply"));
                }
                u = next.normalize();
            }
            samples[i].u = u;
            samples[i].s = s;
            surf.push(sf);
        }
        Ok(Curve {
            samples,
            surf,
            segments,
        })
    }

    /// Number of segments (stations minus one).
    pub fn segments(&self) -> usize {
        self.segments
    }

    /// Surface length of segment `seg`.
    pub fn segment_length(&self, seg: usize) -> f32 {
        self.surf[(seg + 1) * SAMPLES] - self.surf[seg * SAMPLES]
    }

    /// Arc length of the centre curve at station `i`.
    pub fn station_s(&self, i: usize) -> f32 {
        self.samples[i * SAMPLES].s
    }

    /// Arc length of the whole centre curve.
    pub fn length(&self) -> f32 {
        self.samples[self.samples.len() - 1].s
    }

    /// The frame at fraction `frac` (of surface length) through segment `seg`.
    pub fn at(&self, seg: usize, frac: f32) -> Frame {
        let base = seg * SAMPLES;
        let (s0, s1) = (self.surf[base], self.surf[base + SAMPLES]);
        let target = s0 + frac.clamp(0.0, 1.0) * (s1 - s0);
        let mut j = base;
        while j + 1 < base + SAMPLES && self.surf[j + 1] < target {
            j += 1;
        }
        let span = self.surf[j + 1] - self.surf[j];
        let f = if span > 0.0 {
            ((target - self.surf[j]) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (a, b) = (self.samples[j], self.samples[j + 1]);
        let t = a.t.lerp(b.t, f).normalize();
        let u = a.u.lerp(b.u, f);
        let u = (u - t * u.dot(t)).normalize();
        Frame {
            pos: a.pos.lerp(b.pos, f),
            t,
            u,
            ru: a.ru + (b.ru - a.ru) * f,
            rv: a.rv + (b.rv - a.rv) * f,
            s: a.s + (b.s - a.s) * f,
        }
    }

    /// Intervals per span for a ring spacing of about `h`, where the spans run between the stations
    /// `keys` (ascending, first 0, last the final station): at least one per span, so that every key
    /// station (where joints and material borders sit) gets a ring; the others only shape the curve.
    pub fn ring_counts(&self, keys: &[usize], h: f32) -> Vec<u32> {
        keys.windows(2)
            .map(|w| {
                let len: f32 = (w[0]..w[1]).map(|seg| self.segment_length(seg)).sum();
                ((len / h).round() as u32).max(1)
            })
            .collect()
    }

    /// The rings for `counts` intervals per span between `keys`, spaced evenly in surface length
    /// within each span, each with the segment it lies in: first ring at the first station, last at
    /// the last.
    pub fn rings(&self, keys: &[usize], counts: &[u32]) -> Vec<(usize, Frame)> {
        let mut out = Vec::with_capacity(counts.iter().sum::<u32>() as usize + 1);
        for (w, &m) in keys.windows(2).zip(counts) {
            let lens: Vec<f32> = (w[0]..w[1]).map(|seg| self.segment_length(seg)).collect();
            let total: f32 = lens.iter().sum();
            for i in 0..m {
                let mut at = total * i as f32 / m as f32;
                let mut seg = w[0];
                for &l in &lens[..lens.len() - 1] {
                    if at < l {
                        break;
                    }
                    at -= l;
                    seg += 1;
                }
                let l = lens[seg - w[0]];
                let frac = if l > 0.0 { at / l } else { 0.0 };
                out.push((seg, self.at(seg, frac)));
            }
        }
        let last = self.segments - 1;
        out.push((last, self.at(last, 1.0)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_curve_has_exact_length_and_fixed_frame() {
        let st = [
            Station::round([0.0, 0.0, 0.0], 0.1),
            Station::round([0.0, 1.0, 0.0], 0.1),
            Station::round([0.0, 2.0, 0.0], 0.1),
        ];
        let c = Curve::new("test", &st, Vec3::X).unwrap();
        assert!((c.length() - 2.0).abs() < 1e-4);
        let f = c.at(1, 0.5);
        assert!((f.pos - Vec3::new(0.0, 1.5, 0.0)).length() < 1e-4);
        assert!((f.u - Vec3::X).length() < 1e-5);
        assert!((f.v() - Vec3::NEG_Z).length() < 1e-5);
        assert_eq!(c.ring_counts(&[0, 1, 2], 0.25), vec![4, 4]);
        assert_eq!(c.rings(&[0, 1, 2], &[4, 4]).len(), 9);
        // One span over both segments: rings cross the middle station.
        assert_eq!(c.ring_counts(&[0, 2], 0.5), vec![4]);
        let r = c.rings(&[0, 2], &[3]);
        assert_eq!(r.len(), 4);
        assert_eq!(r[2].0, 1);
        assert!((r[1].1.pos.y - 2.0 / 3.0).abs() < 1e-3);
    }

    #[test]
    fn bent_curve_keeps_the_bend_axis() {
        // Down, then forward: the frame axis along X stays X.
        let st = [
            Station::round([0.0, 1.0, 0.0], 0.05),
            Station::round([0.0, 0.1, 0.0], 0.05),
            Station::round([0.0, 0.0, 0.3], 0.05),
        ];
        let c = Curve::new("test", &st, Vec3::X).unwrap();
        for seg in 0..2 {
            for k in 0..=4 {
                let f = c.at(seg, k as f32 / 4.0);
                assert!((f.u - Vec3::X).length() < 1e-4, "{f:?}");
            }
        }
    }

    #[test]
    fn bad_stations_are_errors() {
        let p = Station::round([0.0, 0.0, 0.0], 0.1);
        assert!(Curve::new("t", &[p], Vec3::X).is_err());
        assert!(Curve::new("t", &[p, p], Vec3::X).is_err());
        let q = Station::round([1.0, 0.0, 0.0], 0.1);
        assert!(Curve::new("t", &[p, q], Vec3::X).is_err());
    }
}
