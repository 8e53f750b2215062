//! Thinning a cloud too large to plan on: voxel downsampling to at most a set number of
//! points ([`downsample_to`]).
//!
//! The voxel side starts at `extent / √limit` (a surface filling one face of its bounding
//! box would then just fit) and grows by the square root of the ratio of occupied voxels to
//! the limit (a surface's voxel count falls as the side squared) until the count fits; the
//! kept point of each voxel is the one nearest its members' mean
//! ([`PointCloud::voxel_downsample`]). Everything is a function of the points alone, so the
//! result is deterministic.

use super::{bounds, CloudError, PointCloud};
use crate::math::Real;
use std::collections::HashSet;

/// Clouds with more points than this are thinned before the planner uses them (see
/// [`crate::geometry::cloud::CloudSurfaceConfig::max_points`]).
pub const DEFAULT_MAX_SURFACE_POINTS: usize = 200_000;

/// Most side-growing rounds; each at least multiplies the side by 1.1, so 64 rounds cover any
/// cloud that [`PointCloud::validate`] accepts.
const MAX_ROUNDS: usize = 64;

/// Occupied voxels of side `cell`.
fn occupied(cloud: &PointCloud, cell: Real) -> usize {
    let keys: HashSet<[i64; 3]> = cloud
        .points
        .iter()
        .map(|p| super::voxel_key(p, cell))
        .collect();
    keys.len()
}

/// `cloud` itself when it has at most `max_points` points, else its voxel downsample with
/// the smallest side found (module docs) that leaves at most `max_points`, with that side in
/// metres.
pub fn downsample_to(
    cloud: PointCloud,
    max_points: usize,
) -> Result<(PointCloud, Option<Real>), CloudError> {
    if cloud.points.len() <= max_points {
        return Ok((cloud, None));
    }
    if max_points == 0 {
        return Err(CloudError::BadParameter(format!(
            "{}: the point limit must be at least 1",
            cloud.source
        )));
    }
    let (lo, hi) = bounds(&cloud.points);
    let extent = (hi - lo).max();
    if !(extent.is_finite() && extent > 0.0) {
        return Err(CloudError::BadParameter(format!(
            "{}: {} points with extent {extent} m cannot be thinned to {max_points}; give a cloud whose points are spread out",
            cloud.source,
            cloud.points.len()
        )));
    }
    let mut cell = extent / (max_points as Real).sqrt();
    for _ in 0..MAX_ROUNDS {
        let n = occupied(&cloud, cell);
        if n <= max_points {
            let thin = cloud.voxel_downsample(cell)?;
            return Ok((thin, Some(cell)));
        }
        cell *= (n as Real / max_points as Real).sqrt().max(1.1);
    }
    Err(CloudError::BadParameter(format!(
        "{}: no voxel size thins {} points to {max_points}",
        cloud.source,
        cloud.points.len()
    )))
}
