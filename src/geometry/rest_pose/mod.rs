//! Stable rest poses of a rigid object on a horizontal table, by quasi-static analysis.
//!
//! The table top is the plane z = 0 and gravity points along −z. A convex object resting on a
//! table touches it with its convex hull, so the analysis runs on the hull of the mesh vertices.
//!
//! # Facets
//!
//! The hull triangles are grouped into *facets* by region growing over edge-adjacent triangles:
//! a triangle joins a facet when its normal is within [`RestPoseConfig::coplanar_angle`] of
//! the facet's current area-weighted mean normal. On an exact polyhedron this recovers its
//! polygonal faces. On a noisy scan a flat side is many hull triangles whose normals scatter by
//! a degree or two, and the looser angle gathers them into one facet; a curved surface is cut
//! into patches about `2 · coplanar_angle` wide. A facet f has
//!
//! - the unit normal n_f, the normalised sum of its triangles' area vectors;
//! - the supporting plane n_f · x = h_f with h_f = max_v n_f · v over the hull vertices, which is
//!   the table plane when the object rests on f;
//! - the polygon P_f, the 2-D convex hull of its triangles' vertices projected onto that plane,
//!   and its area A_f.
//!
//! # Stability
//!
//! With the centre of mass c, resting on f puts c at height d_f = h_f − n_f · c. The pose is
//! stable when the foot of c on the plane, c + d_f n_f, lies inside P_f deeper than
//! [`RestPoseConfig::stability_margin`] (relative to the hull diameter): the gravity torque
//! about every polygon edge then presses the object onto the table.
//!
//! On a scan, a rounded or bevelled edge is cut into narrow patches, and one whose plane
//! happens to hold the foot of c counts as stable although the barrier to tip off it is tiny
//! (the discrete counterpart of a curved surface's unstable equilibrium). Such tilted poses
//! show up with a probability of one or two percent on the YCB boxes; `min_probability`
//! decides whether they are kept.
//!
//! # Probabilities
//!
//! The standard quasi-static model (Moll & Erdmann, *Manipulation of pose distributions*, 2002;
//! Wiegley, Goldberg, Peshkin & Brokowski, *A complete algorithm for designing passive fences to
//! orient parts*, 1996): a dropped object first lands on facet f with probability Ω_f / 4π,
//! where Ω_f is the solid angle f subtends from c (Σ_f Ω_f = 4π since c is inside the hull).
//! Ω_f is summed over f's hull triangles with the Van Oosterom–Strackee formula
//! tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (a·c)|b| + (b·c)|a|), with a, b, c the corners
//! relative to c.
//!
//! An unstable facet topples across the polygon edge nearest the foot of c: the object turns
//! about that edge's line, the table's direction in the body frame sweeping from n_f towards the
//! edge's outward direction u as d(φ) = cos φ n_f + sin φ u, until the first hull vertex off
//! the pivot line touches the table, at φ* = min_v atan2(−(v − a)·n_f, (v − a)·u) with a on
//! the pivot line. It lands on the facet g ≠ f whose normal is closest to d(φ*) among the facets
//! with a lower centre of mass (on an exact polyhedron n_g = d(φ*) and d_g < d_f). This repeats
//! until a stable facet. Since d strictly decreases along the way no chain can cycle. A stable
//! facet's probability is Σ Ω_f / 4π over all facets whose chain ends at it.
//!
//! # Merging and output
//!
//! Stable facets that give the same posed object up to yaw (rotation about the vertical
//! through c) and up to the object's symmetry are one rest pose. They are recognised by a
//! yaw-invariant signature of the posed hull: the COM height, the total height, the largest
//! distance of a hull vertex from the vertical axis through c, and three moments of the hull
//! *surface* (uniform area density, so that uneven vertex sampling of a scan does not matter):
//! the standard deviation of its height, its RMS distance from the vertical through c, and
//! the horizontal offset of its centroid from that vertical. They are compared with a
//! tolerance of [`RestPoseConfig::merge_tolerance`] times the hull diameter. The signature is
//! mirror-invariant in height (it has no mean height), so the two opposite sides of a
//! symmetric box merge. It leaves out the facet area on purpose: on a scan the area depends
//! on how the hull triangles clustered (the patches of a scanned can's side differ fivefold),
//! while the posed shape does not. Facets are taken in decreasing own probability and join
//! the first pose whose representative matches. Merged probabilities add; the member with the
//! largest own probability represents the pose, and its facet area is the one reported.
//!
//! Poses below [`RestPoseConfig::min_probability`] are dropped and the rest renormalised to
//! sum to 1; this also absorbs the rare mass of a noisy facet that has no lower facet to fall
//! to. If no pose reaches the threshold, the most probable one alone is kept.
//!
//! Each pose rotates its facet normal onto −z by the minimal rotation (which fixes the yaw),
//! then translates the object so that c lies on the z axis and the lowest vertex on z = 0.

