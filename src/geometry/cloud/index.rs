//! Nearest-neighbour search over a fixed point set, and the cloud's point spacing.

use crate::math::{Point3, Real};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::num::NonZeroUsize;

/// A k-d tree over a fixed point set (kiddo), indices into the slice it was built from.
pub struct PointIndex {
    tree: ImmutableKdTree<Real, 3>,
}

impl std::fmt::Debug for PointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointIndex").finish_non_exhaustive()
    }
}

impl PointIndex {
    /// Builds the tree; `None` for an empty or non-finite set.
    pub fn new(points: &[Point3]) -> Option<Self> {
        if points.is_empty()
            || points
                .iter()
                .any(|p| !p.coords.iter().all(|x| x.is_finite()))
        {
            return None;
        }
        let raw: Vec<[Real; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        ImmutableKdTree::new_from_slice(&raw)
            .ok()
            .map(|tree| Self { tree })
    }

    /// The nearest point's index and squared distance.
    #[inline]
    pub fn nearest(&self, p: &Point3) -> (usize, Real) {
        let r = self
            .tree
            .query(&[p.x, p.y, p.z])
            .nearest_one::<SquaredEuclidean<Real>>()
            .execute();
        (r.item as usize, r.distance)
    }

    /// The indices of every point within `radius` of `p`, in no particular order.
    pub fn within(&self, p: &Point3, radius: Real) -> Vec<usize> {
        self.tree
            .query(&[p.x, p.y, p.z])
            .within::<SquaredEuclidean<Real>>(radius * radius)
            .execute()
            .into_iter()
            .map(|x| x.item as usize)
            .collect()
    }

    /// The `k` nearest points' indices, nearest first (ties by index).
    pub fn nearest_k(&self, p: &Point3, k: NonZeroUsize) -> Vec<usize> {
        let mut r = self
            .tree
            .query(&[p.x, p.y, p.z])
            .nearest_n::<SquaredEuclidean<Real>>(k)
            .execute();
        r.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.item.cmp(&b.item)));
        r.into_iter().map(|x| x.item as usize).collect()
    }
}

/// The median nearest-other-point distance of `points`, metres (0 for fewer than two).
pub fn median_spacing(points: &[Point3]) -> Real {
    let (Some(index), Some(two)) = (PointIndex::new(points), NonZeroUsize::new(2)) else {
        return 0.0;
    };
    if points.len() < 2 {
        return 0.0;
    }
    let mut d: Vec<Real> = points
        .iter()
        .map(|p| {
            let nn = index.nearest_k(p, two);
            nn.iter()
                .map(|&j| (points[j] - p).norm())
                .find(|&x| x > 0.0)
                .unwrap_or(0.0)
        })
        .collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d[d.len() / 2]
}
