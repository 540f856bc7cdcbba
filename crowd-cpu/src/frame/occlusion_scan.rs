//! The occlusion test's read of the depth pyramid, as the CPU runs it: most footprints the
//! default frame tests are small (sphere footprints of 8 to 31 pixels a side for 13,000 of its
//! 14,800 tested instances), and a flat scan of their texels at the level the test decides at
//! takes one or two 16-lane loads a row, where the hierarchical refinement
//! ([`DepthPyramid::occlusion_max`]) pushes, pops and reads texels one at a time down from a
//! level whose texels are larger than the footprint. Both decide exactly as the flat read
//! [`DepthPyramid::max_over_span`] does; wider or taller footprints keep the refinement, which
//! settles their inside with a few coarse texels.

use crowd_core::occlusion::{DepthPyramid, PixelRect};

/// The widest footprint, in texels of its test level, that [`PyramidRead::Rows`] scans flat
/// (a multiple of 16: up to four 16-lane loads a row).
pub const ROWS_MAX_WIDTH: u32 = 64;
/// The tallest footprint, in texel rows of its test level, that [`PyramidRead::Rows`] scans flat.
pub const ROWS_MAX_HEIGHT: u32 = 128;

/// How an occlusion test reads the pyramid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PyramidRead {
    /// [`DepthPyramid::occlusion_max`] for every footprint.
    Refine,
    /// Footprints at most [`ROWS_MAX_WIDTH`] x [`ROWS_MAX_HEIGHT`] texels at their test level
    /// scanned flat in 16-lane rows (AVX-512F), the others refined. Made only where the CPU has
    /// AVX-512F ([`PyramidRead::rows`]), so a read needs no check.
    Rows(RowsFeature),
}

/// Proof that this CPU has AVX-512F (the only way to make one is [`PyramidRead::rows`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowsFeature(());

impl PyramidRead {
    /// [`PyramidRead::Rows`] where this CPU has AVX-512F, else [`PyramidRead::Refine`].
    pub fn best() -> Self {
        Self::rows().unwrap_or(PyramidRead::Refine)
    }

    /// [`PyramidRead::Rows`], where this CPU has AVX-512F.
    pub fn rows() -> Option<Self> {
        rows_available().then_some(PyramidRead::Rows(RowsFeature(())))
    }

    /// What [`DepthPyramid::occlusion_max`] answers for `rect`, `depth` and `span`, read this
    /// way: `m` with `depth > m` exactly when `depth > pyramid.max_over_span(rect, span)`; when
    /// hidden, a max at least that read's, when not, a texel at or past `depth`.
    #[inline]
    pub fn occlusion_max(
        self,
        pyramid: &DepthPyramid,
        rect: PixelRect,
        depth: f32,
        span: u32,
    ) -> f32 {
        if let PyramidRead::Rows(RowsFeature(())) = self {
            if let Some((k, t)) = pyramid.test_texels(rect, span) {
                if t.x1 - t.x0 < ROWS_MAX_WIDTH && t.y1 - t.y0 < ROWS_MAX_HEIGHT {
                    // SAFETY: AVX-512F is present (a `RowsFeature` exists); `t` lies within
                    // level `k` (`test_texels`), so `t` halved lies within level `k + 1`.
                    #[cfg(target_arch = "x86_64")]
                    return unsafe { scan_two_levels(pyramid, k as usize, t, depth) };
                    #[cfg(not(target_arch = "x86_64"))]
                    let _ = k;
                }
            }
        }
        pyramid.occlusion_max(rect, depth, span)
    }
}

/// Whether [`PyramidRead::Rows`] can run here.
fn rows_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Rows of at least this many texels at the test level are read first one level up
/// ([`scan_two_levels`]).
const COARSE_FIRST_ROWS: u32 = 8;

/// [`scan_rows`] of `t` at level `k`, read first at level `k + 1` when `t` is tall enough
/// ([`COARSE_FIRST_ROWS`]): a texel there is the max of the 2 x 2 below, so a footprint hidden
/// there is hidden at `k` (the answer, that level's max, is at least `k`'s), for a quarter of
/// the loads; most tested footprints lie deep behind the crowd and are. Otherwise (a texel at
/// or past `depth` one level up, which may lie just outside `t`) level `k` decides.
///
/// # Safety
/// AVX-512F must be present and `t` within level `k` of `pyramid`.
#[cfg(target_arch = "x86_64")]
#[clippy::msrv = "1.89"]
#[target_feature(enable = "avx512f")]
unsafe fn scan_two_levels(pyramid: &DepthPyramid, k: usize, t: PixelRect, depth: f32) -> f32 {
    if t.y1 - t.y0 + 1 >= COARSE_FIRST_ROWS {
        if let Some(up) = pyramid.levels.get(k + 1) {
            let half = PixelRect {
                x0: t.x0 >> 1,
                y0: t.y0 >> 1,
                x1: t.x1 >> 1,
                y1: t.y1 >> 1,
            };
            let m = scan_rows(&up.texels, up.width as usize, half, depth);
            if depth > m {
                return m;
            }
        }
    }
    let level = &pyramid.levels[k];
    scan_rows(&level.texels, level.width as usize, t, depth)
}

