//! A grasp problem and its answer: the scene (hand, object, pose, table), certification from
//! the configuration alone, and the `dexgrasp.grasps/1` JSON format.

pub mod certify;
pub mod diversity;
pub mod json;
pub mod scene;

pub use scene::Scene;
