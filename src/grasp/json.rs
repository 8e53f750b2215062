//! The `dexgrasp.grasps/1` JSON file (`../shared/spec/grasps-json.md`): serde types that
//! carry exactly the spec's keys, builders from a [`Certificate`], an atomic writer and a
//! validating reader.
//!
//! Lengths are metres, angles radians, forces newtons, quaternions unit-norm `[w, x, y, z]`
//! (written with w ≥ 0). `joints` is written in the URDF's joint order by a hand-written map
//! (de)serialiser over a `Vec`, so the order survives without serde_json's `preserve_order`
//! feature and a reader sees the joints as the hand defines them.

use super::certify::Certificate;
use super::scene::Scene;
use crate::hand::HandConfig;
use crate::math::{Iso3, Point3, Real, UnitQuat, Vec3};
use nalgebra::{Quaternion, Translation3};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};

/// The value of the `schema` key.
pub const SCHEMA: &str = "dexgrasp.grasps/1";

/// How far a quaternion read from a file may be from unit norm.
const UNIT_TOL: Real = 1e-6;

/// Why a grasps file could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraspsFileError {
    /// Reading, writing or renaming the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid JSON of this format.
    #[error("{}: not a {SCHEMA} file: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What serde_json reported (with line and column).
        source: serde_json::Error,
    },
    /// The document could not be serialised.
    #[error("{}: {source}", path.display())]
    Serialize {
        /// The file.
        path: PathBuf,
        /// What serde_json reported.
        source: serde_json::Error,
    },
    /// The document breaks a rule of the format (schema, a non-finite number, a quaternion
    /// that is not unit-norm).
    #[error("{}: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Which value breaks which rule.
        source: RecordError,
    },
}

/// Why a pose record is not a rigid pose.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum PoseError {
    /// A position or quaternion value is NaN or infinite.
    #[error("a pose value is not finite")]
    NonFinite,
    /// The quaternion is farther than 1e-6 from unit norm.
    #[error("quaternion has norm {norm}, not 1")]
    NotUnit {
        /// The quaternion's norm.
        norm: Real,
    },
}

/// Which value of a grasps document or record breaks which rule of the format.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum RecordError {
    /// The `schema` key is not [`SCHEMA`].
    #[error("schema is `{found}`, expected `{SCHEMA}`")]
    Schema {
        /// The value in the document.
        found: String,
    },
    /// A pose is not a rigid pose.
    #[error("{field}: {source}")]
    Pose {
        /// The pose's key, e.g. `grasps[2].wrist`.
        field: String,
        /// What is wrong with it.
        source: PoseError,
    },
    /// A grasp's wrist pose is not a rigid pose.
    #[error(transparent)]
    Wrist(PoseError),
    /// A number is NaN or infinite (JSON has neither).
    #[error("{field} has the non-finite value {value}")]
    NonFinite {
        /// The key, e.g. `grasps[0].metrics.force_ratio`.
        field: String,
        /// The value.
        value: Real,
    },
    /// A joint of the hand is not in the record's `joints`.
    #[error("joint `{name}` missing")]
    MissingJoint {
        /// The joint's URDF name.
        name: String,
    },
}

/// A rigid pose: `position` (metres) and unit `quaternion` `[w, x, y, z]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseRecord {
    /// Translation, metres.
    pub position: [Real; 3],
    /// Rotation, unit quaternion `[w, x, y, z]`.
    pub quaternion: [Real; 4],
}

impl PoseRecord {
    /// The record of `pose`, its quaternion renormalised and taken with w ≥ 0.
    pub fn from_iso(pose: &Iso3) -> Self {
        let q = pose.rotation.quaternion().normalize();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        let t = pose.translation.vector;
        Self {
            position: [t.x, t.y, t.z],
            quaternion: [s * q.w, s * q.i, s * q.j, s * q.k],
        }
    }

    /// The pose; an error when a value is not finite or the quaternion is not unit-norm within
    /// 1e-6.
    pub fn to_iso(&self) -> Result<Iso3, PoseError> {
        if !self
            .position
            .iter()
            .chain(&self.quaternion)
            .all(|x| x.is_finite())
        {
            return Err(PoseError::NonFinite);
        }
        let [w, x, y, z] = self.quaternion;
        let q = Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > UNIT_TOL {
            return Err(PoseError::NotUnit { norm: q.norm() });
        }
        let [px, py, pz] = self.position;
        Ok(Iso3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuat::new_normalize(q),
        ))
    }
}

/// The `hand` block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandRecord {
    /// The hand's name.
    pub name: String,
    /// The URDF's path or `builtin:<name>`.
    pub urdf: String,
    /// The root link, whose pose is each grasp's `wrist`.
    pub root_link: String,
}

