//! One rule per numeric key, checked when the scene is read (issue 12): the
//! bounds of alpha, the rules the command-line options share with the scene,
//! the overflow checks, `--set` values, numbers in messages, the CSV byte
//! order mark, non-regular files, and the intended area of each shape.

use std::path::Path;

use pfem::scene::particles::{self, generate, outline_area, parse_csv, ring_count, Shape};
use pfem::scene::{
    alpha_rule, max_cuts_rule, max_iter_rule, overrides::apply_overrides, tol_rule, Num, Scene, SceneError,
};
use pfem::Point;
use spade::{DelaunayTriangulation, Point2, Triangulation};

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::from_str(text, "scene.toml", Path::new("."))
}

fn err_of(text: &str) -> String {
    let m = parse(text).expect_err(text).to_string();
    assert!(!m.contains('\n'), "{m}");
    m
}

const BASE: &str =
    "name = \"t\"\n[particles]\nshape = \"rectangle\"\nwidth = 2.0\nheight = 1.0\nspacing = 0.5\n[steps]\ncount = 3\n";

#[test]
fn alpha_is_bounded_so_that_4_alpha_squared_is_finite() {
    assert_eq!(
        err_of(&format!("{BASE}[alpha_shape]\nalpha = 1e160\n")),
        "scene.toml: alpha_shape.alpha: must be <= 1e150 (so that the critical lambda_C = 4 alpha^2 is finite), got 1e160"
    );
    assert_eq!(
        err_of(&format!("{BASE}[alpha_shape]\nalpha = 1e-160\n")),
        "scene.toml: alpha_shape.alpha: must be >= 1e-150 (so that the critical lambda_C = 4 alpha^2 is not 0), got 1e-160"
    );
    assert!(err_of(&format!("{BASE}[alpha_shape]\nalpha = inf\n")).contains("must be a finite number, got inf"));
    for a in [1e150, 1e-150, 1e9, 1e-9] {
        let s = parse(&format!("{BASE}[alpha_shape]\nalpha = {a:e}\n")).unwrap();
        assert!((4.0 * s.alpha_shape.alpha * s.alpha_shape.alpha).is_finite());
        assert!(4.0 * s.alpha_shape.alpha * s.alpha_shape.alpha > 0.0);
    }
    // The rule the scene and `pfem detect --alpha` share.
    assert!(alpha_rule(1.0).is_ok() && alpha_rule(1e151).is_err() && alpha_rule(f64::NAN).is_err());
}

#[test]
fn solver_rules_are_the_ones_the_options_use() {
    assert_eq!(max_cuts_rule(61), Err("must be <= 60, got 61".to_string()));
    assert!(max_cuts_rule(60).is_ok() && max_iter_rule(0).is_err() && max_iter_rule(1).is_ok());
    assert!(tol_rule(0.0).is_err() && tol_rule(1.0).is_err() && tol_rule(f64::NAN).is_err() && tol_rule(0.5).is_ok());
    assert_eq!(
        err_of(&format!("{BASE}[solver]\nmax_cuts = 61\n")),
        "scene.toml: solver.max_cuts: must be <= 60, got 61"
    );
}

#[test]
fn overflowing_values_are_refused() {
    // det A = inf - inf = NaN: refused (was accepted by `det <= 0`).
    assert_eq!(
        err_of(&format!(
            "{BASE}[[bc]]\non = \"left\"\naffine = [[1e200, 2e200], [1e200, 1e200]]\n"
        )),
        "scene.toml: bc[0].affine: det A must be > 0 (an orientation-preserving map), got NaN"
    );
    // A tool whose motion leaves the finite numbers.
    let m = err_of(&format!(
        "{BASE}[tool]\npolygon = [[0,0],[1,0],[0,1]]\ntranslate = [1.7e308, 0]\nabout = [1.7e308, 0]\n"
    ));
    assert!(
        m.starts_with("scene.toml: tool.polygon[0]: leaves the finite numbers"),
        "{m}"
    );
}

