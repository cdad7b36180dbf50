//! Scene files: the examples parse, round trips, and errors name the key.

use std::path::{Path, PathBuf};

use pfem::scene::*;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn example_paths() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("pipelines"))
        .unwrap()
        .map(|e| e.unwrap().path().join("scene.toml"))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v.push(root().join("docs/scene-reference.toml"));
    v
}

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::from_str(text, "scene.toml", Path::new("."))
}

const BASE: &str = r#"name = "t"
[particles]
shape = "rectangle"
width = 2.0
height = 1.0
spacing = 0.5
[steps]
count = 3
"#;

#[test]
fn every_example_scene_parses_and_round_trips() {
    let paths = example_paths();
    for required in ["single-triangle", "uniaxial-tension", "simple-shear", "punched-strip"] {
        assert!(
            paths.iter().any(|p| p.to_string_lossy().contains(required)),
            "missing example {required}"
        );
    }
    for p in &paths {
        let s = Scene::from_file(p).unwrap_or_else(|e| panic!("{e}"));
        let text = s.to_toml();
        let back = Scene::from_str(&text, "resolved.toml", p.parent().unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}\n{text}", p.display()));
        assert_eq!(s, back, "{}", p.display());
        // Serialising again gives the same bytes.
        assert_eq!(text, back.to_toml());
    }
}

#[test]
fn example_scenes_have_the_documented_values() {
    let st = Scene::from_file(root().join("pipelines/single-triangle/scene.toml")).unwrap();
    assert_eq!(st.particles.shape, Shape::Triangle);
    let v = st
        .particles
        .vertices
        .expect("the resolved triangle scene has its vertices");
    // Top node pulled to a stretch beyond 2 alpha.
    let uy = st
        .bc
        .iter()
        .find_map(|b| b.displace.as_ref().and_then(|d| d.uy))
        .unwrap();
    let h = v[2][1] - v[0][1];
    assert!((h + uy) / h > 2.0 * st.alpha_shape.alpha);

    let ut = Scene::from_file(root().join("pipelines/uniaxial-tension/scene.toml")).unwrap();
    let uy = ut
        .bc
        .iter()
        .find_map(|b| b.displace.as_ref().and_then(|d| d.uy))
        .unwrap();
    let l_over_l = (ut.particles.height.unwrap() + uy) / ut.particles.height.unwrap();
    // 1.0 -> 2.55 in 40 steps: no step lands exactly on 2 alpha = 1.8, 2.0, 2.2 (the sweep).
    assert!((l_over_l - 2.55).abs() < 1e-12);
    assert_eq!(ut.steps.count, 40);
    for alpha in [0.9, 1.0, 1.1] {
        let k = (2.0 * alpha - 1.0) / ((l_over_l - 1.0) / 40.0);
        assert!(
            (k - k.round()).abs() > 1e-6,
            "a step lands on 2 alpha = {}",
            2.0 * alpha
        );
    }

    let ss = Scene::from_file(root().join("pipelines/simple-shear/scene.toml")).unwrap();
    let a = ss.bc.iter().find_map(|b| b.affine).unwrap();
    assert!((1.0 + a[0][1] - 2.2).abs() < 1e-12, "l/L = 1 + tan gamma");

    let ps = Scene::from_file(root().join("pipelines/punched-strip/scene.toml")).unwrap();
    assert_eq!(ps.name, "punched-strip");
    assert_eq!(ps.particles.hole_radius, Some(2.5));
    assert_eq!(ps.particles.spacing, Some(0.25));
}

#[test]
fn name_defaults_to_folder_of_scene_toml() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("my-run");
    std::fs::create_dir(&sub).unwrap();
    let text = BASE.replace("name = \"t\"\n", "");
    std::fs::write(sub.join("scene.toml"), &text).unwrap();
    std::fs::write(sub.join("other.toml"), &text).unwrap();
    assert_eq!(Scene::from_file(sub.join("scene.toml")).unwrap().name, "my-run");
    assert_eq!(Scene::from_file(sub.join("other.toml")).unwrap().name, "other");
}

