//! Point clouds of one object on a table: loading (PLY, PCD, plain xyz), validation, table
//! removal, voxel thinning, and normal estimation.
//!
//! # Frame and units
//! A cloud is in the **world frame** with the table top at z = 0, in metres (a `scale` turns
//! millimetres into metres). [`load_cloud`] rejects what a planner cannot use, each error
//! naming the file, the field and the fix: no points, a partly non-finite point, a normal
//! that is not a direction, an extent outside [`MIN_EXTENT`]–[`MAX_EXTENT`] m (wrong units,
//! the same test as meshes), more than [`MAX_CLOUD_POINTS`] points or a file over
//! [`MAX_CLOUD_FILE_BYTES`]. Points whose x, y and z are all NaN are the PCL convention for
//! "no return" in organised clouds: they are dropped with a log line. Points below
//! [`TABLE_CLEARANCE`] (on or under the table) are dropped with a log line too.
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

use super::mesh_io::{scale_suggestion, MAX_EXTENT, MIN_EXTENT};
use crate::math::{Mat3, Point3, Real, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};

/// Most points a cloud may hold; thin a larger one first (e.g. a 1.5 mm voxel filter).
pub const MAX_CLOUD_POINTS: usize = 5_000_000;
/// Largest cloud file read, bytes.
pub const MAX_CLOUD_FILE_BYTES: u64 = 1 << 30;
/// Points with z below this (metres) are on or under the table and are dropped.
pub const TABLE_CLEARANCE: Real = 0.002;
/// A point whose normal line passes this close to its part's centroid, `|n̂·r̂| ≥` this with
/// `r̂` the unit direction from the centroid, roots the orientation (module docs).
const RADIAL_ROOT: Real = 0.8;
/// Neighbours used by [`estimate_normals`] by default (the point itself included).
pub const DEFAULT_NORMAL_NEIGHBOURS: usize = 16;

/// Why a cloud could not be loaded or used. Every message names the file, what was wrong,
/// and how to fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CloudError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read point cloud: {source}; check the path and its permissions")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The extension is none of `ply`, `pcd`, `xyz`, `txt`.
    #[error("{path}: unsupported point-cloud format `{ext}`; use .ply, .pcd or .xyz (x y z [nx ny nz] per line)")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// The extension found (empty when there is none).
        ext: String,
    },
    /// The file is not valid in its format.
    #[error("{path}: not a valid {format} point cloud: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// `PLY`, `PCD` or `XYZ`.
        format: &'static str,
        /// What was wrong, where, and the fix.
        message: String,
    },
    /// The scale factor is zero, negative or not finite.
    #[error("{path}: invalid scale {scale}; pass a positive factor such as --scale 0.001 for mm")]
    InvalidScale {
        /// The file.
        path: PathBuf,
        /// The factor given.
        scale: Real,
    },
    /// Nothing to work with.
    #[error("{source_name}: the point cloud has no points{why}")]
    Empty {
        /// The cloud's source.
        source_name: String,
        /// Context such as "above the table".
        why: String,
    },
    /// A point has a non-finite coordinate (and is not an all-NaN "no return" point).
    #[error("{source_name}: point {point} has non-finite {field} = {value}; remove that point or fix the exporter")]
    NonFinite {
        /// The cloud's source.
        source_name: String,
        /// Index of the point in the file.
        point: usize,
        /// `x`, `y`, `z`, `nx`, `ny` or `nz`.
        field: &'static str,
        /// The value read.
        value: Real,
    },
    /// A normal is zero or not finite.
    #[error("{source_name}: point {point} has normal ({nx}, {ny}, {nz}), not a direction; remove the normal fields to have them estimated")]
    BadNormal {
        /// The cloud's source.
        source_name: String,
        /// Index of the point.
        point: usize,
        /// Normal x.
        nx: Real,
        /// Normal y.
        ny: Real,
        /// Normal z.
        nz: Real,
    },
    /// The largest extent is implausible in metres.
    #[error("{source_name}: largest bounding-box extent is {extent:.4} m, outside {MIN_EXTENT}–{MAX_EXTENT} m; the cloud is probably not in metres: load it with --scale {suggestion}")]
    Units {
        /// The cloud's source.
        source_name: String,
        /// Largest bounding-box side after scaling.
        extent: Real,
        /// A power of ten that brings the extent near 0.2 m.
        suggestion: Real,
    },
    /// Too many points or too large a file.
    #[error("{source_name}: {what} is {value}, over the limit {limit}; thin the cloud first (e.g. a 1.5 mm voxel filter)")]
    TooLarge {
        /// The cloud's source.
        source_name: String,
        /// `points` or `file size (bytes)`.
        what: &'static str,
        /// The value found.
        value: u64,
        /// The limit.
        limit: u64,
    },
    /// Too few points for the requested neighbourhood.
    #[error("{source_name}: {points} points are too few for {needed}-neighbour normals; give a denser cloud")]
    TooFewPoints {
        /// The cloud's source.
        source_name: String,
        /// Points in the cloud.
        points: usize,
        /// Points needed.
        needed: usize,
    },
    /// A parameter is unusable.
    #[error("bad point-cloud parameter: {0}")]
    BadParameter(String),
}