/// The texels of `t` (at most [`ROWS_MAX_WIDTH`] wide) in `texels` (rows of `width`), row by
/// row from the top: the first row holding a texel at or past `depth` returns that row's max
/// (itself at or past `depth`); else the max of them all (0 for none), as `max_over_span` folds
/// it. (`max(x, acc)` keeps `acc` where `x` is NaN: the second operand is taken then.)
///
/// # Safety
/// AVX-512F must be present, `t` within `texels` (`t.x1 < width`, `(t.y1 + 1) * width <= len`).
// AVX-512 intrinsics are stable since 1.89 (as the fused pass's kernel).
#[cfg(target_arch = "x86_64")]
#[clippy::msrv = "1.89"]
#[target_feature(enable = "avx512f")]
unsafe fn scan_rows(texels: &[f32], width: usize, t: PixelRect, depth: f32) -> f32 {
    use std::arch::x86_64::*;
    const VECTORS: usize = ROWS_MAX_WIDTH as usize / 16;
    let len = t.x1 - t.x0 + 1;
    let vectors = len.div_ceil(16) as usize;
    let mut masks = [0u16; VECTORS];
    for (j, m) in masks.iter_mut().enumerate() {
        let n = len.saturating_sub(16 * j as u32);
        *m = if n >= 16 {
            0xFFFF
        } else {
            ((1u32 << n) - 1) as u16
        };
    }
    let dv = _mm512_set1_ps(depth);
    let mut acc = _mm512_setzero_ps();
    for y in t.y0 as usize..=t.y1 as usize {
        // SAFETY (of the loads): masked-off lanes are not read, and the lanes kept lie in the
        // row's `t.x0..=t.x1`, within the slice.
        let p = texels.as_ptr().add(y * width + t.x0 as usize);
        let mut row = _mm512_setzero_ps();
        let mut far = 0u16;
        for (j, &m) in masks[..vectors].iter().enumerate() {
            let a = _mm512_maskz_loadu_ps(m, p.add(16 * j));
            far |= _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(m, a, dv);
            row = _mm512_max_ps(a, row);
        }
        if far != 0 {
            return _mm512_reduce_max_ps(row);
        }
        acc = _mm512_max_ps(row, acc);
    }
    _mm512_reduce_max_ps(acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crowd_core::scene::rng::SplitMix64;

    /// On random pyramids (sizes whose rows are not a multiple of 16, depths with runs; a depth
    /// image holds no NaN, on which the refinement and the flat read differ), rectangles of every width up to past the flat scan's, near the image's right and
    /// bottom edges too, depths and spans: both reads decide as the flat `max_over_span`, and
    /// the row scan's hidden answer is at least that read's max (it, or one level up's).
    #[test]
    fn row_scans_decide_as_the_flat_read() {
        let mut rng = SplitMix64::new(21);
        let (mut scanned, mut exact) = (0, 0);
        for (w, h) in [
            (1280u32, 720u32),
            (37, 29),
            (16, 16),
            (17, 3),
            (1, 1),
            (200, 120),
        ] {
            let depth: Vec<f32> = (0..w * h)
                .map(|i| match rng.below(50) {
                    0..=20 => 0.3 + 0.01 * ((i / 7) % 5) as f32,
                    _ => rng.next_f32(),
                })
                .collect();
            let mut p = DepthPyramid::new();
            assert!(p.rebuild(w, h, &depth));
            for _ in 0..3000 {
                let rw = 1 + rng.below(80) as u32;
                let rh = 1 + rng.below(150) as u32;
                let x0 = rng.below(w as usize + 4) as u32;
                let y0 = rng.below(h as usize + 4) as u32;
                let rect = PixelRect {
                    x0,
                    y0,
                    x1: x0 + rw - 1,
                    y1: y0 + rh - 1,
                };
                let d = rng.next_f32() * 1.1;
                let span = [2u32, 3, 8, 64, u32::MAX][rng.below(5)];
                let flat = p.max_over_span(rect, span);
                let reads = [Some(PyramidRead::Refine), PyramidRead::rows()];
                for read in reads.into_iter().flatten() {
                    let m = read.occlusion_max(&p, rect, d, span);
                    assert_eq!(
                        d > m,
                        d > flat,
                        "{read:?} {w}x{h} {rect:?} depth {d} span {span}"
                    );
                    if d <= m {
                        assert!(m >= d, "{read:?}: a visible answer at or past the depth");
                    } else if read != PyramidRead::Refine {
                        let (_, t) = p.test_texels(rect, span).unwrap();
                        if t.x1 - t.x0 < ROWS_MAX_WIDTH && t.y1 - t.y0 < ROWS_MAX_HEIGHT {
                            scanned += 1;
                            // The flat max, or one level up's when that level hid it.
                            assert!(m >= flat, "{m} under the flat max {flat}");
                            exact += u32::from(m.to_bits() == flat.to_bits());
                        }
                    }
                }
            }
        }
        if rows_available() {
            assert!(scanned > 1000, "{scanned} hidden answers scanned flat");
            assert!(
                exact > 100 && exact < scanned,
                "{exact} of {scanned} at the flat max"
            );
        }
    }
}