#[test]
fn expected_area_belongs_to_the_file_shape() {
    let m = err_of(&BASE.replace("spacing = 0.5", "spacing = 0.5\nexpected_area = 2.0"));
    assert!(
        m.starts_with("scene.toml: particles.expected_area: not used by shape = \"rectangle\""),
        "{m}"
    );
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("p.csv"), "0,0\n1,0\n0,1\n").unwrap();
    let file = "[particles]\nshape = \"file\"\nfile = \"p.csv\"\nexpected_area = 0.5\n[steps]\ncount = 1\n";
    let s = Scene::from_str(file, "scene.toml", dir.path()).unwrap();
    assert_eq!(s.particles.expected_area, Some(0.5));
    assert_eq!(Scene::from_stored(&s.to_toml(), "x").unwrap(), s);
    let e = Scene::from_str(&file.replace("0.5", "-1"), "scene.toml", dir.path()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "scene.toml: particles.expected_area: must be > 0, got -1"
    );
}

#[test]
fn messages_print_extreme_numbers_in_exponent_form() {
    assert_eq!(Num(1e-300).to_string(), "1e-300");
    assert_eq!(Num(1.5e20).to_string(), "1.5e20");
    assert_eq!(Num(-1.0).to_string(), "-1");
    assert_eq!(Num(0.25).to_string(), "0.25");
    assert_eq!(Num(0.0).to_string(), "0");
    assert_eq!(Num(f64::NAN).to_string(), "NaN");
    let m = err_of(&BASE.replace("spacing = 0.5", "spacing = 1e-300"));
    assert_eq!(m, "scene.toml: particles.spacing: 1e-300 is too small for width = 2");
    let m = err_of(&BASE.replace("width = 2.0", "width = 1e-300"));
    assert!(m.len() < 200 && m.contains("1e-300"), "{m}");
}

#[test]
fn set_values_are_one_toml_value() {
    let t = "[steps]\ncount = 1\n";
    for bad in ["name=\"x\"\n[evil]\na=1", "name=\"a\", steps.count=1"] {
        let e = apply_overrides(t, "s.toml", &[bad.to_string()])
            .unwrap_err()
            .to_string();
        assert!(!e.contains('\n'), "{e}");
        assert!(
            e.starts_with("--set name=") && e.contains("the value of 'name' is not one TOML value"),
            "{e}"
        );
    }
    // A bare word is a string; TOML values are themselves.
    let out = apply_overrides(t, "s.toml", &["solver.transfer=project".into(), "steps.count=4".into()]).unwrap();
    let v: toml::Table = toml::from_str(&out).unwrap();
    assert_eq!(v["solver"]["transfer"].as_str(), Some("project"));
    assert_eq!(v["steps"]["count"].as_integer(), Some(4));
}

#[test]
fn a_csv_with_a_byte_order_mark_is_read() {
    let p = parse_csv("\u{feff}x,y\n0,0\n1,0\n0,1\n", "p.csv").unwrap();
    assert_eq!(p, vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
    let p = parse_csv("\u{feff}0,0\n1,0\n", "p.csv").unwrap();
    assert_eq!(p[0], [0.0, 0.0]);
}

#[test]
fn only_regular_files_are_read() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("d")).unwrap();
    let file = |f: &str| format!("[particles]\nshape = \"file\"\nfile = \"{f}\"\n[steps]\ncount = 1\n");
    let m = Scene::from_str(&file("d"), "scene.toml", dir.path())
        .unwrap_err()
        .to_string();
    assert!(
        m.starts_with("scene.toml: particles.file: not a regular file (a directory): "),
        "{m}"
    );
    let m = Scene::from_str(&file("/dev/null"), "scene.toml", dir.path())
        .unwrap_err()
        .to_string();
    assert_eq!(
        m,
        "scene.toml: particles.file: not a regular file (a device): /dev/null"
    );
    let m = Scene::from_str(&file("nope.csv"), "scene.toml", dir.path())
        .unwrap_err()
        .to_string();
    assert!(m.starts_with("scene.toml: particles.file: no such file: "), "{m}");
    assert_eq!(
        particles::regular_file(dir.path()),
        Err("not a regular file (a directory)".into())
    );
    let e = Scene::from_file(dir.path()).unwrap_err().to_string();
    assert!(
        e.ends_with("cannot read the scene file: not a regular file (a directory)"),
        "{e}"
    );
}

