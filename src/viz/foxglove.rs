//! A Foxglove-readable MCAP scene: one frame (one log time) per grasp.
//!
//! Every message is a `foxglove.SceneUpdate` in JSON encoding. Each channel carries the
//! message's JSON schema (`jsonschema` encoding), written out here from the Foxglove message
//! definitions, so Foxglove's 3D panel and any MCAP reader (the official Python `mcap`
//! package, `mcap cat`) open the file with nothing of ours.
//!
//! | topic | entity ids | primitives |
//! |---|---|---|
//! | `/object` | `object`, `table` | the mesh as one indexed triangle list (body-frame vertices, pose = body → world); the table as a thin cube whose top is z = 0 |
//! | `/hand` | `hand` | one cube per collision box, one sphere per collision sphere, posed by forward kinematics; the grasp's metrics as entity metadata |
//! | `/contacts` | `contacts` | one sphere per contact point, one arrow per contact force (head at the point), a text label |
//!
//! Everything is in the frame `world` (table top z = 0, +z up), so no transform is needed.
//! Frame `i` is logged at `i` seconds; each entity id is replaced by the next frame's.

use super::scene::{ContactPart, GraspFrame};
use super::{write_atomic, VizError};
use crate::hand::model::CollisionGeometry;
use crate::math::{Iso3, Point3, Real, UnitQuat, Vec3};
use crate::viz::scene::capsule_ball_centres;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// The frame every entity is expressed in.
pub const WORLD_FRAME: &str = "world";
/// The schema name of every message.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Topic of the object mesh and the table.
pub const OBJECT_TOPIC: &str = "/object";
/// Topic of the hand's collision shapes.
pub const HAND_TOPIC: &str = "/hand";
/// Topic of the contact points and force arrows.
pub const CONTACTS_TOPIC: &str = "/contacts";
/// Log-time step between grasps, nanoseconds (one second).
pub const FRAME_STEP_NS: u64 = 1_000_000_000;

/// An RGBA colour, each channel in [0, 1].
pub type Rgba = [f32; 4];

/// Colours and sizes of the drawn scene, shared by the MCAP writer and the renderer.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneStyle {
    /// The object mesh.
    pub object: Rgba,
    /// The table top.
    pub table: Rgba,
    /// Hand boxes and spheres that are not planner fingertips.
    pub hand: Rgba,
    /// Planner fingertips and their force arrows, by finger name; others use `other_finger`.
    pub fingers: Vec<(String, Rgba)>,
    /// Colour of a finger not named in `fingers`.
    pub other_finger: Rgba,
    /// Contact-point markers.
    pub contact: Rgba,
    /// Radius of a contact-point marker, metres.
    pub contact_radius: Real,
    /// Length of the arrow of a frame's largest force, metres; the others are drawn to the
    /// same scale (metres per newton), so their lengths compare within a frame.
    pub longest_arrow: Real,
    /// Arrow shaft diameter, metres.
    pub shaft_diameter: Real,
}

impl Default for SceneStyle {
    /// Tan object, grey table, slate hand; thumb red, index green, middle blue; the largest
    /// force of a frame drawn 6 cm long.
    fn default() -> Self {
        Self {
            object: [0.86, 0.70, 0.42, 1.0],
            table: [0.62, 0.62, 0.62, 1.0],
            hand: [0.42, 0.47, 0.56, 1.0],
            fingers: vec![
                ("thumb".into(), [0.90, 0.22, 0.20, 1.0]),
                ("index".into(), [0.20, 0.72, 0.28, 1.0]),
                ("middle".into(), [0.22, 0.42, 0.92, 1.0]),
                ("ring".into(), [0.80, 0.30, 0.85, 1.0]),
            ],
            other_finger: [0.95, 0.60, 0.10, 1.0],
            contact: [0.98, 0.92, 0.15, 1.0],
            contact_radius: 0.003,
            longest_arrow: 0.06,
            shaft_diameter: 0.005,
        }
    }
}

