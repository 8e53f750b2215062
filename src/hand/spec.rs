//! The fingertip spec: the part of a hand model that a URDF cannot say.
//!
//! A TOML file naming the fingertip links and their sphere radii, the fingers the planner
//! uses (in contact order: for the Allegro hand thumb, index, middle), and the angles at which
//! the other fingers are held. See `data/hands/allegro_right/hand.toml`.

use crate::math::Real;
use serde::Deserialize;
use std::collections::BTreeMap;

/// A fingertip spec as written in TOML.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingertipSpec {
    /// The hand's name, written into outputs (`allegro_right`).
    pub name: String,
    /// The URDF, relative to the spec file, when the spec is loaded on its own.
    #[serde(default)]
    pub urdf: Option<String>,
    /// The link whose pose is the wrist pose in q (`hand_root`).
    pub root_link: String,
    /// Fingers the planner puts in contact, in contact order.
    pub planner_fingers: Vec<String>,
    /// Every fingertip sphere: planner fingers and any others that must not collide.
    pub fingertips: Vec<FingertipEntry>,
    /// Joints held at a fixed angle (radians) by the planner, e.g. an unused finger's.
    #[serde(default)]
    pub held_joints: BTreeMap<String, Real>,
}

/// One fingertip sphere.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FingertipEntry {
    /// The finger's name, e.g. `thumb`.
    pub finger: String,
    /// The link whose frame holds the sphere centre.
    pub link: String,
    /// Sphere radius in metres.
    pub radius: Real,
    /// Sphere centre in the link frame, metres (default: the link origin).
    #[serde(default)]
    pub offset: [Real; 3],
    /// The soft pad around the tip sphere, a capsule in the tip link's frame (default: none,
    /// the sphere alone is the fingertip).
    #[serde(default)]
    pub pad: Option<PadEntry>,
    /// Where the boxes of the link carrying the tip end, as a distance before the tip centre
    /// along the finger, metres (default: the tip radius).
    #[serde(default)]
    pub distal_box_end: Option<Real>,
}

/// A fingertip pad: the capsule swept by a ball of `radius` along the segment `from`–`to`
/// (tip link frame, metres).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PadEntry {
    /// Capsule radius, metres.
    pub radius: Real,
    /// One end of the capsule's axis.
    pub from: [Real; 3],
    /// The other end.
    pub to: [Real; 3],
}

impl FingertipSpec {
    /// Parses spec text; `path` only labels errors.
    pub fn parse(text: &str, path: &str) -> Result<Self, super::HandError> {
        toml::from_str(text).map_err(|e| super::HandError::SpecParse {
            path: path.to_string(),
            message: e.to_string(),
        })
    }
}