/// The area of the Delaunay triangles of `pts` (their convex hull) minus
/// those with every vertex in `hole` (a ring: its polygon), and minus the
/// hull triangles with two vertices on a side `x = side` (a hex lattice's
/// notches) when `notches`.
fn delaunay_area(pts: &[Point], hole: &dyn Fn(Point) -> bool, notch_sides: Option<[f64; 2]>) -> f64 {
    let t: DelaunayTriangulation<Point2<f64>> =
        DelaunayTriangulation::bulk_load(pts.iter().map(|p| Point2::new(p[0], p[1])).collect()).unwrap();
    let mut a = 0.0;
    for f in t.inner_faces() {
        let v = f.vertices().map(|v| [v.position().x, v.position().y]);
        if v.iter().all(|&q| hole(q)) {
            continue;
        }
        if let Some(sides) = notch_sides {
            if sides
                .iter()
                .any(|&s| v.iter().filter(|q| (q[0] - s).abs() < 1e-9).count() >= 2)
            {
                continue;
            }
        }
        a += ((v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0])).abs() / 2.0;
    }
    a
}

/// The intended area of each generated shape is that of the polygon through
/// its boundary particles: against the Delaunay triangulation of the
/// generated set (the hull, less the hole's ring polygon, less a hex
/// lattice's zigzag notches for the lower bound).
#[test]
fn outline_area_of_each_shape_matches_its_particles() {
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs();
    let rect = |extra: &str| {
        parse(&format!(
            "[particles]\nshape = \"rectangle\"\nwidth = 4.0\nheight = 3.0\nspacing = 0.5\n{extra}[steps]\ncount = 1\n"
        ))
        .unwrap()
    };
    let no_hole = |_: Point| false;
    let s = rect("");
    let pts = generate(&s.particles, Path::new(".")).unwrap().points;
    assert_eq!(outline_area(&s.particles), Some((12.0, 12.0)));
    assert!(close(delaunay_area(&pts, &no_hole, None), 12.0));
    // Hex: an odd top row (3 / (0.5 sqrt3/2) -> 6 rows, and 2.5: 5 rows).
    for h in ["3.0", "2.5"] {
        let mut s = rect("lattice = \"hex\"\n");
        s.particles.height = Some(h.parse().unwrap());
        let pts = generate(&s.particles, Path::new(".")).unwrap().points;
        let (lo, hi) = outline_area(&s.particles).unwrap();
        assert!(lo < hi, "{lo} {hi}");
        assert!(close(delaunay_area(&pts, &no_hole, None), hi), "hull {h}");
        assert!(close(delaunay_area(&pts, &no_hole, Some([0.0, 4.0])), lo), "zigzag {h}");
    }
    let plate = parse(
        "[particles]\nshape = \"plate_with_hole\"\nwidth = 10.0\nheight = 20.0\nhole_radius = 2.5\nspacing = 0.5\n[steps]\ncount = 1\n",
    )
    .unwrap();
    let pts = generate(&plate.particles, Path::new(".")).unwrap().points;
    let on_ring = |q: Point| ((q[0] - 5.0).hypot(q[1] - 10.0) - 2.5).abs() < 1e-9;
    let (lo, hi) = outline_area(&plate.particles).unwrap();
    assert_eq!(lo, hi);
    assert!(close(delaunay_area(&pts, &on_ring, None), lo));
    assert!(close(lo, 200.0 - particles::ring_area(2.5, ring_count(2.5, 0.5))));
    let ann = parse(
        "[particles]\nshape = \"annulus\"\ninner_radius = 1.0\nouter_radius = 3.0\nspacing = 0.5\n[steps]\ncount = 1\n",
    )
    .unwrap();
    let pts = generate(&ann.particles, Path::new(".")).unwrap().points;
    let inner = |q: Point| (q[0].hypot(q[1]) - 1.0).abs() < 1e-9;
    let (lo, _) = outline_area(&ann.particles).unwrap();
    assert!(close(delaunay_area(&pts, &inner, None), lo));
    let tri = parse("[particles]\nshape = \"triangle\"\nspacing = 0.25\n[steps]\ncount = 1\n").unwrap();
    assert_eq!(outline_area(&tri.particles), Some((0.5, 0.5)));
    assert_eq!(tri.particles.shape, Shape::Triangle);
}

