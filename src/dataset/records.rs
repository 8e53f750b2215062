//! The dataset's records and their messages: one network-input cloud per (object, rest pose)
//! on `/clouds` (`foxglove.PointCloud`, JSON, normals as extra fields), one certified grasp
//! per message on `/grasps` (the grasp object of `dexgrasp.grasps/1` plus its object block,
//! friction, rest pose, cloud id and finger assignment), and the run's description on
//! `/meta`.
//!
//! Each channel's schema is a JSON Schema stored in the file, so generic MCAP tools and
//! Foxglove read the file with nothing of ours. Message JSON is produced by serde_json from
//! structs (fixed key order), so the bytes are a pure function of the values.

use crate::grasp::json::{ContactRecord, Joints, MetricsRecord, SCHEMA};
use crate::grasp::json::{GraspRecord, GraspsFile, HandRecord, ObjectRecord, PoseRecord};
use crate::math::{Point3, Real, Vec3};
use base64::Engine;
use serde::{Deserialize, Serialize};

/// Topic of the network-input clouds.
pub const CLOUDS_TOPIC: &str = "/clouds";
/// Topic of the certified grasps.
pub const GRASPS_TOPIC: &str = "/grasps";
/// Topic of the run description.
pub const META_TOPIC: &str = "/meta";
/// Schema name of `/clouds` (Foxglove's, so Foxglove draws the clouds).
pub const CLOUD_SCHEMA_NAME: &str = "foxglove.PointCloud";
/// Schema name of `/grasps`.
pub const GRASP_SCHEMA_NAME: &str = "dexgrasp.DatasetGrasp";
/// Schema name of `/meta`.
pub const META_SCHEMA_NAME: &str = "dexgrasp.DatasetMeta";
/// The `schema` value inside `/meta`.
pub const META_SCHEMA: &str = "dexgrasp.dataset/1";
/// Frame of every cloud and grasp: the world, table top at z = 0.
pub const WORLD_FRAME: &str = "world";
/// How far a stored normal may be from unit length.
const UNIT_TOL: Real = 1e-6;
/// `foxglove.NumericType` FLOAT64.
const FLOAT64: u32 = 8;
/// Fields of each packed point: position then outward normal, little-endian f64.
const POINT_FIELDS: [&str; 6] = ["x", "y", "z", "normal_x", "normal_y", "normal_z"];
/// Bytes per packed point.
const POINT_STRIDE: usize = 8 * POINT_FIELDS.len();

/// One network-input cloud per (object, rest pose): world frame, table at z = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct CloudRecord {
    /// Index of the cloud in the dataset; grasps refer to it.
    pub cloud_id: u32,
    /// Catalogue name, e.g. `005_tomato_soup_can`.
    pub object: String,
    /// Index of the rest pose (most probable first).
    pub rest_pose: usize,
    /// Surface points (world), metres; 2048 by default.
    pub points: Vec<Point3>,
    /// Unit outward normals, same length.
    pub normals: Vec<Vec3>,
    /// For a camera view, the camera's pose (camera to world, OpenCV frame: +z along the
    /// optical axis); `None` for the complete cloud.
    pub camera: Option<PoseRecord>,
}

/// One certified grasp from the `/grasps` channel.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetGrasp {
    /// The complete cloud of this (object, rest pose).
    pub cloud_id: u32,
    /// The camera views of the same (object, rest pose): the grasp goes with each of them.
    pub view_clouds: Vec<u32>,
    /// Catalogue name.
    pub object: String,
    /// Index of the rest pose.
    pub rest_pose: usize,
    /// Candidate index used for thumb, index, middle.
    pub assignment: [usize; 3],
    /// Friction coefficient μ the grasp was certified with.
    pub friction: Real,
    /// The spec's grasp object (world frame).
    pub grasp: GraspRecord,
}

impl DatasetGrasp {
    /// Contact points (the `point` field, world frame), order thumb, index, middle; NaN for
    /// a contact the record lacks.
    pub fn contact_points(&self) -> [Point3; 3] {
        std::array::from_fn(|i| {
            self.grasp
                .contacts
                .get(i)
                .map_or(Point3::new(Real::NAN, Real::NAN, Real::NAN), |c| {
                    Point3::from(c.point)
                })
        })
    }

