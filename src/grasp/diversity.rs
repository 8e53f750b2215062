//! How different a set of grasps is, and how to pick grasps that differ (issue 7).
//!
//! # Joint-angle entropy H_mean
//! As in DexGraspNet (Wang et al., ICRA 2023, §V-A): for each joint `j`, the values `θⱼ` of
//! the grasps fall into a histogram of `B = 100` equal bins over the joint's limits
//! `[lowerⱼ, upperⱼ]`, `pₖ = countₖ / N`, and
//!
//! ```text
//!   Hⱼ = −Σₖ pₖ ln pₖ   (nats, 0 ≤ Hⱼ ≤ ln B = 4.605),     H_mean = (1/J) Σⱼ Hⱼ
//! ```
//!
//! `Hⱼ = ln B` when the grasps spread evenly over the bins and 0 when they all share one.
//! A value outside the limits counts in the nearest end bin (a certified grasp is within
//! 10⁻⁹ rad of its limits). [`hand_joint_entropy`] averages over the hand's joints that the
//! planner moves (held joints are constant by construction and would only pull the mean
//! towards 0).
//!
//! # Placement clusters
//! A finger placement is the contact points in contact order, compared as one vector (9-D for
//! three fingers): `δ(P, P′) = (Σᵢ |pᵢ − p′ᵢ|²)^½`, metres. [`cluster_placements`] is
//! complete-linkage agglomerative clustering cut at a distance threshold: every two
//! placements in a cluster are within the threshold of each other, and two clusters merge
//! only while that stays true. The dendrogram is built by the nearest-neighbour-chain
//! algorithm (O(n²) time and memory; exact for complete linkage, which is reducible), with
//! ties broken by index, so the result does not depend on anything but the input order.
//! [`pick_spread`] then takes one grasp per cluster in turn.

use crate::hand::{HandConfig, HandModel};
use crate::math::{find_root, Point3, Real};

/// Histogram bins per joint, as in DexGraspNet.
pub const ENTROPY_BINS: usize = 100;
/// Default cluster diameter of [`cluster_placements`], metres (9-D placement distance):
/// about 1.7 cm per contact point.
pub const DEFAULT_CLUSTER_DISTANCE: Real = 0.03;

/// Bad input to a diversity measure.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DiversityError {
    /// The limits of a joint are not an interval.
    #[error(
        "joint {joint}: limits [{lower}, {upper}] are not a finite interval with lower < upper"
    )]
    BadLimits {
        /// The joint.
        joint: usize,
        /// Lower limit.
        lower: Real,
        /// Upper limit.
        upper: Real,
    },
    /// A grasp has the wrong number of values.
    #[error("grasp {grasp} has {got} values, expected {expected}")]
    Length {
        /// The grasp.
        grasp: usize,
        /// Values given.
        got: usize,
        /// Values expected.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("grasp {grasp}: value {index} is not finite")]
    NonFinite {
        /// The grasp.
        grasp: usize,
        /// The joint or coordinate.
        index: usize,
    },
    /// The bin count or threshold is unusable.
    #[error("bad parameter: {0}")]
    BadParameter(String),
}

/// Entropy in nats of one joint's values over `[lower, upper]` in `bins` bins; 0 for no
/// values.
pub fn joint_entropy(
    values: &[Real],
    lower: Real,
    upper: Real,
    bins: usize,
) -> Result<Real, DiversityError> {
    if bins == 0 {
        return Err(DiversityError::BadParameter("need at least one bin".into()));
    }
    if !(lower.is_finite() && upper.is_finite() && lower < upper) {
        return Err(DiversityError::BadLimits {
            joint: 0,
            lower,
            upper,
        });
    }
    let mut counts = vec![0usize; bins];
    for (g, &v) in values.iter().enumerate() {
        if !v.is_finite() {
            return Err(DiversityError::NonFinite { grasp: g, index: 0 });
        }
        let k = ((v - lower) / (upper - lower) * bins as Real).floor();
        counts[(k.max(0.0) as usize).min(bins - 1)] += 1;
    }
    let n = values.len() as Real;
    Ok(counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as Real / n;
            -p * p.ln()
        })
        .sum())
}

