//! The outputs a person looks at: the Foxglove MCAP scene and the rendered pictures, made from
//! a grasps.json written by `infer`.

use dexgrasp::grasp::json::{self, GraspsFile};
use dexgrasp::hand::model::CollisionGeometry;
use dexgrasp::hand::HandModel;
use dexgrasp::viz::foxglove::{self, SceneStyle};
use dexgrasp::viz::render::{
    arrow_triangles, frame_cameras, render_grasp_png, render_triangles, FrameParts, Image,
    RenderOptions, Triangle,
};
use dexgrasp::viz::{scene, GraspFrame};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Soup-can ring placements in the body frame (axis = body y), radius 4 cm, mid-height.
fn ring(offset: f64) -> String {
    [0.0, 120.0, 240.0]
        .iter()
        .map(|a: &f64| {
            let t = (a + offset).to_radians();
            format!("{:.5},0,{:.5}", 0.04 * t.cos(), 0.04 * t.sin())
        })
        .collect::<Vec<_>>()
        .join(";")
}

/// Two grasps on the built-in soup can, upright (rest pose 1), planned by `infer`.
fn grasps_file(dir: &Path) -> PathBuf {
    let list = dir.join("placements.txt");
    std::fs::write(&list, format!("{}\n{}\n", ring(40.0), ring(200.0))).unwrap();
    let out = dir.join("grasps.json");
    let run = Command::new(env!("CARGO_BIN_EXE_infer"))
        .args(["--object", "005_tomato_soup_can", "--rest-pose", "1"])
        .arg("--contacts-file")
        .arg(&list)
        .arg("--out")
        .arg(&out)
        .env(
            dexgrasp::geometry::cache::CACHE_ENV,
            concat!(env!("CARGO_TARGET_TMPDIR"), "/derived-cache"),
        )
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

fn frames<'a>(
    file: &GraspsFile,
    hand: &HandModel,
    mesh: &'a dexgrasp::geometry::mesh::Mesh,
) -> Vec<GraspFrame<'a>> {
    let pose = file.object.pose.to_iso().unwrap();
    file.grasps
        .iter()
        .enumerate()
        .map(|(i, g)| {
            GraspFrame::from_record(&format!("grasps[{i}]"), hand, mesh, pose, g).unwrap()
        })
        .collect()
}

/// Checks `value` against a JSON schema's `type`, `required`, `properties`, `items`,
/// `minimum`, `maximum` and `oneOf`-of-`const`; returns the first violation's path.
fn check(value: &Value, schema: &Value, at: &str) -> Result<(), String> {
    if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
        return if options.iter().any(|o| o.get("const") == Some(value)) {
            Ok(())
        } else {
            Err(format!("{at}: {value} is none of the allowed constants"))
        };
    }
    let ty = schema["type"].as_str().unwrap_or("any");
    let ok = match ty {
        "object" => value.is_object(),
        "array" => value.is_array(),
        "number" => value.is_number(),
        "integer" => value.is_i64() || value.is_u64(),
        "string" => value.is_string(),
        "boolean" => value.is_boolean(),
        _ => true,
    };
    if !ok {
        return Err(format!("{at}: expected {ty}, got {value}"));
    }
    if let Some(min) = schema.get("minimum").and_then(Value::as_f64) {
        if value.as_f64().unwrap() < min {
            return Err(format!("{at}: {value} < {min}"));
        }
    }
    if let Some(max) = schema.get("maximum").and_then(Value::as_f64) {
        if value.as_f64().unwrap() > max {
            return Err(format!("{at}: {value} > {max}"));
        }
    }
    if let Some(required) = schema.get("required").and_then(Value::as_array) {
        for key in required {
            let key = key.as_str().unwrap();
            if value.get(key).is_none() {
                return Err(format!("{at}: missing required `{key}`"));
            }
        }
    }
    if let (Some(props), Some(map)) = (schema.get("properties"), value.as_object()) {
        for (k, v) in map {
            let sub = props
                .get(k)
                .ok_or_else(|| format!("{at}: `{k}` is not in the schema"))?;
            check(v, sub, &format!("{at}.{k}"))?;
        }
    }
    if let (Some(items), Some(list)) = (schema.get("items"), value.as_array()) {
        for (i, v) in list.iter().enumerate() {
            check(v, items, &format!("{at}[{i}]"))?;
        }
    }
    Ok(())
}