    /// Contact normals (outward, world frame), order thumb, index, middle.
    pub fn contact_normals(&self) -> [Vec3; 3] {
        std::array::from_fn(|i| {
            self.grasp
                .contacts
                .get(i)
                .map_or(Vec3::repeat(Real::NAN), |c| Vec3::from(c.normal))
        })
    }
}

/// A whole dataset file, read into memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// The `/meta` message: configuration, crate version, seed and per-object counts.
    pub meta: serde_json::Value,
    /// The clouds, in file order (by `cloud_id`).
    pub clouds: Vec<CloudRecord>,
    /// The grasps, in file order.
    pub grasps: Vec<DatasetGrasp>,
}

impl Dataset {
    /// The cloud with id `cloud_id`.
    pub fn cloud(&self, cloud_id: u32) -> Option<&CloudRecord> {
        self.clouds.iter().find(|c| c.cloud_id == cloud_id)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Time {
    sec: u32,
    nsec: u32,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Xyz {
    x: Real,
    y: Real,
    z: Real,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Xyzw {
    x: Real,
    y: Real,
    z: Real,
    w: Real,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FoxglovePose {
    position: Xyz,
    orientation: Xyzw,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PackedField {
    name: String,
    offset: u32,
    #[serde(rename = "type")]
    kind: u32,
}

/// The `/clouds` message: `foxglove.PointCloud` plus `cloud_id`, `object`, `rest_pose`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CloudMessage {
    timestamp: Time,
    frame_id: String,
    pose: FoxglovePose,
    point_stride: u32,
    fields: Vec<PackedField>,
    data: String,
    cloud_id: u32,
    object: String,
    rest_pose: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera: Option<PoseRecord>,
}

/// The `/grasps` message: the spec's grasp object with the dataset's fields around it.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GraspMessage {
    cloud_id: u32,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    view_clouds: Vec<u32>,
    object: ObjectRecord,
    rest_pose: usize,
    friction: Real,
    assignment: [usize; 3],
    wrist: PoseRecord,
    joints: Joints,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pregrasp_joints: Option<Joints>,
    contacts: Vec<ContactRecord>,
    metrics: MetricsRecord,
    certified: bool,
    seconds: Real,
}

/// The object block a grasp message carries when the writer was not told one: the catalogue
/// name, mesh `builtin:<name>`, and identity poses (body frame = world frame).
pub fn default_object_block(name: &str) -> ObjectRecord {
    let identity = PoseRecord {
        position: [0.0; 3],
        quaternion: [1.0, 0.0, 0.0, 0.0],
    };
    ObjectRecord {
        name: name.to_string(),
        mesh: format!("builtin:{name}"),
        mesh_to_object: identity.clone(),
        pose: identity,
    }
}

/// Names a cloud in messages: `cloud ID (OBJECT rest pose K)`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CloudName {
    /// The cloud id.
    pub cloud_id: u32,
    /// Catalogue name.
    pub object: String,
    /// Rest pose index.
    pub rest_pose: usize,
}

impl CloudName {
    fn of(cloud: &CloudRecord) -> Self {
        Self {
            cloud_id: cloud.cloud_id,
            object: cloud.object.clone(),
            rest_pose: cloud.rest_pose,
        }
    }
}

impl std::fmt::Display for CloudName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "cloud {} ({} rest pose {})",
            self.cloud_id, self.object, self.rest_pose
        )
    }
}