/// The `object` block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectRecord {
    /// The object's name.
    pub name: String,
    /// The mesh file that was used, or `builtin:<name>`.
    pub mesh: String,
    /// Mesh-file vertices → body frame.
    pub mesh_to_object: PoseRecord,
    /// Body frame → world.
    pub pose: PoseRecord,
}

/// The joint values of a grasp by URDF name, in the hand's joint order. Serialised as a JSON
/// object; a duplicate name in a file is an error.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Joints(pub Vec<(String, Real)>);

impl Joints {
    /// The value of joint `name`.
    pub fn get(&self, name: &str) -> Option<Real> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }
}

impl Serialize for Joints {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (name, v) in &self.0 {
            map.serialize_entry(name, v)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Joints {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct JointsVisitor;
        impl<'de> Visitor<'de> for JointsVisitor {
            type Value = Joints;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object of joint names to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Joints, A::Error> {
                let mut out: Vec<(String, Real)> = Vec::new();
                while let Some((name, v)) = map.next_entry::<String, Real>()? {
                    if out.iter().any(|(n, _)| *n == name) {
                        return Err(serde::de::Error::custom(format!(
                            "joint `{name}` given twice"
                        )));
                    }
                    out.push((name, v));
                }
                Ok(Joints(out))
            }
        }
        d.deserialize_map(JointsVisitor)
    }
}

/// One finger's contact.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactRecord {
    /// Finger name, e.g. `thumb`.
    pub finger: String,
    /// The link carrying the tip sphere.
    pub tip_link: String,
    /// Tip-sphere centre (world), metres.
    pub tip_center: [Real; 3],
    /// Closest point on the object surface (world), metres.
    pub point: [Real; 3],
    /// Outward unit surface normal there.
    pub normal: [Real; 3],
    /// Force the finger applies to the object (world), newtons; `force · normal < 0`.
    pub force: [Real; 3],
}

/// The `metrics` block, recomputed from the final configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsRecord {
    /// J of the fresh wrench QP, N².
    pub wrench_residual: Real,
    /// ‖Σf‖ / mean‖f‖, a fraction.
    pub force_ratio: Real,
    /// ‖Σ(p−c)×f‖ / mean‖(p−c)×f‖, a fraction.
    pub torque_ratio: Real,
    /// Signed distances of the tip centres, metres, in contact order.
    pub tip_signed_distances: Vec<Real>,
    /// Smallest clearance of a non-tip shape to the object or the table, metres.
    pub min_link_clearance: Real,
    /// Smallest clearance between two hand shapes that no joint connects, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_self_clearance: Option<Real>,
    /// Ferrari–Canny ε (Q1): unit normal forces, torques divided by the object's radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub q1: Option<Real>,
    /// The largest force on the object the contacts resist in the weakest of ±x, ±y, ±z, per
    /// newton of total normal force, inside the certification friction cone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_margin: Option<Real>,
    /// How much the surface normal varies over each contact's patch, radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_variation: Option<Vec<Real>>,
}

/// One grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspRecord {
    /// Pose of the hand's root link in the world.
    pub wrist: PoseRecord,
    /// Every actuated joint by URDF name, radians.
    pub joints: Joints,
    /// The open hand the grasp closes from (same wrist pose), every joint by URDF name,
    /// radians: closing from it to `joints` and squeezing along Jᵀf is one line in joint space
    /// (see [`crate::grasp::approach`]). Absent when the contact forces could not be computed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pregrasp_joints: Option<Joints>,
    /// The planner fingers' contacts, in contact order.
    pub contacts: Vec<ContactRecord>,
    /// Recomputed metrics.
    pub metrics: MetricsRecord,
    /// True only when every constraint holds at the stated tolerances.
    pub certified: bool,
    /// Wall time spent on this grasp, seconds.
    pub seconds: Real,
}

/// A metric that could not be computed (or is unbounded, e.g. no self-collision pair in
/// reach) is left out of the file, which has no NaN.
fn finite_or_none(x: Real) -> Option<Real> {
    x.is_finite().then_some(x)
}

fn arr(p: &Point3) -> [Real; 3] {
    [p.x, p.y, p.z]
}

fn varr(v: &Vec3) -> [Real; 3] {
    [v.x, v.y, v.z]
}