/// H_mean (module docs): the mean over `limits.len()` joints of [`joint_entropy`], with
/// `grasps[g][j]` the value of joint `j` in grasp `g`.
pub fn mean_joint_entropy(
    grasps: &[&[Real]],
    limits: &[(Real, Real)],
    bins: usize,
) -> Result<Real, DiversityError> {
    if limits.is_empty() {
        return Err(DiversityError::BadParameter(
            "no joints to average over".into(),
        ));
    }
    for (g, q) in grasps.iter().enumerate() {
        if q.len() != limits.len() {
            return Err(DiversityError::Length {
                grasp: g,
                got: q.len(),
                expected: limits.len(),
            });
        }
        if let Some(index) = q.iter().position(|v| !v.is_finite()) {
            return Err(DiversityError::NonFinite { grasp: g, index });
        }
    }
    let mut total = 0.0;
    let mut column = Vec::with_capacity(grasps.len());
    for (j, &(lo, hi)) in limits.iter().enumerate() {
        column.clear();
        column.extend(grasps.iter().map(|q| q[j]));
        total += joint_entropy(&column, lo, hi, bins).map_err(|e| match e {
            DiversityError::BadLimits { lower, upper, .. } => DiversityError::BadLimits {
                joint: j,
                lower,
                upper,
            },
            other => other,
        })?;
    }
    Ok(total / limits.len() as Real)
}

/// H_mean of hand configurations over the model's joints that are not held, with
/// [`ENTROPY_BINS`] bins over the URDF limits.
pub fn hand_joint_entropy(
    model: &HandModel,
    configs: &[HandConfig],
) -> Result<Real, DiversityError> {
    let free: Vec<usize> = (0..model.joints.len())
        .filter(|j| !model.held_joints.iter().any(|&(h, _)| h == *j))
        .collect();
    let limits: Vec<(Real, Real)> = free
        .iter()
        .map(|&j| (model.joints[j].lower, model.joints[j].upper))
        .collect();
    let mut rows = Vec::with_capacity(configs.len());
    for (g, c) in configs.iter().enumerate() {
        if c.joints.len() != model.joints.len() {
            return Err(DiversityError::Length {
                grasp: g,
                got: c.joints.len(),
                expected: model.joints.len(),
            });
        }
        rows.push(free.iter().map(|&j| c.joints[j]).collect::<Vec<_>>());
    }
    let refs: Vec<&[Real]> = rows.iter().map(Vec::as_slice).collect();
    mean_joint_entropy(&refs, &limits, ENTROPY_BINS)
}

/// A clustering: `labels[i]` is placement `i`'s cluster, numbered by first appearance.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clustering {
    /// Cluster of each placement.
    pub labels: Vec<usize>,
    /// Number of clusters.
    pub count: usize,
}

/// The placement distance `δ(P, P′)` (module docs).
pub fn placement_distance(a: &[Point3], b: &[Point3]) -> Real {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm_squared())
        .sum::<Real>()
        .sqrt()
}

/// Complete-linkage clusters of diameter ≤ `threshold` metres (module docs). Every placement
/// must have the same number of finite points.
pub fn cluster_placements(
    placements: &[Vec<Point3>],
    threshold: Real,
) -> Result<Clustering, DiversityError> {
    if !(threshold.is_finite() && threshold >= 0.0) {
        return Err(DiversityError::BadParameter(format!(
            "cluster threshold must be a non-negative length, got {threshold}"
        )));
    }
    let n = placements.len();
    if let Some(first) = placements.first() {
        for (g, p) in placements.iter().enumerate() {
            if p.len() != first.len() {
                return Err(DiversityError::Length {
                    grasp: g,
                    got: p.len(),
                    expected: first.len(),
                });
            }
            if let Some(i) = p
                .iter()
                .position(|x| !x.coords.iter().all(|v| v.is_finite()))
            {
                return Err(DiversityError::NonFinite { grasp: g, index: i });
            }
        }
    }
    let mut dist = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let d = placement_distance(&placements[i], &placements[j]);
            dist[i * n + j] = d;
            dist[j * n + i] = d;
        }
    }
    let merges = nn_chain_complete(&mut dist, n);
    let mut order: Vec<usize> = (0..merges.len()).collect();
    order.sort_by(|&a, &b| merges[a].2.total_cmp(&merges[b].2).then(a.cmp(&b)));
    let mut parent: Vec<usize> = (0..n).collect();
    for &m in &order {
        let (a, b, h) = merges[m];
        if h > threshold {
            break;
        }
        let (ra, rb) = (find_root(&mut parent, a), find_root(&mut parent, b));
        parent[ra.max(rb)] = ra.min(rb);
    }
    let mut label_of_root = vec![usize::MAX; n];
    let mut labels = Vec::with_capacity(n);
    let mut count = 0;
    for i in 0..n {
        let r = find_root(&mut parent, i);
        if label_of_root[r] == usize::MAX {
            label_of_root[r] = count;
            count += 1;
        }
        labels.push(label_of_root[r]);
    }
    Ok(Clustering { labels, count })
}