/// A point cloud in metres, world frame.
#[derive(Clone, Debug)]
pub struct PointCloud {
    /// Where it came from: a file path or a description.
    pub source: String,
    /// The points.
    pub points: Vec<Point3>,
    /// Unit outward normals, one per point, when known.
    pub normals: Option<Vec<Vec3>>,
}

impl PointCloud {
    /// A cloud from its parts, not validated.
    pub fn new(source: impl Into<String>, points: Vec<Point3>, normals: Option<Vec<Vec3>>) -> Self {
        Self {
            source: source.into(),
            points,
            normals,
        }
    }

    /// Checks what the planner relies on: at least one point, finite coordinates, unit-able
    /// normals (one per point), at most [`MAX_CLOUD_POINTS`], and an extent plausible in
    /// metres. Normals are normalised in place.
    pub fn validate(&mut self) -> Result<(), CloudError> {
        let name = || self.source.clone();
        if self.points.is_empty() {
            return Err(CloudError::Empty {
                source_name: name(),
                why: String::new(),
            });
        }
        if self.points.len() > MAX_CLOUD_POINTS {
            return Err(CloudError::TooLarge {
                source_name: name(),
                what: "points",
                value: self.points.len() as u64,
                limit: MAX_CLOUD_POINTS as u64,
            });
        }
        for (i, p) in self.points.iter().enumerate() {
            for (k, field) in ["x", "y", "z"].into_iter().enumerate() {
                if !p[k].is_finite() {
                    return Err(CloudError::NonFinite {
                        source_name: name(),
                        point: i,
                        field,
                        value: p[k],
                    });
                }
            }
        }
        if let Some(normals) = &mut self.normals {
            if normals.len() != self.points.len() {
                return Err(CloudError::BadParameter(format!(
                    "{}: {} normals for {} points",
                    self.source,
                    normals.len(),
                    self.points.len()
                )));
            }
            for (i, n) in normals.iter_mut().enumerate() {
                let len = n.norm();
                if !(len.is_finite() && len > 1e-12) {
                    return Err(CloudError::BadNormal {
                        source_name: self.source.clone(),
                        point: i,
                        nx: n.x,
                        ny: n.y,
                        nz: n.z,
                    });
                }
                *n /= len;
            }
        }
        let (lo, hi) = bounds(&self.points);
        let extent = (hi - lo).max();
        if !(MIN_EXTENT..=MAX_EXTENT).contains(&extent) {
            return Err(CloudError::Units {
                source_name: name(),
                extent,
                suggestion: scale_suggestion(extent.max(1e-12)),
            });
        }
        Ok(())
    }