mod facet;
mod hull;
mod merge;
mod topple;

use super::mesh::Mesh;
use crate::math::{is_finite3, Iso3, Point3, Real, UnitQuat, Vec3};
use facet::{build_facets, Facet};
use hull::{check_solid, distinct_points, Hull};
use merge::merge_symmetric;
use nalgebra as na;
use parry3d_f64::transformation::ConvexHullError;
use std::f64::consts::{FRAC_PI_2, PI};
use topple::flow_probabilities;

/// Tolerances of [`stable_rest_poses`].
#[derive(Clone, Debug, PartialEq)]
pub struct RestPoseConfig {
    /// Largest angle (rad) between a hull triangle's normal and its facet's mean normal.
    /// The default 0.035 (2°) keeps exact primitives' faces apart (a 64-gon's sides differ by
    /// 5.6°) and gathers the near-coplanar hull triangles of a scanned flat side.
    pub coplanar_angle: Real,
    /// Depth, relative to the hull diameter, by which the foot of the centre of mass must lie
    /// inside a facet polygon for the facet to be stable.
    pub stability_margin: Real,
    /// Tolerance of the merging signature, relative to the hull diameter.
    pub merge_tolerance: Real,
    /// Poses less likely than this are dropped before renormalising.
    pub min_probability: Real,
}

impl Default for RestPoseConfig {
    fn default() -> Self {
        Self {
            coplanar_angle: 0.035,
            stability_margin: 1e-6,
            merge_tolerance: 0.02,
            min_probability: 0.005,
        }
    }
}