#[test]
fn defaults_fill_a_minimal_scene() {
    let s = parse(BASE).unwrap();
    assert_eq!(s.material.mu, 925.0);
    assert_eq!(s.material.lambda, 2160.0);
    assert_eq!(s.material.model, MaterialModel::NeoHooke);
    assert_eq!(
        s.alpha_shape,
        AlphaShapeSpec {
            alpha: 1.0,
            h_min: HMinMode::Reference,
            method: AlphaMethod::Delaunay
        }
    );
    assert_eq!(s.loads.body_force, [0.0, 0.0]);
    assert_eq!(s.output.fields, OutputField::ALL.to_vec());
    assert_eq!(s.solver.transfer, Transfer::Carry);
    assert_eq!(s.particles.origin, [0.0, 0.0]);
    assert_eq!(s.particles.lattice, Some(Lattice::Square));
    assert!(s.tool.is_none() && s.bc.is_empty());
    // An affine bc gets about = [0, 0] resolved.
    let s = parse(&format!("{BASE}[[bc]]\non = \"left\"\naffine = [[1, 0.5], [0, 1]]\n")).unwrap();
    assert_eq!(s.bc[0].about, Some([0.0, 0.0]));
    assert_eq!(
        s.bc[0].action(),
        BcAction::Affine {
            a: [[1.0, 0.5], [0.0, 1.0]],
            about: [0.0, 0.0]
        }
    );
}

#[test]
fn round_trip_of_a_scene_with_every_feature() {
    let text = format!(
        "{BASE}[loads]\nbody_force = [0.5, -9.81e-6]\n[output]\nfields = [\"stress\"]\n[solver]\ntol = 1e-8\nmax_iter = 7\nmax_cuts = 3\ntransfer = \"carry\"\n\
[tool]\npolygon = [[0,0],[1,0],[1,1],[0,1]]\ntranslate = [0.1, -3]\nrotate_deg = 15\nabout = [0.5, 0.5]\npenalty = 1e6\n\
[[bc]]\non = {{ ids = [3, 1, 2] }}\nfix = [\"ux\", \"uy\"]\n[[bc]]\non = {{ box = [0, 0, 0.5, 0.5] }}\ndisplace = {{ ux = 0.1 }}\n\
[[bc]]\non = \"all\"\naffine = [[1.1, 0.2], [0.3, 0.9]]\nabout = [1, 0.5]\n"
    );
    let s = parse(&text).unwrap();
    assert_eq!(s.bc[0].on, Selector::Ids(vec![3, 1, 2]));
    assert_eq!(s.tool.as_ref().unwrap().penalty, Some(1e6));
    let back = parse(&s.to_toml()).unwrap();
    assert_eq!(s, back);
}

/// (replacement applied to BASE or appended text, expected full message)
fn err_of(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => {
            let m = e.to_string();
            assert!(!m.contains('\n'), "message is not one line: {m}");
            assert!(m.starts_with("scene.toml: "), "{m}");
            m
        }
    }
}

#[test]
fn misspelled_keys_are_named_with_a_suggestion() {
    let cases: Vec<(String, &str)> = vec![
        (
            BASE.replace("spacing = 0.5", "spacng = 0.5"),
            "scene.toml: unknown key 'particles.spacng' (did you mean 'spacing'?)",
        ),
        (
            BASE.replace("[steps]", "[step]"),
            "scene.toml: unknown key 'step' (did you mean 'steps'?)",
        ),
        (
            BASE.replace("name = \"t\"", "nmae = \"t\""),
            "scene.toml: unknown key 'nmae' (did you mean 'name'?)",
        ),
        (
            format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"uy\"]\n[[bc]]\non = \"top\"\nfixx = [\"ux\"]\n"),
            "scene.toml: unknown key 'bc[1].fixx' (did you mean 'fix'?)",
        ),
        (
            format!("{BASE}[[bc]]\non = {{ bx = [0,0,1,1] }}\nfix = [\"ux\"]\n"),
            "scene.toml: unknown key 'bc[0].on.bx' (did you mean 'box'?)",
        ),
        (
            format!("{BASE}[[bc]]\non = \"top\"\ndisplace = {{ uz = 1.0 }}\n"),
            "scene.toml: unknown key 'bc[0].displace.uz' (did you mean 'ux'?)",
        ),
        (
            format!("{BASE}[material]\nlamda = 1.0\n"),
            "scene.toml: unknown key 'material.lamda' (did you mean 'lambda'?)",
        ),
        (
            format!("{BASE}[alpha_shape]\nalfa = 1.0\n"),
            "scene.toml: unknown key 'alpha_shape.alfa' (did you mean 'alpha'?)",
        ),
        (
            format!("{BASE}[solver]\nmax_iters = 3\n"),
            "scene.toml: unknown key 'solver.max_iters' (did you mean 'max_iter'?)",
        ),
        (
            format!("{BASE}[tool]\npolygon = [[0,0],[1,0],[0,1]]\nrotate = 3\n"),
            "scene.toml: unknown key 'tool.rotate' (did you mean 'rotate_deg'?)",
        ),
    ];
    for (text, want) in cases {
        assert_eq!(err_of(&text), want);
    }
    // No close match: the allowed keys are listed.
    let m = err_of(&BASE.replace("count = 3", "count = 3\nqqqqqqq = 1"));
    assert_eq!(
        m,
        "scene.toml: unknown key 'steps.qqqqqqq' (expected one of: count, dt, duration)"
    );
}