impl SceneStyle {
    /// The colour of finger `finger`.
    pub fn finger_color(&self, finger: &str) -> Rgba {
        self.fingers
            .iter()
            .find(|(n, _)| n == finger)
            .map_or(self.other_finger, |(_, c)| *c)
    }

    /// The arrow scale of `frame`, metres per newton: [`Self::longest_arrow`] over its largest
    /// force (0 when it has no force).
    pub fn metres_per_newton(&self, frame: &GraspFrame) -> Real {
        let largest = frame
            .contacts
            .iter()
            .map(|c| c.force.norm())
            .fold(0.0, Real::max);
        if largest > 1e-12 {
            self.longest_arrow / largest
        } else {
            0.0
        }
    }

    /// The arrow of a contact force at `metres_per_newton`: `(tail, direction, shaft length,
    /// head length, head diameter)`. The head ends at the contact point, so the arrow shows
    /// the push on the object. `None` for a zero force or scale.
    pub fn force_arrow(
        &self,
        c: &ContactPart,
        metres_per_newton: Real,
    ) -> Option<(Point3, Vec3, Real, Real, Real)> {
        let magnitude = c.force.norm();
        let length = metres_per_newton * magnitude;
        if !(magnitude > 1e-12 && length > 1e-9) {
            return None;
        }
        let dir = c.force / magnitude;
        let head = (0.3 * length).min(4.0 * self.shaft_diameter);
        Some((
            c.point - dir * length,
            dir,
            length - head,
            head,
            2.5 * self.shaft_diameter,
        ))
    }
}

/// What [`write_scene`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneSummary {
    /// Grasp frames.
    pub frames: usize,
    /// Messages over all channels.
    pub messages: usize,
    /// File size, bytes.
    pub bytes: u64,
}

fn obj(pairs: Vec<(&str, Value)>) -> Value {
    Value::Object(pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
}

/// A JSON-schema object with `title`, `description` and `properties`, every property required
/// (as in the Foxglove definitions of the types used here).
fn schema_object(title: &str, description: &str, props: Vec<(&str, Value)>) -> Value {
    let required: Vec<Value> = props.iter().map(|(k, _)| json!(k)).collect();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": obj(props),
        "required": required,
    })
}