    /// Drops the points with `z < z_min` (and their normals); returns how many went.
    pub fn drop_below(&mut self, z_min: Real) -> usize {
        let keep: Vec<bool> = self.points.iter().map(|p| p.z >= z_min).collect();
        let before = self.points.len();
        let mut it = keep.iter();
        self.points.retain(|_| *it.next().unwrap_or(&true));
        if let Some(n) = &mut self.normals {
            let mut it = keep.iter();
            n.retain(|_| *it.next().unwrap_or(&true));
        }
        before - self.points.len()
    }

    /// One point per occupied cube of side `cell` metres: the input point nearest the cell's
    /// mean (deterministic; normals follow their points).
    pub fn voxel_downsample(&self, cell: Real) -> Result<PointCloud, CloudError> {
        if !(cell.is_finite() && cell > 0.0) {
            return Err(CloudError::BadParameter(format!(
                "voxel size must be a positive length in metres, got {cell}"
            )));
        }
        let mut cells: std::collections::BTreeMap<[i64; 3], Vec<usize>> = Default::default();
        for (i, p) in self.points.iter().enumerate() {
            let key = [0, 1, 2].map(|k| (p[k] / cell).floor() as i64);
            cells.entry(key).or_default().push(i);
        }
        let mut points = Vec::with_capacity(cells.len());
        let mut normals = self
            .normals
            .as_ref()
            .map(|_| Vec::with_capacity(cells.len()));
        for members in cells.values() {
            let mean = members
                .iter()
                .fold(Vec3::zeros(), |acc, &i| acc + self.points[i].coords)
                / members.len() as Real;
            let best = members
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    let da = (self.points[a].coords - mean).norm_squared();
                    let db = (self.points[b].coords - mean).norm_squared();
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(members[0]);
            points.push(self.points[best]);
            if let (Some(out), Some(src)) = (&mut normals, &self.normals) {
                out.push(src[best]);
            }
        }
        Ok(PointCloud::new(self.source.clone(), points, normals))
    }

    /// The median distance from a point to its nearest other point, metres (0 for fewer
    /// than two points).
    pub fn median_spacing(&self) -> Real {
        median_spacing(&self.points)
    }

    /// This cloud with normals: the given ones, else [`estimate_normals`] with `k` neighbours.
    pub fn with_normals(mut self, k: usize) -> Result<PointCloud, CloudError> {
        if self.normals.is_none() {
            let normals = estimate_normals(&self.points, k).map_err(|e| match e {
                CloudError::TooFewPoints { points, needed, .. } => CloudError::TooFewPoints {
                    source_name: self.source.clone(),
                    points,
                    needed,
                },
                other => other,
            })?;
            self.normals = Some(normals);
        }
        Ok(self)
    }
}

