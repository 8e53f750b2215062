//! Mesh loading: the real YCB scans, every format, and every kind of bad input.

mod common;

use dexgrasp::geometry::mesh_io::{load_mesh, save_obj, validate, MeshError};
use dexgrasp::geometry::primitives::box_mesh;
use dexgrasp::geometry::{Mesh, MeshDefect};
use dexgrasp::math::Point3;
use std::path::{Path, PathBuf};

/// A box with distinct side lengths, so a permuted or mis-scaled load cannot pass.
fn test_box() -> Mesh {
    box_mesh("test_box", [0.05, 0.03, 0.02])
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Same triangles, corner by corner, within `tol` (loaders may renumber vertices), and the
/// same vertex count.
fn assert_same_mesh(a: &Mesh, b: &Mesh, tol: f64) {
    assert_eq!(a.faces.len(), b.faces.len(), "{} vs {}", a.source, b.source);
    assert_eq!(
        a.vertices.len(),
        b.vertices.len(),
        "{} vs {}",
        a.source,
        b.source
    );
    for f in 0..a.faces.len() {
        for (p, q) in a.triangle(f).iter().zip(b.triangle(f).iter()) {
            assert!((p - q).norm() <= tol, "face {f}: {p} vs {q}");
        }
    }
}

#[test]
fn real_scans_load_with_expected_counts_and_extent() {
    for name in common::YCB_NAMES {
        let path = common::ycb_dir().join(format!("{name}_textured.obj"));
        let mesh = load_mesh(&path, 1.0).unwrap();
        assert_eq!(mesh.faces.len(), 16384, "{name}");
        assert!(
            (8100..=8300).contains(&mesh.vertices.len()),
            "{name}: {}",
            mesh.vertices.len()
        );
        let report = validate(&mesh).unwrap();
        // Welded at UV seams, the scans are closed; a few have a handful of bad edges.
        assert_eq!(report.boundary_edges, 0, "{name}: {report:?}");
        assert!(report.non_manifold_edges <= 10, "{name}: {report:?}");
        let (lo, hi) = mesh.aabb().unwrap();
        let extent = (hi - lo).max();
        assert!((0.08..0.25).contains(&extent), "{name}: {extent}");
        assert!(
            mesh.volume() > 1e-4,
            "{name}: outward, volume {}",
            mesh.volume()
        );
        assert_eq!(mesh.source, path.display().to_string());
    }
}

#[test]
fn obj_round_trip_and_scale() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("box.obj");
    let m = test_box();
    save_obj(&m, &path).unwrap();
    assert_same_mesh(&m, &load_mesh(&path, 1.0).unwrap(), 1e-7);
    // No temporary file is left beside it.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    let doubled = load_mesh(&path, 2.0).unwrap();
    assert!((doubled.volume() - 8.0 * m.volume()).abs() < 1e-9);
}

#[test]
fn obj_quads_are_fan_triangulated_and_missing_mtl_is_fine() {
    let dir = tempfile::tempdir().unwrap();
    let text = "mtllib missing.mtl\nusemtl none\n\
        v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nvt 0 0\nvn 0 0 1\n\
        f 1/1/1 2/1/1 3/1/1 4/1/1\n";
    let path = write(dir.path(), "quad.obj", text.as_bytes());
    let m = load_mesh(&path, 1.0).unwrap();
    assert_eq!(m.vertices.len(), 4);
    assert_eq!(m.faces.len(), 2);
    assert!((m.area() - 0.01).abs() < 1e-9);
}

#[test]
fn binary_stl_loads_to_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_box();
    let tris: Vec<stl_io::Triangle> = (0..m.faces.len())
        .map(|f| {
            let n = m.face_cross(f).normalize();
            let v = m
                .triangle(f)
                .map(|p| stl_io::Vertex::new([p.x as f32, p.y as f32, p.z as f32]));
            stl_io::Triangle {
                normal: stl_io::Normal::new([n.x as f32, n.y as f32, n.z as f32]),
                vertices: v,
            }
        })
        .collect();
    let path = dir.path().join("box.STL");
    let mut file = std::fs::File::create(&path).unwrap();
    stl_io::write_stl(&mut file, tris.iter()).unwrap();
    drop(file);
    let s = load_mesh(&path, 1.0).unwrap();
    assert_eq!(s.faces.len(), 12);
    assert_eq!(s.vertices.len(), 8, "stl_io merges the corners");
    // Vertex order differs from the box's; compare the triangles themselves.
    for f in 0..12 {
        for (p, q) in m.triangle(f).iter().zip(s.triangle(f).iter()) {
            assert!((p - q).norm() < 1e-7, "face {f}: {p} vs {q}");
        }
    }
    assert!((s.volume() - m.volume()).abs() < 1e-9);
    assert!(validate(&s).unwrap().is_watertight_manifold());
}

