//! One grasp posed in the world, ready to draw: the object, the table, the hand's collision
//! shapes and the contact forces.
//!
//! Frames follow `../shared/spec/grasps-json.md`: the object's mesh is stored in its body frame
//! and placed by `body_to_world`; the table top is the plane z = 0; every hand shape is posed
//! as the collision tests pose it (`T_link(q) · O_shape`, [`HandCollider::shape_pose`]), so a
//! picture shows exactly the geometry that was certified.

use super::VizError;
use crate::geometry::catalogue;
use crate::geometry::mesh::Mesh;
use crate::geometry::mesh_io::load_mesh;
use crate::grasp::certify::Certificate;
use crate::grasp::json::{GraspRecord, ObjectRecord};
use crate::grasp::Scene;
use crate::hand::collision::{ClearanceConfig, HandCollider};
use crate::hand::model::CollisionGeometry;
use crate::hand::{HandConfig, HandModel, Kinematics};
use crate::math::{Iso3, Point3, Real, Vec3};
use std::path::Path;

/// One collision shape of the hand, posed in the world.
#[derive(Clone, Debug)]
pub struct HandPart {
    /// The link carrying it.
    pub link: String,
    /// Shape frame → world.
    pub pose: Iso3,
    /// The box or sphere, in its own frame.
    pub geometry: CollisionGeometry,
    /// The finger name when this sphere is a planner fingertip.
    pub fingertip: Option<String>,
}

/// One finger's contact with the force it applies to the object (world frame).
#[derive(Clone, Debug)]
pub struct ContactPart {
    /// Finger name, e.g. `thumb`.
    pub finger: String,
    /// Fingertip sphere centre, metres.
    pub tip_center: Point3,
    /// Contact point on the object surface, metres.
    pub point: Point3,
    /// Outward unit surface normal at `point`.
    pub normal: Vec3,
    /// Force the finger applies to the object, newtons.
    pub force: Vec3,
}

/// The table top drawn under the scene: a finite square in the plane z = `height`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Centre of the square (its z is the table height).
    pub center: Point3,
    /// Half the side length, metres.
    pub half_size: Real,
}

/// One grasp posed in the world.
#[derive(Clone, Debug)]
pub struct GraspFrame<'a> {
    /// A short title, e.g. `grasp 3 (certified)`.
    pub label: String,
    /// The object's surface in its body frame.
    pub mesh: &'a Mesh,
    /// Body frame → world.
    pub body_to_world: Iso3,
    /// Every hand collision shape, posed.
    pub hand: Vec<HandPart>,
    /// The planner fingers' contacts in contact order (those with finite values).
    pub contacts: Vec<ContactPart>,
    /// Whether the grasp was certified, when known.
    pub certified: Option<bool>,
    /// Extra key–value facts shown with the frame (metrics, joint values).
    pub metadata: Vec<(String, String)>,
}

fn point(a: &[Real; 3]) -> Point3 {
    Point3::new(a[0], a[1], a[2])
}

