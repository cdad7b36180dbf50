//! An anti-locking linear triangle: F-bar with the volume change averaged
//! over nodal patches (docs/method.md §12.3).
//!
//! Linear triangles lock when the deformation must (nearly) keep volume,
//! nearly incompressible elasticity or isochoric plastic flow: one volume
//! constraint per triangle is about two per node, as many as the node has
//! degrees of freedom. The F-bar method (E. A. de Souza Neto, D. Perić,
//! M. Dutko, D. R. J. Owen, "Design of simple low order finite elements for
//! large strain analysis of nearly incompressible solids", IJSS 33,
//! 3277–3296, 1996) evaluates the material at a modified gradient whose
//! volume change is taken from a patch; here the patch of a node is the set
//! of triangles around it, as in the averaged nodal pressure/volume
//! triangles and tetrahedra of J. Bonet, A. J. Burton, "A simple average
//! nodal pressure tetrahedral element for incompressible and nearly
//! incompressible dynamic explicit applications", CNME 14, 437–449 (1998)
//! (one volume constraint per node: about half the degrees of freedom). This
//! needs no patch partition of the mesh and no extra unknowns, so it fits
//! PFEM, whose mesh changes every step. (Kratos' PfemSolidMechanics
//! application uses stabilised mixed U–P / U–J triangles instead.)
//!
//! With the notation of `element.rs` (step-start `xi`, `F = F_act F_old`,
//! `A_X = A_xi / det F_old`) and `G_a = F_old^T grad_xi N_a`, so that
//! `F_e = sum_a x_a ⊗ G_a` is linear in the positions:
//!
//! * nodal volume ratio `Jbar_a = v_a / V_a`, `v_a = sum_{e ∋ a} A_X,e J_e`
//!   (current), `V_a = sum_{e ∋ a} A_X,e` (fixed in the step);
//! * element value `Jbar_e = (Jbar_a + Jbar_b + Jbar_c)/3`, a fixed linear
//!   combination `Jbar_e = sum_f w_ef J_f`, `w_ef = 1/3 sum_{a ∈ e ∩ f} A_X,f / V_a`;
//! * plane strain F-bar: `Fbar_e = theta_e F_e`, `theta_e = (Jbar_e / J_e)^{1/2}`
//!   (in plane; `Fbar_33 = 1`), so `det Fbar_e = Jbar_e`;
//! * energy `Pi = sum_e A_X,e W(Fbar_e)` (for J2 the incremental energy),
//!   residual `R = dPi/dx`:
//!   `R_e = A_X,e [theta B^T Pbar + 1/2 t k]`, `Pbar = P(Fbar)`,
//!   `t = tr tau(Fbar)` (in-plane trace), `g_e = dJ_e/dx = J_e B^T F^{-T}`,
//!   `h_e = dJbar_e/dx = sum_f w_ef g_f`, `k = h_e / Jbar_e - g_e / J_e`
//!   (`B^T M` is the vector `(a, i) -> sum_j M_ij G_a,j`). Assembled, the
//!   `h` part is `sum_f A_X,f Q_f g_f` with the nodal
//!   `q_a = 1/(3 V_a) sum_{e ∋ a} A_X,e t_e / (2 Jbar_e)` and
//!   `Q_f = sum_{a ∈ f} q_a`: an averaged nodal pressure;
//! * consistent stiffness `K = dR/dx`, with `A = dP/dF` at `Fbar`
//!   (from `tau`, `c_tau`: `A : dF = (c_tau : sym(l) + l tau) Fbar^{-T}`,
//!   `l = dF Fbar^{-1}`), `s = Fbar : A + Pbar` (`= d t / d Fbar`),
//!   `u = theta B^T Pbar + theta^2 B^T (A : F)`, `r = theta B^T s`:
//!   `K_e = A_X [theta^2 B^T A B + 1/2 u ⊗ k + 1/2 k ⊗ r + 1/4 theta (s : F) k ⊗ k`
//!   `- 1/2 t h ⊗ h / Jbar^2 + 1/2 t g ⊗ g / J^2 - 1/2 t H_e / J] + A_X,e Q_e H_e`,
//!   `H_e = d^2 J_e / dx^2` (constant: `H[(a,x),(b,y)] = -H[(a,y),(b,x)] = G_a × G_b`).
//!   `h` and `k` reach the nodes of every triangle around the element's
//!   nodes, so `K` couples a node with its second ring: the stiffness is
//!   handed out as entries, not as a 6x6 block; the Newton loop assembles
//!   them on the pattern over patches (`Pattern::with_patches`,
//!   docs/method.md §12.4).
//!
//! With [`Volume::Element`] (`Jbar_e = J_e`, `theta = 1`, `k = 0`) this is
//! the plain triangle of `element.rs`, force and stiffness alike.