/// `bc[i].name` (issue 15): optional, a simple identifier (the prefix of the
/// entry's columns in `pfem results`), unique; kept in the stored scene, and
/// a scene without names stores exactly what it stored before.
#[test]
fn bc_names_are_simple_unique_identifiers() {
    let bc = |name: &str| format!("[[bc]]\n{name}on = \"bottom\"\nfix = [\"uy\"]\n");
    let two = |a: &str, b: &str| format!("{BASE}{}{}", bc(a), bc(b));
    for good in ["top", "_x", "Top_2", "a-b", "bc0"] {
        let s = parse(&format!("{BASE}{}", bc(&format!("name = \"{good}\"\n")))).unwrap();
        assert_eq!(s.bc[0].name.as_deref(), Some(good));
        assert_eq!(s.bc[0].label(0), good);
        let back = Scene::from_stored(&s.to_toml(), "stored").unwrap();
        assert_eq!(back, s);
        assert!(s.to_toml().contains(&format!("name = \"{good}\"")));
    }
    let unnamed = parse(&format!("{BASE}{}", bc(""))).unwrap();
    assert_eq!(unnamed.bc[0].label(0), "bc0");
    assert!(!unnamed.to_toml().split("[[bc]]").nth(1).unwrap().contains("name"));
    let cases: [(String, &str); 8] = [
        (two("name = \"\"\n", ""), "scene.toml: bc[0].name: must not be empty"),
        (
            two("name = \"top.y\"\n", ""),
            "scene.toml: bc[0].name: \"top.y\" is not a simple name: a letter or '_', then letters, digits, '_' or '-' (no '.'",
        ),
        (two("name = \"2nd\"\n", ""), "scene.toml: bc[0].name: \"2nd\" is not a simple name"),
        (two("name = \"a b\"\n", ""), "scene.toml: bc[0].name: \"a b\" is not a simple name"),
        (two("name = \"t\\u00e9\"\n", ""), "scene.toml: bc[0].name: \"té\" is not a simple name"),
        (two("name = \"tool\"\n", ""), "scene.toml: bc[0].name: \"tool\" is reserved"),
        (
            two("name = \"top\"\n", "name = \"top\"\n"),
            "scene.toml: bc[1].name: \"top\" is already the name of bc[0]",
        ),
        (
            two("", "name = \"bc0\"\n"),
            "scene.toml: bc[1].name: \"bc0\" is the column prefix of the unnamed bc[0]",
        ),
    ];
    for (text, want) in cases {
        let m = err_of(&text);
        assert!(m.starts_with(want), "{m}\nwanted: {want}");
    }
    // A name that is its own default prefix, or another entry's default
    // prefix when that entry is named too, is fine.
    parse(&two("name = \"bc0\"\n", "name = \"bc1\"\n")).unwrap();
    parse(&two("name = \"bc1\"\n", "name = \"bc0\"\n")).unwrap();
    // A name that is not a string: the key is named.
    assert!(err_of(&two("name = 3\n", "")).contains("bc"), "names the key");
}
