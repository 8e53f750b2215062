//! The built-in catalogue of the six YCB objects of the paper's dataset.
//!
//! Each entry types the facts of its Drake SDFormat model (`ycb/sdf/NAME.sdf`): the mass, the
//! `<visual><pose>` that maps the scan's vertices into the body frame, and the true outer
//! dimensions. The body frame is the SDFormat one: origin at the object's centre, +Y towards
//! the bottom, +Z towards the labelled front. A built-in shape with those dimensions stands in
//! for the scan when the scans are not at hand, so the planner runs without any data files.

use super::mesh::Mesh;
use super::mesh_io::{load_mesh, MeshError};
use super::primitives::{box_mesh, cylinder_mesh, revolve_elliptic};
use crate::math::{iso_from_xyz_rpy, Iso3, Point3, Real};
use std::path::Path;
use std::sync::LazyLock;

/// Segments around the built-in solids of revolution: a 0.2 mm chord error on the soup can.
const SEGMENTS: usize = 64;

/// A catalogue name that does not exist.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CatalogueError {
    /// No object of that name.
    #[error("unknown object `{name}`; valid names: {valid}")]
    UnknownObject {
        /// The name asked for.
        name: String,
        /// The catalogue's names, comma-separated.
        valid: String,
    },
}

/// The true outer shape of an object in its body frame, centred as the SDFormat model is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BuiltinShape {
    /// A box centred at the origin with full side lengths along body x, y, z.
    Box {
        /// Side lengths in metres.
        size: [Real; 3],
    },
    /// A cylinder along body y centred at the origin (the SDFormat cans' axis).
    Cylinder {
        /// Radius in metres.
        radius: Real,
        /// Length in metres.
        length: Real,
    },
    /// A flat bottle along body y with elliptical cross-sections: stations `(y, half_x,
    /// half_z)` ordered from the bottom (+y) to the cap (−y), closed flat at both ends.
    Bottle {
        /// The stations, measured from the scan.
        profile: &'static [(Real, Real, Real)],
    },
}

/// One YCB object: what the planner needs to know without reading any file.
#[derive(Clone, Debug)]
pub struct CatalogueEntry {
    /// The YCB name, e.g. `006_mustard_bottle`.
    pub name: &'static str,
    /// Mass in kg (SDFormat `<inertial><mass>`).
    pub mass: Real,
    /// Scan (mesh) frame → body frame: the SDFormat `<visual><pose>`.
    pub mesh_to_body: Iso3,
    /// The `<visual><pose>` as typed: x y z in metres.
    pub visual_xyz: [Real; 3],
    /// The `<visual><pose>` as typed: roll pitch yaw in radians, R = Rz·Ry·Rx.
    pub visual_rpy: [Real; 3],
    /// The true outer shape in the body frame.
    pub shape: BuiltinShape,
}

/// The SDFormat collision boxes and cylinder are inset from the visual surface by this much
/// (0.5 mm for the boxes, 1 mm for the soup can, as their comments state); the built-in
/// shapes add it back to get the true outer dimensions.
const BOX_INSET: Real = 0.0005;
const CAN_INSET: Real = 0.001;

/// A box from its SDFormat collision `<size>`, grown back to the visual surface.
const fn sdf_box(size: [Real; 3]) -> BuiltinShape {
    let g = 2.0 * BOX_INSET;
    BuiltinShape::Box {
        size: [size[0] + g, size[1] + g, size[2] + g],
    }
}

/// The mustard bottle in its body frame, measured from the real scan (5 mm slices): a flat body
/// 0.096 × 0.058 m with a waist, a shoulder, the cap base and the nozzle. Its SDFormat collision
/// box (0.090 × 0.1603 × 0.0522, centred at y = 0.015) leaves the cap out; this keeps it.
const MUSTARD_PROFILE: &[(Real, Real, Real)] = &[
    (0.0952, 0.0400, 0.0250),
    (0.0900, 0.0470, 0.0287),
    (0.0800, 0.0479, 0.0289),
    (0.0650, 0.0478, 0.0275),
    (0.0500, 0.0458, 0.0258),
    (0.0350, 0.0414, 0.0253),
    (0.0220, 0.0401, 0.0251),
    (0.0100, 0.0420, 0.0251),
    (0.0000, 0.0455, 0.0252),
    (-0.0100, 0.0476, 0.0253),
    (-0.0250, 0.0478, 0.0253),
    (-0.0350, 0.0450, 0.0258),
    (-0.0450, 0.0397, 0.0262),
    (-0.0550, 0.0358, 0.0287),
    (-0.0620, 0.0290, 0.0280),
    (-0.0660, 0.0210, 0.0210),
    (-0.0790, 0.0205, 0.0205),
    (-0.0810, 0.0135, 0.0135),
    (-0.0900, 0.0110, 0.0110),
    (-0.0962, 0.0095, 0.0095),
];

