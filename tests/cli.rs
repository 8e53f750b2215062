//! The binaries, run as a user would.

use std::process::Command;

/// The store of derived data the binaries use here (not the user's cache folder).
const CACHE: &str = concat!(env!("CARGO_TARGET_TMPDIR"), "/derived-cache");
use dexgrasp::geometry::cache::CACHE_ENV;

/// Runs `bin` with `args`: exit code (-1 when killed by a signal), stdout, stderr.
fn run(bin: &str, args: &[&str]) -> (i32, String, String) {
    let exe = match bin {
        "infer" => env!("CARGO_BIN_EXE_infer"),
        "train" => env!("CARGO_BIN_EXE_train"),
        "view" => env!("CARGO_BIN_EXE_view"),
        _ => env!("CARGO_BIN_EXE_gen_dataset"),
    };
    let out = Command::new(exe)
        .args(args)
        .env(CACHE_ENV, CACHE)
        .output()
        .expect("binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_binary_explains_itself() {
    for (bin, word) in [
        ("infer", "--list-rest-poses"),
        ("train", "--dataset"),
        ("gen_dataset", "--shard"),
        ("view", "--certified-only"),
    ] {
        let (code, out, _) = run(bin, &["--help"]);
        assert!(
            code == 0
                && out.contains(word)
                && out.contains("Usage")
                && out.contains("Exit codes: 0 done; 2 bad input"),
            "{bin}: {out}"
        );
    }
}

#[test]
fn infer_lists_rest_poses_of_the_builtin_default() {
    let (code, out, err) = run("infer", &["--list-rest-poses"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("006_mustard_bottle") && out.contains("q ∈ R^22"),
        "{out}"
    );
    let n: usize = out
        .lines()
        .find_map(|l| l.strip_suffix(" stable rest poses (table top at z = 0):"))
        .and_then(|n| n.trim().parse().ok())
        .expect("a count line");
    assert!(n >= 2, "{out}");
    // Probabilities are listed most probable first and sum to one.
    let probs: Vec<f64> = out
        .lines()
        .skip_while(|l| !l.contains("probability"))
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(1)?.parse().ok())
        .collect();
    assert_eq!(probs.len(), n);
    assert!(probs.windows(2).all(|w| w[0] >= w[1]), "{probs:?}");
    assert!((probs.iter().sum::<f64>() - 1.0).abs() < 2e-3, "{probs:?}");
}

#[test]
fn bad_input_gets_an_error_that_names_it() {
    let (code, _, err) = run("infer", &["--object", "007_banana", "--list-rest-poses"]);
    assert!(
        code == 2 && err.contains("007_banana") && err.contains("006_mustard_bottle"),
        "{err}"
    );

    let (code, _, err) = run(
        "infer",
        &["--mesh", "/nonexistent/cup.obj", "--list-rest-poses"],
    );
    assert!(code == 2 && err.contains("/nonexistent/cup.obj"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("mm.obj");
    std::fs::write(
        &big,
        "v 0 0 0\nv 100 0 0\nv 0 100 0\nv 0 0 100\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    let (code, _, err) = run(
        "infer",
        &["--mesh", big.to_str().unwrap(), "--list-rest-poses"],
    );
    assert!(code == 2 && err.contains("--scale 0.001"), "{err}");
    let (code, out, err) = run(
        "infer",
        &[
            "--mesh",
            big.to_str().unwrap(),
            "--scale",
            "0.001",
            "--list-rest-poses",
        ],
    );
    assert!(code == 0 && out.contains("stable rest poses"), "{err}");

    let (code, _, err) = run(
        "infer",
        &["--hand", "/nonexistent/hand.toml", "--list-rest-poses"],
    );
    assert!(code == 2 && err.contains("/nonexistent/hand.toml"), "{err}");

    // Camera views: too many is refused before any work, a negative noise by the parser.
    let out = dir.path().join("views.mcap");
    let (code, _, err) = run(
        "gen_dataset",
        &["--views", "1000", "--out", out.to_str().unwrap()],
    );
    assert!(
        code == 2 && err.contains("--views 1000") && err.contains("256"),
        "{err}"
    );
    let (code, _, err) = run(
        "gen_dataset",
        &["--depth-noise=-1", "--out", out.to_str().unwrap()],
    );
    assert!(code == 2 && err.contains("--depth-noise"), "{err}");
    assert!(!out.exists());
}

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

#[test]
fn infer_contacts_writes_certified_grasps_and_says_why_others_fail() {
    let dir = tempfile::tempdir().unwrap();
    let list = dir.path().join("placements.txt");
    std::fs::write(&list, format!("# two rings and a one-sided placement\n{}\n\n{}\n0.04,0,0;0.0346,0,0.02;0.0346,0,-0.02\n", ring(40.0), ring(200.0))).unwrap();
    let out = dir.path().join("grasps.json");
    // Rest pose 1 of the built-in can is upright.
    let (code, stdout, err) = run(
        "infer",
        &[
            "--object",
            "005_tomato_soup_can",
            "--rest-pose",
            "1",
            "--contacts-file",
            list.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(
        stdout.contains("placement 0: certified") && stdout.contains("placement 1: certified"),
        "{stdout}"
    );
    assert!(
        stdout.contains("placement 2: NOT certified") && stdout.contains("wrench: J"),
        "{stdout}"
    );
    assert!(stdout.contains("2 of 3 placements certified"), "{stdout}");
    let file = dexgrasp::grasp::json::read(&out).unwrap();
    assert_eq!(file.schema, "dexgrasp.grasps/1");
    assert_eq!(file.grasps.iter().filter(|g| g.certified).count(), 2);
    assert_eq!(file.object.name, "005_tomato_soup_can");

    let (code, _, err) = run(
        "infer",
        &["--contacts", "0,0,0;1,2", "--out", out.to_str().unwrap()],
    );
    assert!(
        code == 2 && err.contains("--contacts") && err.contains("x,y,z"),
        "{err}"
    );
    let (code, _, err) = run("infer", &["--rest-pose", "9", "--contacts", &ring(0.0)]);
    assert!(
        code == 2 && err.contains("--rest-pose 9") && err.contains("--list-rest-poses"),
        "{err}"
    );
    let (code, _, err) = run(
        "infer",
        &["--object-pose", "0 0 0 0 0 0 0", "--contacts", &ring(0.0)],
    );
    assert!(code == 2 && err.contains("--object-pose"), "{err}");
    let (code, _, err) = run("infer", &["--model", "/nonexistent/model"]);
    assert!(
        code == 2 && err.contains("/nonexistent/model") && err.contains("--model"),
        "{err}"
    );
}

/// `--no-ik` and `--no-bilevel` run the ablations: no bilevel step (0 solves), and the
/// summary gives each attempt's solves and evaluations.
#[test]
fn infer_ablations_skip_the_bilevel_step_and_report_solves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    for flag in ["--no-ik", "--no-bilevel"] {
        let (_, stdout, err) = run(
            "infer",
            &[
                "--object",
                "005_tomato_soup_can",
                "--rest-pose",
                "1",
                "--contacts",
                &ring(40.0),
                flag,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert!(stdout.contains("placement 0:"), "{flag}: {stdout}{err}");
        assert!(
            stdout.contains("bilevel 0.0 ms (0 solves, 0 evaluations)"),
            "{flag}: {stdout}"
        );
        assert!(!stdout.contains("IK 0.0 ms (0 solves"), "{flag}: {stdout}");
        let file = dexgrasp::grasp::json::read(&out).unwrap();
        assert_eq!(file.grasps.len(), 1, "{flag}");
    }
}

#[test]
fn gen_dataset_help_explains_sharding_and_merge() {
    let (code, out, _) = run("gen_dataset", &["--help"]);
    assert!(
        code == 0 && out.contains("--shard") && out.contains("merge") && out.contains("--preset"),
        "{out}"
    );
}

/// The README's main command, as written there, runs and certifies its grasp.
#[test]
fn readme_main_command_works() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let line = readme
        .lines()
        .find(|l| l.contains("# main job"))
        .expect("a main-job line");
    let cmd = line
        .split(" -- ")
        .nth(1)
        .unwrap()
        .split('#')
        .next()
        .unwrap();
    // Split on spaces outside double quotes.
    let mut args: Vec<String> = Vec::new();
    for (i, part) in cmd.split('"').enumerate() {
        if i % 2 == 1 {
            args.push(part.to_string());
        } else {
            args.extend(part.split_whitespace().map(String::from));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    let pos = args
        .iter()
        .position(|a| a == "--out")
        .expect("--out in the main command");
    args[pos + 1] = out.to_str().unwrap().to_string();
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (code, stdout, err) = run("infer", &refs);
    assert_eq!(code, 0, "{stdout}{err}");
    assert!(stdout.contains("certified grasps from"), "{stdout}");
    let grasps = dexgrasp::grasp::json::read(&out).unwrap().grasps;
    assert_eq!(grasps.len(), 5, "{stdout}");
    assert!(grasps.iter().all(|g| g.certified));
}

/// Flag values that parse as numbers but mean nothing exit with 2 and name the flag.
#[test]
fn meaningless_flag_values_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("t.obj");
    std::fs::write(
        &mesh,
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n",
    )
    .unwrap();
    let mesh = mesh.to_str().unwrap();
    let cases: &[(&str, &[&str], &str)] = &[
        ("infer", &["--budget-seconds", "nan"], "--budget-seconds"),
        ("infer", &["--budget-seconds", "-1"], "--budget-seconds"),
        ("infer", &["--budget-seconds", "inf"], "--budget-seconds"),
        ("infer", &["--grasps", "0"], "--grasps"),
        ("infer", &["--max-samples", "0"], "--max-samples"),
        ("infer", &["--mesh", mesh, "--scale", "nan"], "--scale"),
        ("infer", &["--mesh", mesh, "--mass", "-1"], "--mass"),
        (
            "train",
            &["--dataset", "d.mcap", "--out", "o", "--lr", "nan"],
            "--lr",
        ),
        (
            "train",
            &["--dataset", "d.mcap", "--out", "o", "--batch", "0"],
            "--batch",
        ),
        (
            "train",
            &["--dataset", "d.mcap", "--out", "o", "--val-fraction", "1"],
            "--val-fraction",
        ),
        (
            "train",
            &["--dataset", "d.mcap", "--out", "o", "--max-shift", "-0.1"],
            "--max-shift",
        ),
        (
            "train",
            &[
                "--dataset",
                "d.mcap",
                "--out",
                "o",
                "--checkpoint-every",
                "0",
            ],
            "--checkpoint-every",
        ),
        ("gen_dataset", &["--threads", "0"], "--threads"),
        ("gen_dataset", &["--unit-attempts", "0"], "--unit-attempts"),
        ("view", &["g.json", "--png", "p", "--width", "0"], "--width"),
    ];
    for (bin, args, flag) in cases {
        let (code, _, err) = run(bin, args);
        assert!(
            code == 2 && err.contains(flag),
            "{bin} {args:?}: {code} {err}"
        );
    }
}

/// A missing or malformed file exits with 2 from every binary, naming the file.
#[test]
fn bad_files_exit_2_from_every_binary() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.json");
    std::fs::write(&junk, "{ not json").unwrap();
    let junk = junk.to_str().unwrap();
    let png = dir.path().join("p");
    let png = png.to_str().unwrap();
    let cases: &[(&str, &[&str], &str)] = &[
        (
            "view",
            &["/nonexistent/g.json", "--png", png],
            "/nonexistent/g.json",
        ),
        ("view", &[junk, "--png", png], junk),
        (
            "train",
            &["--dataset", "/nonexistent/d.mcap", "--out", png],
            "/nonexistent/d.mcap",
        ),
        ("train", &["--dataset", junk, "--out", png], junk),
        (
            "gen_dataset",
            &["merge", "--out", png, "/nonexistent/s.mcap"],
            "/nonexistent/s.mcap",
        ),
        (
            "infer",
            &["--cloud", "/nonexistent/c.ply"],
            "/nonexistent/c.ply",
        ),
        (
            "infer",
            &["--contacts-file", "/nonexistent/p.txt"],
            "/nonexistent/p.txt",
        ),
    ];
    for (bin, args, file) in cases {
        let (code, _, err) = run(bin, args);
        assert!(
            code == 2 && err.contains(file),
            "{bin} {args:?}: {code} {err}"
        );
    }
}

/// A placement whose first coordinate is negative is a value, not a flag: it runs (0 when it
/// certifies), a placement that does not certify exits with 3, and an output that cannot be
/// written exits with 1.
#[test]
fn negative_contacts_parse_and_exit_codes_say_what_happened() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    let out = out.to_str().unwrap();
    let ring = ring(200.0);
    assert!(ring.starts_with('-'), "{ring}");
    let can = ["--object", "005_tomato_soup_can", "--rest-pose", "1"];
    let with = |extra: &[&str]| -> Vec<String> {
        can.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    let go = |args: Vec<String>| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        run("infer", &refs)
    };
    let (code, stdout, err) = go(with(&["--contacts", &ring, "--out", out]));
    assert!(
        code == 0 && stdout.contains("placement 0: certified"),
        "{code} {stdout}{err}"
    );
    // Three fingers on one side of the can: no force closure.
    let (code, stdout, err) = go(with(&[
        "--contacts",
        "-0.04,0,0;-0.0346,0,0.02;-0.0346,0,-0.02",
        "--out",
        out,
    ]));
    assert!(
        code == 3 && stdout.contains("placement 0: NOT certified"),
        "{code} {stdout}{err}"
    );
    let (code, _, err) = go(with(&[
        "--contacts",
        &ring,
        "--out",
        "/nonexistent/dir/grasps.json",
    ]));
    assert!(
        code == 1 && err.contains("/nonexistent/dir"),
        "{code} {err}"
    );
    let (code, _, err) = run(
        "infer",
        &[
            "--object",
            "005_tomato_soup_can",
            "--object-pose",
            "-0.1 0 0.0335 1 0 0 0",
            "--contacts",
            &ring,
            "--out",
            out,
        ],
    );
    assert!(code == 0 || code == 3, "{code} {err}");
}

/// A second run on the same mesh reads the set-up's grid and samples back from the store and
/// plans the very same grasps; `--no-cache` plans them too and stores nothing.
#[test]
fn a_second_run_reads_the_set_up_back_and_plans_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let c = cache.to_str().unwrap();
    let go = |name: &str, extra: &[&str]| {
        let out = dir.path().join(name);
        let mut args = vec![
            "--object",
            "009_gelatin_box",
            "--grasps",
            "3",
            "--proposer",
            "analytic",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (code, stdout, err) = run("infer", &args);
        assert_eq!(code, 0, "{stdout}{err}");
        let grasps = dexgrasp::grasp::json::read(&out).unwrap().grasps;
        // Everything but the time each took.
        let plans: Vec<String> = grasps
            .iter()
            .map(|g| format!("{:?} {:?} {:?}", g.wrist, g.joints, g.contacts))
            .collect();
        (stdout, plans)
    };
    let (first, a) = go("a.json", &["--cache-dir", c]);
    assert!(first.contains(&format!("stored in {c}")), "{first}");
    let mut names: Vec<String> = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names[0].starts_with("grid-") && names[1].starts_with("samples-"));
    let (second, b) = go("b.json", &["--cache-dir", c]);
    assert!(second.contains(&format!("read back from {c}")), "{second}");
    assert_eq!(a, b);
    let (third, nc) = go("c.json", &["--no-cache"]);
    assert!(
        !third.contains("stored in") && !third.contains("read back"),
        "{third}"
    );
    assert_eq!(a, nc);
    let (code, _, err) = run("infer", &["--no-cache", "--cache-dir", c]);
    assert_eq!(code, 2, "{err}");
}
