//! The flat hand model: links in topological order, actuated joints in q order, fingertips.
//!
//! Built from a URDF plus a [`FingertipSpec`]. Every link stores the fixed transform from its
//! parent's frame to its own frame at zero joint value and the joint that moves it, so forward
//! kinematics is one pass over `links` (see [`super::kinematics`]).

use super::spec::FingertipSpec;
use super::{urdf, HandError};
use crate::math::{Iso3, Point3, Real, Vec3};
use std::path::Path;

/// The Allegro right hand's URDF, written by us from the Drake model's stated facts.
const ALLEGRO_URDF: &str = include_str!("../../data/hands/allegro_right/allegro_right.urdf");
/// The Allegro right hand's fingertip spec.
const ALLEGRO_SPEC: &str = include_str!("../../data/hands/allegro_right/hand.toml");

/// How a link moves relative to its parent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// Rigidly attached.
    Fixed,
    /// Rotation by `q[index]` radians about `axis` (unit, in the link's own frame).
    Revolute {
        /// Unit axis in the child link frame.
        axis: Vec3,
        /// Index of the joint among the actuated joints.
        index: usize,
    },
    /// Translation by `q[index]` metres along `axis`.
    Prismatic {
        /// Unit axis in the child link frame.
        axis: Vec3,
        /// Index of the joint among the actuated joints.
        index: usize,
    },
}

/// A collision primitive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CollisionGeometry {
    /// An axis-aligned box in its own frame.
    Box {
        /// Half the side lengths, metres.
        half_extents: Vec3,
    },
    /// A sphere about its frame origin.
    Sphere {
        /// Radius, metres.
        radius: Real,
    },
    /// A capsule: the points within `radius` of the segment from −`half_length` to
    /// +`half_length` on its frame's z axis (a fingertip pad).
    Capsule {
        /// Half the axis length, metres.
        half_length: Real,
        /// Radius, metres.
        radius: Real,
    },
    /// The convex hull of a URDF collision mesh, in its own frame.
    Convex {
        /// Index into [`HandModel::convex_hulls`].
        hull: usize,
        /// The largest distance of a hull vertex from the frame origin, metres.
        bound: Real,
    },
}

/// The convex hull of a collision mesh, with what the clearance tests walk.
#[derive(Clone, Debug)]
pub struct ConvexHull {
    /// The mesh file it was built from.
    pub source: String,
    /// Hull vertices in the shape frame (scaled).
    pub vertices: Vec<Point3>,
    /// Hull triangles, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// The hull's edges as vertex index pairs.
    pub edges: Vec<[u32; 2]>,
    /// parry's polyhedron of the same hull, for exact point projection.
    pub shape: std::sync::Arc<parry3d_f64::shape::ConvexPolyhedron>,
}

/// A collision primitive fixed to a link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollisionShape {
    /// The primitive's frame in the link frame.
    pub origin: Iso3,
    /// The primitive.
    pub geometry: CollisionGeometry,
}

/// A link of the kinematic tree.
#[derive(Clone, Debug)]
pub struct Link {
    /// URDF link name.
    pub name: String,
    /// Parent link index (always smaller than this link's), `None` for the root.
    pub parent: Option<usize>,
    /// Parent frame → this frame at zero joint value (the URDF joint `<origin>`).
    pub origin: Iso3,
    /// The joint that moves this link.
    pub joint: JointKind,
    /// Name of that joint (empty for the root).
    pub joint_name: String,
    /// Collision primitives in this link's frame.
    pub collision: Vec<CollisionShape>,
}

/// An actuated joint: one coordinate of q after the wrist's six.
#[derive(Clone, Debug)]
pub struct Joint {
    /// URDF joint name.
    pub name: String,
    /// The link it moves.
    pub link: usize,
    /// Lower limit (rad or m).
    pub lower: Real,
    /// Upper limit (rad or m).
    pub upper: Real,
}

/// A fingertip sphere.
#[derive(Clone, Debug)]
pub struct Fingertip {
    /// Finger name, e.g. `thumb`.
    pub finger: String,
    /// The link carrying the sphere.
    pub link: usize,
    /// Sphere radius, metres.
    pub radius: Real,
    /// Sphere centre in the link frame.
    pub offset: Point3,
    /// The soft pad around the sphere, a capsule on the tip link, if the spec gives one.
    pub pad: Option<CollisionShape>,
    /// The carrying link's boxes end this far before the tip centre along the finger, metres.
    pub distal_box_end: Real,
}