/// Raw facts per object: name, mass, visual pose xyz, visual pose rpy, shape.
type Facts = (&'static str, Real, [Real; 3], [Real; 3], BuiltinShape);

const FACTS: [Facts; 6] = [
    (
        "003_cracker_box",
        0.411,
        [-0.014, 0.103, 0.013],
        [1.57, -1.57, 0.0],
        sdf_box([0.158, 0.2074, 0.0658]),
    ),
    (
        "004_sugar_box",
        0.514,
        [-0.018, 0.088, 0.0039],
        [-0.77, -1.52, 2.36],
        sdf_box([0.0867, 0.1703, 0.0391]),
    ),
    (
        "005_tomato_soup_can",
        0.349,
        [-0.0018, 0.051, -0.084],
        [1.57, 0.13, 0.0],
        BuiltinShape::Cylinder {
            radius: 0.03185 + CAN_INSET,
            length: 0.0999 + 2.0 * CAN_INSET,
        },
    ),
    (
        "006_mustard_bottle",
        0.603,
        [0.0049, 0.092, 0.027],
        [1.57, -0.40, 0.0],
        BuiltinShape::Bottle {
            profile: MUSTARD_PROFILE,
        },
    ),
    (
        "009_gelatin_box",
        0.097,
        [-0.0029, 0.024, -0.015],
        [-0.0085, -0.002, 1.34],
        sdf_box([0.0832, 0.0671, 0.024]),
    ),
    (
        // A rounded box in reality; the box is its bounding shape.
        "010_potted_meat_can",
        0.370,
        [0.034, 0.039, 0.025],
        [1.57, 0.052, 0.0],
        sdf_box([0.0956, 0.0775, 0.0516]),
    ),
];

static CATALOGUE: LazyLock<Vec<CatalogueEntry>> = LazyLock::new(|| {
    FACTS
        .iter()
        .map(|&(name, mass, xyz, rpy, shape)| CatalogueEntry {
            name,
            mass,
            mesh_to_body: iso_from_xyz_rpy(xyz, rpy),
            visual_xyz: xyz,
            visual_rpy: rpy,
            shape,
        })
        .collect()
});

/// The six objects of the paper, in YCB order.
pub fn catalogue() -> &'static [CatalogueEntry] {
    &CATALOGUE
}

/// Looks an object up by its YCB name (`006_mustard_bottle`) or by the name without the
/// number (`mustard_bottle`), so users need not remember the numbers.
pub fn find(name: &str) -> Result<&'static CatalogueEntry, CatalogueError> {
    catalogue()
        .iter()
        .find(|e| {
            e.name == name
                || e.name
                    .split_once('_')
                    .is_some_and(|(_, short)| short == name)
        })
        .ok_or_else(|| CatalogueError::UnknownObject {
            name: name.to_owned(),
            valid: catalogue()
                .iter()
                .map(|e| e.name)
                .collect::<Vec<_>>()
                .join(", "),
        })
}

impl CatalogueEntry {
    /// The built-in shape as a closed, outward mesh in the body frame, with source
    /// `builtin:<name>`. It lands where the real scan lands after [`Self::mesh_to_body`].
    pub fn builtin_mesh(&self) -> Mesh {
        let source = format!("builtin:{}", self.name);
        match self.shape {
            BuiltinShape::Box { size } => box_mesh(&source, size.map(|s| 0.5 * s)),
            BuiltinShape::Cylinder { radius, length } => {
                along_body_y(cylinder_mesh(&source, radius, length, SEGMENTS))
            }
            BuiltinShape::Bottle { profile } => {
                // Stations run bottom (+y) to cap (−y), i.e. increasing local z = −y.
                let local: Vec<(Real, Real, Real)> =
                    profile.iter().map(|&(y, hx, hz)| (hx, hz, -y)).collect();
                along_body_y(revolve_elliptic(&source, &local, SEGMENTS))
            }
        }
    }

    /// Loads the real scan `DIR/NAME_textured.obj` (metres) and maps it into the body frame.
    pub fn load_scan(&self, ycb_dir: &Path) -> Result<Mesh, MeshError> {
        let path = ycb_dir.join(format!("{}_textured.obj", self.name));
        Ok(load_mesh(&path, 1.0)?.transformed(&self.mesh_to_body))
    }
}

/// Turns a solid built about local +z onto body −y: (x, y, z) ↦ (x, −z, y), the exact
/// rotation by +90° about x, so orientation (outward normals) is kept.
fn along_body_y(mut mesh: Mesh) -> Mesh {
    for p in &mut mesh.vertices {
        *p = Point3::new(p.x, -p.z, p.y);
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::topology::analyze;

    #[test]
    fn find_accepts_full_and_short_names_and_lists_valid_ones() {
        assert_eq!(
            find("006_mustard_bottle").unwrap().name,
            "006_mustard_bottle"
        );
        assert_eq!(find("tomato_soup_can").unwrap().mass, 0.349);
        let msg = find("banana").unwrap_err().to_string();
        assert!(
            msg.contains("`banana`") && msg.contains("010_potted_meat_can"),
            "{msg}"
        );
    }

    #[test]
    fn soup_can_lies_along_body_y_and_is_outward() {
        let m = find("005_tomato_soup_can").unwrap().builtin_mesh();
        let (lo, hi) = m.aabb().unwrap();
        assert!((hi.y - lo.y - 0.1019).abs() < 1e-12);
        assert!((hi.x - lo.x - 2.0 * 0.03285).abs() < 1e-9);
        assert!(m.volume() > 0.0);
        assert!(analyze(&m).is_watertight_manifold());
    }

    #[test]
    fn mustard_cap_points_to_minus_y() {
        let m = find("006_mustard_bottle").unwrap().builtin_mesh();
        let (lo, hi) = m.aabb().unwrap();
        assert!((lo.y + 0.0962).abs() < 1e-12 && (hi.y - 0.0952).abs() < 1e-12);
        // The nozzle end is narrow, the bottom is the full flat body.
        let near_cap = m
            .vertices
            .iter()
            .filter(|p| p.y < -0.09)
            .map(|p| p.x.abs())
            .fold(0.0, Real::max);
        assert!(near_cap < 0.012, "{near_cap}");
        assert!(m.volume() > 0.0);
    }
}