/// The complete-linkage dendrogram by the nearest-neighbour chain: merges `(a, b, height)`,
/// `a < b`, in the order found (not sorted). `dist` (n × n) is overwritten by the
/// Lance–Williams update `d(k, a∪b) = max(d(k, a), d(k, b))`, the union kept in slot `a`.
fn nn_chain_complete(dist: &mut [Real], n: usize) -> Vec<(usize, usize, Real)> {
    let mut active = vec![true; n];
    let mut merges = Vec::with_capacity(n.saturating_sub(1));
    let mut chain: Vec<usize> = Vec::new();
    let mut remaining = n;
    while remaining > 1 {
        if chain.is_empty() {
            chain.push(active.iter().position(|&a| a).unwrap_or(0));
        }
        loop {
            let a = chain[chain.len() - 1];
            let prev = (chain.len() >= 2).then(|| chain[chain.len() - 2]);
            // Nearest active neighbour; on a tie prefer the chain's previous element (so the
            // chain always ends), then the lowest index.
            let mut best = prev.unwrap_or(usize::MAX);
            let mut best_d = prev.map_or(Real::INFINITY, |p| dist[a * n + p]);
            for j in 0..n {
                if j != a && active[j] && dist[a * n + j] < best_d {
                    best = j;
                    best_d = dist[a * n + j];
                }
            }
            if Some(best) == prev {
                break;
            }
            chain.push(best);
        }
        let b = chain.pop().unwrap_or(0);
        let a = chain.pop().unwrap_or(0);
        let (a, b) = (a.min(b), a.max(b));
        merges.push((a, b, dist[a * n + b]));
        active[b] = false;
        for k in 0..n {
            if active[k] && k != a {
                let d = dist[k * n + a].max(dist[k * n + b]);
                dist[k * n + a] = d;
                dist[a * n + k] = d;
            }
        }
        remaining -= 1;
    }
    merges
}