impl GraspRecord {
    /// The record of configuration `q` certified as `cert` (from
    /// [`super::certify::certify`] on the same `scene` and `q`), which took `seconds`.
    pub fn from_certificate(
        scene: &Scene,
        q: &HandConfig,
        cert: &Certificate,
        seconds: Real,
    ) -> Self {
        let model = scene.model;
        let named = |values: &[Real]| {
            Joints(
                model
                    .joints
                    .iter()
                    .zip(values)
                    .map(|(j, v)| (j.name.clone(), *v))
                    .collect(),
            )
        };
        let joints = named(&q.joints);
        let pregrasp_joints = cert.approach.as_ref().map(|a| named(&a.pregrasp.joints));
        let nan = Vec3::repeat(Real::NAN);
        let contacts = model
            .planner_fingers
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let tip = &model.fingertips[t];
                let c = cert.contacts.get(i);
                ContactRecord {
                    finger: tip.finger.clone(),
                    tip_link: model.links[tip.link].name.clone(),
                    tip_center: cert.tip_centers.get(i).map_or([Real::NAN; 3], arr),
                    point: c.map_or([Real::NAN; 3], |c| arr(&c.point)),
                    normal: varr(c.map_or(&nan, |c| &c.normal)),
                    force: varr(cert.forces.get(i).unwrap_or(&nan)),
                }
            })
            .collect();
        let m = &cert.metrics;
        Self {
            wrist: PoseRecord::from_iso(&q.wrist),
            joints,
            pregrasp_joints,
            contacts,
            metrics: MetricsRecord {
                wrench_residual: m.wrench_residual,
                force_ratio: m.force_ratio,
                torque_ratio: m.torque_ratio,
                tip_signed_distances: m.tip_signed_distances.clone(),
                min_link_clearance: m.min_link_clearance,
                min_self_clearance: finite_or_none(m.min_self_clearance),
                q1: finite_or_none(m.q1),
                disturbance_margin: finite_or_none(m.disturbance_margin),
                normal_variation: m
                    .normal_variation
                    .iter()
                    .all(|v| v.is_finite())
                    .then(|| m.normal_variation.clone()),
            },
            certified: cert.certified,
            seconds,
        }
    }

    /// The configuration this record describes for a hand whose joints are named
    /// `joint_names` (in q order); an error names a missing joint or says what is wrong with
    /// the wrist pose.
    pub fn to_config(&self, joint_names: &[&str]) -> Result<HandConfig, RecordError> {
        let wrist = self.wrist.to_iso().map_err(RecordError::Wrist)?;
        let joints = joint_names
            .iter()
            .map(|n| {
                self.joints.get(n).ok_or_else(|| RecordError::MissingJoint {
                    name: n.to_string(),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(HandConfig { wrist, joints })
    }
}

/// A whole `dexgrasp.grasps/1` document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspsFile {
    /// Always [`SCHEMA`].
    pub schema: String,
    /// The hand.
    pub hand: HandRecord,
    /// The object and its pose.
    pub object: ObjectRecord,
    /// Friction coefficient μ the grasps were certified with.
    pub friction: Real,
    /// Total normal force of every grasp's contact forces, newtons.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grip_force: Option<Real>,
    /// The grasps.
    pub grasps: Vec<GraspRecord>,
}

impl GraspsFile {
    /// A document for `scene` with friction `friction` holding `grasps`.
    pub fn new(scene: &Scene, friction: Real, grasps: Vec<GraspRecord>) -> Self {
        let model = scene.model;
        let object = scene.object;
        Self {
            schema: SCHEMA.to_string(),
            hand: HandRecord {
                name: model.name.clone(),
                urdf: model.urdf_source.clone(),
                root_link: model.root_link().to_string(),
            },
            object: ObjectRecord {
                name: object.name.clone(),
                mesh: object.mesh.source.clone(),
                mesh_to_object: PoseRecord::from_iso(&object.mesh_to_body),
                pose: PoseRecord::from_iso(&scene.body_to_world),
            },
            friction,
            grip_force: None,
            grasps,
        }
    }

    /// Checks the rules serde cannot: the schema string, every number finite (JSON has no
    /// NaN), every quaternion unit-norm. The error names the offending value.
    pub fn validate(&self) -> Result<(), RecordError> {
        if self.schema != SCHEMA {
            return Err(RecordError::Schema {
                found: self.schema.clone(),
            });
        }
        let pose = |what: &str, p: &PoseRecord| {
            p.to_iso().map(|_| ()).map_err(|source| RecordError::Pose {
                field: what.to_string(),
                source,
            })
        };
        pose("object.mesh_to_object", &self.object.mesh_to_object)?;
        pose("object.pose", &self.object.pose)?;
        finite("friction", &[self.friction])?;
        finite("grip_force", self.grip_force.as_slice())?;
        for (i, g) in self.grasps.iter().enumerate() {
            pose(&format!("grasps[{i}].wrist"), &g.wrist)?;
            for (n, v) in &g.joints.0 {
                finite(&format!("grasps[{i}].joints.{n}"), &[*v])?;
            }
            for (n, v) in g.pregrasp_joints.iter().flat_map(|j| &j.0) {
                finite(&format!("grasps[{i}].pregrasp_joints.{n}"), &[*v])?;
            }
            for (k, c) in g.contacts.iter().enumerate() {
                let at = format!("grasps[{i}].contacts[{k}] ({})", c.finger);
                finite(&format!("{at}.tip_center"), &c.tip_center)?;
                finite(&format!("{at}.point"), &c.point)?;
                finite(&format!("{at}.normal"), &c.normal)?;
                finite(&format!("{at}.force"), &c.force)?;
            }
            let m = &g.metrics;
            let at = format!("grasps[{i}].metrics");
            finite(&format!("{at}.wrench_residual"), &[m.wrench_residual])?;
            finite(&format!("{at}.force_ratio"), &[m.force_ratio])?;
            finite(&format!("{at}.torque_ratio"), &[m.torque_ratio])?;
            finite(
                &format!("{at}.tip_signed_distances"),
                &m.tip_signed_distances,
            )?;
            finite(&format!("{at}.min_link_clearance"), &[m.min_link_clearance])?;
            let optional = [
                ("min_self_clearance", m.min_self_clearance),
                ("q1", m.q1),
                ("disturbance_margin", m.disturbance_margin),
            ];
            for (name, v) in optional {
                finite(&format!("{at}.{name}"), v.as_slice())?;
            }
            if let Some(v) = &m.normal_variation {
                finite(&format!("{at}.normal_variation"), v)?;
            }
            finite(&format!("grasps[{i}].seconds"), &[g.seconds])?;
        }
        Ok(())
    }
}

fn finite(what: &str, xs: &[Real]) -> Result<(), RecordError> {
    match xs.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(RecordError::NonFinite {
            field: what.to_string(),
            value,
        }),
        None => Ok(()),
    }
}

/// Writes the grasps of `scene` to `path` atomically ([`write_atomic`]). A built-in shape
/// (`builtin:<name>`, which other tools read as the real scan of that name) is first written
/// beside it as `<stem>.object.obj` in the body frame, and `object.mesh` names that file
/// (relative to `path`) with an identity `mesh_to_object`, so any tool judges the grasps on
/// the surface they were planned on. So is a single camera view's shadow volume
/// ([`crate::geometry::object::Object::observed`]), which has no file of its own.
pub fn write_grasps_file(
    scene: &Scene,
    path: &Path,
    mut file: GraspsFile,
) -> Result<(), crate::Error> {
    let mesh = &scene.object.mesh;
    let builtin = (mesh.source.starts_with("builtin:") || scene.object.observed.is_some())
        && !mesh.faces.is_empty();
    let name = format!(
        "{}.object.obj",
        path.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "grasps".into())
    );
    if builtin {
        file.object.mesh = name.clone();
        file.object.mesh_to_object = PoseRecord::from_iso(&Iso3::identity());
    }
    // The grasps first: an unwritable folder is reported against the file the user named.
    write_atomic(path, &file)?;
    if builtin {
        crate::geometry::mesh_io::save_obj(mesh, &path.with_file_name(&name))?;
    }
    Ok(())
}

/// Writes `file` to `path` atomically: validated, serialised, written to a temporary file in
/// the same folder, synced, then renamed over `path`. On failure the temporary file is removed
/// and `path` is untouched.
pub fn write_atomic(path: &Path, file: &GraspsFile) -> Result<(), GraspsFileError> {
    file.validate().map_err(|source| GraspsFileError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    let mut text =
        serde_json::to_string_pretty(file).map_err(|source| GraspsFileError::Serialize {
            path: path.to_path_buf(),
            source,
        })?;
    text.push('\n');

    crate::atomic_file::write_atomic(path, text.as_bytes()).map_err(|source| GraspsFileError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Reads and validates a `dexgrasp.grasps/1` file; every error names `path`.
pub fn read(path: &Path) -> Result<GraspsFile, GraspsFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| GraspsFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// Parses and validates `dexgrasp.grasps/1` text; `path` only labels errors.
pub fn parse(text: &str, path: &Path) -> Result<GraspsFile, GraspsFileError> {
    let file: GraspsFile = serde_json::from_str(text).map_err(|source| GraspsFileError::Parse {
        path: path.to_path_buf(),
        source,
    })?;
    file.validate().map_err(|source| GraspsFileError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(file)
}
