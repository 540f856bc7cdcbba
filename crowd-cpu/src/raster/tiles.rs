//! Binning triangles into tiles and rasterizing one tile's depth and visibility.
//!
//! A tile is a band of [`TILE_ROWS`] rows across the whole target: each band is one contiguous slice
//! of every image, so rayon can hand bands to threads with safe `chunks_mut`, and a band of a 1280-wide
//! target (colour, depth, ids, visibility: 320 KiB) stays in a core's cache.
//!
//! Determinism: triangles are binned in fixed-size chunks of the setup list (the chunk size does not
//! depend on the thread count), and a tile walks the chunks in order and each chunk's list in order, so
//! every tile sees its triangles in primitive order, the order a GPU honours. With the depth test Less,
//! the first of two triangles at equal depth keeps the pixel, on either backend, with any thread count.

use super::setup::{SetupTri, ONE};
use rayon::prelude::*;

/// Rows per tile.
pub const TILE_ROWS: u32 = 16;

/// Setup triangles per binning chunk.
pub const BIN_CHUNK: usize = 16 * 1024;

/// The visibility value of a pixel no triangle has won in this draw.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// One chunk's triangles sorted by tile (a counting sort): tile `t` holds
/// `items[offsets[t]..offsets[t + 1]]`, indices into the whole setup list.
#[derive(Clone, Debug, Default)]
struct ChunkBins {
    offsets: Vec<u32>,
    items: Vec<u32>,
}

/// The tile lists of a frame, reused from draw to draw.
#[derive(Clone, Debug, Default)]
pub struct Bins {
    chunks: Vec<ChunkBins>,
    tiles: usize,
}

impl Bins {
    /// Bins `tris` into `tiles` bands of [`TILE_ROWS`] rows, each triangle into every band its pixel
    /// bounds reach.
    pub fn build(&mut self, tris: &[SetupTri], tiles: usize) {
        let n_chunks = tris.len().div_ceil(BIN_CHUNK);
        self.chunks.resize_with(n_chunks, ChunkBins::default);
        self.tiles = tiles;
        self.chunks
            .par_iter_mut()
            .zip(tris.par_chunks(BIN_CHUNK))
            .enumerate()
            .for_each(|(k, (bins, chunk))| {
                let base = (k * BIN_CHUNK) as u32;
                bins.offsets.clear();
                bins.offsets.resize(tiles + 1, 0);
                for t in chunk {
                    let (a, b) = band_range(t);
                    for n in &mut bins.offsets[a + 1..=b + 1] {
                        *n += 1;
                    }
                }
                for i in 0..tiles {
                    bins.offsets[i + 1] += bins.offsets[i];
                }
                bins.items.clear();
                bins.items.resize(bins.offsets[tiles] as usize, 0);
                // Fill with a cursor per tile (offsets[i] moves to the end of tile i, then is restored).
                let mut cursor: Vec<u32> = bins.offsets[..tiles].to_vec();
                for (i, t) in chunk.iter().enumerate() {
                    let (a, b) = band_range(t);
                    for c in &mut cursor[a..=b] {
                        bins.items[*c as usize] = base + i as u32;
                        *c += 1;
                    }
                }
            });
    }

    /// The triangles of tile `tile`, in primitive order, as one list per chunk.
    pub fn tile(&self, tile: usize) -> impl Iterator<Item = &[u32]> + '_ {
        self.chunks.iter().map(move |c| {
            if tile < self.tiles {
                &c.items[c.offsets[tile] as usize..c.offsets[tile + 1] as usize]
            } else {
                &[][..]
            }
        })
    }
}

#[inline]
fn band_range(t: &SetupTri) -> (usize, usize) {
    (
        (t.bbox[1] as u32 / TILE_ROWS) as usize,
        (t.bbox[3] as u32 / TILE_ROWS) as usize,
    )
}

/// Rasterizes triangle `index` into the band starting at row `band_y0` (`depth` and `vis` are the
/// band's rows, `width` pixels each): every covered pixel centre whose depth is Less than the stored
/// one takes the triangle's depth and index. Returns the number of covered samples (fragments).
#[inline]
pub fn raster_triangle(
    tri: &SetupTri,
    index: u32,
    band_y0: u32,
    width: u32,
    depth: &mut [f32],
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
    for py in ry0..=ry1 {
        let row = ((py - band_y0) * width) as usize;
        // Biased edge values: covered iff all three are >= 0 (the top-left rule folded in).
        let mut e = [0i64; 3];
        for i in 0..3 {
            e[i] = edges[i].at_pixel(x0 as i64, py as i64) + edges[i].bias;
        }
        for px in x0..=x1 {
            if (e[0] | e[1] | e[2]) >= 0 {
                let w1 = (e[1] - edges[1].bias) as f32;
                let w2 = (e[2] - edges[2].bias) as f32;
                // Depth is linear in screen space (z/w): the barycentric blend of the vertices' z/w,
                // clamped to the viewport's depth range like a GPU's fragment depth.
                let z = (z0 + (w1 * dz1 + w2 * dz2) * inv_area).clamp(0.0, 1.0);
                let i = row + px as usize;
                fragments += 1;
                if z < depth[i] {
                    depth[i] = z;
                    vis[i] = index;
                }
            }
            e[0] += step[0];
            e[1] += step[1];
            e[2] += step[2];
        }
    }
    fragments
}
