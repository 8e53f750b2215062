//! Stable rest poses on a table (helper C owns this).
