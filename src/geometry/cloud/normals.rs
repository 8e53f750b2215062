//! Normal estimation for a point cloud.
//!
//! # Normals
//! [`estimate_normals`]: the normal of point `pᵢ` is the eigenvector of the smallest
//! eigenvalue of the covariance of its `k` nearest neighbours (PCA; Hoppe et al. 1992),
//! `C = (1/k) Σⱼ (pⱼ − p̄)(pⱼ − p̄)ᵀ`. PCA gives a line, not a direction; the direction is
//! propagated along a minimum spanning tree of the symmetric k-NN graph with edge weight
//! `1 − |n̂ᵢ · n̂ⱼ| + |ê · n̂ᵢ| + |ê · n̂ⱼ|`, `ê` the unit edge direction (so it travels across
//! flat regions before it crosses an edge, and never jumps across a thin wall), flipping
//! `n̂ⱼ` whenever `n̂ᵢ · n̂ⱼ < 0`. The trees grow from roots whose orientation is clear: in each
//! connected part of the graph, every point whose normal line passes near the part's
//! centroid `c` (`|n̂ · r̂| ≥ 0.8`, `r̂` the unit direction from `c`) is oriented away from `c`
//! and starts a tree (a multi-source Prim). A crease or a recessed lid is thereby reached from
//! its own roots instead of across the crease, where PCA normals blur and a single tree
//! flipped whole faces (a soup-can lid, on the real scan). A part without such a point starts
//! from its highest point, whose outward normal points up for an object on a table.

use super::index::PointIndex;
use super::CloudError;
use crate::math::{Mat3, Point3, Real, Vec3};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::num::NonZeroUsize;

/// A point whose normal line passes this close to its part's centroid, `|n̂·r̂| ≥` this with
/// `r̂` the unit direction from the centroid, roots the orientation (module docs).
const RADIAL_ROOT: Real = 0.8;
/// Neighbours used by [`estimate_normals`] by default (the point itself included).
pub const DEFAULT_NORMAL_NEIGHBOURS: usize = 16;

/// Neighbours of [`pca_normals_like`]'s finer normals in a single view's rim test
/// ([`super::shadow::ObservedView::with_estimated_normals`]), the point itself included.
pub const FINE_NORMAL_NEIGHBOURS: usize = 10;

/// Unit normals by k-NN PCA, oriented outward by minimum-spanning-tree propagation (module
/// docs). `k` counts the point itself and must be at least 3.
pub fn estimate_normals(points: &[Point3], k: usize) -> Result<Vec<Vec3>, CloudError> {
    let few = |needed| CloudError::TooFewPoints {
        source_name: "point cloud".into(),
        points: points.len(),
        needed,
    };
    if k < 3 {
        return Err(CloudError::BadParameter(format!(
            "normal estimation needs k ≥ 3 neighbours, got {k}"
        )));
    }
    if points.len() < k {
        return Err(few(k));
    }
    let index = PointIndex::new(points).ok_or_else(|| few(k))?;
    let kk = NonZeroUsize::new(k).ok_or_else(|| few(k))?;
    let neighbours: Vec<Vec<usize>> = points.iter().map(|p| index.nearest_k(p, kk)).collect();
    let mut normals: Vec<Vec3> = neighbours.iter().map(|nb| pca_normal(points, nb)).collect();
    orient_normals(points, &neighbours, &mut normals);
    Ok(normals)
}

/// Unit normals by k-NN PCA over `index` (built on `points`), each oriented to agree with
/// `like` at the same point (`like[i]·n̂ᵢ ≥ 0`): a second estimate over a different support
/// that keeps the first one's orientation. `k` counts the point itself; `None` when it is
/// below 3, above the number of points, or `like` has another length.
pub fn pca_normals_like(
    points: &[Point3],
    index: &PointIndex,
    k: usize,
    like: &[Vec3],
) -> Option<Vec<Vec3>> {
    if k < 3 || k > points.len() || like.len() != points.len() {
        return None;
    }
    let kk = NonZeroUsize::new(k)?;
    Some(
        points
            .iter()
            .zip(like)
            .map(|(p, l)| {
                let n = pca_normal(points, &index.nearest_k(p, kk));
                if n.dot(l) < 0.0 {
                    -n
                } else {
                    n
                }
            })
            .collect(),
    )
}

/// The eigenvector of the smallest eigenvalue of the neighbourhood covariance.
fn pca_normal(points: &[Point3], nb: &[usize]) -> Vec3 {
    let mean = nb.iter().fold(Vec3::zeros(), |a, &j| a + points[j].coords) / nb.len() as Real;
    let mut c = Mat3::zeros();
    for &j in nb {
        let v = points[j].coords - mean;
        c += v * v.transpose();
    }
    let eig = c.symmetric_eigen();
    let imin = eig.eigenvalues.imin();
    let n = eig.eigenvectors.column(imin).into_owned();
    let len = n.norm();
    if len.is_finite() && len > 0.0 {
        n / len
    } else {
        Vec3::z()
    }
}