/// Why a record breaks a rule of the format, or its message could not be made or parsed.
/// Each variant names the record and the field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// A cloud's points and normals differ in number.
    #[error("{cloud}: {points} points but {normals} normals; give one normal per point")]
    CloudLengths {
        /// The cloud.
        cloud: CloudName,
        /// Points.
        points: usize,
        /// Normals.
        normals: usize,
    },
    /// A cloud has no points.
    #[error("{cloud}: no points")]
    CloudEmpty {
        /// The cloud.
        cloud: CloudName,
    },
    /// A point or its normal has a NaN or infinite coordinate.
    #[error("{cloud}: point {index} or its normal is not finite")]
    CloudNotFinite {
        /// The cloud.
        cloud: CloudName,
        /// The point.
        index: usize,
    },
    /// A normal is not of unit length.
    #[error("{cloud}: normal {index} has length {length}, not 1; normalise the normals")]
    CloudNormalLength {
        /// The cloud.
        cloud: CloudName,
        /// The point.
        index: usize,
        /// Its normal's length.
        length: Real,
    },
    /// A `/clouds` message's `data` is not base64.
    #[error("`data` is not base64: {0}")]
    CloudBase64(base64::DecodeError),
    /// A `/clouds` message's `data` is not a whole number of points.
    #[error("`data` has {bytes} bytes, not a multiple of point_stride {stride}")]
    CloudDataLength {
        /// Bytes of `data`.
        bytes: usize,
        /// `point_stride`.
        stride: usize,
    },
    /// A `/clouds` message lacks one of `x y z normal_x normal_y normal_z`.
    #[error("no `{0}` field")]
    CloudFieldMissing(&'static str),
    /// A packed field is neither FLOAT64 nor FLOAT32.
    #[error("field `{name}` has type {kind}; expected FLOAT64 (8) or FLOAT32 (7)")]
    CloudFieldType {
        /// The field.
        name: &'static str,
        /// Its `foxglove.NumericType`.
        kind: u32,
    },
    /// A packed field ends beyond the point stride.
    #[error("field `{name}` runs past point_stride {stride}")]
    CloudFieldOffset {
        /// The field.
        name: &'static str,
        /// `point_stride`.
        stride: usize,
    },
    /// A dataset grasp does not have exactly three contacts.
    #[error("{0} contacts; a dataset grasp has thumb, index and middle")]
    GraspContacts(usize),
    /// A grasp's friction coefficient is not a positive number.
    #[error("friction {0} is not a positive number")]
    GraspFriction(Real),
    /// A grasp breaks a rule of `dexgrasp.grasps/1`; the message names the field.
    #[error("{0}")]
    GraspSpec(String),
    /// `/meta` is not a JSON object.
    #[error("not a JSON object")]
    MetaNotObject,
    /// A message is not JSON of its schema's shape, or could not be serialised.
    #[error(transparent)]
    Json(#[from] serde_json::Error),
}

/// Checks a cloud's lengths, finiteness and unit normals; the error names the cloud.
pub fn validate_cloud(cloud: &CloudRecord) -> Result<(), RecordError> {
    if cloud.points.len() != cloud.normals.len() {
        return Err(RecordError::CloudLengths {
            cloud: CloudName::of(cloud),
            points: cloud.points.len(),
            normals: cloud.normals.len(),
        });
    }
    if cloud.points.is_empty() {
        return Err(RecordError::CloudEmpty {
            cloud: CloudName::of(cloud),
        });
    }
    for (index, (p, n)) in cloud.points.iter().zip(&cloud.normals).enumerate() {
        if !p.coords.iter().chain(n.iter()).all(|x| x.is_finite()) {
            return Err(RecordError::CloudNotFinite {
                cloud: CloudName::of(cloud),
                index,
            });
        }
        if (n.norm() - 1.0).abs() > UNIT_TOL {
            return Err(RecordError::CloudNormalLength {
                cloud: CloudName::of(cloud),
                index,
                length: n.norm(),
            });
        }
    }
    Ok(())
}

/// Checks a grasp by the rules of `dexgrasp.grasps/1` (finite numbers, unit quaternions) and
/// the dataset's (three contacts, finite friction).
pub fn validate_grasp(g: &DatasetGrasp, object: &ObjectRecord) -> Result<(), RecordError> {
    if g.grasp.contacts.len() != 3 {
        return Err(RecordError::GraspContacts(g.grasp.contacts.len()));
    }
    if !(g.friction.is_finite() && g.friction > 0.0) {
        return Err(RecordError::GraspFriction(g.friction));
    }
    // One-grasp document, so the spec's own validator checks every number and pose.
    let doc = GraspsFile {
        schema: SCHEMA.to_string(),
        hand: HandRecord {
            name: String::new(),
            urdf: String::new(),
            root_link: String::new(),
        },
        object: object.clone(),
        friction: g.friction,
        grip_force: None,
        grasps: vec![g.grasp.clone()],
    };
    doc.validate()
        .map_err(|m| RecordError::GraspSpec(m.to_string().replace("grasps[0].", "")))
}

/// The `/clouds` message bytes of `cloud` (validated).
pub fn encode_cloud(cloud: &CloudRecord) -> Result<Vec<u8>, RecordError> {
    validate_cloud(cloud)?;
    let mut data = Vec::with_capacity(POINT_STRIDE * cloud.points.len());
    for (p, n) in cloud.points.iter().zip(&cloud.normals) {
        for v in [p.x, p.y, p.z, n.x, n.y, n.z] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    let msg = CloudMessage {
        timestamp: Time {
            sec: cloud.cloud_id,
            nsec: 0,
        },
        frame_id: WORLD_FRAME.to_string(),
        pose: FoxglovePose {
            position: Xyz {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            },
            orientation: Xyzw {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
        point_stride: POINT_STRIDE as u32,
        fields: POINT_FIELDS
            .iter()
            .enumerate()
            .map(|(i, name)| PackedField {
                name: name.to_string(),
                offset: 8 * i as u32,
                kind: FLOAT64,
            })
            .collect(),
        data: base64::engine::general_purpose::STANDARD.encode(&data),
        cloud_id: cloud.cloud_id,
        object: cloud.object.clone(),
        rest_pose: cloud.rest_pose,
        camera: cloud.camera.clone(),
    };
    Ok(serde_json::to_vec(&msg)?)
}

/// Parses a `/clouds` message (any field layout with FLOAT64 or FLOAT32 `x y z normal_*`).
pub fn decode_cloud(bytes: &[u8]) -> Result<CloudRecord, RecordError> {
    let msg: CloudMessage = serde_json::from_slice(bytes)?;
    let data = base64::engine::general_purpose::STANDARD
        .decode(msg.data.as_bytes())
        .map_err(RecordError::CloudBase64)?;
    let stride = msg.point_stride as usize;
    if stride == 0 || data.len() % stride != 0 {
        return Err(RecordError::CloudDataLength {
            bytes: data.len(),
            stride,
        });
    }
    let mut readers = Vec::with_capacity(POINT_FIELDS.len());
    for name in POINT_FIELDS {
        let f = msg
            .fields
            .iter()
            .find(|f| f.name == name)
            .ok_or(RecordError::CloudFieldMissing(name))?;
        let size = match f.kind {
            FLOAT64 => 8,
            7 => 4,
            kind => return Err(RecordError::CloudFieldType { name, kind }),
        };
        if f.offset as usize + size > stride {
            return Err(RecordError::CloudFieldOffset { name, stride });
        }
        readers.push((f.offset as usize, size));
    }
    let read = |chunk: &[u8], (off, size): (usize, usize)| -> Real {
        if size == 8 {
            Real::from_le_bytes(chunk[off..off + 8].try_into().expect("8 bytes"))
        } else {
            f32::from_le_bytes(chunk[off..off + 4].try_into().expect("4 bytes")) as Real
        }
    };
    let mut points = Vec::with_capacity(data.len() / stride);
    let mut normals = Vec::with_capacity(data.len() / stride);
    for chunk in data.chunks_exact(stride) {
        let v: Vec<Real> = readers.iter().map(|&r| read(chunk, r)).collect();
        points.push(Point3::new(v[0], v[1], v[2]));
        normals.push(Vec3::new(v[3], v[4], v[5]));
    }
    let cloud = CloudRecord {
        cloud_id: msg.cloud_id,
        object: msg.object,
        rest_pose: msg.rest_pose,
        points,
        normals,
        camera: msg.camera,
    };
    validate_cloud(&cloud)?;
    Ok(cloud)
}

/// The `/grasps` message bytes of `g` with object block `object` (validated).
pub fn encode_grasp(g: &DatasetGrasp, object: &ObjectRecord) -> Result<Vec<u8>, RecordError> {
    validate_grasp(g, object)?;
    let r = &g.grasp;
    let msg = GraspMessage {
        cloud_id: g.cloud_id,
        view_clouds: g.view_clouds.clone(),
        object: object.clone(),
        rest_pose: g.rest_pose,
        friction: g.friction,
        assignment: g.assignment,
        wrist: r.wrist.clone(),
        joints: r.joints.clone(),
        pregrasp_joints: r.pregrasp_joints.clone(),
        contacts: r.contacts.clone(),
        metrics: r.metrics.clone(),
        certified: r.certified,
        seconds: r.seconds,
    };
    Ok(serde_json::to_vec(&msg)?)
}

/// Parses and validates a `/grasps` message; returns the grasp and its object block.
pub fn decode_grasp(bytes: &[u8]) -> Result<(DatasetGrasp, ObjectRecord), RecordError> {
    let m: GraspMessage = serde_json::from_slice(bytes)?;
    let g = DatasetGrasp {
        cloud_id: m.cloud_id,
        view_clouds: m.view_clouds,
        object: m.object.name.clone(),
        rest_pose: m.rest_pose,
        assignment: m.assignment,
        friction: m.friction,
        grasp: GraspRecord {
            wrist: m.wrist,
            joints: m.joints,
            pregrasp_joints: m.pregrasp_joints,
            contacts: m.contacts,
            metrics: m.metrics,
            certified: m.certified,
            seconds: m.seconds,
        },
    };
    validate_grasp(&g, &m.object)?;
    Ok((g, m.object))
}

/// The JSON Schema of `/clouds`: Foxglove's `foxglove.PointCloud` plus the dataset's keys.
pub fn cloud_schema() -> serde_json::Value {
    let number = |d: &str| serde_json::json!({"type": "number", "description": d});
    serde_json::json!({
        "title": CLOUD_SCHEMA_NAME,
        "description": "A network-input cloud of one (object, rest pose): surface points in the \
            world frame (table top at z = 0, metres) packed as little-endian float64 \
            x, y, z, normal_x, normal_y, normal_z (unit outward normals).",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object", "title": "time",
                "properties": {
                    "sec": {"type": "integer", "minimum": 0},
                    "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
                },
                "description": "Timestamp of point cloud (the cloud id, in seconds)"
            },
            "frame_id": {"type": "string", "description": "Frame of reference (`world`)"},
            "pose": {
                "title": "foxglove.Pose", "type": "object",
                "description": "The origin of the point cloud relative to the frame of reference",
                "properties": {
                    "position": {"title": "foxglove.Vector3", "type": "object", "properties": {
                        "x": number("x coordinate length"),
                        "y": number("y coordinate length"),
                        "z": number("z coordinate length")}},
                    "orientation": {"title": "foxglove.Quaternion", "type": "object", "properties": {
                        "x": number("x value"), "y": number("y value"),
                        "z": number("z value"), "w": number("w value")}}
                }
            },
            "point_stride": {"type": "integer", "minimum": 0,
                "description": "Number of bytes between points in the `data`"},
            "fields": {
                "type": "array",
                "description": "Fields in `data`",
                "items": {
                    "title": "foxglove.PackedElementField", "type": "object",
                    "properties": {
                        "name": {"type": "string", "description": "Name of the field"},
                        "offset": {"type": "integer", "minimum": 0,
                            "description": "Byte offset from start of data buffer"},
                        "type": {"title": "foxglove.NumericType",
                            "description": "Type of data in the field (8 = FLOAT64)",
                            "oneOf": [
                                {"title": "UNKNOWN", "const": 0}, {"title": "UINT8", "const": 1},
                                {"title": "INT8", "const": 2}, {"title": "UINT16", "const": 3},
                                {"title": "INT16", "const": 4}, {"title": "UINT32", "const": 5},
                                {"title": "INT32", "const": 6}, {"title": "FLOAT32", "const": 7},
                                {"title": "FLOAT64", "const": 8}
                            ]}
                    }
                }
            },
            "data": {"type": "string", "contentEncoding": "base64",
                "description": "Point data, interpreted using `fields`"},
            "cloud_id": {"type": "integer", "minimum": 0,
                "description": "Id that /grasps messages refer to"},
            "object": {"type": "string", "description": "Catalogue name of the object"},
            "rest_pose": {"type": "integer", "minimum": 0,
                "description": "Index of the rest pose, most probable first"},
            "camera": {"type": "object", "description": "A camera view's camera pose (camera to world, OpenCV frame: +z along the optical axis, +y down the image); absent for the complete cloud",
                "properties": {
                    "position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
                    "quaternion": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4,
                        "description": "[w, x, y, z]"}
                },
                "required": ["position", "quaternion"]}
        },
        "required": ["frame_id", "point_stride", "fields", "data", "cloud_id", "object", "rest_pose"]
    })
}

/// The JSON Schema of `/grasps`: the grasp object of `dexgrasp.grasps/1` with its object
/// block, friction, rest pose, cloud id and finger assignment.
pub fn grasp_schema() -> serde_json::Value {
    let vec3 = |d: &str| {
        serde_json::json!({"type": "array", "items": {"type": "number"},
            "minItems": 3, "maxItems": 3, "description": d})
    };
    let pose = |d: &str| {
        serde_json::json!({"type": "object", "description": d,
            "properties": {
                "position": {"type": "array", "items": {"type": "number"}, "minItems": 3,
                    "maxItems": 3, "description": "metres"},
                "quaternion": {"type": "array", "items": {"type": "number"}, "minItems": 4,
                    "maxItems": 4, "description": "unit [w, x, y, z]"}
            },
            "required": ["position", "quaternion"]})
    };
    serde_json::json!({
        "title": GRASP_SCHEMA_NAME,
        "description": "One certified grasp: the grasp object of dexgrasp.grasps/1 (world \
            frame, table top at z = 0; metres, radians, newtons) plus the object block, \
            friction, rest pose, cloud id and finger assignment, so each message stands alone.",
        "type": "object",
        "properties": {
            "cloud_id": {"type": "integer", "minimum": 0, "description": "The complete /clouds message of this object and rest pose"},
            "view_clouds": {"type": "array", "items": {"type": "integer", "minimum": 0},
                "description": "The camera-view /clouds messages of the same object and rest pose (absent without views)"},
            "object": {"type": "object", "description": "The spec's object block",
                "properties": {
                    "name": {"type": "string"},
                    "mesh": {"type": "string", "description": "mesh file used, or builtin:<name>"},
                    "mesh_to_object": pose("mesh-file vertices to the body frame"),
                    "pose": pose("body frame to world: the rest pose on the table")
                },
                "required": ["name", "mesh", "mesh_to_object", "pose"]},
            "rest_pose": {"type": "integer", "minimum": 0},
            "friction": {"type": "number", "description": "friction coefficient μ of the certificate"},
            "assignment": {"type": "array", "items": {"type": "integer", "minimum": 0},
                "minItems": 3, "maxItems": 3,
                "description": "candidate indices used for thumb, index, middle"},
            "wrist": pose("pose of the hand's root link in the world"),
            "joints": {"type": "object", "additionalProperties": {"type": "number"},
                "description": "every revolute joint by URDF name, radians"},
            "pregrasp_joints": {"type": "object", "additionalProperties": {"type": "number"},
                "description": "the open hand the grasp closes from (same wrist), radians"},
            "contacts": {"type": "array", "minItems": 3, "maxItems": 3, "items": {
                "type": "object",
                "properties": {
                    "finger": {"type": "string"},
                    "tip_link": {"type": "string"},
                    "tip_center": vec3("fingertip sphere centre, world, metres"),
                    "point": vec3("closest point on the object surface, world, metres"),
                    "normal": vec3("outward unit surface normal"),
                    "force": vec3("force the finger applies to the object, newtons (force · normal < 0)")
                },
                "required": ["finger", "tip_link", "tip_center", "point", "normal", "force"]}},
            "metrics": {"type": "object", "properties": {
                "wrench_residual": {"type": "number", "description": "J of a fresh wrench QP, N²"},
                "force_ratio": {"type": "number"},
                "torque_ratio": {"type": "number"},
                "tip_signed_distances": {"type": "array", "items": {"type": "number"}},
                "min_link_clearance": {"type": "number"}
            }},
            "certified": {"type": "boolean"},
            "seconds": {"type": "number", "description": "0 in datasets: timings are in the run summary, so the file depends only on seed and configuration"}
        },
        "required": ["cloud_id", "object", "rest_pose", "friction", "assignment", "wrist",
            "joints", "contacts", "metrics", "certified", "seconds"]
    })
}

/// The JSON Schema of `/meta`.
pub fn meta_schema() -> serde_json::Value {
    serde_json::json!({
        "title": META_SCHEMA_NAME,
        "description": "How the dataset was made: schema, crate version, seed, the full \
            configuration, and per-object and per-pose counts at each pruning stage.",
        "type": "object",
        "properties": {
            "schema": {"type": "string", "const": META_SCHEMA},
            "crate_version": {"type": "string"},
            "seed": {"type": "integer", "minimum": 0},
            "config": {"type": "object"},
            "objects": {"type": "array", "items": {"type": "object"}},
        }
    })
}

/// Parses `/meta` (a JSON object).
pub fn decode_meta(bytes: &[u8]) -> Result<serde_json::Value, RecordError> {
    let v: serde_json::Value = serde_json::from_slice(bytes)?;
    if !v.is_object() {
        return Err(RecordError::MetaNotObject);
    }
    Ok(v)
}
