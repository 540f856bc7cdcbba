//! Smooth skin weights along a tube: each joint drives a stretch of the tube (its bone), and across
//! every joint the weight passes from one bone to the next over a region about as wide as the tube.

use super::tube::Curve;
use crate::error::{CoreError, Result};
use crate::mesh::MAX_INFLUENCES;

/// Up to four joints and their weights, largest first, summing to 1; unused slots are joint 0 with
/// weight 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Skin {
    /// Joint indices.
    pub joints: [u16; MAX_INFLUENCES],
    /// Weights.
    pub weights: [f32; MAX_INFLUENCES],
}

impl Skin {
    /// Fully bound to joint `j`.
    pub fn single(j: u16) -> Skin {
        Skin {
            joints: [j, 0, 0, 0],
            weights: [1.0, 0.0, 0.0, 0.0],
        }
    }

    /// The weighted sum of `parts`, keeping the four largest influences and renormalizing.
    pub fn mix(parts: &[(Skin, f32)]) -> Skin {
        let mut acc: Vec<(u16, f32)> = Vec::with_capacity(8);
        for (skin, f) in parts {
            if *f <= 0.0 {
                continue;
            }
            for k in 0..MAX_INFLUENCES {
                let w = skin.weights[k] * f;
                if w <= 0.0 {
                    continue;
                }
                match acc.iter_mut().find(|(j, _)| *j == skin.joints[k]) {
                    Some(e) => e.1 += w,
                    None => acc.push((skin.joints[k], w)),
                }
            }
        }
        acc.retain(|(_, w)| *w > 1e-6);
        acc.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        acc.truncate(MAX_INFLUENCES);
        let sum: f32 = acc.iter().map(|(_, w)| w).sum();
        let mut out = Skin {
            joints: [0; MAX_INFLUENCES],
            weights: [0.0; MAX_INFLUENCES],
        };
        if sum <= 0.0 {
            // Only reachable with no positive part; the caller always passes one.
            return Skin::single(parts.first().map_or(0, |p| p.0.joints[0]));
        }
        for (k, (j, w)) in acc.into_iter().enumerate() {
            out.joints[k] = j;
            out.weights[k] = w / sum;
        }
        out
    }
}

/// `3x^2 - 2x^3` on `x` clamped to [0, 1].
pub(crate) fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Which joint drives each stretch of a tube, by arc length along its centre curve.
#[derive(Clone, Debug)]
pub(crate) struct Chain {
    /// `(start, joint, half-width of the blend at start)`, ascending starts; the first start is 0.
    regions: Vec<(f32, u16, f32)>,
}

impl Chain {
    /// The chain of `curve` where `spec[i] = (station, joint)` means that `joint` drives the tube from
    /// that station on. The blend across each border is `min(0.45 x the shorter neighbouring stretch,
    /// the tube's larger radius there)`, so neighbouring blends never overlap and a vertex has at most
    /// two chain influences.
    pub fn new(
        what: &str,
        curve: &Curve,
        stations: &[super::tube::Station],
        spec: &[(usize, u16)],
    ) -> Result<Chain> {
        if spec.is_empty() || spec[0].0 != 0 {
            return Err(CoreError::invalid(
                what,
                "the skin chain must start at station 0",
            ));
        }
        if spec.windows(2).any(|w| w[1].0 <= w[0].0) || spec.iter().any(|s| s.0 >= stations.len()) {
            return Err(CoreError::invalid(
                what,
                "the skin chain's stations must increase and lie on the tube",
            ));
        }
        let starts: Vec<f32> = spec.iter().map(|s| curve.station_s(s.0)).collect();
        let mut ends = starts[1..].to_vec();
        ends.push(curve.length());
        let lens: Vec<f32> = starts.iter().zip(&ends).map(|(a, b)| b - a).collect();
        let regions = spec
            .iter()
            .enumerate()
            .map(|(i, &(st, j))| {
                let w = if i == 0 {
                    0.0
                } else {
                    let r = stations[st].ru.max(stations[st].rv);
                    (0.45 * lens[i - 1].min(lens[i])).min(r)
                };
                (starts[i], j, w)
            })
            .collect();
        Ok(Chain { regions })
    }

    /// The skin at arc length `s`.
    pub fn at(&self, s: f32) -> Skin {
        for i in 1..self.regions.len() {
            let (start, joint, w) = self.regions[i];
            if w > 0.0 && (s - start).abs() < w {
                let t = smoothstep((s - start + w) / (2.0 * w));
                let prev = self.regions[i - 1].1;
                return Skin::mix(&[(Skin::single(prev), 1.0 - t), (Skin::single(joint), t)]);
            }
        }
        let i = self.regions.iter().rposition(|r| r.0 <= s).unwrap_or(0);
        Skin::single(self.regions[i].1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix_keeps_four_largest_and_normalizes() {
        let a = Skin {
            joints: [1, 2, 3, 0],
            weights: [0.5, 0.3, 0.2, 0.0],
        };
        let b = Skin {
            joints: [4, 5, 1, 0],
            weights: [0.6, 0.3, 0.1, 0.0],
        };
        let m = Skin::mix(&[(a, 0.5), (b, 0.5)]);
        assert!((m.weights.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(m.joints[0], 1); // 0.25 + 0.05
        assert!(m.weights.windows(2).all(|w| w[0] >= w[1]));
    }
}
