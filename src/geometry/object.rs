//! An object to grasp: its mesh in the body frame, mass, centre of mass and signed distance.

/// An object to grasp (helper A owns this).
pub struct Object;