#[test]
fn the_mcap_scene_reads_back_with_every_message_matching_its_schema() {
    let dir = tempfile::tempdir().unwrap();
    let file = json::read(&grasps_file(dir.path())).unwrap();
    assert_eq!(file.grasps.len(), 2);
    let hand = HandModel::allegro_right();
    let mesh = scene::mesh_from_record(&file.object, dir.path()).unwrap();
    let frames = frames(&file, &hand, &mesh);
    let path = dir.path().join("scene.mcap");
    let summary = foxglove::write_scene(&path, &frames).unwrap();
    assert_eq!((summary.frames, summary.messages), (2, 6));

    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len() as u64, summary.bytes);
    let n_boxes = hand
        .links
        .iter()
        .flat_map(|l| &l.collision)
        .filter(|c| matches!(c.geometry, CollisionGeometry::Box { .. }))
        .count();
    // URDF spheres, plus each fingertip pad drawn as balls along its axis.
    let collider = dexgrasp::hand::collision::HandCollider::new(&hand, Default::default());
    let pad_balls: usize = collider
        .shapes
        .iter()
        .filter_map(|s| match s.geometry {
            CollisionGeometry::Capsule {
                half_length,
                radius,
            } => Some(
                dexgrasp::viz::scene::capsule_ball_centres(&s.origin, half_length, radius).len(),
            ),
            _ => None,
        })
        .sum();
    let n_spheres =
        hand.links.iter().map(|l| l.collision.len()).sum::<usize>() - n_boxes + pad_balls;
    assert!(
        n_boxes > 10 && n_spheres >= 4,
        "{n_boxes} boxes, {n_spheres} spheres"
    );

    let mut seen = Vec::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let channel = &message.channel;
        let schema = channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.name, "foxglove.SceneUpdate");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(channel.message_encoding, "json");
        let schema: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(schema["title"], "foxglove.SceneUpdate");
        let body: Value = serde_json::from_slice(&message.data).unwrap();
        check(&body, &schema, &channel.topic).unwrap();
        let frame = (message.log_time / foxglove::FRAME_STEP_NS) as usize;
        assert_eq!(message.log_time, frame as u64 * foxglove::FRAME_STEP_NS);
        let entities = body["entities"].as_array().unwrap();
        let entity = |id: &str| {
            entities
                .iter()
                .find(|e| e["id"] == id)
                .unwrap_or_else(|| panic!("{}: no entity {id}", channel.topic))
        };
        let count = |e: &Value, kind: &str| e[kind].as_array().unwrap().len();
        match channel.topic.as_str() {
            "/object" => {
                let tri = &entity("object")["triangles"][0];
                assert_eq!(
                    tri["indices"].as_array().unwrap().len(),
                    3 * mesh.faces.len()
                );
                assert_eq!(tri["points"].as_array().unwrap().len(), mesh.vertices.len());
                assert_eq!(count(entity("table"), "cubes"), 1);
            }
            "/hand" => {
                let e = entity("hand");
                assert_eq!(count(e, "cubes"), n_boxes);
                assert_eq!(count(e, "spheres"), n_spheres);
                let certified = e["metadata"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|kv| kv["key"] == "certified")
                    .unwrap();
                assert_eq!(certified["value"], file.grasps[frame].certified.to_string());
            }
            "/contacts" => {
                let e = entity("contacts");
                assert_eq!(count(e, "arrows"), 3);
                assert_eq!(count(e, "spheres"), 3);
                // Each arrow's head ends at its contact point, pointing along the force.
                for (a, c) in e["arrows"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .zip(&file.grasps[frame].contacts)
                {
                    let p = &a["pose"]["position"];
                    let q = &a["pose"]["orientation"];
                    let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                        q["w"].as_f64().unwrap(),
                        q["x"].as_f64().unwrap(),
                        q["y"].as_f64().unwrap(),
                        q["z"].as_f64().unwrap(),
                    ));
                    let len =
                        a["shaft_length"].as_f64().unwrap() + a["head_length"].as_f64().unwrap();
                    let tail = nalgebra::Vector3::new(
                        p["x"].as_f64().unwrap(),
                        p["y"].as_f64().unwrap(),
                        p["z"].as_f64().unwrap(),
                    );
                    let head = tail + rot * nalgebra::Vector3::x() * len;
                    let point = nalgebra::Vector3::from(c.point);
                    assert!((head - point).norm() < 1e-9, "{head} vs {point}");
                    let f = nalgebra::Vector3::from(c.force).normalize();
                    assert!((rot * nalgebra::Vector3::x() - f).norm() < 1e-9);
                }
            }
            other => panic!("unexpected topic {other}"),
        }
        seen.push((frame, channel.topic.clone()));
    }
    seen.sort();
    assert_eq!(seen.len(), 6);
    assert!(seen.windows(2).all(|w| w[0] != w[1]), "{seen:?}");

    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, 6);
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (0, foxglove::FRAME_STEP_NS)
    );

    // Same input, same bytes; and no temporary file is left behind.
    let again = dir.path().join("again.mcap");
    foxglove::write_scene(&again, &frames).unwrap();
    assert_eq!(std::fs::read(&again).unwrap(), bytes);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

