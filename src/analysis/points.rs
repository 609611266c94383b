//! The Poincare points a summary keeps, as a range of a block that many summaries share.
//!
//! A GPU batch decodes thousands to millions of summaries at once. Giving each its own
//! heap vector cost more of a 1000-instance batch's decode than the decoding itself (the
//! allocator, not the arithmetic: measured on lavapipe here), so a batch puts all its
//! points in one block and each summary keeps its range of it. The block keeps them as the
//! GPU's ring stores them, 8 bytes a point instead of the 24 of a `PoincarePoint`: the
//! decode runs cold after the kernel, and writing a third of the bytes is most of what it
//! can save. A single trajectory (the CPU mirror, the reference) owns a block of its own,
//! of `PoincarePoint`s, so the f64 reference keeps its f64 points.

use std::ops::Range;
use std::sync::Arc;

use serde::{Serialize, Serializer};

use super::PoincarePoint;

/// Where the points are kept.
enum Block {
    Points(Vec<PoincarePoint>),
    /// `[t_s, beta_rad]` in f32, as the GPU ring stores them: the time positive for a
    /// maximum, negative for a minimum.
    Ring(Vec<[f32; 2]>),
}

/// The point a GPU ring slot holds.
pub fn from_ring_slot([t, b]: [f32; 2]) -> PoincarePoint {
    PoincarePoint { t_s: f64::from(t.abs()), beta_rad: f64::from(b), maximum: t > 0.0 }
}

/// A summary's Poincare points, oldest first: a range of a shared block. Read by value
/// (`iter`, `get`), since a block of ring slots holds no `PoincarePoint` to lend.
#[derive(Clone)]
pub struct PoincarePoints {
    block: Arc<Block>,
    range: Range<usize>,
}

impl Block {
    fn len(&self) -> usize {
        match self {
            Block::Points(p) => p.len(),
            Block::Ring(s) => s.len(),
        }
    }
}

/// A block of GPU ring slots many summaries share (`PoincarePoints::of_ring_block`).
#[derive(Clone)]
pub struct RingBlock(Arc<Block>);

impl RingBlock {
    /// Slots as the GPU ring stores them, oldest first within each summary's range.
    pub fn new(slots: Vec<[f32; 2]>) -> Self {
        RingBlock(Arc::new(Block::Ring(slots)))
    }

    /// How many slots it holds.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl PoincarePoints {
    /// The slots `range` of `block`.
    ///
    /// # Panics
    /// When `range` is not within `block`.
    pub fn of_ring_block(block: &RingBlock, range: Range<usize>) -> Self {
        assert!(range.start <= range.end && range.end <= block.len(), "points {range:?} of a block of {}", block.len());
        PoincarePoints { block: Arc::clone(&block.0), range }
    }

    /// How many points.
    pub fn len(&self) -> usize {
        self.range.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.range.is_empty()
    }

    /// Point `i`, oldest first.
    pub fn get(&self, i: usize) -> Option<PoincarePoint> {
        (i < self.len()).then(|| match &*self.block {
            Block::Points(p) => p[self.range.start + i],
            Block::Ring(s) => from_ring_slot(s[self.range.start + i]),
        })
    }

    /// The points, oldest first.
    pub fn iter(&self) -> Iter<'_> {
        Iter(match &*self.block {
            Block::Points(p) => Slots::Points(p[self.range.clone()].iter()),
            Block::Ring(s) => Slots::Ring(s[self.range.clone()].iter()),
        })
    }

    /// The points in a vector of their own.
    pub fn to_vec(&self) -> Vec<PoincarePoint> {
        self.iter().collect()
    }
}

impl Default for PoincarePoints {
    fn default() -> Self {
        Vec::new().into()
    }
}

impl From<Vec<PoincarePoint>> for PoincarePoints {
    fn from(points: Vec<PoincarePoint>) -> Self {
        let range = 0..points.len();
        PoincarePoints { block: Arc::new(Block::Points(points)), range }
    }
}

impl PoincarePoints {
    /// The points of several summaries (`parts`, each oldest first) in one block, one
    /// allocation for them all: each summary's points, in the order of `parts`.
    pub fn in_one_block(parts: &[Vec<PoincarePoint>]) -> Vec<PoincarePoints> {
        let mut points = Vec::with_capacity(parts.iter().map(Vec::len).sum());
        let mut ranges = Vec::with_capacity(parts.len());
        for part in parts {
            ranges.push(points.len()..points.len() + part.len());
            points.extend_from_slice(part);
        }
        let block = Arc::new(Block::Points(points));
        ranges.into_iter().map(|range| PoincarePoints { block: Arc::clone(&block), range }).collect()
    }
}

/// The points of a `PoincarePoints`, by value.
#[derive(Clone)]
pub struct Iter<'a>(Slots<'a>);

