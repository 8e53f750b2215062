//! Seeded procedural shapes: deterministic, prefix-stable, every kind closed and outward with
//! the analytic volume, sized for the Allegro hand; and `gen_dataset` on `procedural:2` and on
//! a `--mesh-dir` folder, with the errors of bad object input.

use dexgrasp::dataset::read_dataset;
use dexgrasp::dataset::units::Shard;
use dexgrasp::geometry::mesh_io::{save_obj, validate};
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::primitives::box_mesh;
use dexgrasp::geometry::procedural::{
    procedural_shape, procedural_shapes, ProceduralKind, ProceduralSpec, MAX_DENSITY,
    MAX_GRASP_WIDTH, MAX_SIDE, MIN_DENSITY, MIN_SIDE,
};
use dexgrasp::geometry::topology::analyze;
use dexgrasp::hand::HandModel;
use dexgrasp::pipeline::gen_dataset::{
    self, meshes_dir, GenConfig, ObjectSource, Preset, RunOptions,
};
use std::collections::HashSet;
use std::path::Path;

#[test]
fn same_seed_same_shapes_other_seed_other_shapes_and_prefix_stable() {
    let a = procedural_shapes(7, 10);
    let b = procedural_shapes(7, 10);
    let c = procedural_shapes(8, 10);
    let five = procedural_shapes(7, 5);
    for k in 0..10 {
        assert_eq!(a[k].mesh.vertices, b[k].mesh.vertices, "shape {k}");
        assert_eq!(a[k].density, b[k].density);
        assert_ne!(
            a[k].mesh.vertices, c[k].mesh.vertices,
            "shape {k} seed 7 vs 8"
        );
        assert_eq!(a[k].name, format!("procedural_{k:04}"));
        assert_eq!(a[k].mesh.source, format!("procedural:7:{k}"));
    }
    for (p, full) in five.iter().zip(&a) {
        assert_eq!(p.mesh.vertices, full.mesh.vertices);
        assert_eq!(p.mesh.faces, full.mesh.faces);
    }
    assert_eq!(procedural_shape(7, 9).mesh.vertices, a[9].mesh.vertices);
}

#[test]
fn every_kind_is_closed_outward_sized_and_weighed() {
    let kinds: HashSet<ProceduralKind> = procedural_shapes(3, 7).iter().map(|s| s.kind).collect();
    assert_eq!(
        kinds.len(),
        ProceduralKind::ALL.len(),
        "the first 7 hold every kind"
    );
    let shapes = (0..4).flat_map(|seed| procedural_shapes(seed, 28));
    for s in &shapes.collect::<Vec<_>>() {
        let what = format!("{} ({:?})", s.name, s.kind);
        let report = validate(&s.mesh).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(report.is_watertight_manifold(), "{what}: {report:?}");
        assert_eq!(analyze(&s.mesh).degenerate_faces, 0, "{what}");

        let (lo, hi) = s.mesh.aabb().unwrap();
        let side = hi - lo;
        let tol = 1e-9;
        assert!(side.min() >= MIN_SIDE - tol, "{what}: sides {side:?}");
        assert!(side.max() <= MAX_SIDE + tol, "{what}: sides {side:?}");
        assert!(
            side.min() <= MAX_GRASP_WIDTH + tol,
            "{what}: no side the hand spans"
        );

        let v = s.mesh.volume();
        assert!(v > 0.0, "{what}: volume {v}, inward normals");
        let bbox = side.x * side.y * side.z;
        assert!(
            v <= bbox * (1.0 + 1e-9),
            "{what}: volume {v} over its box {bbox}"
        );
        if let Some(exact) = s.analytic_volume {
            let rel = (v - exact).abs() / exact;
            assert!(rel < 0.02, "{what}: mesh volume {v} vs analytic {exact}");
        } else {
            assert_eq!(s.kind, ProceduralKind::Superquadric);
        }
        assert!((MIN_DENSITY..=MAX_DENSITY).contains(&s.density), "{what}");
        assert_eq!(s.mass(), s.density * v);
        let o = s.to_object();
        assert_eq!((o.name.as_str(), o.mass), (s.name.as_str(), s.mass()));
    }
}