#![allow(clippy::needless_range_loop)] // index loops follow the indices of the equations
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too

use crate::mechanics::element::{ElementError, RefGeometry};
use crate::mechanics::material::{MaterialError, NeoHooke};
use crate::mechanics::plasticity::{History, J2State, PlasticityError, J2};
use crate::mechanics::tensor::{det, inverse};
use crate::{Mat2, Point};
use nalgebra::{Matrix3, Matrix4, Vector3};
use thiserror::Error;

/// What one material point returns for a (modified) deformation gradient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// Energy per reference volume (incremental for J2).
    pub energy: f64,
    /// Kirchhoff stress (in-plane).
    pub tau: Mat2,
    /// Kirchhoff-based spatial tangent `c_tau = J c`, Voigt (11, 22, 12),
    /// tensor shear (the convention of `SpatialTangent::voigt`).
    pub c_tau: Matrix3<f64>,
}

/// A material evaluated element by element (the history, if any, is the
/// implementor's).
pub trait PointMaterial {
    /// Why a point could not be evaluated.
    type Error: std::error::Error + Copy + 'static;
    /// Response of element `element` at the in-plane gradient `f` (`F_33 = 1`).
    fn respond(&self, element: usize, f: &Mat2) -> Result<Response, Self::Error>;

    /// Response at `Fbar = theta F_act F_old` given also `theta` and the
    /// step's relative gradient `F_act`: what [`Patches::evaluate`] calls.
    /// By default [`PointMaterial::respond`] at `fbar`; a material whose
    /// state is spatial and of the step start overrides it ([`J2Step`]).
    fn respond_at(&self, element: usize, fbar: &Mat2, _theta: f64, _f_act: &Mat2) -> Result<Response, Self::Error> {
        self.respond(element, fbar)
    }
}

impl PointMaterial for NeoHooke {
    type Error = MaterialError;
    fn respond(&self, _element: usize, f: &Mat2) -> Result<Response, MaterialError> {
        let s = self.evaluate(f)?;
        Ok(Response {
            energy: s.energy,
            tau: s.tau,
            c_tau: s.tangent.voigt() * s.j,
        })
    }
}

/// The J2 model with one history per element (the last converged state).
#[derive(Clone, Copy, Debug)]
pub struct J2Field<'a> {
    pub model: J2,
    pub history: &'a [History],
}

impl PointMaterial for J2Field<'_> {
    type Error = PlasticityError;
    fn respond(&self, element: usize, f: &Mat2) -> Result<Response, PlasticityError> {
        let s = self.model.evaluate(f, &self.history[element])?;
        Ok(Response {
            energy: s.energy,
            tau: s.tau,
            c_tau: s.tangent.0 * s.j,
        })
    }
}

/// The J2 model with the history of [`crate::mechanics::newton`]: per
/// element the plastic state of the last converged (sub-)increment pulled
/// back to the step start (at the step start it is `b_e,n`,
/// [`crate::mechanics::plasticity::GaussHistory::to_history`]), and `theta`
/// at the step start, `theta_0`. The material point sees the modified
/// relative gradient `fbar = (theta / theta_0) F_act` (docs/method.md
/// §12.4): `b_e^tr = fbar b_e,n fbar^T`, so the step starts from the stress
/// of `b_e,n` whatever `F_old` and `theta_0` are. `tau` and `c_tau` are
/// spatial, the same for `Fbar = theta F_act F_old` (which differs from
/// `fbar` by a constant right factor), so the element's residual and
/// stiffness formulas hold unchanged; `respond` (without `F_act`) is the
/// same model with the history taken as `C_p^{-1}` of the total `F`
/// ([`J2Field`]).
#[derive(Clone, Copy, Debug)]
pub struct J2Step<'a> {
    pub model: J2,
    pub history: &'a [History],
    pub theta0: &'a [f64],
}

impl J2Step<'_> {
    /// The material point of element `element` at `theta`, `F_act`.
    pub fn point(&self, element: usize, theta: f64, f_act: &Mat2) -> Result<J2State, PlasticityError> {
        self.model
            .evaluate(&(f_act * (theta / self.theta0[element])), &self.history[element])
    }
}

