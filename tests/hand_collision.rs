//! Hand clearance against independent references: parry's exact convex queries for boxes and
//! balls, the closed-form table distance, and central differences for the gradients.

mod common;

use common::sphere_points;
use dexgrasp::geometry::field::SphereField;
use dexgrasp::hand::collision::{
    box_signed_distance, ClearanceConfig, HandCollider, ObjectCollider, Obstacle,
};
use dexgrasp::hand::model::CollisionGeometry;
use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{iso_to_parry, to_glam, Iso3, Point3, Real, Vec3};
use parry3d_f64::query::{self, PointQuery};
use parry3d_f64::shape::{Ball, Cuboid, HalfSpace};

#[test]
fn box_signed_distance_matches_parry_cuboid_projection() {
    let h = Vec3::new(0.01, 0.015, 0.03);
    let cuboid = Cuboid::new(dexgrasp::math::vec_to_glam(&h));
    let mut s = 0.77_f64;
    for _ in 0..2000 {
        let mut r = || {
            s = (s * 7919.0 + 0.123).fract();
            s - 0.5
        };
        let p = Point3::new(r() * 0.06, r() * 0.08, r() * 0.12);
        let (d, on, n) = box_signed_distance(&h, &p);
        let proj = cuboid.project_local_point(to_glam(&p), false);
        let dist = (proj.point - to_glam(&p)).length();
        let want = if proj.is_inside { -dist } else { dist };
        assert!((d - want).abs() < 1e-12, "{p:?}: {d} vs {want}");
        assert!((to_glam(&on) - proj.point).length() < 1e-12);
        assert!((n.norm() - 1.0).abs() < 1e-12);
        // The normal is the gradient: stepping along it changes d at unit rate.
        let (d2, _, _) = box_signed_distance(&h, &(p + n * 1e-7));
        assert!(((d2 - d) / 1e-7 - 1.0).abs() < 1e-5);
    }
}

fn test_scene() -> (HandModel, HandConfig, SphereField) {
    let model = HandModel::allegro_right();
    // Palm facing +x, tilted so that no clearance ties between symmetric features.
    let wrist = Iso3::new(Vec3::new(0.0, 0.0, 0.02), Vec3::new(0.05, -0.2, 0.03));
    let mut q = HandConfig::neutral(&model, wrist);
    for (i, v) in q.joints.iter_mut().enumerate() {
        *v += 0.05 * ((i * 7 % 5) as Real - 2.0);
    }
    q.clamp_to_limits(&model);
    let ball = SphereField {
        center: Point3::new(0.06, 0.01, 0.09),
        radius: 0.04,
    };
    (model, q, ball)
}

#[test]
fn box_and_sphere_clearances_agree_with_parry_exact_distances() {
    let (model, q, ball) = test_scene();
    let kin = Kinematics::new(&model, &q);
    let collider = HandCollider::new(&model, ClearanceConfig::default());
    let samples = sphere_points(&ball.center, ball.radius, 0.0015);
    let (mut overlapping, mut apart) = (0, 0);
    // Move the ball along x to sweep the gap from overlap to clear separation.
    for shift in [
        -0.06, -0.05, -0.045, -0.04, -0.035, -0.03, -0.025, -0.02, -0.01, 0.0,
    ] {
        let body_to_world = Iso3::translation(shift, 0.0, 0.0);
        let obj = ObjectCollider::new(&ball, body_to_world, &samples);
        let center = body_to_world * ball.center;
        let parry_ball = Ball::new(ball.radius);
        let ball_pose = iso_to_parry(&Iso3::translation(center.x, center.y, center.z));
        for (s, shape) in collider.shapes.iter().enumerate() {
            let Some(c) = collider.object_clearance(&model, &kin, &obj, s) else {
                assert!(shape.planner_tip.is_some());
                continue;
            };
            let pose = iso_to_parry(&collider.shape_pose(&kin, s));
            let want = query::contact(
                &pose,
                shape.parry_shape().as_ref(),
                &ball_pose,
                &parry_ball,
                1.0,
            )
            .unwrap()
            .unwrap()
            .dist;
            if want > ClearanceConfig::default().margin {
                // Far from the object the answer is coarse, but never near contact.
                assert!(
                    c.distance > ClearanceConfig::default().margin - 5e-4,
                    "shape {s}: {} vs {want}",
                    c.distance
                );
                continue;
            }
            // Separation: sampled from both sides, so within a fraction of the spacings.
            // Overlap: the sampled depth may be shallower than the exact translational depth,
            // but never reports a clear gap.
            let tol = if want >= 0.0 {
                5e-4
            } else {
                0.5 * want.abs() + 5e-4
            };
            assert!(
                (c.distance - want).abs() < tol,
                "shape {s} shift {shift}: {} vs {want}",
                c.distance
            );
            assert_eq!(
                c.distance < 0.0,
                want < 0.0,
                "shape {s} shift {shift}: sign {} vs {want}",
                c.distance
            );
            // Witness points: the hand one lies on the shape, the obstacle one on the ball.
            let on_ball = (c.on_obstacle - center).norm() - ball.radius;
            if c.distance >= 0.0 {
                assert!(
                    on_ball.abs() < 1e-9
                        || (c.on_hand - c.on_obstacle).norm() - c.distance.abs() < 1e-9
                );
            }
            if want < 0.0 {
                overlapping += 1;
            } else {
                apart += 1;
            }
        }
    }
    assert!(
        overlapping >= 4 && apart >= 4,
        "the sweep must cover both ({overlapping}, {apart})"
    );
}