#[test]
fn specs_parse_and_bad_ones_name_the_fix() {
    assert_eq!(ProceduralSpec::parse("tomato_soup_can").unwrap(), None);
    let s = ProceduralSpec::parse("procedural:5").unwrap().unwrap();
    assert_eq!((s.count, s.seed), (5, None));
    let s = ProceduralSpec::parse("procedural:2@42").unwrap().unwrap();
    assert_eq!((s.count, s.seed), (2, Some(42)));
    for bad in [
        "procedural:",
        "procedural:0",
        "procedural:x",
        "procedural:3@y",
    ] {
        let e = ProceduralSpec::parse(bad).unwrap_err().to_string();
        assert!(e.contains(bad) && e.contains("procedural:N@SEED"), "{e}");
    }
}

fn tiny(objects: &[&str]) -> GenConfig {
    GenConfig {
        objects: objects.iter().map(|s| s.to_string()).collect(),
        points: 32,
        cloud_points: 32,
        rest_poses: Some(1),
        max_ik_per_pose: Some(2),
        max_grasps_per_pose: Some(1),
        unit_attempts: 2,
        span_samples: 2000,
        ..GenConfig::preset(Preset::Default)
    }
}

fn run(config: &GenConfig, out: &Path) -> dexgrasp::Result<gen_dataset::GenReport> {
    let opts = RunOptions {
        out: out.to_path_buf(),
        threads: Some(2),
        shard: None,
    };
    gen_dataset::run(config, &HandModel::allegro_right(), &opts, &|_| {})
}

#[test]
fn gen_dataset_writes_procedural_shapes_and_their_obj_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("proc.mcap");
    let config = GenConfig {
        seed: 5,
        ..tiny(&["procedural:2"])
    };
    run(&config, &out).unwrap();

    let d = read_dataset(&out).unwrap();
    // Each pose's complete cloud (its camera views follow all of them).
    let names: Vec<&str> = d
        .clouds
        .iter()
        .filter(|c| c.camera.is_none())
        .map(|c| c.object.as_str())
        .collect();
    assert_eq!(names, ["procedural_0000", "procedural_0001"]);
    assert_eq!(
        d.meta["config"]["objects"],
        serde_json::json!(["procedural_0000", "procedural_0001"])
    );
    assert_eq!(
        d.meta["config"]["object_sources"][1]["mesh"],
        "procedural:5:1"
    );
    let bytes = std::fs::read(&out).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/grasps" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let name = v["object"]["name"].as_str().unwrap();
            let index = &name["procedural_".len()..].parse::<usize>().unwrap();
            assert_eq!(v["object"]["mesh"], format!("procedural:5:{index}"));
        }
    }

    for (k, shape) in procedural_shapes(5, 2).iter().enumerate() {
        let obj = meshes_dir(&out).join(format!("procedural_{k:04}.obj"));
        let loaded = Object::from_file(&obj, 1.0, None).unwrap();
        assert_eq!(loaded.name, shape.name);
        // The loader renumbers vertices by first use; positions round-trip exactly.
        let key = |m: &dexgrasp::geometry::Mesh| {
            let mut v: Vec<[u64; 3]> = m
                .vertices
                .iter()
                .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                .collect();
            v.sort();
            v
        };
        assert_eq!(key(&loaded.mesh), key(&shape.mesh), "full precision");
        assert_eq!(loaded.mesh.faces.len(), shape.mesh.faces.len());
        assert_eq!(loaded.mesh.volume(), shape.mesh.volume());
    }
    let leftovers: Vec<_> = std::fs::read_dir(meshes_dir(&out))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers.len(), 2, "no temporary files: {leftovers:?}");

    // Shards merged: the dataset's bytes and its OBJ files.
    let mut parts = Vec::new();
    for index in 0..2 {
        let part = dir.path().join(format!("part{index}.mcap"));
        let opts = RunOptions {
            out: part.clone(),
            threads: Some(1),
            shard: Some(Shard { index, count: 2 }),
        };
        gen_dataset::run(&config, &HandModel::allegro_right(), &opts, &|_| {}).unwrap();
        parts.push(part);
    }
    let merged = dir.path().join("merged.mcap");
    gen_dataset::merge(&parts, &merged).unwrap();
    assert_eq!(bytes, std::fs::read(&merged).unwrap());
    for k in 0..2 {
        let name = format!("procedural_{k:04}.obj");
        assert_eq!(
            std::fs::read(meshes_dir(&out).join(&name)).unwrap(),
            std::fs::read(meshes_dir(&merged).join(&name)).unwrap()
        );
    }
}