impl PointMaterial for J2Step<'_> {
    type Error = PlasticityError;
    fn respond(&self, element: usize, f: &Mat2) -> Result<Response, PlasticityError> {
        J2Field {
            model: self.model,
            history: self.history,
        }
        .respond(element, f)
    }
    fn respond_at(&self, element: usize, _fbar: &Mat2, theta: f64, f_act: &Mat2) -> Result<Response, PlasticityError> {
        let s = self.point(element, theta, f_act)?;
        Ok(Response {
            energy: s.energy,
            tau: s.tau,
            c_tau: s.tangent.0 * s.j,
        })
    }
}

/// Why the F-bar element could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FbarError<E: std::error::Error + 'static> {
    /// A geometric failure of one triangle (as in `element.rs`).
    #[error(transparent)]
    Geometry(#[from] ElementError),
    /// The material failed at the modified gradient of an element.
    #[error("element {element}: {source}")]
    Material { element: usize, source: E },
}

/// Where the element's volume change comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Volume {
    /// Its own: the plain linear triangle (locks).
    Element,
    /// The average of its nodes' patch volume ratios (F-bar, does not lock).
    NodalAverage,
}

/// The fixed data of one load step: step-start geometry, `F_old`, the
/// patches.
#[derive(Clone, Debug)]
pub struct Patches {
    tris: Vec<[u32; 3]>,
    /// `G_a = F_old^T grad_xi N_a`.
    g: Vec<[[f64; 2]; 3]>,
    /// `grad_xi N_a` and `A_xi`.
    geom: Vec<RefGeometry>,
    f_old: Vec<Mat2>,
    area_x: Vec<f64>,
    node_vol: Vec<f64>,
    volume: Volume,
}

impl Patches {
    /// Step-start positions `xi`, triangles (counter-clockwise), `F_old` per
    /// triangle.
    pub fn new(xi: &[Point], tris: &[[u32; 3]], f_old: &[Mat2], volume: Volume) -> Result<Patches, ElementError> {
        let mut g = Vec::with_capacity(tris.len());
        let mut geom = Vec::with_capacity(tris.len());
        let mut area_x = Vec::with_capacity(tris.len());
        let mut node_vol = vec![0.0; xi.len()];
        for (e, t) in tris.iter().enumerate() {
            let rg = RefGeometry::new(e, [xi[t[0] as usize], xi[t[1] as usize], xi[t[2] as usize]])?;
            let fo = &f_old[e];
            if !fo.iter().all(|v| v.is_finite()) {
                return Err(ElementError::NonFinite { element: e });
            }
            let jo = det(fo);
            if !(jo > 0.0) {
                return Err(ElementError::InvertedTotal { element: e, j: jo });
            }
            let mut ge = [[0.0; 2]; 3];
            for a in 0..3 {
                let v = fo.transpose() * nalgebra::Vector2::new(rg.grad[a][0], rg.grad[a][1]);
                ge[a] = [v[0], v[1]];
            }
            let ax = rg.area / jo;
            for &a in t {
                node_vol[a as usize] += ax;
            }
            g.push(ge);
            geom.push(rg);
            area_x.push(ax);
        }
        Ok(Patches {
            tris: tris.to_vec(),
            g,
            geom,
            f_old: f_old.to_vec(),
            area_x,
            node_vol,
            volume,
        })
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// `A_X,e = A_xi,e / det F_old,e` of each triangle.
    pub fn area_x(&self) -> &[f64] {
        &self.area_x
    }
}

/// One element at the current positions: its kinematics and the material's
/// response at `Fbar`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElementPoint {
    /// `F_act`, `F`, `J`, `Jbar_e`, `theta`, `Fbar`.
    pub kin: Kinematics,
    /// The material at `Fbar`.
    pub response: Response,
}

impl ElementPoint {
    /// Cauchy stress at `Fbar`, `tau / Jbar`.
    pub fn sigma(&self) -> Mat2 {
        self.response.tau / self.kin.jbar
    }
}

/// The kinematics of one element at the current positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    /// `F_act`.
    pub f_act: Mat2,
    /// `F = F_act F_old`.
    pub f: Mat2,
    /// `J = det F`.
    pub j: f64,
    /// `Jbar_e`.
    pub jbar: f64,
    /// `theta = (Jbar / J)^{1/2}`.
    pub theta: f64,
    /// `Fbar = theta F`.
    pub fbar: Mat2,
}