#[test]
fn unknown_values_are_named_with_a_suggestion() {
    let cases: Vec<(String, &str)> = vec![
        (
            BASE.replace("\"rectangle\"", "\"rectangel\""),
            "scene.toml: particles.shape: unknown value 'rectangel' (did you mean 'rectangle'?)",
        ),
        (
            format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"uy\"]\n[[bc]]\non = \"topp\"\nfix = [\"ux\"]\n"),
            "scene.toml: bc[1].on: unknown value 'topp' (did you mean 'top'?)",
        ),
        (
            format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"uz\"]\n"),
            "scene.toml: bc[0].fix[0]: unknown value 'uz' (did you mean 'ux'?)",
        ),
        (
            format!("{BASE}[solver]\ntransfer = \"cary\"\n"),
            "scene.toml: solver.transfer: unknown value 'cary' (did you mean 'carry'?)",
        ),
        (
            format!("{BASE}[output]\nfields = [\"stress\", \"eig_c\"]\n"),
            "scene.toml: output.fields[1]: unknown value 'eig_c' (did you mean 'eig_C'?)",
        ),
        (
            format!("{BASE}[alpha_shape]\nh_min = \"initial\"\n"),
            "scene.toml: alpha_shape.h_min: unknown value 'initial' (expected one of: reference, current)",
        ),
    ];
    for (text, want) in cases {
        assert_eq!(err_of(&text), want);
    }
}

#[test]
fn wrong_types_and_missing_keys_name_the_key() {
    assert_eq!(
        err_of(&BASE.replace("spacing = 0.5", "spacing = \"a\"")),
        "scene.toml: particles.spacing: invalid type: string \"a\", expected a number"
    );
    assert!(err_of(&BASE.replace("count = 3", "count = 2.5")).starts_with("scene.toml: steps.count: invalid type"));
    assert!(err_of(&BASE.replace("count = 3", "count = -3")).starts_with("scene.toml: steps.count: invalid value"));
    assert_eq!(
        err_of(&BASE.replace("count = 3", "")),
        "scene.toml: steps.count: missing (this key is required)"
    );
    assert_eq!(
        err_of(&BASE.replace("[steps]\ncount = 3\n", "")),
        "scene.toml: steps: missing (this key is required)"
    );
    assert_eq!(
        err_of(&BASE.replace("shape = \"rectangle\"\n", "")),
        "scene.toml: particles.shape: missing (this key is required)"
    );
    assert_eq!(
        err_of(&BASE.replace("height = 1.0\n", "")),
        "scene.toml: particles.height: missing (required for shape = \"rectangle\")"
    );
    assert!(err_of(&format!("{BASE}[loads]\nbody_force = [1.0]\n"))
        .starts_with("scene.toml: loads.body_force: invalid length 1"));
    let m = err_of("[particles\nshape = 1\n");
    assert!(m.starts_with("scene.toml: line 1, column 11: TOML syntax error"), "{m}");
}