fn changed(a: &Image, b: &Image) -> usize {
    a.rgb
        .chunks(3)
        .zip(b.rgb.chunks(3))
        .filter(|(x, y)| x != y)
        .count()
}

#[test]
fn every_part_is_visible_in_both_views_and_the_png_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let file = json::read(&grasps_file(dir.path())).unwrap();
    let hand = HandModel::allegro_right();
    let mesh = scene::mesh_from_record(&file.object, dir.path()).unwrap();
    let frames = frames(&file, &hand, &mesh);
    let options = RenderOptions {
        width: 320,
        height: 240,
        supersample: 1,
        ..RenderOptions::default()
    };
    let frame = &frames[0];
    let parts = FrameParts::new(frame, &options.style, options.segments);
    let style = SceneStyle::default();
    let scale = style.metres_per_newton(frame);
    let arrow = |k: usize| -> Vec<Triangle> {
        let c = &frame.contacts[k];
        let (tail, dir, shaft, head, hd) = style.force_arrow(c, scale).unwrap();
        arrow_triangles(
            &tail,
            &dir,
            shaft,
            style.shaft_diameter,
            head,
            hd,
            options.segments,
            [0.0; 3],
        )
    };
    for (v, camera) in frame_cameras(frame, &options).unwrap().iter().enumerate() {
        let all = render_triangles(&parts.solid(), &parts.arrows, camera, &options);
        let without = |skip: &str| {
            let keep =
                |name: &str, t: &Vec<Triangle>| if name == skip { vec![] } else { t.clone() };
            let solid: Vec<Triangle> = [
                keep("object", &parts.object),
                keep("table", &parts.table),
                keep("hand", &parts.hand),
                parts.contacts.clone(),
            ]
            .concat();
            render_triangles(&solid, &keep("arrows", &parts.arrows), camera, &options)
        };
        for (part, least) in [
            ("object", 400),
            ("table", 10000),
            ("hand", 2000),
            ("arrows", 100),
        ] {
            let n = changed(&all, &without(part));
            assert!(n >= least, "view {v}: the {part} changes only {n} pixels");
        }
        // Each force arrow on its own shows: drawn black alone over the scene, it changes pixels.
        for k in 0..3 {
            let img = render_triangles(&parts.solid(), &arrow(k), camera, &options);
            let without_arrows = render_triangles(&parts.solid(), &[], camera, &options);
            let n = changed(&img, &without_arrows);
            assert!(n >= 25, "view {v}: arrow {k} changes only {n} pixels");
        }
    }

    let png_dir = dir.path().join("pictures");
    let path = render_grasp_png(&png_dir, 7, frame, &options).unwrap();
    assert_eq!(path, png_dir.join("grasp_007.png"));
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (640, 240));
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
}