/// A validated hand model.
#[derive(Clone, Debug)]
pub struct HandModel {
    /// Hand name from the spec.
    pub name: String,
    /// Where the URDF came from: a path or `builtin:<name>`.
    pub urdf_source: String,
    /// Links, root first, parents before children.
    pub links: Vec<Link>,
    /// Actuated joints in q order (URDF order).
    pub joints: Vec<Joint>,
    /// Every fingertip of the spec, in spec order.
    pub fingertips: Vec<Fingertip>,
    /// Indices into `fingertips` of the planner's fingers, in contact order.
    pub planner_fingers: Vec<usize>,
    /// Joints the planner holds fixed: (joint index, value).
    pub held_joints: Vec<(usize, Real)>,
    /// Hulls of the URDF's mesh collision elements (see [`CollisionGeometry::Convex`]).
    pub convex_hulls: Vec<ConvexHull>,
}

/// The capsule of a pad entry: its frame at the axis midpoint with z along the axis.
fn pad_shape(p: &super::spec::PadEntry) -> Result<CollisionShape, String> {
    let finite = p.from.iter().chain(&p.to).all(|x| x.is_finite());
    if !finite {
        return Err("`from` and `to` must be finite (metres, tip link frame)".into());
    }
    if !(p.radius.is_finite() && p.radius > 0.0 && p.radius < 0.1) {
        return Err(format!(
            "radius {} m: give the pad radius in metres (0 < r < 0.1)",
            p.radius
        ));
    }
    let (a, b) = (Point3::from(p.from), Point3::from(p.to));
    let axis = b - a;
    let length = axis.norm();
    if length > 0.2 {
        return Err(format!(
            "axis {length} m long: give `from` and `to` in metres (under 0.2 m apart)"
        ));
    }
    let rotation = match axis.try_normalize(1e-12) {
        Some(z) => crate::math::UnitQuat::rotation_between(&Vec3::z(), &z).unwrap_or_else(|| {
            crate::math::UnitQuat::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI)
        }),
        None => crate::math::UnitQuat::identity(),
    };
    let mid = nalgebra::center(&a, &b);
    Ok(CollisionShape {
        origin: Iso3::from_parts(mid.coords.into(), rotation),
        geometry: CollisionGeometry::Capsule {
            half_length: 0.5 * length,
            radius: p.radius,
        },
    })
}

impl HandModel {
    /// The built-in Allegro right hand: fingers thumb (`link_15_tip`), index (`link_3_tip`) and
    /// middle (`link_7_tip`), tip spheres r = 0.012 m, ring finger held straight.
    pub fn allegro_right() -> Self {
        Self::from_strings(
            ALLEGRO_URDF,
            "builtin:allegro_right",
            ALLEGRO_SPEC,
            "builtin:allegro_right/hand.toml",
        )
        .expect("the built-in Allegro model is valid (tested)")
    }

    /// Loads a hand from a URDF file and a fingertip-spec file.
    pub fn from_files(urdf_path: &Path, spec_path: &Path) -> Result<Self, HandError> {
        let read = |p: &Path| {
            std::fs::read_to_string(p).map_err(|source| HandError::Io {
                path: p.to_path_buf(),
                source,
            })
        };
        let urdf_text = read(urdf_path)?;
        let spec_text = read(spec_path)?;
        Self::from_strings(
            &urdf_text,
            &urdf_path.display().to_string(),
            &spec_text,
            &spec_path.display().to_string(),
        )
    }

    /// Loads a hand from a fingertip spec whose `urdf` field names the URDF (relative to it).
    pub fn from_spec_file(spec_path: &Path) -> Result<Self, HandError> {
        let text = std::fs::read_to_string(spec_path).map_err(|source| HandError::Io {
            path: spec_path.to_path_buf(),
            source,
        })?;
        let label = spec_path.display().to_string();
        let spec = FingertipSpec::parse(&text, &label)?;
        let urdf = spec.urdf.as_ref().ok_or_else(|| HandError::Invalid {
            path: label.clone(),
            field: "urdf".into(),
            message: "missing; name the URDF file (relative to this spec) or pass --urdf".into(),
        })?;
        let urdf_path = spec_path.parent().unwrap_or(Path::new(".")).join(urdf);
        Self::from_files(&urdf_path, spec_path)
    }

