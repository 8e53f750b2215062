//! The only user of `urdf_rs`: turns a parsed URDF into the flat [`super::model`] description.

use super::model::{CollisionGeometry, CollisionShape, ConvexHull, JointKind, Link};
use super::HandError;
use crate::math::{iso_from_xyz_rpy, point_from_glam, to_glam, Iso3, Point3, Real, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A URDF reduced to what the planner needs: links in topological order (root first), each
/// with its parent joint, plus the actuated joints' names and limits in URDF order.
pub(super) struct ParsedUrdf {
    pub links: Vec<Link>,
    pub joints: Vec<(String, usize, Real, Real)>,
    pub hulls: Vec<ConvexHull>,
}

/// Parses URDF text. `path` only labels errors.
pub(super) fn parse(text: &str, path: &str, root: &str) -> Result<ParsedUrdf, HandError> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| HandError::UrdfParse {
        path: path.to_string(),
        message: e.to_string(),
    })?;
    let invalid = |field: String, message: String| HandError::Invalid {
        path: path.to_string(),
        field,
        message,
    };
    let urdf_links: HashMap<&str, &urdf_rs::Link> =
        robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    if !urdf_links.contains_key(root) {
        return Err(invalid(
            format!("root link `{root}`"),
            format!(
                "no such link; the URDF has {}; set `root_link` in the fingertip spec",
                list(robot.links.iter().map(|l| l.name.as_str()))
            ),
        ));
    }
    // Names are the keys of everything below (q order, fingertips, held joints).
    if urdf_links.len() != robot.links.len() {
        return Err(invalid(
            "links".into(),
            "two links share a name; give every link a unique name".into(),
        ));
    }
    let mut joint_names = std::collections::HashSet::new();
    if let Some(j) = robot.joints.iter().find(|j| !joint_names.insert(&j.name)) {
        return Err(invalid(
            format!("joint {}", j.name),
            "the name is used twice; give every joint a unique name".into(),
        ));
    }
    let mut child_joints: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut has_parent: HashMap<&str, &str> = HashMap::new();
    for j in &robot.joints {
        for end in [&j.parent.link, &j.child.link] {
            if !urdf_links.contains_key(end.as_str()) {
                return Err(invalid(
                    format!("joint {}", j.name),
                    format!("refers to link `{end}`, which the URDF does not define"),
                ));
            }
        }
        if let Some(other) = has_parent.insert(j.child.link.as_str(), j.name.as_str()) {
            return Err(invalid(
                format!("link {}", j.child.link),
                format!(
                    "has two parent joints, `{other}` and `{}`; a URDF must be a tree",
                    j.name
                ),
            ));
        }
        child_joints
            .entry(j.parent.link.as_str())
            .or_default()
            .push(j);
    }
    if let Some(j) = has_parent.get(root) {
        return Err(invalid(
            format!("root link `{root}`"),
            format!("has parent joint `{j}`; the root must be the top of the tree"),
        ));
    }

    let mut hulls = Vec::new();
    let mut links = vec![Link {
        name: root.to_string(),
        parent: None,
        origin: Iso3::identity(),
        joint: JointKind::Fixed,
        joint_name: String::new(),
        collision: collision_shapes(urdf_links[root], path, &mut hulls)?,
    }];
    // Actuated joints keep their URDF order in q, whatever the tree's shape.
    let actuated = |j: &urdf_rs::Joint| {
        matches!(
            j.joint_type,
            urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Prismatic
        )
    };
    let q_index: HashMap<&str, usize> = robot
        .joints
        .iter()
        .filter(|j| actuated(j))
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    let mut joints: Vec<Option<(String, usize, Real, Real)>> = vec![None; q_index.len()];
    // Breadth-first from the root keeps every parent before its children.
    let mut k = 0;
    while k < links.len() {
        let parent_name = links[k].name.clone();
        for j in child_joints.get(parent_name.as_str()).into_iter().flatten() {
            // A NaN in an origin would load and poison every pose below it, so none gets in.
            let origin = finite_origin(&j.origin, path, &format!("joint {} <origin>", j.name))?;
            let axis = Vec3::from(j.axis.xyz.0);
            let field = || format!("joint {}", j.name);
            let unit_axis = || {
                let n = axis.norm();
                if !(n.is_finite() && n > 1e-9) {
                    return Err(invalid(
                        format!("joint {} <axis>", j.name),
                        format!(
                            "xyz = {:?} is zero or non-finite; give a finite, non-zero axis",
                            j.axis.xyz.0
                        ),
                    ));
                }
                Ok(axis / n)
            };
            let joint = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute
                | urdf_rs::JointType::Continuous
                | urdf_rs::JointType::Prismatic => {
                    if j.mimic.is_some() {
                        return Err(invalid(
                            field(),
                            "mimic joints are not supported; make it an independent joint".into(),
                        ));
                    }
                    let (lo, hi) = match j.joint_type {
                        urdf_rs::JointType::Continuous => {
                            (-std::f64::consts::PI, std::f64::consts::PI)
                        }
                        _ => (j.limit.lower, j.limit.upper),
                    };
                    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                        return Err(invalid(
                            format!("joint {} <limit>", j.name),
                            format!(
                                "lower = {lo}, upper = {hi}: give finite limits with lower ≤ upper"
                            ),
                        ));
                    }
                    let index = q_index[j.name.as_str()];
                    joints[index] = Some((j.name.clone(), links.len(), lo, hi));
                    let axis = unit_axis()?;
                    if matches!(j.joint_type, urdf_rs::JointType::Prismatic) {
                        JointKind::Prismatic { axis, index }
                    } else {
                        JointKind::Revolute { axis, index }
                    }
                }
                _ => {
                    return Err(invalid(
                        field(),
                        format!(
                        "type {:?} is not supported; use revolute, continuous, prismatic or fixed",
                        j.joint_type
                    ),
                    ))
                }
            };
            links.push(Link {
                name: j.child.link.clone(),
                parent: Some(k),
                origin,
                joint,
                joint_name: j.name.clone(),
                collision: collision_shapes(urdf_links[j.child.link.as_str()], path, &mut hulls)?,
            });
        }
        k += 1;
    }
    let reached = joints.iter().filter(|j| j.is_some()).count();
    if reached != joints.len() {
        return Err(invalid(
            "joints".into(),
            format!(
                "{} actuated joints are not below root link `{root}`; every joint must hang from the root",
                joints.len() - reached
            ),
        ));
    }
    Ok(ParsedUrdf {
        links,
        joints: joints.into_iter().flatten().collect(),
        hulls,
    })
}

