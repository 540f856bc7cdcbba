//! Binning triangles into tiles and rasterizing one tile's depth and visibility.
//!
//! A tile is a band of [`TILE_ROWS`] rows across the whole target: each band is one contiguous slice
//! of every image, so rayon can hand bands to threads with safe `chunks_mut`, and a band of a 1280-wide
//! target (colour, depth, ids, visibility: 320 KiB) stays in a core's cache.
//!
//! Determinism: triangles are set up and binned in chunks of a fixed number of source triangles (the
//! chunk size does not depend on the thread count), and a tile walks the chunks in order and each
//! chunk's list in order, so every tile sees its triangles in primitive order, the order a GPU honours.
//! With the depth test Less,
//! the first of two triangles at equal depth keeps the pixel, on either backend, with any thread count.

use super::setup::{SetupTri, ONE};

/// Rows per tile.
pub const TILE_ROWS: u32 = 16;

/// The visibility value of a pixel no triangle has won in this draw.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Bits of a visibility value that hold the triangle's index within its chunk; the chunk index is
/// above them. A chunk of `SETUP_CHUNK` (4096) source triangles makes at most 7 pieces of each.
pub const LOCAL_BITS: u32 = 15;

/// Sorts one chunk's triangles by tile (a counting sort): tile `t` holds
/// `items[offsets[t]..offsets[t + 1]]`, indices into `tris`, in order. Each triangle goes into every
/// band its pixel bounds reach.
pub fn bin_chunk(tris: &[SetupTri], tiles: usize, offsets: &mut Vec<u32>, items: &mut Vec<u16>) {
    offsets.clear();
    offsets.resize(tiles + 1, 0);
    for t in tris {
        let (a, b) = band_range(t);
        for n in &mut offsets[a + 1..=b + 1] {
            *n += 1;
        }
    }
    for i in 0..tiles {
        offsets[i + 1] += offsets[i];
    }
    items.clear();
    items.resize(offsets[tiles] as usize, 0);
    let mut cursor = offsets[..tiles].to_vec();
    for (i, t) in tris.iter().enumerate() {
        let (a, b) = band_range(t);
        for c in &mut cursor[a..=b] {
            items[*c as usize] = i as u16;
            *c += 1;
        }
    }
}

#[inline]
fn band_range(t: &SetupTri) -> (usize, usize) {
    (
        (t.bbox[1] as u32 / TILE_ROWS) as usize,
        (t.bbox[3] as u32 / TILE_ROWS) as usize,
    )
}

/// Triangles at least this many pixels wide find each row's covered span by solving the edge
/// functions instead of testing every pixel of their bounds.
const SPAN_WIDTH: u32 = 8;

/// The draw-order rank of a cleared pixel: nothing at equal depth replaces it (as with Less).
pub const ORDER_CLEAR: u32 = 0;
/// The ground's rank: it is drawn first, so it keeps a tie against any instance.
pub const ORDER_GROUND: u32 = 1;
/// The rank of a fragment whose draw gave no ranks: it never wins a tie (plain Less).
pub const ORDER_UNRANKED: u32 = u32::MAX;

/// The rank of instance `id` (its place in instance order), after the ground's.
#[inline]
pub fn order_of_instance(id: u32) -> u32 {
    id.saturating_add(2).min(ORDER_UNRANKED - 1)
}

/// Rasterizes triangle `index` into the band starting at row `band_y0` (`depth`, `order` and `vis`
/// are the band's rows, `width` pixels each): every covered pixel centre whose depth is Less than
/// the stored one, or equal with a lower `rank` than the stored fragment's, takes the triangle's
/// depth, rank and index. Returns the number of covered samples (fragments).
///
/// Why ranks: the first of two fragments at equal depth keeps the pixel under Less, so the image
/// depends on the order instances are drawn in. Drawn in instance order with ranks that grow with
/// it (`order_of_instance`), a later fragment never has a lower rank and the rule is Less exactly;
/// drawn in another order (occlusion's two phases), the ranks give the pixel to the fragment that
/// instance order would have, so the image is the same.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn raster_triangle(
    tri: &SetupTri,
    index: u32,
    rank: u32,
    band_y0: u32,
    width: u32,
    depth: &mut [f32],
    order: &mut [u32],
    vis: &mut [u32],
) -> u64 {
    let rows = (depth.len() / width as usize) as u32;
    let [x0, y0, x1, y1] = tri.bbox.map(u32::from);
    let ry0 = y0.max(band_y0);
    let ry1 = y1.min(band_y0 + rows - 1);
    if ry0 > ry1 {
        return 0;
    }
    let edges = tri.edges();
    let step = [edges[0].a * ONE, edges[1].a * ONE, edges[2].a * ONE];
    let z0 = tri.z[0];
    let dz1 = tri.z[1] - z0;
    let dz2 = tri.z[2] - z0;
    let inv_area = tri.inv_area;
    let mut fragments = 0;
    // Depth is linear in screen space (z/w): the barycentric blend of the vertices' z/w, clamped to
    // the viewport's depth range like a GPU's fragment depth. `e` are the biased edge values.
    let mut fragment = |i: usize, e: &[i64; 3]| {
        let w1 = (e[1] - edges[1].bias) as f32;
        let w2 = (e[2] - edges[2].bias) as f32;
        let z = (z0 + (w1 * dz1 + w2 * dz2) * inv_area).clamp(0.0, 1.0);
        let old = depth[i];
        let pass = z < old || (z == old && rank < order[i]);
        // Branch-free: overlapping depths make this branch unpredictable.
        depth[i] = if pass { z } else { old };
        order[i] = if pass { rank } else { order[i] };
        vis[i] = if pass { index } else { vis[i] };
    };
    let wide = x1 - x0 >= SPAN_WIDTH;
    for py in ry0..=ry1 {
        let row = ((py - band_y0) * width) as usize + x0 as usize;
        // Biased edge values at the row's first pixel: covered iff all three are >= 0 (the
        // top-left rule folded in).
        let mut e = [0i64; 3];
        for i in 0..3 {
            e[i] = edges[i].at_pixel(x0 as i64, py as i64) + edges[i].bias;
        }
        if wide {
            // The row's covered span, solved from the three edge functions (exact integers, so the
            // same pixels as the per-pixel test).
            let (mut lo, mut hi) = (0i64, (x1 - x0) as i64);
            for i in 0..3 {
                let a = step[i];
                if a > 0 {
                    if e[i] < 0 {
                        lo = lo.max((-e[i] + a - 1) / a);
                    }
                } else if a < 0 {
                    hi = if e[i] < 0 { -1 } else { hi.min(e[i] / -a) };
                } else if e[i] < 0 {
                    hi = -1;
                }
            }
            if lo > hi {
                continue;
            }
            let mut e = [0, 1, 2].map(|i| e[i] + step[i] * lo);
            for k in lo..=hi {
                fragment(row + k as usize, &e);
                e[0] += step[0];
                e[1] += step[1];
                e[2] += step[2];
            }
            fragments += (hi - lo + 1) as u64;
        } else {
            for k in 0..=(x1 - x0) as usize {
                if (e[0] | e[1] | e[2]) >= 0 {
                    fragment(row + k, &e);
                    fragments += 1;
                }
                e[0] += step[0];
                e[1] += step[1];
                e[2] += step[2];
            }
        }
    }
    fragments
}