#[test]
fn out_of_range_values_name_the_key() {
    let cases: Vec<(String, &str)> = vec![
        (BASE.replace("spacing = 0.5", "spacing = -1"), "scene.toml: particles.spacing: must be > 0, got -1"),
        (BASE.replace("spacing = 0.5", "spacing = nan"), "scene.toml: particles.spacing: must be a finite number, got NaN"),
        (BASE.replace("width = 2.0", "width = 0.0"), "scene.toml: particles.width: must be > 0, got 0"),
        (format!("{BASE}[alpha_shape]\nalpha = 0\n"), "scene.toml: alpha_shape.alpha: must be > 0, got 0"),
        (format!("{BASE}[material]\nmu = -5\n"), "scene.toml: material.mu: must be > 0, got -5"),
        (format!("{BASE}[material]\nlambda = -925\n"), "scene.toml: material.lambda: must be >= 0 (for lambda < 0 the volumetric energy lambda/4 (J^2 - 1) has no lower bound), got -925"),
        (format!("{BASE}[material]\nlambda = -1\n"), "scene.toml: material.lambda: must be >= 0 (for lambda < 0 the volumetric energy lambda/4 (J^2 - 1) has no lower bound), got -1"),
        (BASE.replace("count = 3", "count = 0"), "scene.toml: steps.count: must be >= 1, got 0"),
        (format!("{BASE}[solver]\ntol = 2\n"), "scene.toml: solver.tol: must be < 1, got 2"),
        (format!("{BASE}[solver]\nmax_iter = 0\n"), "scene.toml: solver.max_iter: must be >= 1, got 0"),
        (format!("{BASE}[output]\nfields = [\"stress\", \"stress\"]\n"), "scene.toml: output.fields[1]: listed twice"),
        (format!("{BASE}[[bc]]\non = \"bottom\"\n"), "scene.toml: bc[0]: needs exactly one of fix, displace, affine (none given)"),
        (format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"ux\"]\ndisplace = {{ uy = 1 }}\n"), "scene.toml: bc[0]: needs exactly one of fix, displace, affine (got fix and displace)"),
        (format!("{BASE}[[bc]]\non = \"bottom\"\nfix = []\n"), "scene.toml: bc[0].fix: must list at least one of \"ux\", \"uy\""),
        (format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"ux\", \"ux\"]\n"), "scene.toml: bc[0].fix: lists a component twice"),
        (format!("{BASE}[[bc]]\non = \"bottom\"\ndisplace = {{}}\n"), "scene.toml: bc[0].displace: must give ux and/or uy"),
        (format!("{BASE}[[bc]]\non = \"bottom\"\nfix = [\"ux\"]\nabout = [0, 0]\n"), "scene.toml: bc[0].about: only used with affine"),
        (format!("{BASE}[[bc]]\non = \"left\"\naffine = [[-1, 0], [0, 1]]\n"), "scene.toml: bc[0].affine: det A must be > 0 (an orientation-preserving map), got -1"),
        (format!("{BASE}[[bc]]\non = {{ box = [1, 0, 0, 1] }}\nfix = [\"ux\"]\n"), "scene.toml: bc[0].on.box: must be [xmin, ymin, xmax, ymax] with xmin <= xmax and ymin <= ymax, got [1, 0, 0, 1]"),
        (format!("{BASE}[[bc]]\non = {{ ids = [1, 1] }}\nfix = [\"ux\"]\n"), "scene.toml: bc[0].on.ids: lists particle 1 twice"),
        (format!("{BASE}[[bc]]\non = \"hole\"\nfix = [\"ux\"]\n"), "scene.toml: bc[0].on: set \"hole\" does not exist for shape = \"rectangle\" (only plate_with_hole has a hole)"),
        (format!("{BASE}[tool]\npolygon = [[0,0],[1,0]]\n"), "scene.toml: tool.polygon: needs >= 3 vertices, got 2"),
        (format!("{BASE}[tool]\npolygon = [[0,0],[0,1],[1,0]]\n"), "scene.toml: tool.polygon: must be counter-clockwise (it is clockwise: reverse the vertex order)"),
        (format!("{BASE}[tool]\npolygon = [[0,0],[1,1],[1,0],[0,1]]\n"), "scene.toml: tool.polygon: is not simple: edge 0 (vertex 0 to 1) meets edge 2"),
        (format!("{BASE}[tool]\npolygon = [[0,0],[1,0],[0,1]]\npenalty = 0\n"), "scene.toml: tool.penalty: must be > 0, got 0"),
        (BASE.replace("spacing = 0.5", "spacing = 0.5\nhole_radius = 0.2"), "scene.toml: particles.hole_radius: not used by shape = \"rectangle\" (remove it; this shape takes: width, height, spacing, lattice)"),
    ];
    for (text, want) in cases {
        assert_eq!(err_of(&text), want);
    }
}