fn vector(a: &[Real; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// Every collision shape of `model` at configuration `q`, posed by forward kinematics.
pub fn posed_hand(model: &HandModel, q: &HandConfig) -> Result<Vec<HandPart>, VizError> {
    q.check(model)
        .map_err(|e| VizError::invalid("hand configuration", e.to_string()))?;
    let kin = Kinematics::new(model, q);
    let collider = HandCollider::new(model, ClearanceConfig::default());
    Ok(collider
        .shapes
        .iter()
        .enumerate()
        .map(|(s, shape)| HandPart {
            link: model.links[shape.link].name.clone(),
            pose: collider.shape_pose(&kin, s),
            geometry: shape.geometry,
            fingertip: shape
                .planner_tip
                .or(shape.pad_of)
                .map(|t| model.fingertips[t].finger.clone()),
        })
        .collect())
}

impl<'a> GraspFrame<'a> {
    /// The frame of grasp record `record` (from a `dexgrasp.grasps/1` file) for the hand
    /// `model` and the object surface `mesh` (body frame) placed by `body_to_world`.
    ///
    /// Errors name `what` (e.g. `grasps[2]`) when a joint of the hand is missing from the
    /// record, the wrist pose is not a unit-quaternion pose, or a value is not finite.
    pub fn from_record(
        what: &str,
        model: &HandModel,
        mesh: &'a Mesh,
        body_to_world: Iso3,
        record: &GraspRecord,
    ) -> Result<Self, VizError> {
        let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        let q = record.to_config(&names).map_err(|m| {
            VizError::invalid(
                what,
                format!(
                    "{m}; the file must come from the same hand ({})",
                    model.name
                ),
            )
        })?;
        let hand = posed_hand(model, &q).map_err(|e| VizError::invalid(what, e.to_string()))?;
        let contacts = record
            .contacts
            .iter()
            .map(|c| ContactPart {
                finger: c.finger.clone(),
                tip_center: point(&c.tip_center),
                point: point(&c.point),
                normal: vector(&c.normal),
                force: vector(&c.force),
            })
            .filter(contact_is_finite)
            .collect();
        let status = if record.certified {
            "certified"
        } else {
            "not certified"
        };
        let m = &record.metrics;
        let metadata = vec![
            ("certified".into(), record.certified.to_string()),
            (
                "wrench_residual".into(),
                format!("{:.3e}", m.wrench_residual),
            ),
            ("force_ratio".into(), format!("{:.4}", m.force_ratio)),
            ("torque_ratio".into(), format!("{:.4}", m.torque_ratio)),
            (
                "min_link_clearance_m".into(),
                format!("{:.4}", m.min_link_clearance),
            ),
            ("seconds".into(), format!("{:.4}", record.seconds)),
        ];
        Self::new(
            format!("{what} ({status})"),
            mesh,
            body_to_world,
            hand,
            contacts,
            Some(record.certified),
            metadata,
        )
    }

    /// The frame of configuration `q` in `scene`, with the contacts and forces of `cert` (from
    /// [`crate::grasp::certify::certify`] on the same scene and `q`).
    pub fn from_certificate(
        label: impl Into<String>,
        scene: &Scene<'a>,
        q: &HandConfig,
        cert: &Certificate,
    ) -> Result<Self, VizError> {
        let model = scene.model;
        let hand = posed_hand(model, q)?;
        let contacts = model
            .planner_fingers
            .iter()
            .enumerate()
            .filter_map(|(i, &t)| {
                Some(ContactPart {
                    finger: model.fingertips[t].finger.clone(),
                    tip_center: *cert.tip_centers.get(i)?,
                    point: cert.contacts.get(i)?.point,
                    normal: cert.contacts.get(i)?.normal,
                    force: *cert.forces.get(i)?,
                })
            })
            .filter(contact_is_finite)
            .collect();
        let m = &cert.metrics;
        let metadata = vec![
            ("certified".into(), cert.certified.to_string()),
            (
                "wrench_residual".into(),
                format!("{:.3e}", m.wrench_residual),
            ),
            ("force_ratio".into(), format!("{:.4}", m.force_ratio)),
            ("torque_ratio".into(), format!("{:.4}", m.torque_ratio)),
            (
                "min_link_clearance_m".into(),
                format!("{:.4}", m.min_link_clearance),
            ),
        ];
        Self::new(
            label.into(),
            &scene.object.mesh,
            scene.body_to_world,
            hand,
            contacts,
            Some(cert.certified),
            metadata,
        )
    }

    /// A frame from its parts, checked: the mesh is structurally sound and every pose and
    /// contact value is finite.
    pub fn new(
        label: String,
        mesh: &'a Mesh,
        body_to_world: Iso3,
        hand: Vec<HandPart>,
        contacts: Vec<ContactPart>,
        certified: Option<bool>,
        metadata: Vec<(String, String)>,
    ) -> Result<Self, VizError> {
        mesh.check_structure()
            .map_err(|e| VizError::invalid(&label, e.to_string()))?;
        if !iso_is_finite(&body_to_world) {
            return Err(VizError::invalid(&label, "the object pose is not finite"));
        }
        if let Some(p) = hand.iter().find(|p| !iso_is_finite(&p.pose)) {
            return Err(VizError::invalid(
                &label,
                format!("the pose of a shape on link {} is not finite", p.link),
            ));
        }
        if let Some(c) = contacts.iter().find(|c| !contact_is_finite(c)) {
            return Err(VizError::invalid(
                &label,
                format!("the {} contact has a non-finite value", c.finger),
            ));
        }
        Ok(Self {
            label,
            mesh,
            body_to_world,
            hand,
            contacts,
            certified,
            metadata,
        })
    }

    /// Axis-aligned bounds `(min, max)` of the object and the hand in the world.
    pub fn bounds(&self) -> (Point3, Point3) {
        let mut lo = Point3::from(Vec3::repeat(Real::INFINITY));
        let mut hi = Point3::from(Vec3::repeat(Real::NEG_INFINITY));
        let mut add = |p: Point3| {
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        };
        for v in &self.mesh.vertices {
            add(self.body_to_world * v);
        }
        for part in &self.hand {
            let c = Point3::from(part.pose.translation.vector);
            match part.geometry {
                CollisionGeometry::Sphere { radius }
                | CollisionGeometry::Convex { bound: radius, .. } => {
                    add(c - Vec3::repeat(radius));
                    add(c + Vec3::repeat(radius));
                }
                CollisionGeometry::Capsule {
                    half_length,
                    radius,
                } => {
                    for c in capsule_ball_centres(&part.pose, half_length, radius) {
                        add(c - Vec3::repeat(radius));
                        add(c + Vec3::repeat(radius));
                    }
                }
                CollisionGeometry::Box { half_extents: h } => {
                    for i in 0..8 {
                        let corner = Point3::new(
                            if i & 1 == 0 { -h.x } else { h.x },
                            if i & 2 == 0 { -h.y } else { h.y },
                            if i & 4 == 0 { -h.z } else { h.z },
                        );
                        add(part.pose * corner);
                    }
                }
            }
        }
        (lo, hi)
    }

    /// The table square drawn under this frame: centred below the bounds, at least twice as
    /// wide as they are, with a 5 cm rim.
    pub fn table(&self) -> Table {
        let (lo, hi) = self.bounds();
        let half = 0.5 * (hi - lo);
        Table {
            center: Point3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.0),
            half_size: 2.0 * half.x.max(half.y) + 0.05,
        }
    }
}

fn iso_is_finite(iso: &Iso3) -> bool {
    iso.translation
        .vector
        .iter()
        .chain(iso.rotation.coords.iter())
        .all(|x| x.is_finite())
}

fn contact_is_finite(c: &ContactPart) -> bool {
    c.tip_center
        .coords
        .iter()
        .chain(c.point.coords.iter())
        .chain(c.normal.iter())
        .chain(c.force.iter())
        .all(|x| x.is_finite())
}

/// The object surface of a grasps file's `object` block, in the body frame.
///
/// `builtin:NAME` is the catalogue's built-in shape (already in the body frame); any other
/// value is a mesh file whose vertices `mesh_to_object` maps into the body frame, as the spec
/// says. A relative path is taken from the working directory (where `infer` ran), else from
/// `base` (the grasps file's folder).
pub fn mesh_from_record(object: &ObjectRecord, base: &Path) -> Result<Mesh, VizError> {
    let what = "object.mesh";
    if let Some(name) = object.mesh.strip_prefix("builtin:") {
        let entry = catalogue::find(name).map_err(|e| VizError::invalid(what, e.to_string()))?;
        return Ok(entry.builtin_mesh());
    }
    let path = Path::new(&object.mesh);
    let path = if path.is_relative() && !path.exists() {
        base.join(path)
    } else {
        path.to_path_buf()
    };
    let mesh_to_object = object
        .mesh_to_object
        .to_iso()
        .map_err(|m| VizError::invalid("object.mesh_to_object", m.to_string()))?;
    let mesh = load_mesh(&path, 1.0).map_err(|e| {
        VizError::invalid(
            what,
            format!("{e}; give the object with --object NAME [--ycb-dir DIR] or --mesh FILE"),
        )
    })?;
    Ok(mesh.transformed(&mesh_to_object))
}

/// Centres of balls of the capsule's radius, spaced at most one radius apart along its axis
/// (frame z, half length `h`): drawn together they show the capsule.
pub fn capsule_ball_centres(pose: &Iso3, h: Real, radius: Real) -> Vec<Point3> {
    let n = ((2.0 * h) / radius).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| pose * Point3::new(0.0, 0.0, -h + 2.0 * h * k as Real / n as Real))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn hand_shapes_follow_forward_kinematics() {
        let model = HandModel::allegro_right();
        let wrist = Iso3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            crate::math::UnitQuat::from_scaled_axis(Vec3::new(0.3, -0.5, 0.2)),
        );
        let q = HandConfig::neutral(&model, wrist);
        let parts = posed_hand(&model, &q).unwrap();
        // The URDF's shapes plus one pad capsule per fingertip.
        let n_shapes: usize = model.links.iter().map(|l| l.collision.len()).sum();
        assert_eq!(parts.len(), n_shapes + model.fingertips.len());
        // Each planner tip sphere sits at the fingertip centre K_i(q).
        let kin = Kinematics::new(&model, &q);
        for (t, tip) in model.planner_tips().enumerate() {
            let k = kin.planner_tip_centers(&model)[t];
            let part = parts
                .iter()
                .find(|p| {
                    p.fingertip.as_deref() == Some(tip.finger.as_str())
                        && matches!(p.geometry, CollisionGeometry::Sphere { .. })
                })
                .expect("a tip sphere per planner finger");
            let c = Point3::from(part.pose.translation.vector);
            assert!((c - k).norm() < 1e-12, "{}: {c} vs {k}", tip.finger);
        }
    }

    #[test]
    fn a_record_missing_a_joint_is_an_error_naming_it() {
        let model = HandModel::allegro_right();
        let mesh = catalogue::find("005_tomato_soup_can")
            .unwrap()
            .builtin_mesh();
        let record = GraspRecord {
            wrist: crate::grasp::json::PoseRecord {
                position: [0.0, 0.0, 0.2],
                quaternion: [1.0, 0.0, 0.0, 0.0],
            },
            joints: crate::grasp::json::Joints(vec![("joint_0".into(), 0.1)]),
            pregrasp_joints: None,
            contacts: vec![],
            metrics: crate::grasp::json::MetricsRecord {
                wrench_residual: 0.0,
                force_ratio: 0.0,
                torque_ratio: 0.0,
                tip_signed_distances: vec![],
                min_link_clearance: 0.0,
                min_self_clearance: None,
                q1: None,
                disturbance_margin: None,
                normal_variation: None,
            },
            certified: false,
            seconds: 0.0,
        };
        let e = GraspFrame::from_record("grasps[4]", &model, &mesh, Iso3::identity(), &record)
            .unwrap_err()
            .to_string();
        assert!(e.contains("grasps[4]") && e.contains("joint_1"), "{e}");
    }
}
