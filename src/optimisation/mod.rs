//! The upper level: projection of a finger placement onto the surface, IK, and the bilevel
//! refinement of Eq. (6).