/// The test box as an ASCII PLY: float vertices, uchar/int quads (fan-triangulated on load).
fn box_ply_ascii() -> String {
    let m = test_box();
    let mut s = String::from(
        "ply\nformat ascii 1.0\ncomment test box\nelement vertex 8\n\
         property float x\nproperty float y\nproperty float z\nproperty uchar red\n\
         element face 6\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for p in &m.vertices {
        s += &format!("{} {} {} 255\n", p.x, p.y, p.z);
    }
    // Consecutive face pairs of box_mesh are the two halves of one quad.
    for pair in m.faces.chunks(2) {
        let [a, b, c] = pair[0];
        s += &format!("4 {a} {b} {c} {}\n", pair[1][2]);
    }
    s
}

#[test]
fn ascii_and_binary_ply_load_to_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let m = test_box();
    let ascii = load_mesh(&write(dir.path(), "a.ply", box_ply_ascii().as_bytes()), 1.0).unwrap();
    assert_same_mesh(&m, &ascii, 1e-7);

    // Binary little-endian: double vertices, `vertex_index` lists of uint as triangles.
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\n\
         element face {}\nproperty list uchar uint vertex_index\nend_header\n",
        m.vertices.len(),
        m.faces.len()
    )
    .into_bytes();
    for p in &m.vertices {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    for f in &m.faces {
        bytes.push(3);
        for i in f {
            bytes.extend_from_slice(&i.to_le_bytes());
        }
    }
    let binary = load_mesh(&write(dir.path(), "b.ply", &bytes), 1.0).unwrap();
    assert_same_mesh(&m, &binary, 0.0);
}

#[test]
fn empty_files_are_empty_errors_in_every_format() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["e.obj", "e.stl", "e.ply"] {
        let err = load_mesh(&write(dir.path(), name, b""), 1.0).unwrap_err();
        assert!(
            matches!(
                err,
                MeshError::Structure(MeshDefect::Empty {
                    vertices: 0,
                    faces: 0,
                    ..
                })
            ),
            "{name}: {err}"
        );
        assert!(err.to_string().contains(name), "{err}");
    }
    // Vertices but no faces.
    let err = load_mesh(&write(dir.path(), "pts.obj", b"v 0 0 0\nv 1 0 0\n"), 1.0).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::Structure(MeshDefect::Empty { faces: 0, .. })
        ),
        "{err}"
    );
}

#[test]
fn nan_vertex_is_named_with_index_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let text = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 nan\nf 1 2 3\nf 1 2 4\n";
    let err = load_mesh(&write(dir.path(), "nan.obj", text.as_bytes()), 1.0).unwrap_err();
    match &err {
        MeshError::Structure(MeshDefect::NonFinite {
            vertex,
            axis,
            value,
            ..
        }) => {
            assert_eq!((*vertex, *axis), (3, 'z'));
            assert!(value.is_nan());
        }
        other => panic!("expected NonFinite, got {other}"),
    }
    assert!(
        err.to_string()
            .contains("vertex 3 has non-finite z coordinate NaN"),
        "{err}"
    );

    let mut m = test_box();
    m.vertices[3] = Point3::new(0.0, f64::INFINITY, 0.0);
    let err = validate(&m).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::Structure(MeshDefect::NonFinite {
                vertex: 3,
                axis: 'y',
                ..
            })
        ),
        "{err}"
    );
}

#[test]
fn out_of_range_index_names_face_and_index() {
    let mut m = test_box();
    m.faces[5][1] = 8;
    let err = validate(&m).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::Structure(MeshDefect::IndexOutOfRange {
                face: 5,
                index: 8,
                count: 8,
                ..
            })
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("face 5 refers to vertex 8"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let text = box_ply_ascii().replacen("4 0 2 3 1", "4 0 2 3 -1", 1);
    let err = load_mesh(&write(dir.path(), "neg.ply", text.as_bytes()), 1.0).unwrap_err();
    assert!(
        matches!(
            err,
            MeshError::Structure(MeshDefect::IndexOutOfRange {
                face: 0,
                index: -1,
                ..
            })
        ),
        "{err}"
    );

    // tobj checks OBJ indices itself and reports a parse error.
    let obj = b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 9\n";
    let err = load_mesh(&write(dir.path(), "oob.obj", obj), 1.0).unwrap_err();
    assert!(
        matches!(err, MeshError::Parse { format: "OBJ", .. }),
        "{err}"
    );
}

#[test]
fn millimetre_mesh_suggests_scale_and_loads_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mm.obj");
    let mut m = test_box();
    m.vertices.iter_mut().for_each(|p| p.coords *= 1000.0);
    save_obj(&m, &path).unwrap();
    let err = load_mesh(&path, 1.0).unwrap_err();
    match &err {
        MeshError::Units {
            extent, suggestion, ..
        } => {
            assert!((extent - 100.0).abs() < 1e-9);
            assert_eq!(*suggestion, 0.001);
        }
        other => panic!("expected Units, got {other}"),
    }
    assert!(err.to_string().contains("--scale 0.001"), "{err}");
    let fixed = load_mesh(&path, 0.001).unwrap();
    assert_same_mesh(&test_box(), &fixed, 1e-9);
}

