//! Surface sampling with normals (helper B owns this).
