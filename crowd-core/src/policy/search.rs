//! [`ErrorSearch`]: [`levels::level_for_error`] made cheap for the per-candidate loop of the `screen`
//! policy, with the same result for every threshold (a table lookup replaces the binary search).
//!
//! Why: `level_for_error` binary-searches the error table (`vertex_count + 1` entries, about 12
//! steps), and its branches follow the candidates' distances, so they mispredict; that search was
//! most of `screen`'s time at a million instances. The table holds only a few distinct values
//! (the default characters: 44 to 81 runs of equal errors), so the answer is found from a short
//! list of run starts, entered through a bucket table indexed by the threshold's float bits.
//!
//! Exactness: for a non-increasing table without NaN, `partition_point(|x| x > e)` is the number of
//! entries greater than `e`, which is also the number of run starts greater than `e` plus the
//! lengths of their runs, i.e. the first run start whose value is at most `e`. For non-negative
//! thresholds the float bits order as the values do, so the count at the largest threshold of a
//! bucket is a lower bound for every threshold in it, and a short upward scan finishes it. Tables
//! that are not non-increasing, hold a NaN or a negative error, and thresholds that are negative or
//! NaN, take [`levels::level_for_error`] itself.

use super::levels;

/// Bits of `+inf`: non-negative floats (and only those, with `+inf`) have bits at most this.
const INF_BITS: u32 = 0x7f80_0000;
/// At most this many buckets per character (a few kilobytes).
const MAX_BUCKETS: u32 = 1024;
/// Buckets never finer than `2^MIN_SHIFT` float bit patterns (128 per octave).
const MIN_SHIFT: u32 = 16;

/// One character's error table prepared for [`ErrorSearch::level`] (built once per frame by
/// `SelectInput::new`; a few microseconds).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ErrorSearch {
    /// Whether the table qualified (see the module doc); if not, every query takes the reference.
    fast: bool,
    /// The tables this was built from (`error`'s then `level_up`'s address and length), to refuse
    /// tables it was not made for: the fast path answers from copies of both.
    built_for: [usize; 4],
    /// Values of the run starts of the error table, strictly decreasing, then `-inf`.
    x: Vec<f32>,
    /// `level_up[min(k, v)]` of each run start `k`, then `level_up[min(len, v)]`.
    level: Vec<u32>,
    /// Runs with a positive value (`x[..positive]` are `> 0`).
    positive: u32,
    /// Bits of `x[0]`: thresholds at or above it select `level[0]`.
    hi: u32,
    /// Bits of the smallest positive value: thresholds below it count every positive run.
    lo: u32,
    /// Bucket of bits `u` is `(u >> shift) - base`.
    shift: u32,
    /// `lo >> shift`.
    base: u32,
    /// Per bucket, the number of runs greater than the largest threshold of the bucket.
    bucket: Vec<u32>,
}

/// The tables of a qualifying [`ErrorSearch`] (see [`ErrorSearch::parts`]).
#[derive(Clone, Copy, Debug)]
pub struct SearchParts<'a> {
    /// Bits of the largest error: thresholds at or above it take run 0.
    pub hi: u32,
    /// Bits of the smallest positive error: thresholds below it take run `positive`.
    pub lo: u32,
    /// Bucket of bits `u` is `(u >> shift) - base`.
    pub shift: u32,
    /// `lo >> shift`.
    pub base: u32,
    /// Runs with a positive value.
    pub positive: u32,
    /// Per bucket, the run to start scanning from.
    pub bucket: &'a [u32],
    /// Values of the run starts, strictly decreasing, then `-inf`.
    pub x: &'a [f32],
    /// The level of each run.
    pub level: &'a [u32],
}

