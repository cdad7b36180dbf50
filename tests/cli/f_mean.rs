//! `solver.f_mean = "polar"` through the binary (docs/method.md §5.1): the
//! turning plunge (`pipelines/turning/plunge.toml`) at spacing 0.5 to step
//! 40, where the chip curls and the alpha shape joins it to the workpiece.

use std::path::Path;

use pfem::mechanics::material::NeoHooke;
use pfem::Mat2;

use crate::support::*;

fn tensors(st: &pfem::state::State, path: &str) -> Vec<Mat2> {
    st.tensors(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn triangles(st: &pfem::state::State) -> Vec<[usize; 3]> {
    st.i64s("/mesh/triangles")
        .expect("/mesh/triangles")
        .chunks(3)
        .map(|c| [c[0] as usize, c[1] as usize, c[2] as usize])
        .collect()
}

/// The largest excess of the two energy bounds of the polar mean over the
/// steps of a run (neo-Hooke energy density per reference volume, MPa):
/// a triangle's `W(F_old)` over the mean of its particles' `W(F)` (the
/// projected `F` of the step before: eq. 19), and a particle's `W(F)` over
/// the area-weighted mean of its triangles' `W(F_e)` (eqs. 17–18).
/// Returns (excess of eq. 19, its step, excess of eqs. 17–18).
fn worst_excess(run: &Path, nh: &NeoHooke) -> (f64, usize, f64) {
    let w = |f: &Mat2| nh.energy(f).unwrap_or(f64::INFINITY);
    let files = step_files(run);
    let (mut worst19, mut at, mut worst17) = (f64::NEG_INFINITY, 0, f64::NEG_INFINITY);
    let mut prev = read(&files[1]);
    for (s, file) in files.iter().enumerate().skip(2) {
        let st = read(file);
        // eq. 19: F_old of this step's triangles from the particles' F of the step before.
        let nodal = tensors(&prev, "/particles/F");
        for (t, f_old) in triangles(&st).iter().zip(tensors(&st, "/gauss/F_old")) {
            let mean = t.iter().map(|&i| w(&nodal[i])).sum::<f64>() / 3.0;
            let e = w(&f_old) - mean;
            if e > worst19 {
                (worst19, at) = (e, s);
            }
        }
        // eqs. 17-18: the particles' F from the Gauss points, weights A_e / 3 (current area).
        let x = prev.points("/particles/x").unwrap();
        let (mut num, mut den) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        for (t, f) in triangles(&prev).iter().zip(tensors(&prev, "/gauss/F")) {
            let [a, b, c] = t.map(|i| x[i]);
            let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
            for &i in t {
                num[i] += area * w(&f);
                den[i] += area;
            }
        }
        for (i, f) in nodal.iter().enumerate().filter(|(i, _)| den[*i] > 0.0) {
            worst17 = worst17.max(w(f) - num[i] / den[i]);
        }
        prev = st;
    }
    (worst19, at, worst17)
}

/// With the polar mean no triangle of a new mesh starts with more energy
/// density than the mean of its particles', and no particle with more than
/// the mean of its triangles' (Jensen, docs/method.md §5.1), at every step;
/// the linear mean (the default) breaks the first bound once the chip has
/// curled (measured: by 9.6 MPa at step 36, where the run's elastic energy
/// jumps from 0.10 to 2.9 N mm per mm at the remeshing; 2e-13 with polar).
/// Both run without the tip's path and corner contact (the plunge as it was
/// before `tool.cutting_corners`): with them the chip of the first 40 steps
/// at 0.5 stays flat enough that the linear mean makes no such triangle, and
/// the counterexample would be lost.
#[test]
fn polar_mean_creates_no_energy_density_in_the_turning_plunge() {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/pipelines/turning/plunge.toml");
    let nh = NeoHooke {
        mu: 925.0,
        lambda: 2160.0,
    };
    let d = tempfile::tempdir().unwrap();
    let p = d.path();
    for (mean, out) in [("polar", "polar"), ("linear", "linear")] {
        let set = format!("solver.f_mean={mean}");
        pfem(
            p,
            &[
                "run",
                scene,
                "-o",
                out,
                "-q",
                "--until",
                "40",
                "--set",
                "particles.spacing=0.5",
                "--set",
                &set,
                "--set",
                "tool.corners=false",
                "--set",
                "tool.cutting_corners=[]",
            ],
        )
        .ok();
        assert_eq!(step_files(&p.join(out)).len(), 41, "{mean}");
    }
    let (e19, at, e17) = worst_excess(&p.join("polar"), &nh);
    assert!(e19 <= 1e-9 && e17 <= 1e-9, "polar: excess {e19} (step {at}), {e17}");
    let (e19, at, _) = worst_excess(&p.join("linear"), &nh);
    assert!(e19 > 1.0, "linear: largest excess {e19} at step {at}");
}