fn number(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn array_of(items: Value, description: &str) -> Value {
    json!({"type": "array", "items": items, "description": description})
}

fn vector3_schema(description: &str) -> Value {
    schema_object(
        "foxglove.Vector3",
        description,
        vec![
            ("x", number("x component")),
            ("y", number("y component")),
            ("z", number("z component")),
        ],
    )
}

fn point3_schema() -> Value {
    schema_object(
        "foxglove.Point3",
        "A point representing a position in 3D space",
        vec![
            ("x", number("x coordinate position")),
            ("y", number("y coordinate position")),
            ("z", number("z coordinate position")),
        ],
    )
}

fn quaternion_schema() -> Value {
    schema_object(
        "foxglove.Quaternion",
        "Quaternion denoting orientation in 3D space",
        vec![
            ("x", number("x value")),
            ("y", number("y value")),
            ("z", number("z value")),
            ("w", number("w value")),
        ],
    )
}

fn pose_schema(description: &str) -> Value {
    schema_object(
        "foxglove.Pose",
        description,
        vec![
            (
                "position",
                vector3_schema("Point denoting position in 3D space"),
            ),
            ("orientation", quaternion_schema()),
        ],
    )
}

fn color_schema(description: &str) -> Value {
    schema_object(
        "foxglove.Color",
        description,
        vec![
            ("r", number("Red value between 0 and 1")),
            ("g", number("Green value between 0 and 1")),
            ("b", number("Blue value between 0 and 1")),
            ("a", number("Alpha value between 0 and 1")),
        ],
    )
}

fn time_schema(title: &str, description: &str) -> Value {
    let sec = if title == "time" {
        json!({"type": "integer", "minimum": 0})
    } else {
        json!({"type": "integer"})
    };
    json!({
        "type": "object",
        "title": title,
        "properties": {
            "sec": sec,
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    })
}

fn boolean(description: &str) -> Value {
    json!({"type": "boolean", "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn indices() -> Value {
    array_of(
        json!({"type": "integer", "minimum": 0}),
        "Indices into the `points` and `colors` attribute arrays; empty for none",
    )
}

/// The JSON schema of `foxglove.SceneUpdate`: every field of the message definition, with
/// the same required lists, built from its parts (Vector3, Pose, Color, the primitives).
pub fn scene_update_schema() -> Value {
    let arrow = schema_object(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        vec![
            ("pose", pose_schema("Position of the arrow's tail and orientation of the arrow. Identity orientation means the arrow points in the +x direction.")),
            ("shaft_length", number("Length of the arrow shaft")),
            ("shaft_diameter", number("Diameter of the arrow shaft")),
            ("head_length", number("Length of the arrow head")),
            ("head_diameter", number("Diameter of the arrow head")),
            ("color", color_schema("Color of the arrow")),
        ],
    );
    let cube = schema_object(
        "foxglove.CubePrimitive",
        "A primitive representing a cube or rectangular prism",
        vec![
            (
                "pose",
                pose_schema("Position of the center of the cube and orientation of the cube"),
            ),
            ("size", vector3_schema("Size of the cube along each axis")),
            ("color", color_schema("Color of the cube")),
        ],
    );
    let sphere = schema_object(
        "foxglove.SpherePrimitive",
        "A primitive representing a sphere or ellipsoid",
        vec![
            (
                "pose",
                pose_schema("Position of the center of the sphere and orientation of the sphere"),
            ),
            (
                "size",
                vector3_schema("Size (diameter) of the sphere along each axis"),
            ),
            ("color", color_schema("Color of the sphere")),
        ],
    );
    let cylinder = schema_object(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        vec![
            ("pose", pose_schema("Position of the center of the cylinder and orientation of the cylinder. The flat face(s) are perpendicular to the z-axis.")),
            ("size", vector3_schema("Size of the cylinder's bounding box")),
            ("bottom_scale", number("0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom of the bounding box")),
            ("top_scale", number("0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the bounding box")),
            ("color", color_schema("Color of the cylinder")),
        ],
    );
    let line = schema_object(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        vec![
            (
                "type",
                json!({
                    "title": "foxglove.LineType",
                    "description": "An enumeration indicating how input points should be interpreted to create lines",
                    "oneOf": [
                        {"title": "LINE_STRIP", "const": 0, "description": "Connected line segments: 0-1, 1-2, ..., (n-1)-n"},
                        {"title": "LINE_LOOP", "const": 1, "description": "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0"},
                        {"title": "LINE_LIST", "const": 2, "description": "Individual line segments: 0-1, 2-3, 4-5, ..."},
                    ],
                }),
            ),
            ("pose", pose_schema("Origin of lines relative to reference frame")),
            ("thickness", number("Line thickness")),
            ("scale_invariant", boolean("Indicates whether `thickness` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)")),
            ("points", array_of(point3_schema(), "Points along the line")),
            ("color", color_schema("Solid color to use for the whole line. Ignored if `colors` is non-empty.")),
            ("colors", array_of(color_schema("A color in RGBA format"), "Per-point colors (if non-empty, must have the same length as `points`).")),
            ("indices", indices()),
        ],
    );
    let triangles = schema_object(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        vec![
            ("pose", pose_schema("Origin of triangles relative to reference frame")),
            ("points", array_of(point3_schema(), "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)")),
            ("color", color_schema("Solid color to use for the whole shape. Ignored if `colors` is non-empty.")),
            ("colors", array_of(color_schema("A color in RGBA format"), "Per-vertex colors (if specified, must have the same length as `points`).")),
            ("indices", indices()),
        ],
    );
    let text = schema_object(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        vec![
            ("pose", pose_schema("Position of the center of the text box and orientation of the text. Identity orientation means the text is oriented in the xy-plane and flows from -x to +x.")),
            ("billboard", boolean("Whether the text should respect `pose.orientation` (false) or always face the camera (true)")),
            ("font_size", number("Font size (height of one line of text)")),
            ("scale_invariant", boolean("Indicates whether `font_size` is a fixed size in screen pixels (true), or specified in world coordinates and scales with distance from the camera (false)")),
            ("color", color_schema("Color of the text")),
            ("text", string("Text")),
        ],
    );
    let model = schema_object(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        vec![
            ("pose", pose_schema("Origin of model relative to reference frame")),
            ("scale", vector3_schema("Scale factor to apply to the model along each axis")),
            ("color", color_schema("Solid color to use for the whole model if `override_color` is true.")),
            ("override_color", boolean("Whether to use the color specified in `color` instead of any materials embedded in the original model.")),
            ("url", string("URL pointing to model file. One of `url` or `data` should be non-empty.")),
            ("media_type", string("Media type of embedded model (e.g. `model/gltf-binary`). Required if `data` is provided instead of `url`.")),
            ("data", json!({"type": "string", "contentEncoding": "base64", "description": "Embedded model. One of `url` or `data` should be non-empty."})),
        ],
    );
    let key_value = schema_object(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        vec![("key", string("Key")), ("value", string("Value"))],
    );
    let entity = schema_object(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene. An entity may be composed of multiple primitives which all share the same frame of reference.",
        vec![
            ("timestamp", time_schema("time", "Timestamp of the entity")),
            ("frame_id", string("Frame of reference")),
            ("id", string("Identifier for the entity. A entity will replace any prior entity on the same topic with the same `id`.")),
            ("lifetime", time_schema("duration", "Length of time (relative to `timestamp`) after which the entity should be automatically removed. Zero value indicates the entity should remain visible until it is replaced or deleted.")),
            ("frame_locked", boolean("Whether the entity should keep its location in the fixed frame (false) or follow the frame specified in `frame_id` as it moves relative to the fixed frame (true)")),
            ("metadata", array_of(key_value, "Additional user-provided metadata associated with the entity. Keys must be unique.")),
            ("arrows", array_of(arrow, "Arrow primitives")),
            ("cubes", array_of(cube, "Cube primitives")),
            ("spheres", array_of(sphere, "Sphere primitives")),
            ("cylinders", array_of(cylinder, "Cylinder primitives")),
            ("lines", array_of(line, "Line primitives")),
            ("triangles", array_of(triangles, "Triangle list primitives")),
            ("texts", array_of(text, "Text primitives")),
            ("models", array_of(model, "Model primitives")),
        ],
    );
    let deletion = schema_object(
        "foxglove.SceneEntityDeletion",
        "Command to remove previously published entities",
        vec![
            ("timestamp", time_schema("time", "Timestamp of the deletion. Only matching entities earlier than this timestamp will be deleted.")),
            (
                "type",
                json!({
                    "title": "foxglove.SceneEntityDeletionType",
                    "description": "Type of deletion action to perform",
                    "oneOf": [
                        {"title": "MATCHING_ID", "const": 0, "description": "Delete the existing entity on the same topic that has the provided `id`"},
                        {"title": "ALL", "const": 1, "description": "Delete all existing entities on the same topic"},
                    ],
                }),
            ),
            ("id", string("Identifier which must match if `type` is `MATCHING_ID`.")),
        ],
    );
    schema_object(
        SCENE_UPDATE,
        "An update to the entities displayed in a 3D scene",
        vec![
            ("deletions", array_of(deletion, "Scene entities to delete")),
            (
                "entities",
                array_of(entity, "Scene entities to add or replace"),
            ),
        ],
    )
}

fn vec3_json(v: &Vec3) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}

fn point_json(p: &Point3) -> Value {
    json!({"x": p.x, "y": p.y, "z": p.z})
}

fn pose_json(iso: &Iso3) -> Value {
    let q = iso.rotation.quaternion();
    json!({
        "position": vec3_json(&iso.translation.vector),
        "orientation": {"x": q.i, "y": q.j, "z": q.k, "w": q.w},
    })
}

fn color_json(c: &Rgba) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

fn time_json(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// An entity with every primitive list empty; fill the ones used.
fn entity(id: &str, ns: u64) -> serde_json::Map<String, Value> {
    let Value::Object(map) = json!({
        "timestamp": time_json(ns),
        "frame_id": WORLD_FRAME,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }) else {
        unreachable!("a JSON object literal")
    };
    map
}

fn update(entities: Vec<serde_json::Map<String, Value>>) -> Value {
    json!({
        "deletions": [],
        "entities": entities.into_iter().map(Value::Object).collect::<Vec<_>>(),
    })
}

fn sphere_json(center: &Point3, radius: Real, color: &Rgba) -> Value {
    json!({
        "pose": pose_json(&Iso3::translation(center.x, center.y, center.z)),
        "size": vec3_json(&Vec3::repeat(2.0 * radius)),
        "color": color_json(color),
    })
}

/// The rotation taking +x onto the unit vector `dir`.
pub(crate) fn rotation_from_x(dir: &Vec3) -> UnitQuat {
    UnitQuat::rotation_between(&Vec3::x(), dir)
        .unwrap_or_else(|| UnitQuat::from_scaled_axis(Vec3::z() * std::f64::consts::PI))
}

/// The three `foxglove.SceneUpdate` messages of one frame logged at `ns`, by topic.
pub fn frame_messages(
    frame: &GraspFrame,
    ns: u64,
    style: &SceneStyle,
) -> Vec<(&'static str, Value)> {
    let mut object = entity("object", ns);
    let points: Vec<Value> = frame.mesh.vertices.iter().map(point_json).collect();
    let idx: Vec<u32> = frame.mesh.faces.iter().flatten().copied().collect();
    object["triangles"] = json!([{
        "pose": pose_json(&frame.body_to_world),
        "points": points,
        "color": color_json(&style.object),
        "colors": [],
        "indices": idx,
    }]);
    let table = frame.table();
    let thickness = 0.004;
    let mut table_entity = entity("table", ns);
    table_entity["cubes"] = json!([{
        "pose": pose_json(&Iso3::translation(table.center.x, table.center.y, table.center.z - 0.5 * thickness)),
        "size": vec3_json(&Vec3::new(2.0 * table.half_size, 2.0 * table.half_size, thickness)),
        "color": color_json(&style.table),
    }]);

    let mut hand = entity("hand", ns);
    let mut cubes = Vec::new();
    let mut spheres = Vec::new();
    for part in &frame.hand {
        let color = part
            .fingertip
            .as_deref()
            .map_or(style.hand, |f| style.finger_color(f));
        match part.geometry {
            CollisionGeometry::Box { half_extents } => cubes.push(json!({
                "pose": pose_json(&part.pose),
                "size": vec3_json(&(2.0 * half_extents)),
                "color": color_json(&color),
            })),
            CollisionGeometry::Sphere { radius }
            // A mesh hull is drawn as its bounding sphere: the scene carries no hull vertices.
            | CollisionGeometry::Convex { bound: radius, .. } => spheres.push(json!({
                "pose": pose_json(&part.pose),
                "size": vec3_json(&Vec3::repeat(2.0 * radius)),
                "color": color_json(&color),
            })),
            // A pad capsule is drawn as balls along its axis.
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => {
                for c in capsule_ball_centres(&part.pose, half_length, radius) {
                    spheres.push(json!({
                        "pose": pose_json(&crate::math::Iso3::from_parts(c.coords.into(), part.pose.rotation)),
                        "size": vec3_json(&Vec3::repeat(2.0 * radius)),
                        "color": color_json(&color),
                    }));
                }
            }
        }
    }
    hand["cubes"] = Value::Array(cubes);
    hand["spheres"] = Value::Array(spheres);
    hand["metadata"] = frame
        .metadata
        .iter()
        .map(|(k, v)| json!({"key": k, "value": v}))
        .collect();

    let mut contacts = entity("contacts", ns);
    contacts["spheres"] = frame
        .contacts
        .iter()
        .map(|c| sphere_json(&c.point, style.contact_radius, &style.contact))
        .collect();
    let scale = style.metres_per_newton(frame);
    contacts["arrows"] = frame
        .contacts
        .iter()
        .filter_map(|c| {
            let (tail, dir, shaft, head, head_d) = style.force_arrow(c, scale)?;
            let pose = Iso3::from_parts(tail.coords.into(), rotation_from_x(&dir));
            Some(json!({
                "pose": pose_json(&pose),
                "shaft_length": shaft,
                "shaft_diameter": style.shaft_diameter,
                "head_length": head,
                "head_diameter": head_d,
                "color": color_json(&style.finger_color(&c.finger)),
            }))
        })
        .collect();
    let (lo, hi) = frame.bounds();
    let above = Point3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), hi.z + 0.03);
    contacts["texts"] = json!([{
        "pose": pose_json(&Iso3::translation(above.x, above.y, above.z)),
        "billboard": true,
        "font_size": 14.0,
        "scale_invariant": true,
        "color": color_json(&[1.0, 1.0, 1.0, 1.0]),
        "text": format!("{}; arrows {:.1} cm/N", frame.label, 100.0 * scale),
    }]);

    vec![
        (OBJECT_TOPIC, update(vec![object, table_entity])),
        (HAND_TOPIC, update(vec![hand])),
        (CONTACTS_TOPIC, update(vec![contacts])),
    ]
}

/// Writes `frames` to `path` as an MCAP file with the default [`SceneStyle`]; see
/// [`write_scene_with`].
pub fn write_scene(path: &Path, frames: &[GraspFrame]) -> Result<SceneSummary, VizError> {
    write_scene_with(path, frames, &SceneStyle::default())
}

/// Writes `frames` to `path` as an MCAP file (zstd chunks, single-threaded so the bytes do not
/// depend on the machine), frame `i` at log time `i` seconds, atomically (temporary file, then
/// rename). An empty `frames` is an error: a scene with nothing to show is a mistake upstream.
pub fn write_scene_with(
    path: &Path,
    frames: &[GraspFrame],
    style: &SceneStyle,
) -> Result<SceneSummary, VizError> {
    if frames.is_empty() {
        return Err(VizError::invalid(
            path.display().to_string(),
            "no grasps to write; the scene needs at least one frame",
        ));
    }
    let mcap_err = |source| VizError::Mcap {
        path: path.to_path_buf(),
        source,
    };
    let schema = serde_json::to_vec(&scene_update_schema()).expect("a JSON value serialises");
    let mut writer = mcap::WriteOptions::new()
        .library(concat!("dexgrasp ", env!("CARGO_PKG_VERSION")))
        .compression_threads(0)
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(mcap_err)?;
    let schema_id = writer
        .add_schema(SCENE_UPDATE, "jsonschema", &schema)
        .map_err(mcap_err)?;
    let mut channels = BTreeMap::new();
    for topic in [OBJECT_TOPIC, HAND_TOPIC, CONTACTS_TOPIC] {
        let id = writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(mcap_err)?;
        channels.insert(topic, id);
    }
    let mut messages = 0;
    for (i, frame) in frames.iter().enumerate() {
        let ns = i as u64 * FRAME_STEP_NS;
        for (topic, message) in frame_messages(frame, ns, style) {
            let data = serde_json::to_vec(&message).expect("a JSON value serialises");
            writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: channels[topic],
                        sequence: i as u32,
                        log_time: ns,
                        publish_time: ns,
                    },
                    &data,
                )
                .map_err(mcap_err)?;
            messages += 1;
        }
    }
    writer.finish().map_err(mcap_err)?;
    let bytes = writer.into_inner().into_inner();
    write_atomic(path, &bytes)?;
    Ok(SceneSummary {
        frames: frames.len(),
        messages,
        bytes: bytes.len() as u64,
    })
}