/// Why [`stable_rest_poses`] found no poses.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RestPoseError {
    /// A vertex, the centre of mass or a tolerance is NaN or infinite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// A tolerance is out of its range.
    #[error("invalid rest-pose configuration: {0}")]
    InvalidConfig(&'static str),
    /// Fewer than four distinct vertices.
    #[error("need at least 4 distinct vertices, got {0}")]
    TooFewPoints(usize),
    /// All vertices lie on a plane (or a line), so there is no solid hull.
    #[error("the vertices are coplanar: no solid convex hull")]
    Coplanar,
    /// The centre of mass lies outside the hull or on its boundary; `distance` is its largest
    /// signed distance to a hull plane (positive outside).
    #[error("centre of mass outside the convex hull (signed distance {distance:.3e} m)")]
    ComOutsideHull {
        /// Largest signed distance to a hull plane, in metres.
        distance: Real,
    },
    /// parry's quickhull failed.
    #[error("convex hull failed: {0}")]
    Hull(#[from] ConvexHullError),
}

/// One stable rest pose on the table z = 0.
#[derive(Clone, Debug)]
pub struct RestPose {
    /// Body frame → world: the facet on z = 0, the centre of mass on the z axis.
    pub body_to_world: Iso3,
    /// Probability of ending in this pose (the returned set sums to 1).
    pub probability: Real,
    /// Height of the centre of mass above the table.
    pub com_height: Real,
    /// Outward unit normal of the supporting facet in the body frame (mapped to −z).
    pub facet_normal_body: Vec3,
    /// Area of the supporting facet polygon in m².
    pub facet_area: Real,
}

/// The stable rest poses of `mesh` (body frame) with centre of mass `com` (body frame), most
/// likely first, probabilities summing to 1. See the [module docs](self) for the model.
pub fn stable_rest_poses(
    mesh: &Mesh,
    com: &Point3,
    config: &RestPoseConfig,
) -> Result<Vec<RestPose>, RestPoseError> {
    validate_config(config)?;
    if !is_finite3(&com.coords) {
        return Err(RestPoseError::NonFinite("centre of mass"));
    }
    let points = distinct_points(mesh)?;
    let scale = check_solid(&points)?;
    let hull = Hull::new(&points, scale)?;
    let c = com.coords;
    let inside = hull.max_plane_distance(&c);
    if inside > -1e-9 * hull.diameter {
        return Err(RestPoseError::ComOutsideHull { distance: inside });
    }
    let facets = build_facets(&hull, &c, config);
    let own = flow_probabilities(&hull, &facets, &c);
    let groups = merge_symmetric(&hull, &facets, &own, &c, config);
    let mut poses: Vec<RestPose> = groups
        .into_iter()
        .map(|(rep, p)| place(mesh, &facets[rep], &c, p))
        .collect();
    poses.sort_by(|a, b| {
        b.probability
            .total_cmp(&a.probability)
            .then(a.com_height.total_cmp(&b.com_height))
    });
    let kept = poses
        .iter()
        .take_while(|p| p.probability >= config.min_probability)
        .count()
        .max(1);
    poses.truncate(kept);
    let total: Real = poses.iter().map(|p| p.probability).sum();
    if total > 0.0 {
        poses.iter_mut().for_each(|p| p.probability /= total);
    }
    Ok(poses)
}

fn validate_config(config: &RestPoseConfig) -> Result<(), RestPoseError> {
    let RestPoseConfig {
        coplanar_angle,
        stability_margin,
        merge_tolerance,
        min_probability,
    } = *config;
    if ![
        coplanar_angle,
        stability_margin,
        merge_tolerance,
        min_probability,
    ]
    .iter()
    .all(|x| x.is_finite())
    {
        return Err(RestPoseError::NonFinite("configuration value"));
    }
    if !(0.0..FRAC_PI_2).contains(&coplanar_angle) {
        return Err(RestPoseError::InvalidConfig(
            "coplanar_angle must be in [0, π/2)",
        ));
    }
    if stability_margin < 0.0 || merge_tolerance < 0.0 {
        return Err(RestPoseError::InvalidConfig(
            "tolerances must be non-negative",
        ));
    }
    if !(0.0..1.0).contains(&min_probability) {
        return Err(RestPoseError::InvalidConfig(
            "min_probability must be in [0, 1)",
        ));
    }
    Ok(())
}

/// The pose resting on `facet`: minimal rotation of its normal onto −z, COM on the z axis,
/// lowest vertex on z = 0.
fn place(mesh: &Mesh, facet: &Facet, c: &Vec3, probability: Real) -> RestPose {
    let down = -Vec3::z();
    let rotation = UnitQuat::rotation_between(&facet.normal, &down)
        .unwrap_or_else(|| UnitQuat::from_axis_angle(&Vec3::x_axis(), PI));
    let rc = rotation * c;
    let zmin = mesh
        .vertices
        .iter()
        .map(|p| (rotation * p).z)
        .fold(Real::INFINITY, Real::min);
    let translation = na::Translation3::new(-rc.x, -rc.y, -zmin);
    RestPose {
        body_to_world: Iso3::from_parts(translation, rotation),
        probability,
        com_height: rc.z - zmin,
        facet_normal_body: facet.normal,
        facet_area: facet.area,
    }
}

#[cfg(test)]
mod tests {
    use super::facet::{convex_polygon, polygon_area};
    use super::*;
    use crate::geometry::primitives::{box_mesh, cylinder_mesh};

    fn poses(mesh: &Mesh, com: Point3) -> Vec<RestPose> {
        stable_rest_poses(mesh, &com, &RestPoseConfig::default()).unwrap()
    }

    #[test]
    fn cube_faces_merge_into_one_pose() {
        let mesh = box_mesh("cube", [0.05; 3]);
        let p = poses(&mesh, Point3::origin());
        assert_eq!(p.len(), 1, "{p:#?}");
        assert!((p[0].probability - 1.0).abs() < 1e-12);
        assert!((p[0].com_height - 0.05).abs() < 1e-12);
        assert!((p[0].facet_area - 0.01).abs() < 1e-12);
    }

    #[test]
    fn box_probabilities_follow_solid_angles() {
        let h = [0.03, 0.05, 0.08];
        let mesh = box_mesh("box", h);
        let p = poses(&mesh, Point3::origin());
        assert_eq!(p.len(), 3);
        // Every face is stable, so each pose owns the solid angle of its two faces.
        let hull = Hull::new(&distinct_points(&mesh).unwrap(), 1.0).unwrap();
        let c = Vec3::zeros();
        let omega: Real = (0..hull.tris.len()).map(|t| hull.solid_angle(t, &c)).sum();
        assert!((omega - 4.0 * PI).abs() < 1e-12);
        for pose in &p {
            let axis = pose.facet_normal_body.iamax();
            let mut want = 0.0;
            for t in 0..hull.tris.len() {
                if hull.normal[t].unwrap()[axis].abs() > 0.5 {
                    want += hull.solid_angle(t, &c) / (4.0 * PI);
                }
            }
            assert!(
                (pose.probability - want).abs() < 1e-12,
                "{pose:?} want {want}"
            );
        }
    }

    #[test]
    fn off_centre_com_splits_opposite_faces() {
        let h = [0.03, 0.05, 0.08];
        let mesh = box_mesh("box", h);
        // Shifted along y: resting on −y or +y are no longer the same pose.
        let p = poses(&mesh, Point3::new(0.0, 0.01, 0.0));
        assert_eq!(p.len(), 4, "{p:#?}");
        for want in [0.03, 0.04, 0.06, 0.08] {
            assert!(
                p.iter().any(|q| (q.com_height - want).abs() < 1e-12),
                "{p:#?}"
            );
        }
        // Shifted along every axis: six distinct poses, the lowest COM the likeliest side.
        let p = poses(&mesh, Point3::new(0.005, 0.01, 0.02));
        assert_eq!(p.len(), 6, "{p:#?}");
        assert!((p[0].com_height - 0.025).abs() < 1e-12, "{p:#?}");
    }

    /// A box of half-extents `h` sheared by x += `shear` · z (a leaning tower).
    fn leaning_box(h: [Real; 3], shear: Real) -> Mesh {
        let mut mesh = box_mesh("leaning", h);
        mesh.vertices.iter_mut().for_each(|v| v.x += shear * v.z);
        mesh
    }

    #[test]
    fn leaning_tower_falls_over() {
        let h = [0.02, 0.03, 0.1];
        let on_end = |p: &[RestPose]| p.iter().any(|q| q.facet_normal_body.z.abs() > 0.99);
        // A mild lean keeps the COM over the 4 × 6 cm base ...
        let mild = leaning_box(h, 0.1);
        let p = poses(&mild, mild.center_of_mass());
        assert!(on_end(&p), "{p:#?}");
        // ... a strong one puts it 6 cm past the base's edge, so the ends topple onto sides.
        let strong = leaning_box(h, 0.8);
        let com = strong.center_of_mass();
        assert!(com.coords.norm() < 1e-12);
        let p = poses(&strong, com);
        assert!(!on_end(&p), "{p:#?}");
        assert!(!p.is_empty());
        let total: Real = p.iter().map(|q| q.probability).sum();
        assert!((total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn poses_rest_on_the_table_with_com_on_the_axis() {
        let mesh = cylinder_mesh("cyl", 0.04, 0.05, 48);
        let com = Point3::new(0.0, 0.0, 0.004);
        for p in poses(&mesh, com) {
            let zmin = mesh
                .vertices
                .iter()
                .map(|v| (p.body_to_world * v).z)
                .fold(Real::INFINITY, Real::min);
            assert!(zmin.abs() < 1e-12);
            let c = p.body_to_world * com;
            assert!(c.x.abs() < 1e-12 && c.y.abs() < 1e-12);
            assert!((c.z - p.com_height).abs() < 1e-12);
        }
    }

    #[test]
    fn degenerate_input_is_an_error_not_a_panic() {
        let cfg = RestPoseConfig::default();
        let o = Point3::origin();
        let flat = Mesh::new(
            "flat",
            (0..10)
                .map(|i| Point3::new(i as Real, (i * i) as Real, 0.0))
                .collect(),
            vec![],
        );
        assert!(matches!(
            stable_rest_poses(&flat, &o, &cfg),
            Err(RestPoseError::Coplanar)
        ));
        let line = Mesh::new(
            "line",
            (0..10).map(|i| Point3::new(i as Real, 0.0, 0.0)).collect(),
            vec![],
        );
        assert!(matches!(
            stable_rest_poses(&line, &o, &cfg),
            Err(RestPoseError::Coplanar)
        ));
        let three = Mesh::new(
            "3",
            vec![
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
                Point3::new(0.0, 0.0, 1.0),
                Point3::new(1.0, 0.0, 0.0),
            ],
            vec![],
        );
        assert!(matches!(
            stable_rest_poses(&three, &o, &cfg),
            Err(RestPoseError::TooFewPoints(3))
        ));
        let empty = Mesh::new("empty", vec![], vec![]);
        assert!(matches!(
            stable_rest_poses(&empty, &o, &cfg),
            Err(RestPoseError::TooFewPoints(0))
        ));
        let cube = box_mesh("cube", [0.05; 3]);
        let out = Point3::new(0.2, 0.0, 0.0);
        assert!(matches!(
            stable_rest_poses(&cube, &out, &cfg),
            Err(RestPoseError::ComOutsideHull { .. })
        ));
        let on_face = Point3::new(0.05, 0.0, 0.0);
        assert!(matches!(
            stable_rest_poses(&cube, &on_face, &cfg),
            Err(RestPoseError::ComOutsideHull { .. })
        ));
        let nan = Point3::new(Real::NAN, 0.0, 0.0);
        assert!(matches!(
            stable_rest_poses(&cube, &nan, &cfg),
            Err(RestPoseError::NonFinite(_))
        ));
        let mut bad = cube.clone();
        bad.vertices[3].y = Real::INFINITY;
        assert!(matches!(
            stable_rest_poses(&bad, &o, &cfg),
            Err(RestPoseError::NonFinite(_))
        ));
        let silly = RestPoseConfig {
            min_probability: 1.5,
            ..cfg.clone()
        };
        assert!(matches!(
            stable_rest_poses(&cube, &o, &silly),
            Err(RestPoseError::InvalidConfig(_))
        ));
        let silly = RestPoseConfig {
            coplanar_angle: Real::NAN,
            ..cfg
        };
        assert!(matches!(
            stable_rest_poses(&cube, &o, &silly),
            Err(RestPoseError::NonFinite(_))
        ));
    }

    #[test]
    fn polygon_hull_is_counter_clockwise() {
        let pts = [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (1.0, 0.5),
        ]
        .map(|(x, y)| na::Vector2::new(x, y))
        .to_vec();
        let poly = convex_polygon(pts);
        assert_eq!(poly.len(), 4);
        assert!((polygon_area(&poly) - 1.0).abs() < 1e-15);
    }
}