fn collision_shapes(
    link: &urdf_rs::Link,
    path: &str,
    hulls: &mut Vec<ConvexHull>,
) -> Result<Vec<CollisionShape>, HandError> {
    let mut shapes = Vec::new();
    for c in &link.collision {
        let origin = finite_origin(
            &c.origin,
            path,
            &format!("link {} <collision> <origin>", link.name),
        )?;
        let geometry = match &c.geometry {
            urdf_rs::Geometry::Box { size } => CollisionGeometry::Box {
                half_extents: Vec3::from(size.0) * 0.5,
            },
            urdf_rs::Geometry::Sphere { radius } => CollisionGeometry::Sphere { radius: *radius },
            urdf_rs::Geometry::Capsule { radius, length }
            | urdf_rs::Geometry::Cylinder { radius, length } => {
                // The bounding box of a cylinder or capsule contains it, so it can only
                // over-report collisions, never miss one.
                tracing::warn!(
                    "{path}: link {}: cylinder/capsule collision replaced by its bounding box",
                    link.name
                );
                let half_len = 0.5 * length
                    + if matches!(c.geometry, urdf_rs::Geometry::Capsule { .. }) {
                        *radius
                    } else {
                        0.0
                    };
                CollisionGeometry::Box {
                    half_extents: Vec3::new(*radius, *radius, half_len),
                }
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let field = format!("link {} <collision> <mesh>", link.name);
                let hull = convex_hull(filename, scale.as_ref().map(|s| s.0), path, &field)?;
                let bound = hull
                    .vertices
                    .iter()
                    .map(|v| v.coords.norm())
                    .fold(0.0, Real::max);
                hulls.push(hull);
                CollisionGeometry::Convex {
                    hull: hulls.len() - 1,
                    bound,
                }
            }
        };
        let ok = match &geometry {
            CollisionGeometry::Box { half_extents } => {
                half_extents.iter().all(|h| h.is_finite() && *h > 0.0)
            }
            CollisionGeometry::Sphere { radius } => radius.is_finite() && *radius > 0.0,
            CollisionGeometry::Capsule { .. } | CollisionGeometry::Convex { .. } => true,
        };
        if !ok {
            return Err(HandError::Invalid {
                path: path.to_string(),
                field: format!("link {} <collision>", link.name),
                message: "collision geometry must have positive, finite size".into(),
            });
        }
        // Clearance probes scale with a shape's size, so an absurd one would never finish.
        let half_size = match &geometry {
            CollisionGeometry::Box { half_extents } => half_extents.max(),
            CollisionGeometry::Sphere { radius } => *radius,
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => half_length + radius,
            CollisionGeometry::Convex { bound, .. } => *bound,
        };
        if 2.0 * half_size > MAX_SHAPE_SIZE {
            return Err(HandError::Invalid {
                path: path.to_string(),
                field: format!("link {} <collision>", link.name),
                message: format!(
                    "a {:.3} m shape, over the {MAX_SHAPE_SIZE} m a hand's link can be; URDF \
                     sizes are metres (a size in millimetres gives this)",
                    2.0 * half_size
                ),
            });
        }
        shapes.push(CollisionShape { origin, geometry });
    }
    Ok(shapes)
}

