//! `[material] model = "j2"` and its keys, `[solver] element` (issue 16,
//! docs/method.md §12): defaults, the rules with messages naming the key,
//! did-you-mean for a misspelt key or value, J2 keys refused with
//! neo-Hooke, and a neo-Hooke scene that stores exactly what it stored
//! before the keys existed.

use std::path::Path;

use pfem::scene::{ElementChoice, LineSearch, MaterialModel, OrderingChoice, Scene, SceneError};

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

fn j2(keys: &str) -> String {
    format!("{BASE}[material]\nmodel = \"j2\"\nmu = 80000.0\nlambda = 120000.0\n{keys}")
}

#[test]
fn j2_defaults_resolve_as_documented() {
    let s = parse(&j2("yield_stress = 250.0\n")).unwrap();
    assert_eq!(s.material.model, MaterialModel::J2);
    assert_eq!(s.material.j2_parameters(), Some([250.0, 0.0, 250.0, 0.0]));
    let s = parse(&j2(
        "yield_stress = 250.0\nhardening = 100.0\nsaturation_stress = 400.0\nsaturation_exponent = 16.5\n",
    ))
    .unwrap();
    assert_eq!(s.material.j2_parameters(), Some([250.0, 100.0, 400.0, 16.5]));
    // The stored scene reads back the same (what a state file holds).
    let back = Scene::from_stored(&s.to_toml(), "stored").unwrap();
    assert_eq!(back, s);
    assert!(s.to_toml().contains("model = \"j2\""), "{}", s.to_toml());
    // Neo-Hooke has no J2 parameters.
    assert_eq!(parse(BASE).unwrap().material.j2_parameters(), None);
}

#[test]
fn j2_rules_name_the_key() {
    assert_eq!(
        err_of(&j2("")),
        "scene.toml: material.yield_stress: missing (required for material.model = \"j2\"; the initial yield stress, MPa)"
    );
    assert_eq!(
        err_of(&j2("yield_stress = 0.0\n")),
        "scene.toml: material.yield_stress: must be > 0, got 0"
    );
    assert_eq!(
        err_of(&j2("yield_stress = -5.0\n")),
        "scene.toml: material.yield_stress: must be > 0, got -5"
    );
    assert!(err_of(&j2("yield_stress = nan\n")).contains("material.yield_stress: must be a finite number"));
    assert_eq!(
        err_of(&j2("yield_stress = 250.0\nhardening = -1.0\n")),
        "scene.toml: material.hardening: must be >= 0 (no softening), got -1"
    );
    assert_eq!(
        err_of(&j2("yield_stress = 250.0\nsaturation_stress = 200.0\n")),
        "scene.toml: material.saturation_stress: must be >= material.yield_stress = 250 (no softening), got 200"
    );
    assert_eq!(
        err_of(&j2("yield_stress = 250.0\nsaturation_exponent = -2.0\n")),
        "scene.toml: material.saturation_exponent: must be >= 0, got -2"
    );
    assert!(
        err_of(&j2("yield_stress = 250.0\nhardening = inf\n")).contains("material.hardening: must be a finite number")
    );
    // saturation_stress = yield_stress is allowed (no saturation term).
    parse(&j2(
        "yield_stress = 250.0\nsaturation_stress = 250.0\nsaturation_exponent = 3.0\n",
    ))
    .unwrap();
    // The rule of lambda holds for J2 too.
    assert!(err_of(&format!(
        "{BASE}[material]\nmodel = \"j2\"\nlambda = -1.0\nyield_stress = 1.0\n"
    ))
    .contains("material.lambda: must be >= 0"));
}

#[test]
fn j2_keys_are_refused_with_neo_hooke() {
    for key in ["yield_stress", "hardening", "saturation_stress", "saturation_exponent"] {
        for model in ["", "model = \"neo-hooke\"\n"] {
            assert_eq!(
                err_of(&format!("{BASE}[material]\n{model}{key} = 1.0\n")),
                format!(
                    "scene.toml: material.{key}: is a key of the J2 model: set material.model = \"j2\" (the model \"neo-hooke\" has no yield stress)"
                )
            );
        }
    }
}