#[test]
fn particle_count_is_capped() {
    let m = err_of(&BASE.replace("spacing = 0.5", "spacing = 1e-4"));
    assert_eq!(m, "scene.toml: particles.spacing: too small: it would make about 200030001 particles, more than the limit 50000000");
    // Just under the cap is accepted (not generated here).
    assert!(parse(&BASE.replace("spacing = 0.5", "spacing = 5e-4")).is_ok());
}

#[test]
fn spacing_must_divide_the_extents() {
    let m = err_of(&BASE.replace("spacing = 0.5", "spacing = 0.3"));
    assert!(
        m.starts_with("scene.toml: particles.spacing: width/spacing = 2/0.3 = 6.666667 is not a whole number"),
        "{m}"
    );
    assert!(
        m.contains("use spacing = 0.3333333333 (6 cells) or 0.2857142857 (7 cells)"),
        "{m}"
    );
    // The suggested spacing is accepted.
    let ok = BASE
        .replace("height = 1.0", "height = 2.0")
        .replace("spacing = 0.5", "spacing = 0.3333333333");
    assert!(parse(&ok).is_ok());
    // Hex needs only the width divisible.
    let hex = BASE
        .replace("height = 1.0", "height = 1.37")
        .replace("spacing = 0.5", "spacing = 0.5\nlattice = \"hex\"");
    assert!(parse(&hex).is_ok());
}

#[test]
fn shape_specific_rules() {
    let plate = "name = \"p\"\n[particles]\nshape = \"plate_with_hole\"\nwidth = 10.0\nheight = 20.0\nhole_radius = 2.5\nspacing = 0.25\n[steps]\ncount = 1\n";
    assert!(parse(plate).is_ok());
    assert_eq!(
        err_of(&plate.replace("2.5", "5.0")),
        "scene.toml: particles.hole_radius: must be < min(width, height)/2 = 5, got 5"
    );
    assert!(err_of(&plate.replace("2.5", "4.9")).starts_with("scene.toml: particles.hole_radius: leaves a ligament of"));
    assert!(err_of(&plate.replace("2.5", "0.1")).starts_with("scene.toml: particles.hole_radius: must be >= spacing"));
    assert_eq!(
        err_of(&plate.replace("hole_radius = 2.5\n", "")),
        "scene.toml: particles.hole_radius: missing (required for shape = \"plate_with_hole\")"
    );

    let ann = "[particles]\nshape = \"annulus\"\ninner_radius = 5.0\nouter_radius = 10.0\nspacing = 0.25\n[steps]\ncount = 1\n";
    let s = parse(ann).unwrap();
    assert_eq!(s.particles.lattice, None);
    assert_eq!(
        err_of(&ann.replace("inner_radius = 5.0", "inner_radius = 12.0")),
        "scene.toml: particles.inner_radius: must be < outer_radius (10), got 12"
    );
    assert!(err_of(&ann.replace("spacing = 0.25", "spacing = 0.3"))
        .starts_with("scene.toml: particles.spacing: (outer_radius - inner_radius)/spacing"));
    assert!(err_of(&format!("{ann}[[bc]]\non = \"hole\"\nfix = [\"ux\"]\n"))
        .starts_with("scene.toml: bc[0].on: set \"hole\" does not exist"));
    assert!(parse(&format!("{ann}[[bc]]\non = \"inner\"\nfix = [\"ux\", \"uy\"]\n")).is_ok());
    assert_eq!(
        err_of(&ann.replace("spacing = 0.25", "spacing = 0.25\nlattice = \"hex\"")),
        "scene.toml: particles.lattice: not used by shape = \"annulus\" (remove it; this shape takes: inner_radius, outer_radius, spacing)"
    );

    let tri = "[particles]\nshape = \"triangle\"\n[steps]\ncount = 1\n";
    assert_eq!(parse(tri).unwrap().particles.vertices, Some(DEFAULT_TRIANGLE));
    assert_eq!(
        err_of(&tri.replace("\"triangle\"", "\"triangle\"\nvertices = [[0,0],[1,1],[2,2]]")),
        "scene.toml: particles.vertices: are collinear (zero area)"
    );
    assert_eq!(
        err_of(&tri.replace("\"triangle\"", "\"triangle\"\nwidth = 1"))
            .split(" (")
            .next()
            .unwrap(),
        "scene.toml: particles.width: not used by shape = \"triangle\""
    );

    let file = "[particles]\nshape = \"file\"\nfile = \"pts.csv\"\n[steps]\ncount = 1\n";
    let dir = tempfile::tempdir().unwrap();
    let m = Scene::from_str(file, "scene.toml", dir.path()).unwrap_err().to_string();
    assert!(m.starts_with("scene.toml: particles.file: no such file: "), "{m}");
    // A stored scene is not checked against the file system.
    let stored = Scene::from_stored(file, "state.h5:/scene").unwrap();
    assert_eq!(stored.particles.file.as_deref(), Some("pts.csv"));
    std::fs::write(dir.path().join("pts.csv"), "0,0\n1,0\n0,1\n").unwrap();
    let s = Scene::from_str(file, "scene.toml", dir.path()).unwrap();
    assert_eq!(Scene::from_stored(&s.to_toml(), "state.h5:/scene").unwrap(), s);
    // Range errors still apply to stored scenes.
    let e = Scene::from_stored(&s.to_toml().replace("count = 1", "count = 0"), "state.h5:/scene").unwrap_err();
    assert_eq!(e.to_string(), "state.h5:/scene: steps.count: must be >= 1, got 0");
}