/// Axis-aligned bounds of a non-empty point set.
pub(crate) fn bounds(points: &[Point3]) -> (Point3, Point3) {
    points.iter().fold(
        (
            Point3::new(Real::MAX, Real::MAX, Real::MAX),
            Point3::new(Real::MIN, Real::MIN, Real::MIN),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    )
}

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

/// Loads a cloud from `.ply`, `.pcd` or `.xyz` / `.txt` (case-insensitive), multiplies every
/// point by `scale`, validates it (module docs) and drops the points below
/// [`TABLE_CLEARANCE`]. Normals are read when the file has them (`nx ny nz` in PLY,
/// `normal_x normal_y normal_z` in PCD, columns 4–6 in xyz).
pub fn load_cloud(path: &Path, scale: Real) -> Result<PointCloud, CloudError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(CloudError::InvalidScale {
            path: path.to_owned(),
            scale,
        });
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let parse: fn(&Path, &[u8]) -> Result<Raw, CloudError> = match ext.as_str() {
        "ply" => parse_ply,
        "pcd" => super::cloud_pcd::parse_pcd,
        "xyz" | "txt" => parse_xyz,
        _ => {
            return Err(CloudError::UnsupportedFormat {
                path: path.to_owned(),
                ext,
            })
        }
    };
    let io = |source| CloudError::Io {
        path: path.to_owned(),
        source,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    let source_name = path.display().to_string();
    if size > MAX_CLOUD_FILE_BYTES {
        return Err(CloudError::TooLarge {
            source_name,
            what: "file size (bytes)",
            value: size,
            limit: MAX_CLOUD_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let raw = parse(path, &bytes)?;
    let mut cloud = raw.into_cloud(source_name, scale)?;
    cloud.validate()?;
    let dropped = cloud.drop_below(TABLE_CLEARANCE);
    if dropped > 0 {
        tracing::info!(
            cloud = %cloud.source,
            dropped,
            kept = cloud.points.len(),
            "dropped points on or below the table (z < {} mm)",
            1e3 * TABLE_CLEARANCE
        );
    }
    if cloud.points.is_empty() {
        return Err(CloudError::Empty {
            source_name: cloud.source,
            why: format!(
                " above the table (all {dropped} have z < {} mm); give it in the world frame with the table at z = 0",
                1e3 * TABLE_CLEARANCE
            ),
        });
    }
    Ok(cloud)
}

/// Parsed rows before validation: `[x, y, z]` and optional `[nx, ny, nz]`, file units.
pub(crate) struct Raw {
    pub(crate) points: Vec<[Real; 3]>,
    pub(crate) normals: Option<Vec<[Real; 3]>>,
}

impl Raw {
    /// Drops the all-NaN "no return" points (logged), scales, and builds the cloud.
    fn into_cloud(self, source: String, scale: Real) -> Result<PointCloud, CloudError> {
        if self.points.len() > MAX_CLOUD_POINTS {
            return Err(CloudError::TooLarge {
                source_name: source,
                what: "points",
                value: self.points.len() as u64,
                limit: MAX_CLOUD_POINTS as u64,
            });
        }
        let mut points = Vec::with_capacity(self.points.len());
        let mut normals = self.normals.as_ref().map(|_| Vec::new());
        let mut no_return = 0usize;
        for (i, p) in self.points.iter().enumerate() {
            if p.iter().all(|x| x.is_nan()) {
                no_return += 1;
                continue;
            }
            for (k, field) in ["x", "y", "z"].into_iter().enumerate() {
                if !p[k].is_finite() {
                    return Err(CloudError::NonFinite {
                        source_name: source,
                        point: i,
                        field,
                        value: p[k],
                    });
                }
            }
            points.push(Point3::new(p[0] * scale, p[1] * scale, p[2] * scale));
            if let (Some(out), Some(src)) = (&mut normals, &self.normals) {
                let n = src[i];
                for (k, field) in ["nx", "ny", "nz"].into_iter().enumerate() {
                    if !n[k].is_finite() {
                        return Err(CloudError::NonFinite {
                            source_name: source,
                            point: i,
                            field,
                            value: n[k],
                        });
                    }
                }
                out.push(Vec3::new(n[0], n[1], n[2]));
            }
        }
        if no_return > 0 {
            tracing::info!(cloud = %source, no_return, "dropped all-NaN (no-return) points");
        }
        Ok(PointCloud::new(source, points, normals))
    }
}

fn parse_error(path: &Path, format: &'static str, message: impl Into<String>) -> CloudError {
    CloudError::Parse {
        path: path.to_owned(),
        format,
        message: message.into(),
    }
}

/// Plain text: `x y z` or `x y z nx ny nz` per line, separated by spaces, tabs or commas;
/// blank lines and `#` / `//` comments skipped. Every data line has the same column count.
fn parse_xyz(path: &Path, bytes: &[u8]) -> Result<Raw, CloudError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        parse_error(
            path,
            "XYZ",
            format!("not UTF-8 text ({e}); save it as plain text"),
        )
    })?;
    let mut points = Vec::new();
    let mut normals: Vec<[Real; 3]> = Vec::new();
    let mut columns = None;
    for (no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        let want = *columns.get_or_insert(fields.len());
        if !(want == 3 || want == 6) {
            return Err(parse_error(
                path,
                "XYZ",
                format!(
                    "line {}: {} columns; each line must be `x y z` or `x y z nx ny nz`",
                    no + 1,
                    fields.len()
                ),
            ));
        }
        if fields.len() != want {
            return Err(parse_error(
                path,
                "XYZ",
                format!(
                    "line {}: {} columns where earlier lines have {want}; give every point the same fields",
                    no + 1,
                    fields.len()
                ),
            ));
        }
        let mut v = [0.0; 6];
        for (k, s) in fields.iter().enumerate() {
            v[k] = s.parse::<Real>().map_err(|_| {
                let field = ["x", "y", "z", "nx", "ny", "nz"][k];
                parse_error(
                    path,
                    "XYZ",
                    format!("line {}: field {field} `{s}` is not a number", no + 1),
                )
            })?;
        }
        points.push([v[0], v[1], v[2]]);
        if want == 6 {
            normals.push([v[3], v[4], v[5]]);
        }
    }
    let has_normals = columns == Some(6);
    Ok(Raw {
        points,
        normals: has_normals.then_some(normals),
    })
}

/// PLY (ASCII or binary): the `vertex` element's `x y z`, and `nx ny nz` when present;
/// faces are ignored.
fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Raw, CloudError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| parse_error(path, "PLY", e.to_string()))?;
    let scalar = |p: Option<&Property>| -> Option<Real> {
        match *p? {
            Property::Float(x) => Some(x.into()),
            Property::Double(x) => Some(x),
            Property::Char(x) => Some(x.into()),
            Property::UChar(x) => Some(x.into()),
            Property::Short(x) => Some(x.into()),
            Property::UShort(x) => Some(x.into()),
            Property::Int(x) => Some(x.into()),
            Property::UInt(x) => Some(x.into()),
            _ => None,
        }
    };
    let verts = ply
        .payload
        .get("vertex")
        .map(Vec::as_slice)
        .unwrap_or_default();
    let has_normals = verts
        .first()
        .is_some_and(|v| ["nx", "ny", "nz"].iter().all(|k| v.contains_key(*k)));
    let mut points = Vec::with_capacity(verts.len());
    let mut normals = Vec::new();
    for (i, v) in verts.iter().enumerate() {
        let get = |k: &str| {
            scalar(v.get(k)).ok_or_else(|| {
                parse_error(
                    path,
                    "PLY",
                    format!("vertex {i} lacks a numeric `{k}` property; export x, y, z as numbers"),
                )
            })
        };
        points.push([get("x")?, get("y")?, get("z")?]);
        if has_normals {
            normals.push([get("nx")?, get("ny")?, get("nz")?]);
        }
    }
    Ok(Raw {
        points,
        normals: has_normals.then_some(normals),
    })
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

    #[test]
    fn voxel_downsample_keeps_one_point_per_cell() {
        let pts = vec![
            Point3::new(0.001, 0.001, 0.001),
            Point3::new(0.002, 0.002, 0.002),
            Point3::new(0.0015, 0.0015, 0.0015),
            Point3::new(0.051, 0.0, 0.0),
        ];
        let c = PointCloud::new("t", pts, None)
            .voxel_downsample(0.01)
            .unwrap();
        assert_eq!(c.points.len(), 2);
        assert_eq!(c.points[0], Point3::new(0.0015, 0.0015, 0.0015));
        assert!(PointCloud::new("t", vec![], None)
            .voxel_downsample(0.0)
            .is_err());
    }

    #[test]
    fn validate_names_the_bad_point() {
        let mut c = PointCloud::new(
            "f.xyz",
            vec![
                Point3::new(0.0, 0.0, 0.1),
                Point3::new(0.1, Real::INFINITY, 0.1),
            ],
            None,
        );
        let e = c.validate().unwrap_err();
        assert!(
            matches!(
                e,
                CloudError::NonFinite {
                    point: 1,
                    field: "y",
                    ..
                }
            ),
            "{e}"
        );
        let mut mm = PointCloud::new(
            "mm.xyz",
            vec![Point3::new(0.0, 0.0, 10.0), Point3::new(60.0, 0.0, 100.0)],
            None,
        );
        match mm.validate() {
            Err(CloudError::Units { suggestion, .. }) => assert_eq!(suggestion, 0.001),
            other => panic!("{other:?}"),
        }
    }
}