    /// Builds a hand from URDF and spec text; the labels name them in errors.
    pub fn from_strings(
        urdf_text: &str,
        urdf_label: &str,
        spec_text: &str,
        spec_label: &str,
    ) -> Result<Self, HandError> {
        let spec = FingertipSpec::parse(spec_text, spec_label)?;
        let parsed = urdf::parse(urdf_text, urdf_label, &spec.root_link)?;
        let invalid = |field: String, message: String| HandError::Invalid {
            path: spec_label.to_string(),
            field,
            message,
        };
        let link_names = || {
            parsed
                .links
                .iter()
                .map(|l| l.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut fingertips = Vec::new();
        for (k, f) in spec.fingertips.iter().enumerate() {
            let link = parsed
                .links
                .iter()
                .position(|l| l.name == f.link)
                .ok_or_else(|| {
                    invalid(
                        format!("fingertips[{k}].link"),
                        format!(
                            "`{}` is not a link reachable from the root; links: {}",
                            f.link,
                            link_names()
                        ),
                    )
                })?;
            if !(f.radius.is_finite() && f.radius > 0.0 && f.radius < 0.1) {
                return Err(invalid(
                    format!("fingertips[{k}].radius"),
                    format!(
                        "{} m: give the tip sphere radius in metres (0 < r < 0.1)",
                        f.radius
                    ),
                ));
            }
            if !f.offset.iter().all(|x| x.is_finite()) {
                return Err(invalid(
                    format!("fingertips[{k}].offset"),
                    "must be finite".into(),
                ));
            }
            if fingertips.iter().any(|t: &Fingertip| t.finger == f.finger) {
                return Err(invalid(
                    format!("fingertips[{k}].finger"),
                    format!("`{}` listed twice", f.finger),
                ));
            }
            let pad = match &f.pad {
                None => None,
                Some(p) => {
                    Some(pad_shape(p).map_err(|m| invalid(format!("fingertips[{k}].pad"), m))?)
                }
            };
            let distal_box_end = f.distal_box_end.unwrap_or(f.radius);
            if !(distal_box_end.is_finite() && (0.0..0.1).contains(&distal_box_end)) {
                return Err(invalid(
                    format!("fingertips[{k}].distal_box_end"),
                    format!("{distal_box_end} m: give the distance before the tip centre in metres (0 ≤ d < 0.1)"),
                ));
            }
            fingertips.push(Fingertip {
                finger: f.finger.clone(),
                link,
                radius: f.radius,
                offset: Point3::from(f.offset),
                pad,
                distal_box_end,
            });
        }
        let mut planner_fingers = Vec::new();
        for (k, name) in spec.planner_fingers.iter().enumerate() {
            let idx = fingertips
                .iter()
                .position(|t| &t.finger == name)
                .ok_or_else(|| {
                    invalid(
                        format!("planner_fingers[{k}]"),
                        format!("`{name}` has no [[fingertips]] entry"),
                    )
                })?;
            planner_fingers.push(idx);
        }
        if planner_fingers.len() != 3 {
            return Err(invalid(
                "planner_fingers".into(),
                format!(
                    "lists {} fingers; the planner uses exactly 3",
                    planner_fingers.len()
                ),
            ));
        }
        let joints: Vec<Joint> = parsed
            .joints
            .iter()
            .map(|(name, link, lower, upper)| Joint {
                name: name.clone(),
                link: *link,
                lower: *lower,
                upper: *upper,
            })
            .collect();
        let mut held_joints = Vec::new();
        for (name, &value) in &spec.held_joints {
            let j = joints.iter().position(|j| &j.name == name).ok_or_else(|| {
                invalid(
                    format!("held_joints.{name}"),
                    "no actuated joint of that name in the URDF".into(),
                )
            })?;
            let jt = &joints[j];
            if !(value >= jt.lower && value <= jt.upper) {
                return Err(invalid(
                    format!("held_joints.{name}"),
                    format!(
                        "{value} is outside the joint limits [{}, {}]",
                        jt.lower, jt.upper
                    ),
                ));
            }
            held_joints.push((j, value));
        }
        held_joints.sort_by_key(|&(j, _)| j);
        Ok(Self {
            name: spec.name,
            urdf_source: urdf_label.to_string(),
            links: parsed.links,
            joints,
            fingertips,
            planner_fingers,
            held_joints,
            convex_hulls: parsed.hulls,
        })
    }

    /// Dimension of q: six wrist directions plus one per actuated joint (22 for Allegro).
    pub fn dof(&self) -> usize {
        6 + self.joints.len()
    }

    /// Index of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of an actuated joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The name of the root link (the wrist frame of q).
    pub fn root_link(&self) -> &str {
        &self.links[0].name
    }

    /// A neutral joint vector: held joints at their held value, the others at 0 clamped into
    /// their limits.
    pub fn neutral_joints(&self) -> Vec<Real> {
        let mut q: Vec<Real> = self
            .joints
            .iter()
            .map(|j| 0.0f64.clamp(j.lower, j.upper))
            .collect();
        for &(j, v) in &self.held_joints {
            q[j] = v;
        }
        q
    }

    /// The fingertips the planner uses, in contact order.
    pub fn planner_tips(&self) -> impl Iterator<Item = &Fingertip> {
        self.planner_fingers.iter().map(|&i| &self.fingertips[i])
    }

    /// The smallest planner tip radius, metres (+∞ without planner fingers): the band and
    /// the reach rules hold for every tip when they hold for it.
    pub fn smallest_planner_tip_radius(&self) -> Real {
        self.planner_tips()
            .map(|t| t.radius)
            .fold(Real::INFINITY, Real::min)
    }
}