/// Up to `n` indices spread across clusters: the clusters in turn (in label order, i.e. by
/// their first member), each giving its next member in input order, until `n` are picked or
/// none are left. With the input ranked best first, this is the best grasp of each cluster,
/// then the second best of each, and so on.
pub fn pick_spread(clustering: &Clustering, n: usize) -> Vec<usize> {
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); clustering.count];
    for (i, &l) in clustering.labels.iter().enumerate() {
        members[l].push(i);
    }
    let mut out = Vec::with_capacity(n.min(clustering.labels.len()));
    let mut round = 0;
    while out.len() < n {
        let before = out.len();
        for m in &members {
            if out.len() == n {
                break;
            }
            if let Some(&i) = m.get(round) {
                out.push(i);
            }
        }
        if out.len() == before {
            break;
        }
        round += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_over_every_bin_is_ln_100_and_equal_values_are_0() {
        let (lo, hi) = (-0.5, 1.5);
        let centres: Vec<Real> = (0..100)
            .map(|k| lo + (k as Real + 0.5) * (hi - lo) / 100.0)
            .collect();
        let h = joint_entropy(&centres, lo, hi, ENTROPY_BINS).unwrap();
        assert!((h - (100.0 as Real).ln()).abs() < 1e-12, "{h}");
        let twice: Vec<Real> = centres.iter().chain(&centres).copied().collect();
        assert!((joint_entropy(&twice, lo, hi, 100).unwrap() - (100.0 as Real).ln()).abs() < 1e-12);
        assert_eq!(joint_entropy(&[0.3; 17], lo, hi, 100).unwrap(), 0.0);
        assert_eq!(joint_entropy(&[], lo, hi, 100).unwrap(), 0.0);
    }

    #[test]
    fn two_and_uneven_bins_and_the_mean_over_joints() {
        // Two bins, half each: ln 2. Three values in one bin and one in another:
        // −(¾ ln ¾ + ¼ ln ¼).
        let h2 = joint_entropy(&[0.1, 0.9], 0.0, 1.0, 100).unwrap();
        assert!((h2 - (2.0 as Real).ln()).abs() < 1e-12);
        let h = joint_entropy(&[0.1, 0.1, 0.1, 0.9], 0.0, 1.0, 100).unwrap();
        let want = -(0.75 * (0.75 as Real).ln() + 0.25 * (0.25 as Real).ln());
        assert!((h - want).abs() < 1e-12);
        // Ends: the upper limit and a value just past it land in the last bin.
        assert_eq!(
            joint_entropy(&[1.0, 1.0 + 1e-12], 0.0, 1.0, 100).unwrap(),
            0.0
        );
        let g: Vec<Vec<Real>> = vec![vec![0.1, 5.0], vec![0.9, 5.0]];
        let refs: Vec<&[Real]> = g.iter().map(Vec::as_slice).collect();
        let m = mean_joint_entropy(&refs, &[(0.0, 1.0), (0.0, 10.0)], 100).unwrap();
        assert!((m - 0.5 * (2.0 as Real).ln()).abs() < 1e-12);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(
            joint_entropy(&[0.0], 1.0, 1.0, 100),
            Err(DiversityError::BadLimits { .. })
        ));
        let g = [vec![0.1, Real::NAN]];
        let refs: Vec<&[Real]> = g.iter().map(Vec::as_slice).collect();
        assert_eq!(
            mean_joint_entropy(&refs, &[(0.0, 1.0), (0.0, 1.0)], 100),
            Err(DiversityError::NonFinite { grasp: 0, index: 1 })
        );
        assert!(matches!(
            mean_joint_entropy(&refs, &[(0.0, 1.0)], 100),
            Err(DiversityError::Length { .. })
        ));
        assert!(cluster_placements(&[], -1.0).is_err());
    }

    fn placement(x: Real) -> Vec<Point3> {
        vec![
            Point3::new(x, 0.0, 0.0),
            Point3::new(x, 0.1, 0.0),
            Point3::new(x, 0.0, 0.1),
        ]
    }

    #[test]
    fn complete_linkage_bounds_the_cluster_diameter() {
        // placement(x) vs placement(x′): δ = √3 |x − x′|; positions given in δ units.
        let at = |d: Real| placement(d / (3.0 as Real).sqrt());
        let pos = [0.0, 0.004, 0.009, 0.035, 0.041, 0.044, 0.08, 0.083, 0.09];
        let ps: Vec<Vec<Point3>> = pos.iter().map(|&d| at(d)).collect();
        let c = cluster_placements(&ps, 0.0205).unwrap();
        assert_eq!(c.labels, vec![0, 0, 0, 1, 1, 1, 2, 2, 2]);
        for l in 0..c.count {
            let m: Vec<usize> = (0..9).filter(|&i| c.labels[i] == l).collect();
            let diameter = m
                .iter()
                .flat_map(|&a| m.iter().map(move |&b| (a, b)))
                .map(|(a, b)| placement_distance(&ps[a], &ps[b]))
                .fold(0.0, Real::max);
            assert!(diameter <= 0.0205 + 1e-12);
        }
        assert_eq!(cluster_placements(&ps, 0.0).unwrap().count, 9);
        assert_eq!(cluster_placements(&ps, 1.0).unwrap().count, 1);
        // A chain 0, 1.5, 3 cm: single linkage at 2 cm would join all three; complete
        // linkage keeps the diameter ≤ 2 cm, so two clusters.
        let chain: Vec<Vec<Point3>> = [0.0, 0.015, 0.03].iter().map(|&d| at(d)).collect();
        assert_eq!(cluster_placements(&chain, 0.02).unwrap().count, 2);
    }

    #[test]
    fn separated_groups_are_found_and_picks_spread_across_them() {
        let mut ps = Vec::new();
        for i in 0..12 {
            let group = [0.0, 0.3, 0.6][i % 3];
            ps.push(placement(group + 0.001 * i as Real));
        }
        let c = cluster_placements(&ps, DEFAULT_CLUSTER_DISTANCE).unwrap();
        assert_eq!(c.count, 3);
        assert_eq!(&c.labels[..6], &[0, 1, 2, 0, 1, 2]);
        assert_eq!(pick_spread(&c, 4), vec![0, 1, 2, 3]);
        assert_eq!(pick_spread(&c, 2), vec![0, 1]);
        assert_eq!(pick_spread(&c, 50).len(), 12);
        // Deterministic: the same input gives the same labels.
        assert_eq!(
            cluster_placements(&ps, DEFAULT_CLUSTER_DISTANCE).unwrap(),
            c
        );
    }
}
