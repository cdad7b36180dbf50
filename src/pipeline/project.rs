//! `project`: the Gauss-point `F` back to the particles (docs/method.md §5).

use super::loaded::Loaded;
use super::report::{ProjectSummary, Report, Summary};
use crate::error::{Error, Result};
use crate::mechanics::projection::{project_history_lumped, NodalHistory};
use crate::state::layout::Stage;
use crate::state::layout::{gauss, mesh, particles, solution, transfer};
use crate::state::Attr;

/// `project`: lumped L2 projection of the Gauss-point `F` to the particles
/// over the current configuration (eqs. 13–18):
/// `F_I = sum_e (A_e/3) F_e / sum_e (A_e/3)` over the triangles touching `I`;
/// free particles keep their `F`. The result is the next step's `F_old`
/// (eq. 19). With `solver.f_mean = "polar"` both means are the polar mean
/// of docs/method.md §5.1 (`project_polar`, `interpolate_f_old_polar`).
/// With `transfer = "carry"` the Gauss-point `F` and the triangles
/// are kept too, for an exact carry-over when the next mesh is the same.
///
/// J2 (docs/method.md §12.5): the converged history `/gauss/be`,
/// `/gauss/eps_p` is projected the same way, `b_e` through its logarithm
/// (`/particles/log_be`, `/particles/eps_p`, `project_history`), and with
/// `carry` kept on the triangles too (`/transfer/be`, `/transfer/eps_p`).
///
/// Reported: the smoothing the projection causes, `max_e |F_e - sum_I N_I F_I| / |F_e|`
/// (Frobenius norms), i.e. what eq. 19 would give back at the Gauss points.
pub fn run(input: Loaded) -> Result<(Loaded, Report)> {
    let step = input.require(&[Stage::Solve], Stage::Project)?;
    let (st, scene) = input.into_scene()?;
    let input = &st;
    let x = input.field(particles::X, 0).map_err(Error::Input)?;
    let n = x.len();
    let tris = input.field(mesh::TRIANGLES, n).map_err(Error::Input)?;
    let gauss_f = input.field(gauss::F, 0).map_err(Error::Input)?;
    let prev = input.field(particles::F, 0).map_err(Error::Input)?;
    let (nodal, back) = if scene.solver.f_mean == crate::scene::FMean::Polar {
        let nodal = crate::mechanics::projection::project_polar(&x, &tris, &gauss_f, &prev);
        let back = crate::mechanics::projection::interpolate_f_old_polar(&tris, &nodal);
        (nodal, back)
    } else {
        let nodal = crate::mechanics::projection::project_lumped(&x, &tris, &gauss_f, &prev);
        let back = crate::mechanics::projection::interpolate_f_old(&tris, &nodal);
        (nodal, back)
    };
    let smoothing = gauss_f
        .iter()
        .zip(&back)
        .map(|(a, b)| (a - b).norm() / a.norm())
        .fold(0.0f64, f64::max);
    let history = project_history(input, &scene, &x, &tris)?;
    let mut out = st;
    out.set_tensors(particles::F.path, &nodal);
    out.remove_group(transfer::GROUP);
    let carry = matches!(scene.solver.transfer, crate::scene::Transfer::Carry);
    if carry {
        out.set_index_rows(transfer::TRIANGLES.path, &tris);
        out.set_tensors(transfer::GAUSS_F.path, &gauss_f);
    }
    if let Some((nodal, be, eps_p)) = history {
        out.set_f64_2d(particles::LOG_BE.path, &nodal.log_be.concat(), 4);
        out.set_f64(particles::EPS_P.path, &nodal.eps_p);
        if carry {
            out.set_f64_2d(transfer::BE.path, &be.concat(), 4);
            out.set_f64(transfer::EPS_P.path, &eps_p);
        }
    }
    out.set_attr(solution::GROUP, "projection_smoothing", Attr::F64(smoothing));
    let report = Report {
        stage: Stage::Project,
        step,
        parameters: serde_json::json!({"transfer": scene.solver.transfer.as_str()}),
        summary: Summary::Project(ProjectSummary {
            particles: n,
            projection_smoothing: smoothing,
        }),
    };
    Ok((Loaded::output(out, scene, Stage::Project, step), report))
}

/// The J2 history of a solved state projected to the particles: the lumped
/// L2 projection (eqs. 17–18, the weights of `F`'s) of `log b_e` and `e`
/// ([`crate::mechanics::projection::project_history_lumped`]; why the
/// logarithm: docs/method.md §12.5). Particles in no triangle keep the
/// input's `/particles/log_be`, `/particles/eps_p` (the virgin state when it
/// has none yet: the first step). Returns the nodal history and the
/// Gauss-point rows it came from; `None` for a neo-Hooke scene.
#[allow(clippy::type_complexity)]
fn project_history(
    st: &crate::state::State,
    scene: &crate::scene::Scene,
    x: &[crate::Point],
    tris: &[[u32; 3]],
) -> Result<Option<(NodalHistory, Vec<[f64; 4]>, Vec<f64>)>> {
    if scene.material.model != crate::scene::MaterialModel::J2 {
        return Ok(None);
    }
    let n = x.len();
    let be = st.field(gauss::BE, 0).map_err(Error::Input)?;
    let eps_p = st.field(gauss::EPS_P, 0).map_err(Error::Input)?;
    if be.len() != tris.len() || eps_p.len() != tris.len() {
        return Err(Error::Input(format!(
            "{} has {} rows and {} {}, but /mesh/triangles has {}",
            gauss::BE.path,
            be.len(),
            gauss::EPS_P.path,
            eps_p.len(),
            tris.len()
        )));
    }
    let prev = if st.has_key(particles::LOG_BE) {
        let log_be = st.field(particles::LOG_BE, n).map_err(Error::Input)?;
        let e = st.field(particles::EPS_P, n).map_err(Error::Input)?;
        if log_be.len() != n || e.len() != n {
            return Err(Error::Input(format!(
                "{} has {} rows and {} {} for {n} particles",
                particles::LOG_BE.path,
                log_be.len(),
                particles::EPS_P.path,
                e.len()
            )));
        }
        NodalHistory { log_be, eps_p: e }
    } else {
        NodalHistory::virgin(n)
    };
    let nodal = project_history_lumped(x, tris, &be, &eps_p, &prev);
    Ok(Some((nodal, be, eps_p)))
}
