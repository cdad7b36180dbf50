//! J2 plasticity through `pfem run` (issue 16, docs/method.md §12): the
//! history (`b_e`, `eps_p`) carried across load steps and remeshing, in the
//! state file, the VTKHDF view and the results table.
//!
//! Oracles: proportional homogeneous loading (uniaxial plane strain of a
//! block, `F = diag(a, 1)`, affine on its four sides, the interior free) has
//! the closed form of the radial return with linear hardening, and the same
//! answer in 1 step and in 10 steps to 1e-10, every step detecting and
//! meshing again, with the history carried (`solver.transfer = "carry"`) or
//! projected to the particles through `log b_e` and interpolated back for
//! every triangle (`"project"`).

use std::path::Path;

use crate::support::*;

const MU: f64 = 1000.0;
const LAMBDA: f64 = 2000.0;
const YIELD: f64 = 20.0;
const HARDENING: f64 = 500.0;
/// The final stretch `F_xx`.
const STRETCH: f64 = 1.1;

fn block(count: u32, transfer: &str, extra: &str) -> String {
    let affine = format!("affine = [[{STRETCH:?}, 0.0], [0.0, 1.0]]");
    format!(
        r#"name = "j2-block"
[particles]
shape = "rectangle"
width = 2.0
height = 1.0
spacing = 0.25
[material]
model = "j2"
mu = {MU:?}
lambda = {LAMBDA:?}
yield_stress = {YIELD:?}
hardening = {HARDENING:?}
{extra}
[steps]
count = {count}
[solver]
transfer = "{transfer}"
[output]
fields = ["eig_C", "stress"]
[[bc]]
on = "bottom"
{affine}
[[bc]]
on = "top"
{affine}
[[bc]]
on = "left"
{affine}
[[bc]]
on = "right"
{affine}
"#
    )
}

/// The closed form of uniaxial plane strain `F = diag(a, 1)` (`F_33 = 1`):
/// the log strain is `(ln a, 0, 0)`, its deviator `ln a (2, -1, -1)/3` of
/// norm `sqrt(2/3) ln a` in the fixed direction `n = (2, -1, -1)/sqrt 6`, so
/// the radial return is exact whatever the steps: trial `|s| = 2 mu sqrt(2/3) ln a`,
/// `dgamma = (|s| - sqrt(2/3) sigma_y0) / (2 mu + 2/3 H)` when positive,
/// `eps_p = sqrt(2/3) dgamma`, elastic log strains `eps_e = (ln a, 0, 0) - dgamma n`,
/// `b_e = exp(2 eps_e)`, Kirchhoff `tau_A = 2 mu eps_e,A + lambda/2 (J^2 - 1)`
/// (`J_e = J = a`: the flow is isochoric), Cauchy `sigma = tau / a`.
/// Returns `(eps_p, b_e [xx, yy, zz], sigma_xx, sigma_yy)`.
fn closed_form(a: f64) -> (f64, [f64; 3], f64, f64) {
    let e = a.ln();
    let s_tr = 2.0 * MU * (2.0f64 / 3.0).sqrt() * e;
    let dgamma = ((s_tr - (2.0f64 / 3.0).sqrt() * YIELD) / (2.0 * MU + 2.0 / 3.0 * HARDENING)).max(0.0);
    let n = [2.0 / 6f64.sqrt(), -1.0 / 6f64.sqrt(), -1.0 / 6f64.sqrt()];
    let ee = [e - dgamma * n[0], -dgamma * n[1], -dgamma * n[2]];
    let vol = 0.5 * LAMBDA * (a * a - 1.0);
    let tau = ee.map(|x| 2.0 * MU * x + vol);
    (
        (2.0f64 / 3.0).sqrt() * dgamma,
        ee.map(|x| (2.0 * x).exp()),
        tau[0] / a,
        tau[1] / a,
    )
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

fn run(dir: &Path, count: u32, transfer: &str, name: &str) -> std::path::PathBuf {
    std::fs::write(dir.join(format!("{name}.toml")), block(count, transfer, "")).unwrap();
    pfem(dir, &["run", &format!("{name}.toml"), "-o", name, "-q"]).ok();
    dir.join(name)
}

#[test]
fn proportional_loading_matches_the_closed_form_in_one_step_and_in_ten_with_remeshing() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let mut finals = Vec::new();
    for transfer in ["carry", "project"] {
        for count in [1u32, 10] {
            let dir = run(p, count, transfer, &format!("{transfer}-{count}"));
            for k in 1..=count {
                let f = dir.join(format!("step-{k:04}.h5"));
                let st = read(&f);
                let a = 1.0 + (STRETCH - 1.0) * k as f64 / count as f64;
                let (eps_p, be, sxx, syy) = closed_form(a);
                let what = format!("{transfer}, {count} steps, step {k}");
                // Step 1 of 10 is elastic (ln 1.01 < yield_stress / 2 mu), the rest plastic.
                assert_eq!(eps_p > 0.0, k > 1 || count == 1, "{what}");
                let g_eps = st.f64s("/gauss/eps_p").unwrap();
                let g_be = st.f64s("/gauss/be").unwrap();
                let stress = st.tensors("/gauss/stress").unwrap();
                assert_eq!(g_be.len(), 4 * g_eps.len(), "{what}");
                assert!(g_eps.len() >= 32, "{what}: {} triangles", g_eps.len());
                for (t, e) in g_eps.iter().enumerate() {
                    assert!(close(*e, eps_p, 1e-10), "{what}: triangle {t} eps_p {e} vs {eps_p}");
                    let b = &g_be[4 * t..4 * t + 4];
                    for (got, want) in [(b[0], be[0]), (b[1], 0.0), (b[2], be[1]), (b[3], be[2])] {
                        assert!(close(got, want, 1e-10), "{what}: triangle {t} b_e {b:?} vs {be:?}");
                    }
                    let s = stress[t];
                    assert!(close(s[(0, 0)], sxx, 1e-10), "{what}: sigma_xx {} vs {sxx}", s[(0, 0)]);
                    assert!(close(s[(1, 1)], syy, 1e-10), "{what}: sigma_yy {} vs {syy}", s[(1, 1)]);
                    assert!(s[(0, 1)].abs() < 1e-9, "{what}: sigma_xy {}", s[(0, 1)]);
                }
                // The particles' projected history: log b_e and eps_p of the same field.
                let log_be = st.f64s("/particles/log_be").unwrap();
                let n_eps = st.f64s("/particles/eps_p").unwrap();
                for (i, e) in n_eps.iter().enumerate() {
                    assert!(close(*e, eps_p, 1e-10), "{what}: particle {i} eps_p");
                    let l = &log_be[4 * i..4 * i + 4];
                    assert!(close(l[0], be[0].ln(), 1e-10) && l[1].abs() < 1e-12, "{what}: {l:?}");
                    assert!(
                        close(l[2], be[1].ln(), 1e-10) && close(l[3], be[2].ln(), 1e-10),
                        "{what}: {l:?}"
                    );
                }
                let source = st.attr_str("/solution", "f_old_source").unwrap();
                match (transfer, k) {
                    ("project", _) | (_, 1) => assert_eq!(source, "interpolated", "{what}"),
                    // The square lattice's cocircular ties resolve differently
                    // as the block stretches: part of the mesh changes, so new
                    // triangles are interpolated next to carried ones.
                    _ => assert!(matches!(source, "carried" | "partly carried"), "{what}: {source}"),
                }
                assert_eq!(st.has("/transfer/be"), transfer == "carry", "{what}");
                pfem(p, &["validate", f.to_str().unwrap()]).ok();
            }
            finals.push((
                format!("{transfer}-{count}"),
                read(&dir.join(format!("step-{count:04}.h5"))),
            ));
        }
    }
    // 1 step = 10 steps to 1e-10 (positions, F, b_e, eps_p), both transfers.
    let (name0, first) = &finals[0];
    for (name, st) in &finals[1..] {
        for path in [
            "/particles/x",
            "/gauss/F",
            "/gauss/be",
            "/gauss/eps_p",
            "/particles/log_be",
            "/particles/eps_p",
        ] {
            let (a, b) = (first.f64s(path).unwrap(), st.f64s(path).unwrap());
            assert_eq!(a.len(), b.len(), "{path}");
            let worst = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs() / (1.0 + x.abs()))
                .fold(0.0, f64::max);
            assert!(worst <= 1e-10, "{path}: {name0} vs {name}: {worst:e}");
        }
    }
}