/// The mesh at the current positions: every element's point and the nodal
/// averaged pressures `Q_e`.
#[derive(Clone, Debug)]
pub struct FbarState {
    /// Per element.
    pub points: Vec<ElementPoint>,
    /// `Q_e = sum_{a in e} q_a` (module doc).
    q_elem: Vec<f64>,
    n_nodes: usize,
}

#[inline]
fn flat(i: usize, j: usize) -> usize {
    2 * i + j
}

/// `A = dP/dF` as a 4x4 matrix over flattened index pairs `(ij) -> 2i + j`,
/// from `tau` and `c_tau` at `f`: `A : dF = (c_tau : sym(l) + l tau) F^{-T}`,
/// `l = dF F^{-1}`.
pub fn first_elasticity(f: &Mat2, tau: &Mat2, c_tau: &Matrix3<f64>) -> Matrix4<f64> {
    let finv = inverse(f).expect("F invertible (checked by the caller)");
    let mut a = Matrix4::zeros();
    for k in 0..2 {
        for l in 0..2 {
            let mut df = Mat2::zeros();
            df[(k, l)] = 1.0;
            let lv = df * finv;
            let ev = Vector3::new(lv[(0, 0)], lv[(1, 1)], lv[(0, 1)] + lv[(1, 0)]);
            let cs = c_tau * ev;
            let c = Mat2::new(cs[0], cs[2], cs[2], cs[1]);
            let dp = (c + lv * tau) * finv.transpose();
            for i in 0..2 {
                for j in 0..2 {
                    a[(flat(i, j), flat(k, l))] = dp[(i, j)];
                }
            }
        }
    }
    a
}

/// `B^T M`: `(a, i) -> sum_j M_ij G_a,j`.
#[inline]
fn bt(g: &[[f64; 2]; 3], m: &Mat2) -> [f64; 6] {
    let mut v = [0.0; 6];
    for a in 0..3 {
        for i in 0..2 {
            v[2 * a + i] = m[(i, 0)] * g[a][0] + m[(i, 1)] * g[a][1];
        }
    }
    v
}

impl Patches {
    /// Evaluates every element at the current positions `x`.
    pub fn evaluate<M: PointMaterial>(&self, x: &[Point], mat: &M) -> Result<FbarState, FbarError<M::Error>> {
        let ne = self.tris.len();
        let kin = self.kinematics(x)?;
        let mut points = Vec::with_capacity(ne);
        for (e, k) in kin.into_iter().enumerate() {
            let response = mat
                .respond_at(e, &k.fbar, k.theta, &k.f_act)
                .map_err(|source| FbarError::Material { element: e, source })?;
            points.push(ElementPoint { kin: k, response });
        }
        self.finish_state(points, x.len())
    }

    /// The kinematics of every element at `x` (no material).
    pub fn kinematics(&self, x: &[Point]) -> Result<Vec<Kinematics>, ElementError> {
        let ne = self.tris.len();
        let mut fs = Vec::with_capacity(ne);
        let mut v_node = vec![0.0; self.node_vol.len()];
        for (e, t) in self.tris.iter().enumerate() {
            let mut f_act = Mat2::zeros();
            for a in 0..3 {
                let p = x[t[a] as usize];
                for i in 0..2 {
                    for k in 0..2 {
                        f_act[(i, k)] += p[i] * self.geom[e].grad[a][k];
                    }
                }
            }
            if !f_act.iter().all(|v| v.is_finite()) {
                return Err(ElementError::NonFinite { element: e });
            }
            let j_act = det(&f_act);
            if !(j_act > 0.0) {
                return Err(ElementError::InvertedActual { element: e, j_act });
            }
            let f = f_act * self.f_old[e];
            let j = det(&f);
            for &a in t {
                v_node[a as usize] += self.area_x[e] * j;
            }
            fs.push((f, j, f_act));
        }
        let mut out = Vec::with_capacity(ne);
        for (e, t) in self.tris.iter().enumerate() {
            let (f, j, f_act) = fs[e];
            let jbar = match self.volume {
                Volume::Element => j,
                Volume::NodalAverage => {
                    t.iter()
                        .map(|&a| v_node[a as usize] / self.node_vol[a as usize])
                        .sum::<f64>()
                        / 3.0
                }
            };
            if !(j > 0.0) || !(jbar > 0.0) {
                return Err(ElementError::InvertedTotal {
                    element: e,
                    j: j.min(jbar),
                });
            }
            let theta = (jbar / j).sqrt();
            out.push(Kinematics {
                f_act,
                f,
                j,
                jbar,
                theta,
                fbar: f * theta,
            });
        }
        Ok(out)
    }

