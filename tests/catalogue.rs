//! The YCB catalogue against the real scans and their SDFormat files.

mod common;

use dexgrasp::geometry::catalogue::{catalogue, find, BuiltinShape};
use dexgrasp::geometry::mesh_io::MeshError;
use dexgrasp::geometry::object::ObjectError;
use dexgrasp::geometry::topology::analyze;
use dexgrasp::geometry::Object;

/// `<inertial><mass>` and `<visual><pose>` of `ycb/sdf/NAME.sdf`, read from the file.
fn sdf_facts(name: &str) -> (f64, [f64; 6]) {
    let path = common::assets_dir().join(format!("ycb/sdf/{name}.sdf"));
    let text = std::fs::read_to_string(&path).unwrap();
    let between = |from: &str, open: &str, close: &str| -> String {
        let rest = &text[text.find(from).unwrap()..];
        let start = rest.find(open).unwrap() + open.len();
        rest[start..start + rest[start..].find(close).unwrap()]
            .trim()
            .to_owned()
    };
    let mass = between("<inertial>", "<mass>", "</mass>").parse().unwrap();
    let pose: Vec<f64> = between("<visual", "<pose>", "</pose>")
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    (mass, pose.try_into().unwrap())
}

#[test]
fn six_objects_with_sdf_mass_and_pose() {
    let names: Vec<&str> = catalogue().iter().map(|e| e.name).collect();
    assert_eq!(names, common::YCB_NAMES);
    for e in catalogue() {
        let (mass, pose) = sdf_facts(e.name);
        assert_eq!(e.mass, mass, "{}", e.name);
        let typed = [e.visual_xyz, e.visual_rpy].concat();
        assert_eq!(typed, pose, "{}", e.name);
        assert!(
            (e.mesh_to_body.translation.vector - nalgebra::Vector3::from(e.visual_xyz)).norm()
                < 1e-15
        );
        assert_eq!(find(e.name).unwrap().name, e.name);
    }
}

#[test]
fn builtin_shapes_are_closed_and_match_the_scans() {
    for e in catalogue() {
        let builtin = e.builtin_mesh();
        assert_eq!(builtin.source, format!("builtin:{}", e.name));
        let report = analyze(&builtin);
        assert!(report.is_watertight_manifold(), "{}: {report:?}", e.name);
        assert_eq!(report.degenerate_faces, 0, "{}", e.name);

        let scan = e.load_scan(&common::ycb_dir()).unwrap();
        let ratio = builtin.volume() / scan.volume();
        assert!(
            (0.75..1.25).contains(&ratio),
            "{}: volume ratio {ratio}",
            e.name
        );

        let (bl, bh) = builtin.aabb().unwrap();
        let (sl, sh) = scan.aabb().unwrap();
        let worst = (bl - sl).abs().max().max((bh - sh).abs().max());
        assert!(
            worst < 0.015,
            "{}: bbox sides differ by up to {worst} m",
            e.name
        );
        // The centre of mass lands near the body origin for both (the frames are centred).
        assert!(scan.center_of_mass().coords.norm() < 0.02, "{}", e.name);
    }
}

#[test]
fn box_dimensions_are_the_sdf_collision_boxes_plus_inset() {
    let want = [
        ("003_cracker_box", [0.158, 0.2074, 0.0658]),
        ("004_sugar_box", [0.0867, 0.1703, 0.0391]),
        ("009_gelatin_box", [0.0832, 0.0671, 0.024]),
        ("010_potted_meat_can", [0.0956, 0.0775, 0.0516]),
    ];
    for (name, size) in want {
        let e = find(name).unwrap();
        let BuiltinShape::Box { size: got } = e.shape else {
            panic!("{name} is not a box")
        };
        for k in 0..3 {
            assert!(
                (got[k] - size[k] - 0.001).abs() < 1e-12,
                "{name}[{k}]: {}",
                got[k]
            );
        }
        let (lo, hi) = e.builtin_mesh().aabb().unwrap();
        assert!(((hi - lo).x - got[0]).abs() < 1e-12);
    }
}

#[test]
fn unknown_name_lists_the_valid_ones() {
    let msg = find("011_banana").unwrap_err().to_string();
    for name in common::YCB_NAMES {
        assert!(msg.contains(name), "{msg}");
    }
}

#[test]
fn objects_from_catalogue_and_scan_agree() {
    let builtin = Object::from_catalogue("mustard_bottle", None).unwrap();
    let scan = Object::from_catalogue("006_mustard_bottle", Some(&common::ycb_dir())).unwrap();
    assert_eq!(builtin.name, "006_mustard_bottle");
    assert_eq!((builtin.mass, scan.mass), (0.603, 0.603));
    assert_eq!(scan.mesh.faces.len(), 16384);
    // The bottle's mass sits towards its heavy bottom (+y), in both meshes alike.
    assert!(
        scan.com.y > 0.005 && builtin.com.y > 0.005,
        "{} {}",
        scan.com,
        builtin.com
    );
    assert!(
        (scan.com - builtin.com).norm() < 0.005,
        "{} vs {}",
        scan.com,
        builtin.com
    );
}

#[test]
fn object_from_file_keeps_the_file_frame_and_default_mass() {
    let path = common::ycb_dir().join("005_tomato_soup_can_textured.obj");
    let o = Object::from_file(&path, 1.0, None).unwrap();
    assert_eq!(o.name, "005_tomato_soup_can_textured");
    assert_eq!(o.mass, dexgrasp::geometry::object::DEFAULT_MASS);
    assert_eq!(o.mesh_to_body, nalgebra::Isometry3::identity());
    // Scan frame: the can stands on z = 0, axis along z.
    let (lo, hi) = o.mesh.aabb().unwrap();
    assert!(
        lo.z.abs() < 0.005 && (hi.z - lo.z - 0.102).abs() < 0.003,
        "{lo} {hi}"
    );
}

#[test]
fn missing_scan_folder_is_an_io_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let err = Object::from_catalogue("003_cracker_box", Some(dir.path())).unwrap_err();
    assert!(
        matches!(
            &err,
            ObjectError::Mesh(MeshError::Io { path, .. })
                if path.ends_with("003_cracker_box_textured.obj")
        ),
        "{err}"
    );
    // Folded into the crate error, the message is kept.
    let folded: dexgrasp::Error = err.into();
    assert!(
        folded.to_string().contains("003_cracker_box_textured.obj"),
        "{folded}"
    );
}
