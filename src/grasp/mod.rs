//! A grasp problem and its answer: the scene (hand, object, pose, table), certification from
//! the configuration alone (the approach it closes from included), and the `dexgrasp.grasps/1` JSON format.

pub mod approach;
pub mod certify;
pub mod diversity;
pub mod json;
pub mod scene;

pub use scene::Scene;