#[test]
fn table_clearance_matches_parry_half_space() {
    let (model, mut q, _) = test_scene();
    q.wrist = Iso3::new(Vec3::new(0.01, 0.02, 0.03), Vec3::new(1.2, 0.3, -0.4));
    let kin = Kinematics::new(&model, &q);
    let collider = HandCollider::new(&model, ClearanceConfig::default());
    let plane = HalfSpace::new(parry3d_f64::math::Vector::Z);
    let mut below = 0;
    for (s, shape) in collider.shapes.iter().enumerate() {
        let c = collider.table_clearance(&model, &kin, s);
        assert_eq!(c.obstacle, Obstacle::Table);
        let pose = iso_to_parry(&collider.shape_pose(&kin, s));
        let want = query::contact(
            &iso_to_parry(&Iso3::identity()),
            &plane,
            &pose,
            shape.parry_shape().as_ref(),
            10.0,
        )
        .unwrap()
        .unwrap()
        .dist;
        assert!(
            (c.distance - want).abs() < 1e-9,
            "shape {s}: {} vs {want}",
            c.distance
        );
        below += usize::from(want < 0.0);
    }
    assert!(
        below > 0,
        "the pose must put part of the hand under the table"
    );
}

/// ∇φ against central differences of φ(q ⊕ h eᵢ), for every shape near the ball or table.
#[test]
fn clearance_gradients_match_central_differences() {
    let (model, q, ball) = test_scene();
    let collider = HandCollider::new(&model, ClearanceConfig::default());
    let samples = sphere_points(&ball.center, ball.radius, 0.0015);
    let obj = ObjectCollider::new(&ball, Iso3::translation(-0.008, 0.0, 0.0), &samples);
    let kin = Kinematics::new(&model, &q);
    let h = 1e-7;
    let mut checked = 0;
    for s in 0..collider.shapes.len() {
        let eval = |q: &HandConfig| {
            let k = Kinematics::new(&model, q);
            (
                collider
                    .object_clearance(&model, &k, &obj, s)
                    .map(|c| c.distance),
                collider.table_clearance(&model, &k, s).distance,
            )
        };
        let obj_c = collider.object_clearance(&model, &kin, &obj, s);
        let table_c = collider.table_clearance(&model, &kin, s);
        for i in 0..model.dof() {
            let mut d = vec![0.0; model.dof()];
            d[i] = h;
            let (op, tp) = eval(&q.retract(&d));
            d[i] = -h;
            let (om, tm) = eval(&q.retract(&d));
            let fd_t = (tp - tm) / (2.0 * h);
            assert!(
                (fd_t - table_c.gradient[i]).abs() < 1e-5,
                "table shape {s} dir {i}: {fd_t} vs {}",
                table_c.gradient[i]
            );
            if let (Some(c), Some(p), Some(m)) = (&obj_c, op, om) {
                // Analytic sphere-vs-ball is smooth; for boxes the witness is a sample, so
                // compare only where it did not switch within ±h.
                let fd = (p - m) / (2.0 * h);
                let smooth = ((p - c.distance) - (c.distance - m)).abs() < 1e-10;
                if smooth {
                    assert!(
                        (fd - c.gradient[i]).abs() < 1e-4,
                        "object shape {s} dir {i}: {fd} vs {}",
                        c.gradient[i]
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 100, "gradient checks ran: {checked}");
}

/// On the real mustard scan, separated box clearances match parry's exact cuboid-to-mesh
/// distance, and overlaps are reported as overlaps.
#[test]
fn box_clearance_on_the_real_mustard_scan_matches_parry_mesh_distance() {
    use dexgrasp::geometry::{catalogue, sample::sample_poisson_disk, sdf::ObjectSdf};
    let ycb = common::ycb_dir();
    let mesh = catalogue::find("006_mustard_bottle")
        .unwrap()
        .load_scan(&ycb)
        .unwrap();
    let sdf = ObjectSdf::new(&mesh);
    let mut samples = mesh.vertices.clone();
    samples.extend(
        sample_poisson_disk(&mesh, 0.0015, None, 3)
            .unwrap()
            .iter()
            .map(|s| s.point),
    );
    let trimesh = parry3d_f64::shape::TriMesh::new(
        mesh.vertices.iter().map(to_glam).collect(),
        mesh.faces.clone(),
    )
    .unwrap();

    let model = HandModel::allegro_right();
    let collider = HandCollider::new(&model, ClearanceConfig::default());
    let (mut apart, mut overlapping) = (0, 0);
    // The palm (+x of hand_root) sweeps towards the bottle's broad side (body z).
    for gap in [-0.03, -0.015, -0.005, 0.002, 0.006, 0.012] {
        let wrist = Iso3::new(
            Vec3::new(0.0, 0.0, -0.0412 - gap),
            Vec3::new(0.0, -std::f64::consts::FRAC_PI_2, 0.0),
        ) * Iso3::new(Vec3::new(0.0, 0.0, -0.05), Vec3::new(0.0, 0.0, 0.1));
        let q = HandConfig::neutral(&model, wrist);
        let kin = Kinematics::new(&model, &q);
        let obj = ObjectCollider::new(&sdf, Iso3::identity(), &samples);
        for (s, shape) in collider.shapes.iter().enumerate() {
            let CollisionGeometry::Box { half_extents } = shape.geometry else {
                continue;
            };
            let c = collider.object_clearance(&model, &kin, &obj, s).unwrap();
            let pose = iso_to_parry(&collider.shape_pose(&kin, s));
            let cub = Cuboid::new(dexgrasp::math::vec_to_glam(&half_extents));
            let exact = query::distance(&pose, &cub, &iso_to_parry(&Iso3::identity()), &trimesh)
                .unwrap()
                .distance;
            if exact > 0.0 && exact < 0.015 {
                assert!(
                    (c.distance - exact).abs() < 5e-4,
                    "shape {s} gap {gap}: {} vs {exact}",
                    c.distance
                );
                apart += 1;
            } else if exact == 0.0 {
                // parry's mesh is a hollow shell: zero means the box touches the surface.
                assert!(
                    c.distance < 5e-4,
                    "shape {s} gap {gap}: overlap reported as {}",
                    c.distance
                );
                overlapping += 1;
            }
        }
    }
    assert!(
        apart >= 3 && overlapping >= 3,
        "sweep must cover both ({apart}, {overlapping})"
    );
}

/// The hand's collision geometry is DexGraspBench's Allegro (MuJoCo Menagerie): every distal
/// box ends 16 mm past its distal joint (thumb 31.4 mm) with its cross-section and knuckle end
/// unchanged, and every fingertip carries an r = 12 mm pad capsule whose axis runs from 9 to
/// 29 mm past the distal joint (thumb 27 to 43 mm). Every other shape is the URDF's.
#[test]
fn distal_boxes_and_pads_match_the_menagerie_allegro() {
    use dexgrasp::hand::collision::fingertip_pad_cut;
    use dexgrasp::hand::model::CollisionShape;
    let model = HandModel::allegro_right();
    let collider = HandCollider::new(&model, ClearanceConfig::default());
    // Distal link: (box end, pad axis from, pad axis to), metres past the distal joint.
    let expected = |name: &str| match name {
        "link_3" | "link_7" | "link_11" => Some((0.016, 0.009, 0.029)),
        "link_15" => Some((0.0314, 0.027, 0.043)),
        _ => None,
    };
    let (mut cut, mut pads, mut urdf_shapes) = (0, 0, 0);
    for (l, link) in model.links.iter().enumerate() {
        let ours: Vec<_> = collider
            .shapes
            .iter()
            .filter(|s| s.link == l && !matches!(s.geometry, CollisionGeometry::Capsule { .. }))
            .collect();
        assert_eq!(ours.len(), link.collision.len(), "link {}", link.name);
        for (shape, urdf) in ours.iter().zip(&link.collision) {
            urdf_shapes += 1;
            match (expected(&link.name), urdf.geometry, shape.geometry) {
                (
                    Some((end, _, _)),
                    CollisionGeometry::Box { half_extents: h0 },
                    CollisionGeometry::Box { half_extents: h1 },
                ) => {
                    let far = shape.origin * Point3::new(0.0, 0.0, h1.z);
                    let near = shape.origin * Point3::new(0.0, 0.0, -h1.z);
                    let near0 = urdf.origin * Point3::new(0.0, 0.0, -h0.z);
                    assert!((far.z - end).abs() < 1e-12, "{}: {}", link.name, far.z);
                    assert!((near - near0).norm() < 1e-12);
                    assert_eq!((h1.x, h1.y), (h0.x, h0.y));
                    cut += 1;
                }
                _ => assert_eq!(shape.origin, urdf.origin, "link {}", link.name),
            }
        }
    }
    for shape in &collider.shapes {
        let CollisionGeometry::Capsule {
            half_length,
            radius,
        } = shape.geometry
        else {
            continue;
        };
        // The pad sits on the tip link; express its axis in the distal link's frame.
        let tip_link = &model.links[shape.link];
        let distal = &model.links[tip_link.parent.unwrap()];
        let (_, from, to) = expected(&distal.name).expect("a pad on a distal link's tip");
        let ends = [-half_length, half_length]
            .map(|z| tip_link.origin * (shape.origin * Point3::new(0.0, 0.0, z)));
        assert!(
            (ends[0] - Point3::new(0.0, 0.0, from)).norm() < 1e-12,
            "{ends:?}"
        );
        assert!(
            (ends[1] - Point3::new(0.0, 0.0, to)).norm() < 1e-12,
            "{ends:?}"
        );
        assert_eq!(radius, 0.012);
        assert_eq!(
            shape.fingertip.map(|t| model.fingertips[t].link),
            Some(shape.link)
        );
        let planner = model.planner_fingers.contains(&shape.fingertip.unwrap());
        assert_eq!(shape.pad_of.is_some(), planner);
        pads += 1;
    }
    assert_eq!(cut, 4, "the four distal boxes");
    assert_eq!(pads, 4, "a pad on every fingertip");
    assert_eq!(urdf_shapes + pads, collider.shapes.len());

    // A box far from the tip is unchanged; one wholly inside the pad region is dropped.
    let shape = |z: Real, hz: Real| CollisionShape {
        origin: Iso3::translation(0.0, 0.0, z),
        geometry: CollisionGeometry::Box {
            half_extents: Vec3::new(0.01, 0.01, hz),
        },
    };
    let tip = Point3::new(0.0, 0.0, 0.05);
    assert_eq!(
        fingertip_pad_cut(&shape(0.0, 0.01), &tip, 0.012),
        Some(shape(0.0, 0.01))
    );
    assert_eq!(fingertip_pad_cut(&shape(0.045, 0.004), &tip, 0.012), None);
}

/// The grid-screened exact collider (`Scene::exact_object_collider`) answers every clearance
/// below the margin exactly as the unscreened one does, and beyond it stays at or beyond the
/// margin: hands placed at random around the real mustard scan, every shape compared,
/// boxes and pads near the surface among them.
#[test]
fn the_screened_exact_collider_answers_as_the_unscreened_one_below_the_margin() {
    use dexgrasp::geometry::object::Object;
    use dexgrasp::grasp::Scene;
    let ycb = common::ycb_dir();
    let object = Object::from_catalogue("006_mustard_bottle", Some(&ycb)).unwrap();
    let model = HandModel::allegro_right();
    let scene = Scene::new(&model, &object, Iso3::translation(0.0, 0.0, 0.1));
    let screened = scene.exact_object_collider();
    assert!(
        !std::ptr::eq(screened, &scene.object_collider),
        "the scan has no boundary: it is screened"
    );
    let margin = scene.collider.config.margin;
    let mut state = 0x2545_f491_4f6c_dd1d_u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as Real / (1u64 << 53) as Real
    };
    let (mut near_boxes, mut near_pads, mut far) = (0, 0, 0);
    let com = scene.com_world;
    for _ in 0..80 {
        let dir = Vec3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5).normalize();
        let axis = Vec3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5) * 6.0;
        let wrist = Iso3::new(com.coords + dir * (0.06 + 0.06 * uniform()), axis);
        let mut q = HandConfig::neutral(&model, wrist);
        for (v, jt) in q.joints.iter_mut().zip(&model.joints) {
            *v = jt.lower + (jt.upper - jt.lower) * uniform();
        }
        let kin = Kinematics::new(&model, &q);
        for s in 0..scene.collider.shapes.len() {
            let reference =
                scene
                    .collider
                    .object_clearance(&model, &kin, &scene.object_collider, s);
            let answer = scene.collider.object_clearance(&model, &kin, screened, s);
            let (Some(a), Some(b)) = (answer, reference) else {
                assert!(scene.collider.shapes[s].planner_tip.is_some());
                continue;
            };
            if a.distance < margin || b.distance < margin {
                assert_eq!(a.distance, b.distance, "shape {s}");
                assert_eq!(a.on_hand, b.on_hand, "shape {s}");
                match scene.collider.shapes[s].geometry {
                    CollisionGeometry::Capsule { .. } => near_pads += 1,
                    _ => near_boxes += 1,
                }
            } else {
                far += 1;
            }
        }
    }
    assert!(
        near_boxes >= 100 && near_pads >= 20 && far >= 100,
        "the placements must cover near and far shapes ({near_boxes}, {near_pads}, {far})"
    );
}