#[test]
fn misspelt_keys_and_values_get_suggestions() {
    let m = err_of(&j2("yield_stres = 250.0\n"));
    assert!(
        m.contains("material.yield_stres") && m.contains("did you mean 'yield_stress'?"),
        "{m}"
    );
    let m = err_of(&j2("yield_stress = 250.0\nhardenning = 1.0\n"));
    assert!(m.contains("did you mean 'hardening'?"), "{m}");
    let m = err_of(&format!("{BASE}[material]\nmodel = \"j3\"\n"));
    assert!(m.contains("material.model") && m.contains("j2"), "{m}");
    let m = err_of(&format!("{BASE}[solver]\nelement = \"f-bar\"\n"));
    assert!(m.contains("solver.element") && m.contains("fbar"), "{m}");
    let m = err_of(&format!("{BASE}[solver]\nelemnt = \"fbar\"\n"));
    assert!(m.contains("did you mean 'element'?"), "{m}");
}

#[test]
fn element_choice_defaults_to_linear_and_is_stored_only_when_fbar() {
    let s = parse(BASE).unwrap();
    assert_eq!(s.solver.element, ElementChoice::Linear);
    assert!(!s.to_toml().contains("element"), "{}", s.to_toml());
    let s = parse(&format!("{BASE}[solver]\nelement = \"fbar\"\n")).unwrap();
    assert_eq!(s.solver.element, ElementChoice::Fbar);
    assert!(s.to_toml().contains("element = \"fbar\""), "{}", s.to_toml());
    assert_eq!(Scene::from_stored(&s.to_toml(), "stored").unwrap(), s);
    let s = parse(&format!("{BASE}[solver]\nelement = \"linear\"\n")).unwrap();
    assert_eq!(s, parse(BASE).unwrap());
}

/// The stored scene of a neo-Hooke scene (hashed into every state file) is
/// the text it was before the J2 and element keys: none of them appears.
#[test]
fn neo_hooke_scene_stores_no_new_key() {
    let s = parse(BASE).unwrap();
    let t = s.to_toml();
    for key in ["yield_stress", "hardening", "saturation", "element"] {
        assert!(!t.contains(key), "{key} in\n{t}");
    }
    assert!(t.contains("model = \"neo-hooke\""), "{t}");
}

/// `solver.line_search`: `residual` by default and then not stored (every
/// scene's stored text, and so its hashes, as before the key), `energy`
/// stored; anything else refused with the key and the choices.
#[test]
fn line_search_defaults_to_residual_and_is_stored_only_when_energy() {
    let s = parse(BASE).unwrap();
    assert_eq!(s.solver.line_search, LineSearch::Residual);
    assert!(!s.to_toml().contains("line_search"), "{}", s.to_toml());
    let s = parse(&format!("{BASE}[solver]\nline_search = \"energy\"\n")).unwrap();
    assert_eq!(s.solver.line_search, LineSearch::Energy);
    assert!(s.to_toml().contains("line_search = \"energy\""), "{}", s.to_toml());
    assert_eq!(parse(&s.to_toml()).unwrap(), s);
    let m = err_of(&format!("{BASE}[solver]\nline_search = \"armijo\"\n"));
    assert!(
        m.contains("solver.line_search") && m.contains("residual") && m.contains("energy"),
        "{m}"
    );
}

/// `solver.ordering`: `amd` by default and then not stored, `nd`,
/// `node-amd` and `metis` stored; anything else refused with the key and the choices.
#[test]
fn ordering_defaults_to_amd_and_is_stored_only_when_another() {
    let s = parse(BASE).unwrap();
    assert_eq!(s.solver.ordering, OrderingChoice::Amd);
    assert!(!s.to_toml().contains("ordering"), "{}", s.to_toml());
    for (name, o) in [
        ("nd", OrderingChoice::Nd),
        ("node-amd", OrderingChoice::NodeAmd),
        ("metis", OrderingChoice::Metis),
    ] {
        let s = parse(&format!("{BASE}[solver]\nordering = \"{name}\"\n")).unwrap();
        assert_eq!(s.solver.ordering, o);
        assert!(
            s.to_toml().contains(&format!("ordering = \"{name}\"")),
            "{}",
            s.to_toml()
        );
        assert_eq!(parse(&s.to_toml()).unwrap(), s);
    }
    let m = err_of(&format!("{BASE}[solver]\nordering = \"scotch\"\n"));
    assert!(
        m.contains("solver.ordering") && m.contains("amd") && m.contains("metis"),
        "{m}"
    );
}