#[test]
fn error_key_accessor() {
    let e = parse(&BASE.replace("spacing = 0.5", "spacing = -1")).unwrap_err();
    assert_eq!(e.key(), Some("particles.spacing"));
    let e = parse(&BASE.replace("spacing = 0.5", "spacng = 0.5")).unwrap_err();
    assert_eq!(e.key(), Some("particles.spacng"));
    let e = Scene::from_file("/nonexistent/scene.toml").unwrap_err();
    assert!(matches!(e, SceneError::Io { .. }));
    assert!(e
        .to_string()
        .starts_with("/nonexistent/scene.toml: cannot read the scene file"));
}

mod prop {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]
        /// Any valid scene survives Scene -> TOML -> Scene bit for bit (floats included).
        #[test]
        fn round_trip_random_scenes(
            nx in 1usize..50, ny in 1usize..50, s in 1e-3f64..10.0,
            ox in -1e3f64..1e3, oy in -1e3f64..1e3,
            mu in 1e-3f64..1e5, lam in 0.0f64..1e3, alpha in 1e-3f64..10.0,
            count in 1u32..1000, uy in -1e3f64..1e3, a12 in -3.0f64..3.0,
            fx in -1.0f64..1.0, tol in 1e-14f64..0.5, hex in any::<bool>(), carry in any::<bool>(),
        ) {
            let text = format!(
                "name = \"r\"\n[particles]\nshape = \"rectangle\"\nwidth = {:?}\nheight = {:?}\nspacing = {s:?}\nlattice = \"{}\"\norigin = [{ox:?}, {oy:?}]\n\
                 [material]\nmu = {mu:?}\nlambda = {:?}\n[alpha_shape]\nalpha = {alpha:?}\n[steps]\ncount = {count}\n[loads]\nbody_force = [{fx:?}, 0.0]\n\
                 [solver]\ntol = {tol:?}\ntransfer = \"{}\"\n[[bc]]\non = \"top\"\ndisplace = {{ uy = {uy:?} }}\n[[bc]]\non = \"left\"\naffine = [[1.0, {a12:?}], [0.0, 1.0]]\nabout = [{ox:?}, {oy:?}]\n",
                nx as f64 * s, (ny as f64 * s).max(s), if hex { "hex" } else { "square" }, lam * mu, if carry { "carry" } else { "project" },
            );
            let scene = match parse(&text) {
                Ok(sc) => sc,
                // nx*s may be off the whole-number test by rounding only for huge n: not here.
                Err(e) => return Err(TestCaseError::fail(format!("{e}\n{text}"))),
            };
            let back = parse(&scene.to_toml()).unwrap();
            prop_assert_eq!(&scene, &back);
            prop_assert_eq!(scene.material.mu.to_bits(), mu.to_bits());
        }
    }
}