#[derive(Clone)]
enum Slots<'a> {
    Points(std::slice::Iter<'a, PoincarePoint>),
    Ring(std::slice::Iter<'a, [f32; 2]>),
}

impl Iterator for Iter<'_> {
    type Item = PoincarePoint;
    fn next(&mut self) -> Option<PoincarePoint> {
        match &mut self.0 {
            Slots::Points(p) => p.next().copied(),
            Slots::Ring(s) => s.next().copied().map(from_ring_slot),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        match &self.0 {
            Slots::Points(p) => p.size_hint(),
            Slots::Ring(s) => s.size_hint(),
        }
    }
}

impl ExactSizeIterator for Iter<'_> {}

impl<'a> IntoIterator for &'a PoincarePoints {
    type Item = PoincarePoint;
    type IntoIter = Iter<'a>;
    fn into_iter(self) -> Iter<'a> {
        self.iter()
    }
}

/// Equal when the points are, however they are stored.
impl PartialEq for PoincarePoints {
    fn eq(&self, other: &Self) -> bool {
        self.len() == other.len() && self.iter().eq(other.iter())
    }
}

impl std::fmt::Debug for PoincarePoints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Serialize for PoincarePoints {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slot `k` of a test ring: maxima at even `k`, every value exact in f32.
    fn slot(k: usize) -> [f32; 2] {
        let t = 0.5 + k as f32;
        [if k.is_multiple_of(2) { t } else { -t }, -(k as f32) * 0.25]
    }

    fn point(k: usize) -> PoincarePoint {
        PoincarePoint { t_s: 0.5 + k as f64, beta_rad: -(k as f64) * 0.25, maximum: k.is_multiple_of(2) }
    }

    #[test]
    fn a_range_of_ring_slots_reads_and_compares_like_its_own_vector_of_points() {
        let block = RingBlock::new((0..10).map(slot).collect());
        let mid = PoincarePoints::of_ring_block(&block, 3..7);
        let own = PoincarePoints::from((3..7).map(point).collect::<Vec<_>>());
        assert_eq!(mid.len(), 4);
        assert_eq!(mid.get(0), Some(point(3)));
        assert_eq!(mid.get(3), Some(point(6)));
        assert_eq!(mid.get(4), None);
        assert_eq!(own.get(1), Some(point(4)));
        assert_eq!(mid.to_vec(), (3..7).map(point).collect::<Vec<_>>());
        assert_eq!(mid, own);
        assert_eq!(own, mid);
        assert_ne!(mid, PoincarePoints::of_ring_block(&block, 3..6));
        assert_ne!(mid, PoincarePoints::of_ring_block(&block, 4..8));
        assert_eq!(format!("{mid:?}"), format!("{:?}", (3..7).map(point).collect::<Vec<_>>()));
        assert_eq!(format!("{own:?}"), format!("{mid:?}"));
        assert_eq!(
            serde_json::to_string(&mid).unwrap(),
            serde_json::to_string(&(3..7).map(point).collect::<Vec<_>>()).unwrap()
        );
        assert_eq!(serde_json::to_string(&own).unwrap(), serde_json::to_string(&mid).unwrap());
        assert!(PoincarePoints::of_ring_block(&block, 10..10).is_empty() && PoincarePoints::default().is_empty());
        assert_eq!((&mid).into_iter().len(), 4);
        assert_eq!(own.iter().len(), 4);
    }

    #[test]
    fn summaries_sharing_one_block_each_read_their_own_points() {
        let parts: Vec<Vec<PoincarePoint>> = vec![(0..3).map(point).collect(), Vec::new(), (3..7).map(point).collect()];
        let shared = PoincarePoints::in_one_block(&parts);
        assert_eq!(shared.len(), 3);
        for (points, part) in shared.iter().zip(&parts) {
            assert_eq!(points.to_vec(), *part);
            assert_eq!(*points, PoincarePoints::from(part.clone()));
        }
        assert!(shared[1].is_empty());
        assert_eq!(shared[2].get(0), Some(point(3)));
        assert!(Arc::ptr_eq(&shared[0].block, &shared[2].block), "one block for all");
        assert!(PoincarePoints::in_one_block(&[]).is_empty());
    }

    #[test]
    fn a_ring_slot_says_maximum_by_the_sign_of_its_time() {
        assert_eq!(from_ring_slot([2.5, -0.125]), PoincarePoint { t_s: 2.5, beta_rad: -0.125, maximum: true });
        assert_eq!(from_ring_slot([-2.5, 0.125]), PoincarePoint { t_s: 2.5, beta_rad: 0.125, maximum: false });
        // A turning point at t = 0 cannot carry a sign: it reads as a minimum.
        assert!(!from_ring_slot([0.0, 1.0]).maximum);
    }

    #[test]
    #[should_panic(expected = "points 8..11 of a block of 10")]
    fn a_range_past_the_block_is_refused() {
        let block = RingBlock::new((0..10).map(slot).collect());
        let _ = PoincarePoints::of_ring_block(&block, 8..11);
    }
}
