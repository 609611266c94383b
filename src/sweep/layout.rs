//! Where each instance sits in the store, and how a sweep is cut into groups that stream.
//!
//! The store's grid is C-ordered over (airspeed, beta0, the further axes in their order),
//! while the instances run point by point: (point, airspeed, beta0). A *position* is an
//! index in the store's order; `SweepPlan::instance_at` maps it to the instance.
//!
//! The store is chunked (`chunk_shape`) with its trailing dimensions whole, one dimension
//! cut, and ones before it, so every chunk is a run of consecutive positions. A *group* is
//! a run of whole chunks: the engine marches one group while the store writes the one
//! before, and nothing of a group stays in memory once it is written.

use std::ops::Range;

use serde::Serialize;

/// Instances a chunk holds by default (`sweep.chunk_instances`; its trailing dimensions whole): 0.5 MB of one f64 field,
/// 8 MB of the Poincare points at 16 per instance, before compression.
pub const INSTANCES_PER_CHUNK: u64 = 1 << 16;

/// Instances a group holds at most on a hardware GPU (whole chunks; a chunk larger than
/// this is one group): four chunks of `INSTANCES_PER_CHUNK`, enough to fill a large
/// GPU (an H100 keeps 270 336 threads resident).
pub const GROUP_INSTANCES: usize = 4 * INSTANCES_PER_CHUNK as usize;

/// A group on the CPU engine or a CPU rasteriser (lavapipe): one chunk, which keeps every
/// core busy with a quarter of the results in flight (about 1 KB an instance while it is
/// marched and written: `docs/performance-log.md`).
pub const CPU_GROUP_INSTANCES: usize = INSTANCES_PER_CHUNK as usize;

/// Where one instance sits in the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InstanceMeta {
    pub speed_m_s: f64,
    pub beta0_rad: f64,
    pub speed_index: usize,
    pub beta_index: usize,
    /// The grid point over the further axes (`SweepPlan::axes`; 0 without axes).
    pub point_index: usize,
}

/// The chunk shape of a grid `shape`: whole trailing dimensions while they fit in
/// `per_chunk` elements, then as much of the next as fits, then ones.
pub fn chunk_shape(shape: &[u64], per_chunk: u64) -> Vec<u64> {
    let mut room = per_chunk.max(1);
    let mut out = vec![1; shape.len()];
    for (c, &n) in out.iter_mut().zip(shape).rev() {
        *c = n.clamp(1, room.max(1));
        room /= (*c).max(1);
        if *c < n {
            break;
        }
    }
    out
}

/// One chunk: its positions, and the region of the grid they fill (start and shape).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Chunk {
    pub positions: Range<usize>,
    pub start: Vec<u64>,
    pub shape: Vec<u64>,
}

impl Chunk {
    /// Its indices in the chunk grid of chunk shape `chunks`.
    pub fn index(&self, chunks: &[u64]) -> Vec<u64> {
        self.start.iter().zip(chunks).map(|(a, c)| a / c).collect()
    }
}

/// The chunks of a grid `shape` cut by `chunk_shape`'s `chunks`, in the store's order.
pub fn chunks(shape: &[u64], chunks: &[u64]) -> Vec<Chunk> {
    // The cut dimension: the last one not whole (0 when every one is).
    let d = (0..shape.len()).rev().find(|&k| chunks[k] < shape[k]).unwrap_or(0);
    let trail: u64 = shape[d + 1..].iter().product();
    let lead: u64 = shape[..d].iter().product();
    let (n, c) = (shape[d], chunks[d].max(1));
    let mut out = Vec::new();
    for l in 0..lead {
        let mut start = unravel(l, &shape[..d]);
        start.push(0);
        start.extend(std::iter::repeat_n(0, shape.len() - d - 1));
        for j in (0..n).step_by(c as usize) {
            let len = c.min(n - j);
            start[d] = j;
            let mut region = vec![1; d];
            region.push(len);
            region.extend_from_slice(&shape[d + 1..]);
            let first = ((l * n + j) * trail) as usize;
            out.push(Chunk { positions: first..first + (len * trail) as usize, start: start.clone(), shape: region });
        }
    }
    out
}

/// The C-order multi-index of `flat` in `shape`.
fn unravel(mut flat: u64, shape: &[u64]) -> Vec<u64> {
    let mut out = vec![0; shape.len()];
    for (o, &n) in out.iter_mut().zip(shape).rev() {
        *o = flat % n.max(1);
        flat /= n.max(1);
    }
    out
}

/// Runs of whole chunks of about `instances` positions each (at least one chunk a group).
pub fn groups(chunks: &[Chunk], instances: usize) -> Vec<Range<usize>> {
    let mut out: Vec<Range<usize>> = Vec::new();
    for c in chunks {
        match out.last_mut() {
            Some(g) if g.end == c.positions.start && g.len() + c.positions.len() <= instances.max(1) => {
                g.end = c.positions.end;
            }
            _ => out.push(c.positions.clone()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_keep_the_trailing_dimensions_whole_while_they_fit() {
        assert_eq!(chunk_shape(&[251, 81], 1 << 16), vec![251, 81]);
        assert_eq!(chunk_shape(&[1000, 100, 10], 1 << 16), vec![65, 100, 10]);
        assert_eq!(chunk_shape(&[10, 100_000], 1 << 16), vec![1, 65_536]);
        assert_eq!(chunk_shape(&[3, 0], 8), vec![3, 1]);
    }

    /// Every chunk's positions are exactly the C-order positions of its region, and the
    /// chunks tile the grid in order: brute force over several shapes.
    #[test]
    fn each_chunk_is_a_run_of_positions_and_the_chunks_tile_the_grid() {
        for (shape, per) in [
            (vec![7u64, 5, 3], 20u64),
            (vec![7, 5, 3], 15),
            (vec![7, 5, 3], 1),
            (vec![7, 5, 3], 1000),
            (vec![4, 9], 5),
            (vec![1, 1, 13, 2], 6),
        ] {
            let c = chunk_shape(&shape, per);
            let list = chunks(&shape, &c);
            let mut next = 0;
            for ch in &list {
                assert_eq!(ch.positions.start, next, "{shape:?} {c:?}");
                next = ch.positions.end;
                let total: u64 = shape.iter().product();
                let expected: Vec<usize> = (0..total)
                    .filter(|&f| {
                        let ix = unravel(f, &shape);
                        ix.iter().zip(&ch.start).zip(&ch.shape).all(|((&i, &s), &n)| i >= s && i < s + n)
                    })
                    .map(|f| f as usize)
                    .collect();
                assert_eq!(expected, ch.positions.clone().collect::<Vec<_>>(), "{shape:?} {c:?} {ch:?}");
                assert!(ch.shape.iter().zip(&c).all(|(a, b)| a <= b));
            }
            assert_eq!(next as u64, shape.iter().product::<u64>());
        }
    }

    #[test]
    fn groups_are_runs_of_whole_chunks_up_to_their_size() {
        let shape = [10u64, 6];
        let list = chunks(&shape, &chunk_shape(&shape, 12));
        assert_eq!(list.len(), 5);
        assert_eq!(groups(&list, 25), vec![0..24, 24..48, 48..60]);
        assert_eq!(groups(&list, 1), (0..5).map(|k| 12 * k..12 * k + 12).collect::<Vec<_>>());
        assert_eq!(groups(&list, 1000), vec![0..60]);
    }
}
