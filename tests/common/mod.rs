//! Shared helpers for the integration tests.
#![allow(dead_code)]

use dexgrasp::geometry::mesh_io::load_mesh;
use dexgrasp::geometry::Mesh;
use std::path::PathBuf;

/// The reference assets: `$DEXGRASP_ASSETS`, else `../shared/assets` beside the repository.
pub fn assets_dir() -> PathBuf {
    let dir = std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets"));
    assert!(
        dir.join("ycb/meshes").is_dir(),
        "reference assets not found at {}: put the shared folder beside the repository or set DEXGRASP_ASSETS",
        dir.display()
    );
    dir
}

/// The folder of real YCB scans, `NAME_textured.obj`.
pub fn ycb_dir() -> PathBuf {
    assets_dir().join("ycb/meshes")
}

/// The real scan `ycb_dir()/NAME_textured.obj` in its own (scan) frame, loaded and validated
/// by the library. For the body frame use `catalogue::find(NAME)?.load_scan(&ycb_dir())`.
pub fn ycb_scan(name: &str) -> Mesh {
    let path = ycb_dir().join(format!("{name}_textured.obj"));
    load_mesh(&path, 1.0).unwrap_or_else(|e| panic!("{e}"))
}

/// The Drake Allegro right-hand URDF.
pub fn allegro_urdf() -> PathBuf {
    assets_dir().join("allegro_drake/urdf/allegro_hand_description_right.urdf")
}

/// The six object names of the paper's dataset.
pub const YCB_NAMES: [&str; 6] = [
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "009_gelatin_box",
    "010_potted_meat_can",
];
