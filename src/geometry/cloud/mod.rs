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
//! See [`normals`]: k-NN PCA, oriented along a minimum spanning tree.
//!
//! # Parts
//! [`io`] reads files (`pcd` the PCL format), [`normals`] estimates normals, [`index`]
//! finds neighbours, [`surface`] answers signed-distance queries from the cloud, and
//! [`shadow`] turns one camera view into the solid of what it saw and what it could not.

pub mod index;
pub mod io;
pub mod normals;
pub(crate) mod pcd;
pub mod reconstruct;
pub mod shadow;
pub mod surface;
pub mod voxel;

pub use index::{median_spacing, PointIndex};

/// How far a complete cloud's implicit surface may lie from the object's true surface, on
/// either side, metres. Certification and refinement narrow the fingertip band by it at both
/// ends on a cloud object, so a tip inside the narrowed band on the cloud is inside the full
/// band on the object. On 1,500 points of the built-in soup can (`tests/infer_model.rs`),
/// grasps at the band's edge on the cloud lay 0.1 mm outside it on the mesh; with this margin
/// they certify on the mesh, and with 0.5 mm almost no placement refines into the band.
pub const CLOUD_SURFACE_ERROR: crate::math::Real = 2e-4;
pub use io::load_cloud;
pub use normals::{
    estimate_normals, pca_normals_like, DEFAULT_NORMAL_NEIGHBOURS, FINE_NORMAL_NEIGHBOURS,
};
pub use shadow::{estimate_camera, shadow_mesh, CameraEstimate, ObservedView, ShadowConfig};
pub use surface::{CloudQuery, CloudSurface, CloudSurfaceConfig, ImplicitValue};
pub use voxel::{downsample_to, DEFAULT_MAX_SURFACE_POINTS};

use super::mesh_io::{scale_suggestion, MAX_EXTENT, MIN_EXTENT};
use crate::math::{Point3, Real, Vec3};
use std::path::PathBuf;

/// The angle, radians, between the unit normal `n` and the mean of `normals`; NaN when there
/// are none or they cancel.
pub(crate) fn mean_normal_turn(normals: impl Iterator<Item = Vec3>, n: &Vec3) -> Real {
    let sum: Vec3 = normals.sum();
    sum.try_normalize(1e-12)
        .map_or(Real::NAN, |mean| mean.dot(n).clamp(-1.0, 1.0).acos())
}

/// `|n·(p − ō)|`, the offset along the unit normal `n` of `p` from the mean `ō` of `points`;
/// NaN when there are none ([`shadow::ViewContact::patch_offset`]).
pub(crate) fn mean_offset(points: impl Iterator<Item = Point3>, p: &Point3, n: &Vec3) -> Real {
    let (sum, count) = points.fold((Vec3::zeros(), 0usize), |(s, k), q| (s + q.coords, k + 1));
    if count == 0 {
        return Real::NAN;
    }
    n.dot(&(p.coords - sum / count as Real)).abs()
}

/// Most points a cloud may hold; thin a larger one first (e.g. a 1.5 mm voxel filter).
pub const MAX_CLOUD_POINTS: usize = 5_000_000;
/// Largest cloud file read, bytes.
pub const MAX_CLOUD_FILE_BYTES: u64 = 1 << 30;
/// Points with z below this (metres) are on or under the table and are dropped.
pub const TABLE_CLEARANCE: Real = 0.002;

/// Why a cloud could not be loaded or used. Every message names the file, what was wrong,
/// and how to fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CloudError {
    /// The file could not be opened or read.
    #[error("{path}: cannot read point cloud: {error}; check the path and its permissions")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error; not a `source`, as the message already shows it and a chain would
        /// print it twice.
        error: std::io::Error,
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

/// The integer coordinates of the cube of edge `cell` (metres) that holds `p`: one voxel grid
/// for [`PointCloud::voxel_downsample`] and for sizing it in [`voxel::downsample_to`].
pub(crate) fn voxel_key(p: &Point3, cell: Real) -> [i64; 3] {
    [0, 1, 2].map(|k| (p[k] / cell).floor() as i64)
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

    /// Drops the points on or under the table (`z <` [`TABLE_CLEARANCE`]) with a log line, as
    /// every cloud the planner takes has them dropped; returns how many went. An error when
    /// that leaves none.
    pub fn drop_table_points(&mut self) -> Result<usize, CloudError> {
        let dropped = self.drop_below(TABLE_CLEARANCE);
        if dropped > 0 {
            tracing::info!(
                cloud = %self.source,
                dropped,
                kept = self.points.len(),
                "dropped points on or below the table (z < {} mm)",
                1e3 * TABLE_CLEARANCE
            );
            if self.points.is_empty() {
                return Err(CloudError::Empty {
                    source_name: self.source.clone(),
                    why: format!(
                        " above the table (all {dropped} have z < {} mm); give it in the world frame with the table at z = 0",
                        1e3 * TABLE_CLEARANCE
                    ),
                });
            }
        }
        Ok(dropped)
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
        let keys: Vec<[i64; 3]> = self.points.iter().map(|p| voxel_key(p, cell)).collect();
        // Sorted by (cell, index): cells in key order, members in input order, without a
        // map of vectors (a 10⁶-point cloud would allocate one per cell).
        let mut order: Vec<u32> = (0..self.points.len() as u32).collect();
        order.sort_unstable_by_key(|&i| (keys[i as usize], i));
        let mut points = Vec::new();
        let mut normals = self.normals.as_ref().map(|_| Vec::new());
        for members in order.chunk_by(|&a, &b| keys[a as usize] == keys[b as usize]) {
            let mean = members.iter().fold(Vec3::zeros(), |acc, &i| {
                acc + self.points[i as usize].coords
            }) / members.len() as Real;
            let best = members
                .iter()
                .map(|&i| i as usize)
                .min_by(|&a, &b| {
                    let da = (self.points[a].coords - mean).norm_squared();
                    let db = (self.points[b].coords - mean).norm_squared();
                    da.total_cmp(&db).then(a.cmp(&b))
                })
                .unwrap_or(members[0] as usize);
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

#[cfg(test)]
mod tests {
    use super::*;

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