impl ErrorSearch {
    /// Prepares `error` (non-increasing, one entry per level) with its `level_up` table.
    pub fn new(error: &[f32], level_up: &[u32]) -> Self {
        let built_for = Self::key(error, level_up);
        let decreasing = error.windows(2).all(|w| w[0] >= w[1]);
        let clean = error.iter().all(|x| !x.is_nan() && *x >= 0.0);
        if level_up.is_empty() || !decreasing || !clean {
            return ErrorSearch {
                built_for,
                ..Default::default()
            };
        }
        let v = level_up.len() - 1;
        let mut x = Vec::new();
        let mut level = Vec::new();
        for (k, &e) in error.iter().enumerate() {
            if k == 0 || e != error[k - 1] {
                x.push(e);
                level.push(level_up[k.min(v)]);
            }
        }
        let positive = x.iter().filter(|&&e| e > 0.0).count() as u32;
        level.push(level_up[error.len().min(v)]);
        x.push(f32::NEG_INFINITY);
        let mut s = ErrorSearch {
            fast: true,
            built_for,
            x,
            level,
            positive,
            ..Default::default()
        };
        if positive > 0 {
            s.hi = s.x[0].to_bits();
            s.lo = s.x[positive as usize - 1].to_bits();
        }
        // Buckets cover the thresholds in [lo, hi) (none when a single positive run).
        if s.hi > s.lo {
            s.shift = MIN_SHIFT;
            while ((s.hi - 1) >> s.shift) - (s.lo >> s.shift) + 1 > MAX_BUCKETS {
                s.shift += 1;
            }
            s.base = s.lo >> s.shift;
            let buckets = ((s.hi - 1) >> s.shift) - s.base + 1;
            s.bucket = (0..buckets)
                .map(|b| {
                    // The largest threshold of the bucket, below `hi`.
                    let top = ((((b + s.base) as u64 + 1) << s.shift) - 1).min(s.hi as u64 - 1);
                    s.runs_above(f32::from_bits(top as u32))
                })
                .collect();
        }
        s
    }

    /// The prepared tables, for a backend that runs [`Self::level`]'s steps itself (a SIMD
    /// kernel): `None` when the table did not qualify (every threshold then takes
    /// [`levels::level_for_error`]). For a non-negative, non-NaN threshold of bits `u`, the run
    /// is `0` when `u >= hi`, `positive` when `u < lo`, else `bucket[(u >> shift) - base]`; the
    /// scan then moves on while `x[run] > e`, and the level is `level[run]`.
    pub fn parts(&self) -> Option<SearchParts<'_>> {
        self.fast.then_some(SearchParts {
            hi: self.hi,
            lo: self.lo,
            shift: self.shift,
            base: self.base,
            positive: self.positive,
            bucket: &self.bucket,
            x: &self.x,
            level: &self.level,
        })
    }

    /// Whether this was built from exactly `error` and `level_up` (the same slices of the same
    /// tables).
    #[inline]
    pub fn is_for(&self, error: &[f32], level_up: &[u32]) -> bool {
        self.built_for == Self::key(error, level_up)
    }

    /// The addresses and lengths of the two tables.
    #[inline]
    fn key(error: &[f32], level_up: &[u32]) -> [usize; 4] {
        [
            error.as_ptr() as usize,
            error.len(),
            level_up.as_ptr() as usize,
            level_up.len(),
        ]
    }

    /// The number of run starts greater than `e` (for building; `x` is strictly decreasing, so
    /// these are a prefix).
    fn runs_above(&self, e: f32) -> u32 {
        self.x.partition_point(|&x| x > e) as u32
    }

    /// [`levels::level_for_error`]`(error, level_up, e)`, for the `error` and `level_up` this was
    /// built from.
    #[inline(always)]
    pub fn level(&self, error: &[f32], level_up: &[u32], e: f32) -> u32 {
        let u = e.to_bits();
        if !self.fast || u > INF_BITS {
            // Negative or NaN threshold, or a table this does not cover.
            return reference(error, level_up, e);
        }
        let c = if u >= self.hi {
            // At or above the largest error (also: no positive error at all, hi = 0).
            0
        } else if u < self.lo {
            self.positive
        } else {
            let mut c = self.bucket[((u >> self.shift) - self.base) as usize];
            // The first two steps of the scan without a branch: whether the threshold passes a
            // run start inside its bucket follows the instances' distances, which a branch
            // predictor cannot, and few buckets hold more than two run starts. Never past the
            // -inf sentinel (no threshold here is below it), where the scan ends at the latest.
            c += (self.x[c as usize] > e) as u32;
            c += (self.x[c as usize] > e) as u32;
            while self.x[c as usize] > e {
                c += 1;
            }
            c
        };
        self.level[c as usize]
    }
}