#[test]
fn empty_or_bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = foxglove::write_scene(&dir.path().join("x.mcap"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.mcap") && e.contains("no grasps"), "{e}");

    let mesh = dexgrasp::geometry::catalogue::find("005_tomato_soup_can")
        .unwrap()
        .builtin_mesh();
    let frame = GraspFrame::new(
        "f".into(),
        &mesh,
        dexgrasp::math::Iso3::identity(),
        vec![],
        vec![],
        None,
        vec![],
    )
    .unwrap();
    let e = foxglove::write_scene(
        &dir.path().join("no/such/dir/x.mcap"),
        std::slice::from_ref(&frame),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no/such/dir/x.mcap"), "{e}");

    let mut bad = mesh.clone();
    bad.vertices[3].x = f64::NAN;
    let e = GraspFrame::new(
        "grasps[1]".into(),
        &bad,
        dexgrasp::math::Iso3::identity(),
        vec![],
        vec![],
        None,
        vec![],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("grasps[1]") && e.contains("vertex 3"), "{e}");

    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let e = render_grasp_png(&blocker, 0, &frame, &RenderOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("file"), "{e}");
    let e = render_grasp_png(
        dir.path(),
        0,
        &frame,
        &RenderOptions {
            width: 0,
            ..RenderOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("image size"), "{e}");
}

fn view(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_view"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_view_binary_writes_both_outputs_and_names_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let grasps = grasps_file(dir.path());
    let g = grasps.to_str().unwrap();
    let mcap_path = dir.path().join("scene.mcap");
    let png_dir = dir.path().join("png");
    let (ok, out, err) = view(&[
        g,
        "--mcap",
        mcap_path.to_str().unwrap(),
        "--png",
        png_dir.to_str().unwrap(),
        "--width",
        "160",
        "--height",
        "120",
    ]);
    assert!(ok, "{out}{err}");
    assert!(
        out.contains("2 grasps of 005_tomato_soup_can") && out.contains("2 pictures"),
        "{out}"
    );
    assert!(mcap_path.is_file());
    for i in 0..2 {
        assert!(png_dir.join(format!("grasp_{i:03}.png")).is_file());
    }
    // Drawn again from the same file, the scene is the same bytes.
    let other = dir.path().join("other.mcap");
    let (ok, _, err) = view(&[g, "--mcap", other.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(
        std::fs::read(&other).unwrap(),
        std::fs::read(&mcap_path).unwrap()
    );

    let (ok, out, _) = view(&["--help"]);
    assert!(
        ok && out.contains("--mcap") && out.contains("Foxglove"),
        "{out}"
    );
    let (ok, _, err) = view(&[g]);
    assert!(
        !ok && err.contains("--mcap") && err.contains("--png"),
        "{err}"
    );
    let (ok, _, err) = view(&["/nonexistent/grasps.json", "--png", "x"]);
    assert!(!ok && err.contains("/nonexistent/grasps.json"), "{err}");
    let broken = dir.path().join("broken.json");
    std::fs::write(&broken, "{\"schema\": 3}").unwrap();
    let (ok, _, err) = view(&[broken.to_str().unwrap(), "--png", "x"]);
    assert!(
        !ok && err.contains("broken.json") && err.contains("dexgrasp.grasps/1"),
        "{err}"
    );
    let (ok, _, err) = view(&[g, "--object", "007_banana", "--png", "x"]);
    assert!(!ok && err.contains("007_banana"), "{err}");
}