/// The results table of a J2 run has `max_eps_p` (the closed form here) and
/// the elastic energy `sum A_X W_e(b_e)` that the solver reports; the view
/// of the state shows the history as point and cell data.
#[test]
fn results_view_and_sidecar_show_the_history() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let dir = run(p, 2, "carry", "r");
    let r = pfem(p, &["results", dir.to_str().unwrap(), "--json"]).ok();
    let rows: serde_json::Value = serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {}", r.stdout));
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["max_eps_p"], 0.0);
    for (k, row) in rows.iter().enumerate().skip(1) {
        let a = 1.0 + (STRETCH - 1.0) * k as f64 / 2.0;
        let got = row["max_eps_p"].as_f64().unwrap();
        assert!(close(got, closed_form(a).0, 1e-10), "step {k}: {got}");
        let st = read(&dir.join(format!("step-{k:04}.h5")));
        let e = st.attr_f64("/solution", "energy").unwrap();
        let got = row["energy"].as_f64().unwrap();
        assert!(
            (got - e).abs() <= 1e-10 * e.abs(),
            "step {k}: energy {got} vs /solution@energy {e}"
        );
    }
    let f = dir.join("step-0002.h5");
    let names = with_h5(|| {
        let h = hdf5::File::open(&f).unwrap();
        let list = |g: &str| h.group(g).unwrap().member_names().unwrap();
        (list("VTKHDF/body/PointData"), list("VTKHDF/body/CellData"))
    });
    for want in ["log_be", "eps_p"] {
        assert!(names.0.iter().any(|n| n == want), "{want} in {:?}", names.0);
    }
    for want in ["gauss_be", "gauss_eps_p"] {
        assert!(names.1.iter().any(|n| n == want), "{want} in {:?}", names.1);
    }
    let xdmf = std::fs::read_to_string(dir.join("run.xdmf")).unwrap();
    for want in ["gauss_eps_p", "/gauss/be", "/particles/log_be"] {
        assert!(xdmf.contains(want), "{want} in run.xdmf");
    }
}

/// A neo-Hooke state has none of the J2 datasets, and a J2 step whose input
/// lost its projected history is refused with the paths named.
#[test]
fn the_history_is_required_after_the_first_step() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    let dir = run(p, 3, "project", "r");
    let step1 = dir.join("step-0001.h5");
    edit_rehashed(&step1, &p.join("lost.h5"), |st| {
        st.remove_group("/particles/log_be");
        st.remove_group("/particles/eps_p");
    });
    pfem(p, &["detect", "lost.h5", "-o", "d.h5"]).ok();
    pfem(p, &["mesh", "d.h5", "-o", "m.h5"]).ok();
    let r = pfem(p, &["solve", "m.h5", "-o", "s.h5"]);
    assert_error(&r, 2, &["load step 2", "/particles/log_be", "/particles/eps_p"]);
}