#[test]
fn catalogue_runs_keep_their_configuration_record() {
    let hand = HandModel::allegro_right();
    let config = GenConfig::preset(Preset::Default);
    let record = config.record(&[ObjectSource::Catalogue("005_tomato_soup_can")], &hand);
    assert_eq!(
        record["objects"],
        serde_json::json!(["005_tomato_soup_can"])
    );
    assert!(record.get("mesh_dir").is_none() && record.get("object_sources").is_none());
}

#[test]
fn mesh_dir_objects_and_bad_object_input() {
    let dir = tempfile::tempdir().unwrap();
    let meshes = dir.path().join("meshes");
    std::fs::create_dir(&meshes).unwrap();
    let out = dir.path().join("out.mcap");
    let with_dir = |objects: &[&str]| GenConfig {
        mesh_dir: Some(meshes.clone()),
        ..tiny(objects)
    };

    let e = run(&with_dir(&[]), &out).unwrap_err().to_string();
    assert!(e.contains("no .obj, .stl or .ply file"), "{e}");
    let e = run(
        &GenConfig {
            mesh_dir: Some(dir.path().join("absent")),
            ..tiny(&[])
        },
        &out,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("absent") && e.contains("cannot list"), "{e}");

    save_obj(
        &box_mesh("b", [0.03, 0.02, 0.04]),
        &meshes.join("brick.obj"),
    )
    .unwrap();
    std::fs::write(meshes.join("notes.txt"), "not a mesh").unwrap();
    run(&with_dir(&[]), &out).unwrap();
    let d = read_dataset(&out).unwrap();
    assert_eq!(d.clouds.iter().filter(|c| c.camera.is_none()).count(), 1);
    assert!(d.clouds.iter().all(|c| c.object == "brick"));
    let path = meshes.join("brick.obj").display().to_string();
    assert_eq!(d.meta["config"]["object_sources"][0]["mesh"], path);
    assert!(!meshes_dir(&out).exists(), "no procedural shape, no folder");

    // A name shared by two objects, and a mesh in millimetres.
    save_obj(
        &box_mesh("b", [0.03, 0.02, 0.04]),
        &meshes.join("procedural_0000.obj"),
    )
    .unwrap();
    let e = run(&with_dir(&["procedural:1"]), &out)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`procedural_0000`") && e.contains("procedural_0000.obj"),
        "{e}"
    );
    std::fs::remove_file(meshes.join("procedural_0000.obj")).unwrap();
    save_obj(
        &box_mesh("b", [30.0, 20.0, 40.0]),
        &meshes.join("millimetres.obj"),
    )
    .unwrap();
    let e = run(&with_dir(&[]), &out).unwrap_err().to_string();
    assert!(
        e.contains("millimetres.obj") && e.contains("--scale"),
        "{e}"
    );

    let e = run(&tiny(&["procedural:0"]), &out).unwrap_err().to_string();
    assert!(e.contains("procedural:0"), "{e}");
}