    /// The nodal averaged pressures of the evaluated `points`.
    fn finish_state<E: std::error::Error + 'static>(
        &self,
        points: Vec<ElementPoint>,
        n_nodes: usize,
    ) -> Result<FbarState, FbarError<E>> {
        let ne = self.tris.len();
        let mut q_elem = vec![0.0; ne];
        match self.volume {
            Volume::Element => {
                for (q, p) in q_elem.iter_mut().zip(&points) {
                    *q = trace_tau(p) / (2.0 * p.kin.jbar);
                }
            }
            Volume::NodalAverage => {
                let mut q_node = vec![0.0; self.node_vol.len()];
                for (e, t) in self.tris.iter().enumerate() {
                    let c = self.area_x[e] * trace_tau(&points[e]) / (2.0 * points[e].kin.jbar);
                    for &a in t {
                        q_node[a as usize] += c;
                    }
                }
                for (a, q) in q_node.iter_mut().enumerate() {
                    if self.node_vol[a] > 0.0 {
                        *q /= 3.0 * self.node_vol[a];
                    }
                }
                for (e, t) in self.tris.iter().enumerate() {
                    q_elem[e] = t.iter().map(|&a| q_node[a as usize]).sum();
                }
            }
        }
        Ok(FbarState {
            points,
            q_elem,
            n_nodes,
        })
    }

    /// `Pi = sum_e A_X,e W(Fbar_e)`.
    pub fn energy(&self, st: &FbarState) -> f64 {
        st.points
            .iter()
            .zip(&self.area_x)
            .map(|(p, a)| a * p.response.energy)
            .sum()
    }

    /// `g_e = dJ_e/dx` on the element's own dofs.
    fn g_vec(&self, e: usize, p: &ElementPoint) -> [f64; 6] {
        let finv_t = inverse(&p.kin.f).expect("J > 0").transpose();
        let mut v = bt(&self.g[e], &finv_t);
        v.iter_mut().for_each(|c| *c *= p.kin.j);
        v
    }

    /// `h_e = dJbar_e/dx` as (global dof, value) entries, merged.
    fn h_vec(&self, e: usize, st: &FbarState, adj: &[Vec<u32>]) -> Vec<(usize, f64)> {
        let t = self.tris[e];
        let mut out: Vec<(usize, f64)> = Vec::new();
        match self.volume {
            Volume::Element => {
                let g = self.g_vec(e, &st.points[e]);
                for d in 0..6 {
                    out.push((2 * t[d / 2] as usize + d % 2, g[d]));
                }
            }
            Volume::NodalAverage => {
                for &a in &t {
                    let wa = 1.0 / (3.0 * self.node_vol[a as usize]);
                    for &f in &adj[a as usize] {
                        let f = f as usize;
                        let g = self.g_vec(f, &st.points[f]);
                        let tf = self.tris[f];
                        for d in 0..6 {
                            out.push((2 * tf[d / 2] as usize + d % 2, wa * self.area_x[f] * g[d]));
                        }
                    }
                }
            }
        }
        merge(out)
    }

    /// Triangles around each node.
    fn adjacency(&self, n_nodes: usize) -> Vec<Vec<u32>> {
        let mut adj = vec![Vec::new(); n_nodes];
        for (e, t) in self.tris.iter().enumerate() {
            for &a in t {
                adj[a as usize].push(e as u32);
            }
        }
        adj
    }

    /// Internal force `R = dPi/dx` (2 entries per node, zero for nodes in no
    /// triangle).
    pub fn residual(&self, st: &FbarState) -> Vec<f64> {
        let mut r = vec![0.0; 2 * st.n_nodes];
        for (e, t) in self.tris.iter().enumerate() {
            let p = &st.points[e];
            let ax = self.area_x[e];
            let pbar = p.response.tau * inverse(&p.kin.fbar).expect("Jbar > 0").transpose();
            let b = bt(&self.g[e], &pbar);
            let g = self.g_vec(e, p);
            let tr = trace_tau(p);
            for d in 0..6 {
                // theta B^T Pbar - 1/2 t g / J, plus the nodal pressure part A_X Q_e g_e.
                let v = ax * (p.kin.theta * b[d] - 0.5 * tr * g[d] / p.kin.j) + ax * st.q_elem[e] * g[d];
                r[2 * t[d / 2] as usize + d % 2] += v;
            }
        }
        r
    }

    /// Consistent stiffness `K = dR/dx` (module doc): `add(row, col, value)`
    /// for every contribution (rows and columns are global dofs `2 node + comp`;
    /// entries repeat and are to be summed).
    pub fn stiffness(&self, st: &FbarState, mut add: impl FnMut(usize, usize, f64)) {
        let adj = self.adjacency(st.n_nodes);
        for (e, t) in self.tris.iter().enumerate() {
            let p = &st.points[e];
            let ax = self.area_x[e];
            let dof = |d: usize| 2 * t[d / 2] as usize + d % 2;
            let ge = &self.g[e];
            let am = first_elasticity(&p.kin.fbar, &p.response.tau, &p.response.c_tau);
            let pbar = p.response.tau * inverse(&p.kin.fbar).expect("Jbar > 0").transpose();
            let tr = trace_tau(p);
            let th = p.kin.theta;
            // A : F, Fbar : A + Pbar.
            let mut a_f = Mat2::zeros();
            let mut s = pbar;
            for i in 0..2 {
                for j in 0..2 {
                    for k in 0..2 {
                        for l in 0..2 {
                            a_f[(i, j)] += am[(flat(i, j), flat(k, l))] * p.kin.f[(k, l)];
                            s[(k, l)] += p.kin.fbar[(i, j)] * am[(flat(i, j), flat(k, l))];
                        }
                    }
                }
            }
            let s_f = s.component_mul(&p.kin.f).sum();
            let bp = bt(ge, &pbar);
            let baf = bt(ge, &a_f);
            let bs = bt(ge, &s);
            let u: [f64; 6] = std::array::from_fn(|d| th * bp[d] + th * th * baf[d]);
            let r: [f64; 6] = std::array::from_fn(|d| th * bs[d]);
            let g = self.g_vec(e, p);
            // Local part: theta^2 B^T A B + 1/2 t g(x)g / J^2 + (Q_e - 1/2 t / J) H_e.
            let hcoef = st.q_elem[e] - 0.5 * tr / p.kin.j;
            for a in 0..3 {
                for i in 0..2 {
                    for b in 0..3 {
                        for jj in 0..2 {
                            let mut v = 0.0;
                            for q in 0..2 {
                                for w in 0..2 {
                                    v += am[(flat(i, q), flat(jj, w))] * ge[a][q] * ge[b][w];
                                }
                            }
                            v *= th * th;
                            v += 0.5 * tr * g[2 * a + i] * g[2 * b + jj] / (p.kin.j * p.kin.j);
                            if i != jj {
                                let cross = ge[a][0] * ge[b][1] - ge[a][1] * ge[b][0];
                                v += hcoef * if i == 0 { cross } else { -cross };
                            }
                            add(dof(2 * a + i), dof(2 * b + jj), ax * v);
                        }
                    }
                }
            }
            // Patch part: k = h / Jbar - g / J (for Volume::Element h = g, k = 0 and
            // the h(x)h term cancels the local g(x)g one).
            let h = self.h_vec(e, st, &adj);
            let mut k: Vec<(usize, f64)> = h.iter().map(|&(d, v)| (d, v / p.kin.jbar)).collect();
            for d in 0..6 {
                k.push((dof(d), -g[d] / p.kin.j));
            }
            let k = merge(k);
            for d in 0..6 {
                for &(c, kv) in &k {
                    add(dof(d), c, ax * 0.5 * u[d] * kv);
                    add(c, dof(d), ax * 0.5 * kv * r[d]);
                }
            }
            let kk = 0.25 * th * s_f;
            let hh = -0.5 * tr / (p.kin.jbar * p.kin.jbar);
            for &(c1, k1) in &k {
                for &(c2, k2) in &k {
                    add(c1, c2, ax * kk * k1 * k2);
                }
            }
            for &(c1, h1) in &h {
                for &(c2, h2) in &h {
                    add(c1, c2, ax * hh * h1 * h2);
                }
            }
        }
    }
}

#[inline]
fn trace_tau(p: &ElementPoint) -> f64 {
    p.response.tau[(0, 0)] + p.response.tau[(1, 1)]
}

fn merge(mut v: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    v.sort_unstable_by_key(|e| e.0);
    let mut out: Vec<(usize, f64)> = Vec::with_capacity(v.len());
    for (d, x) in v {
        match out.last_mut() {
            Some(l) if l.0 == d => l.1 += x,
            _ => out.push((d, x)),
        }
    }
    out
}
