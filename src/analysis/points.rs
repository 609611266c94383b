//! The Poincare points a summary keeps, as a slice of a block that many summaries share.
//!
//! A GPU batch decodes thousands to millions of summaries at once. Giving each its own
//! heap vector cost more of a 1000-instance batch's decode than the decoding itself (the
//! allocator, not the arithmetic: measured on lavapipe here), so a batch puts all its
//! points in one block and each summary keeps its range of it. A single trajectory (the
//! CPU mirror, the reference) simply owns a block of its own.

use std::ops::{Deref, Range};
use std::sync::Arc;

use serde::{Serialize, Serializer};

use super::PoincarePoint;

/// A summary's Poincare points, oldest first: a range of a shared block. Reads as a slice.
#[derive(Clone, Default)]
pub struct PoincarePoints {
    block: Arc<Vec<PoincarePoint>>,
    range: Range<usize>,
}

impl PoincarePoints {
    /// The points `range` of `block`.
    ///
    /// # Panics
    /// When `range` is not within `block`.
    pub fn shared(block: &Arc<Vec<PoincarePoint>>, range: Range<usize>) -> Self {
        assert!(range.start <= range.end && range.end <= block.len(), "points {range:?} of a block of {}", block.len());
        PoincarePoints { block: Arc::clone(block), range }
    }
}

impl From<Vec<PoincarePoint>> for PoincarePoints {
    fn from(points: Vec<PoincarePoint>) -> Self {
        let range = 0..points.len();
        PoincarePoints { block: Arc::new(points), range }
    }
}

impl Deref for PoincarePoints {
    type Target = [PoincarePoint];
    fn deref(&self) -> &[PoincarePoint] {
        &self.block[self.range.clone()]
    }
}

impl<'a> IntoIterator for &'a PoincarePoints {
    type Item = &'a PoincarePoint;
    type IntoIter = std::slice::Iter<'a, PoincarePoint>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

/// Equal when the points are, wherever they are stored.
impl PartialEq for PoincarePoints {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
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

    fn point(k: usize) -> PoincarePoint {
        PoincarePoint { t_s: k as f64, beta_rad: -(k as f64), maximum: k.is_multiple_of(2) }
    }

    #[test]
    fn a_shared_range_reads_and_compares_like_its_own_vector() {
        let block = Arc::new((0..10).map(point).collect::<Vec<_>>());
        let mid = PoincarePoints::shared(&block, 3..7);
        let own = PoincarePoints::from((3..7).map(point).collect::<Vec<_>>());
        assert_eq!(mid.len(), 4);
        assert_eq!(mid[0], point(3));
        assert_eq!(mid, own);
        assert_ne!(mid, PoincarePoints::shared(&block, 3..6));
        assert_eq!(format!("{mid:?}"), format!("{:?}", (3..7).map(point).collect::<Vec<_>>()));
        assert_eq!(serde_json::to_string(&mid).unwrap(), serde_json::to_string(&(3..7).map(point).collect::<Vec<_>>()).unwrap());
        assert!(PoincarePoints::shared(&block, 10..10).is_empty() && PoincarePoints::default().is_empty());
        assert_eq!((&mid).into_iter().count(), 4);
    }

    #[test]
    #[should_panic(expected = "points 8..11 of a block of 10")]
    fn a_range_past_the_block_is_refused() {
        let block = Arc::new((0..10).map(point).collect::<Vec<_>>());
        let _ = PoincarePoints::shared(&block, 8..11);
    }
}