/// Orders `f64` weights in a heap (all finite here).
#[derive(Clone, Copy, PartialEq)]
struct Weight(Real);
impl Eq for Weight {}
impl PartialOrd for Weight {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Weight {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Prim's minimum spanning tree over the symmetric k-NN graph, weight [`edge_weight`],
/// flipping each newly reached normal to agree with the one it was reached from.
fn orient_normals(points: &[Point3], neighbours: &[Vec<usize>], normals: &mut [Vec3]) {
    let n = points.len();
    let mut adj: Vec<Vec<usize>> = neighbours.to_vec();
    for (i, nb) in neighbours.iter().enumerate() {
        for &j in nb {
            if j != i {
                adj[j].push(i);
            }
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    let mut done = vec![false; n];
    // Parts in the order of their highest point.
    let mut by_height: Vec<usize> = (0..n).collect();
    by_height.sort_by(|&a, &b| points[b].z.total_cmp(&points[a].z).then(a.cmp(&b)));
    for &seed in &by_height {
        if done[seed] {
            continue;
        }
        let part = connected_part(seed, &adj, &done);
        let centroid = part
            .iter()
            .fold(Vec3::zeros(), |a, &i| a + points[i].coords)
            / part.len() as Real;
        // Roots: every point whose normal line passes near the centroid, oriented away from
        // it; without any, the highest point, oriented up (or away from the centroid).
        let mut heap = BinaryHeap::new();
        for &i in &part {
            let r = points[i].coords - centroid;
            if normals[i].dot(&r).abs() >= RADIAL_ROOT * r.norm() {
                heap.push(Reverse((Weight(0.0), i, i)));
            }
        }
        if heap.is_empty() {
            heap.push(Reverse((Weight(0.0), seed, seed)));
        }
        let push = |heap: &mut BinaryHeap<_>, i: usize, normals: &[Vec3], done: &[bool]| {
            for &j in &adj[i] {
                if !done[j] {
                    heap.push(Reverse((Weight(edge_weight(points, normals, i, j)), j, i)));
                }
            }
        };
        while let Some(Reverse((_, j, from))) = heap.pop() {
            if done[j] {
                continue;
            }
            let flip = if from == j {
                let nj = normals[j];
                let up = if j == seed
                    && nj.z.abs() >= 0.3
                    && nj.dot(&(points[j].coords - centroid)).abs()
                        < RADIAL_ROOT * (points[j].coords - centroid).norm()
                {
                    nj.z
                } else {
                    nj.dot(&(points[j].coords - centroid))
                };
                up < 0.0
            } else {
                normals[j].dot(&normals[from]) < 0.0
            };
            if flip {
                normals[j] = -normals[j];
            }
            done[j] = true;
            push(&mut heap, j, normals, &done);
        }
    }
}

/// The cost of carrying an orientation from `i` to `j`: `1 − |n̂ᵢ·n̂ⱼ| + |ê·n̂ᵢ| + |ê·n̂ⱼ|` with
/// `ê` the unit direction from `pᵢ` to `pⱼ`. The last two terms are 0 when each point lies in
/// the other's tangent plane (one smooth sheet) and near 2 across a thin wall, where the
/// normals are antiparallel and `1 − |n̂ᵢ·n̂ⱼ|` alone would call the pair cheap.
fn edge_weight(points: &[Point3], normals: &[Vec3], i: usize, j: usize) -> Real {
    let e = points[j] - points[i];
    let len = e.norm();
    let across = if len > 0.0 {
        (e.dot(&normals[i]).abs() + e.dot(&normals[j]).abs()) / len
    } else {
        0.0
    };
    1.0 - normals[i].dot(&normals[j]).abs() + across
}

/// The not-yet-oriented points reachable from `seed`.
fn connected_part(seed: usize, adj: &[Vec<usize>], done: &[bool]) -> Vec<usize> {
    let mut seen = vec![false; adj.len()];
    let mut stack = vec![seed];
    let mut out = Vec::new();
    seen[seed] = true;
    while let Some(i) = stack.pop() {
        out.push(i);
        for &j in &adj[i] {
            if !seen[j] && !done[j] {
                seen[j] = true;
                stack.push(j);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pca_normals_of_a_plane_point_up() {
        let pts: Vec<Point3> = (0..100)
            .map(|i| Point3::new((i % 10) as Real * 0.01, (i / 10) as Real * 0.01, 0.05))
            .collect();
        let n = estimate_normals(&pts, 8).unwrap();
        assert!(
            n.iter().all(|n| (n - Vec3::z()).norm() < 1e-9),
            "{:?}",
            n[0]
        );
    }

    #[test]
    fn sphere_normals_point_outward() {
        let c = Vec3::new(0.0, 0.0, 0.06);
        let pts: Vec<Point3> = (0..2000)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as Real + 0.5) / 2000.0;
                let phi = i as Real * 2.399963;
                let s = (1.0 - z * z).sqrt();
                Point3::from(c + Vec3::new(s * phi.cos(), s * phi.sin(), z) * 0.05)
            })
            .collect();
        let n = estimate_normals(&pts, 12).unwrap();
        let worst = pts
            .iter()
            .zip(&n)
            .map(|(p, n)| n.dot(&(p.coords - c).normalize()))
            .fold(1.0, Real::min);
        assert!(worst > 0.99, "{worst}");
    }
}