#[test]
fn bad_paths_formats_and_scales_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.obj");
    let err = load_mesh(&missing, 1.0).unwrap_err();
    match &err {
        MeshError::Io { path, error } => {
            assert_eq!(path, &missing);
            assert_eq!(error.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("expected Io, got {other}"),
    }
    // The binaries print the whole chain (`{:#}`): the OS message must appear once.
    let MeshError::Io { error, .. } = &err else {
        unreachable!()
    };
    let chain = format!(
        "{:#}",
        anyhow::Error::new(load_mesh(&missing, 1.0).unwrap_err())
    );
    assert_eq!(chain.matches(&error.to_string()).count(), 1, "{chain}");
    assert!(chain.contains("missing.obj"), "{chain}");

    let err = load_mesh(&write(dir.path(), "m.fbx", b"x"), 1.0).unwrap_err();
    assert!(
        matches!(&err, MeshError::UnsupportedFormat { ext, .. } if ext == "fbx"),
        "{err}"
    );
    let err = load_mesh(&write(dir.path(), "noext", b"x"), 1.0).unwrap_err();
    assert!(
        matches!(&err, MeshError::UnsupportedFormat { ext, .. } if ext.is_empty()),
        "{err}"
    );

    for scale in [0.0, -1.0, f64::NAN] {
        let err = load_mesh(&missing, scale).unwrap_err();
        assert!(matches!(err, MeshError::InvalidScale { .. }), "{err}");
    }

    // Garbage in each format is a parse error, never a panic.
    let err = load_mesh(&write(dir.path(), "g.ply", b"not a ply\n"), 1.0).unwrap_err();
    assert!(
        matches!(err, MeshError::Parse { format: "PLY", .. }),
        "{err}"
    );
    let err = load_mesh(&write(dir.path(), "g.stl", b"abc"), 1.0).unwrap_err();
    assert!(
        matches!(err, MeshError::Parse { format: "STL", .. }),
        "{err}"
    );
    let err = load_mesh(&write(dir.path(), "g.obj", b"v 1 x 2\nf 1 1 1\n"), 1.0).unwrap_err();
    assert!(
        matches!(err, MeshError::Parse { format: "OBJ", .. }),
        "{err}"
    );
}

/// A `nan` vertex in an ASCII PLY is named by element, row and value (it was a grammar error
/// at 1:1), and a binary PLY declaring more rows than its bytes hold is refused unread.
#[test]
fn ply_nan_and_huge_counts_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let head = |format: &str, n: &str| {
        format!("ply\nformat {format} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n")
    };
    let ply = head("ascii", "3") + "0 0 0\n0.1 0 0\n0 0.1 inf\n3 0 1 2\n";
    let e = load_mesh(&write(dir.path(), "nan.ply", ply.as_bytes()), 1.0).unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(e, MeshError::Parse { .. })
            && s.contains("nan.ply")
            && s.contains("element `vertex` row 2: value `inf` is not finite"),
        "{s}"
    );
    let ply = head("binary_little_endian", "4000000000") + "\x01";
    let e = load_mesh(&write(dir.path(), "huge.ply", ply.as_bytes()), 1.0).unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(e, MeshError::Parse { .. }) && s.contains("4000000000 `vertex` rows"),
        "{s}"
    );
}

#[test]
fn a_mesh_over_the_triangle_limit_is_a_clear_error() {
    use dexgrasp::geometry::mesh_io::{check_triangle_count, MAX_MESH_TRIANGLES};
    let path = Path::new("huge.stl");
    assert!(check_triangle_count(path, MAX_MESH_TRIANGLES, MAX_MESH_TRIANGLES).is_ok());
    let e = check_triangle_count(path, 13, 12).unwrap_err();
    assert!(
        matches!(
            e,
            MeshError::TooManyTriangles {
                triangles: 13,
                limit: 12,
                ..
            }
        ),
        "{e}"
    );
    let msg = e.to_string();
    assert!(msg.starts_with("huge.stl: 13 triangles"), "{msg}");
    assert!(msg.contains("decimate"), "{msg}");
}

#[test]
#[ignore = "writes and loads a 10⁶-triangle mesh (seconds)"]
fn a_million_triangles_load() {
    use dexgrasp::geometry::primitives::sphere_mesh;
    let dir = tempfile::tempdir().unwrap();
    let mesh = sphere_mesh("ball", 0.05, 1002);
    assert!(mesh.faces.len() >= 1_000_000, "{}", mesh.faces.len());
    let path = dir.path().join("ball.obj");
    save_obj(&mesh, &path).unwrap();
    let t0 = std::time::Instant::now();
    let loaded = load_mesh(&path, 1.0).unwrap();
    assert_eq!(loaded.faces.len(), mesh.faces.len());
    eprintln!(
        "{} triangles loaded in {:.2} s",
        loaded.faces.len(),
        t0.elapsed().as_secs_f64()
    );
}