/// The slow path, kept out of the per-candidate loop.
#[cold]
#[inline(never)]
fn reference(error: &[f32], level_up: &[u32], e: f32) -> u32 {
    levels::level_for_error(error, level_up, e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every entry, its neighbours in f32 and a spread of other thresholds.
    fn thresholds(error: &[f32]) -> Vec<f32> {
        let mut t = vec![
            0.0,
            -0.0,
            -1.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
            1e-40,
            f32::MAX,
        ];
        for &e in error {
            let b = e.to_bits();
            t.extend([e, e * 0.5, e * 2.0]);
            t.extend([b.wrapping_add(1), b.wrapping_sub(1)].map(f32::from_bits));
        }
        for k in -150..130 {
            t.push(1.37f32.powi(k));
        }
        t
    }

    fn check(error: &[f32], level_up: &[u32]) {
        let s = ErrorSearch::new(error, level_up);
        assert!(s.is_for(error, level_up));
        for e in thresholds(error) {
            assert_eq!(
                s.level(error, level_up, e),
                levels::level_for_error(error, level_up, e),
                "threshold {e:e} ({:#x}) on {error:?}",
                e.to_bits()
            );
        }
    }

    #[test]
    fn agrees_with_the_binary_search() {
        const UP: [u32; 7] = [0, 2, 2, 3, 6, 6, 6];
        check(&[9.0, 4.0, 4.0, 1.0, 0.5, 0.5, 0.0], &UP);
        check(&[9.0, 4.0, 4.0, 1.0, 0.5, 0.5, 0.25], &UP);
        check(&[0.0; 7], &UP);
        check(&[f32::INFINITY, 4.0, 4.0, 1.0, 0.5, 1e-30, 0.0], &UP);
        check(&[1e30, 1e20, 1e10, 1.0, 1e-10, 1e-20, 1e-38], &UP);
        check(&[3.0, 3.0, 3.0, 3.0, 3.0, 3.0, 3.0], &UP);
        // Not the shape it wants: the reference answers.
        check(&[1.0, 2.0, 0.5, 0.4, 0.3, 0.2, 0.0], &UP);
        check(&[1.0, f32::NAN, 0.5, 0.4, 0.3, 0.2, 0.0], &UP);
        check(&[1.0, 0.5, 0.4, 0.3, 0.2, 0.0, -1.0], &UP);
        // Shorter or longer error tables than level_up.
        check(&[9.0, 4.0, 1.0], &UP);
        check(&[9.0, 4.0, 4.0, 1.0, 0.5, 0.5, 0.2, 0.1, 0.0], &UP);
        check(&[], &UP);
    }

    #[test]
    fn agrees_on_long_tables_with_many_runs() {
        // Runs of varying length, spanning 30 octaves, and a level_up with gaps.
        let mut error = Vec::new();
        let mut x = 1.5f32;
        for k in 0..3000u32 {
            if k % (1 + k % 7) == 0 {
                x *= 0.993;
            }
            error.push(if k == 2999 { 0.0 } else { x });
        }
        let up: Vec<u32> = (0..3000u32).map(|k| (k | 3).min(2999)).collect();
        check(&error, &up);
        let mut tiny: Vec<f32> = error.iter().map(|e| e * 1e-25).collect();
        check(&tiny, &up);
        tiny[0] = 1e20;
        check(&tiny, &up);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 64, ..Default::default() })]

        /// Random non-increasing tables (runs of equal values, zeros at the end or not) and
        /// random thresholds, including exact table values.
        #[test]
        fn agrees_on_random_tables(
            steps in proptest::collection::vec((0.0f32..1.0, 1usize..40), 1..60),
            scale_exp in -30i32..30,
            zeros in 0usize..3,
            gaps in proptest::collection::vec(0u32..4, 1..300),
            probes in proptest::collection::vec(-1.0f32..2.0, 32),
        ) {
            let scale = 2f32.powi(scale_exp);
            let mut x = scale;
            let mut error = Vec::new();
            for (f, run) in steps {
                x *= f;
                error.extend(std::iter::repeat_n(x, run));
            }
            error.extend(std::iter::repeat_n(0.0, zeros));
            let mut up = Vec::new();
            let mut l = 0u32;
            for k in 0..error.len() as u32 {
                l = l.max(k) + gaps[k as usize % gaps.len()] % 2;
                up.push(l);
            }
            check(&error, &up);
            let s = ErrorSearch::new(&error, &up);
            for p in probes {
                let e = p * scale;
                proptest::prop_assert_eq!(
                    s.level(&error, &up, e),
                    levels::level_for_error(&error, &up, e)
                );
            }
        }
    }

    #[test]
    fn refuses_another_table() {
        let a = [1.0f32, 0.5, 0.0];
        let b = a;
        let up = [0, 1, 2];
        let up2 = up;
        let s = ErrorSearch::new(&a, &up);
        assert!(s.is_for(&a, &up));
        assert!(!s.is_for(&b, &up));
        assert!(!s.is_for(&a[..2], &up));
        // The fast path answers from its copy of level_up: another level_up is refused too.
        assert!(!s.is_for(&a, &up2));
        assert!(!s.is_for(&a, &up[..2]));
    }
}