/// The mesh file a URDF `<mesh filename>` names: relative to the URDF's folder, an absolute
/// path, `file://PATH`, or `package://PKG/REST` resolved in the nearest folder named PKG
/// above the URDF.
fn resolve_mesh(filename: &str, urdf_path: &str) -> Option<PathBuf> {
    let base = Path::new(urdf_path).parent().unwrap_or(Path::new("."));
    if let Some(rest) = filename.strip_prefix("package://") {
        let (pkg, rest) = rest.split_once('/')?;
        let abs = std::path::absolute(base).ok()?;
        return abs
            .ancestors()
            .find(|a| a.file_name().is_some_and(|n| n == pkg))
            .map(|a| a.join(rest));
    }
    let name = filename.strip_prefix("file://").unwrap_or(filename);
    Some(base.join(name))
}

/// The convex hull of the mesh file `filename` (scaled per axis by `scale`); every failure is
/// an error naming the URDF, `field` and the mesh file.
fn convex_hull(
    filename: &str,
    scale: Option<[Real; 3]>,
    path: &str,
    field: &str,
) -> Result<ConvexHull, HandError> {
    let invalid = |message: String| HandError::Invalid {
        path: path.to_string(),
        field: field.to_string(),
        message,
    };
    let scale = scale.unwrap_or([1.0; 3]);
    if !scale.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(invalid(format!(
            "scale = {scale:?}: give three positive, finite numbers"
        )));
    }
    let file = resolve_mesh(filename, path).ok_or_else(|| {
        invalid(format!(
            "`{filename}`: no folder named after its package above the URDF; \
             give the mesh path relative to the URDF"
        ))
    })?;
    let mesh = crate::geometry::mesh_io::load_mesh(&file, 1.0)
        .map_err(|e| invalid(format!("mesh `{filename}` ({}): {e}", file.display())))?;
    let points: Vec<_> = mesh
        .vertices
        .iter()
        .map(|v| to_glam(&Point3::new(v.x * scale[0], v.y * scale[1], v.z * scale[2])))
        .collect();
    if !points.iter().all(|p| p.is_finite()) {
        return Err(invalid(format!(
            "mesh `{filename}` has a non-finite vertex (after scaling); fix the mesh file"
        )));
    }
    let no_hull = |why: String| {
        invalid(format!(
            "mesh `{filename}` has no convex hull ({why}); it must enclose a volume"
        ))
    };
    let (verts, faces) = parry3d_f64::transformation::try_convex_hull(&points)
        .map_err(|e| no_hull(format!("{e:?}")))?;
    let shape = parry3d_f64::shape::ConvexPolyhedron::from_convex_mesh(verts.clone(), &faces)
        .ok_or_else(|| no_hull("degenerate".into()))?;
    let mut edges: Vec<[u32; 2]> = faces
        .iter()
        .flat_map(|f| [[f[0], f[1]], [f[1], f[2]], [f[2], f[0]]])
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    edges.sort_unstable();
    edges.dedup();
    Ok(ConvexHull {
        source: file.display().to_string(),
        vertices: verts.into_iter().map(point_from_glam).collect(),
        faces,
        edges,
        shape: Arc::new(shape),
    })
}

/// The largest collision shape a hand link may have (box edge, sphere or hull diameter), metres.
pub const MAX_SHAPE_SIZE: Real = 1.0;

/// The pose of a URDF `<origin>`, or an error naming `field` when any of its numbers is not
/// finite.
fn finite_origin(o: &urdf_rs::Pose, path: &str, field: &str) -> Result<Iso3, HandError> {
    for (name, v) in [("xyz", o.xyz.0), ("rpy", o.rpy.0)] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(HandError::Invalid {
                path: path.to_string(),
                field: field.to_string(),
                message: format!("{name} = {v:?} is not finite; give three finite numbers"),
            });
        }
    }
    Ok(iso_from_xyz_rpy(o.xyz.0, o.rpy.0))
}

fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.collect();
    format!("links [{}]", v.join(", "))
}
