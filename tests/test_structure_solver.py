"""Verification of the stage-3 structural solver (freefem_scripts/structure.edp) against closed forms.

Every test runs FreeFEM on a small mesh (seconds). Tolerances are stated in each test; the measured
values are recorded in docs/structure-solver.md.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import structure_fixtures as sf  # noqa: E402
from orchestrator.freefem import FreeFemRuntimeError, run_script  # noqa: E402

try:
    from orchestrator.freefem import find_freefem
    find_freefem()
except Exception:  # pragma: no cover - machines without FreeFEM
    pytest.skip("FreeFem++ not available", allow_module_level=True)


def rel(a, b):
    return abs(a / b - 1.0)


# ---------------------------------------------------------------------------------------------
# 1. constitutive update: consistent tangent == finite differences of the return mapping
# ---------------------------------------------------------------------------------------------
TANGENT_CHECK_EDP = r"""
load "Element_QF"
include "json.idp"
include "solid_plasticity.idp"
mesh Th = square(2, 2);
fespace Qh(Th, FEQF2);
spDeclareFields(Qh)
spDeclarePlaneStress(Qh)
real spApexReg = 1e-6, spTiny = 1e-300;
real E = 1e4, nu = 0.3;
Qh spG = E / (2 * (1 + nu)), spK = E / (3 * (1 - 2 * nu));
Qh spEta, spEtaB, spKy;
Qh e1 = 1e-3 * (1 + 3 * sin(7 * x + 3 * y)), e2 = 1e-3 * (-2 + cos(5 * x - 2 * y)), e4 = 1e-3 * cos(3 * x + 9 * y);
spPxx = 1e-4 * x; spPyy = -1e-4 * y; spPzz = 1e-5; spPxy = 2e-5;
Qh ezz0 = 0;
int ps;
func int solveLocal() {
  if (ps == 0) { spEzz = 0; spReturnMap spTangentCoef return 0; }
  spEzz = ezz0;
  int its;
  spPlaneStressSolve(50, 1e-13, its)
  return its;
}
macro setE(d1, d2, d4) spExx = e1 + (d1); spEyy = e2 + (d2); spExy = e4 + 0.5 * (d4); //
real[int] errs(4), plastic(4), szzmax(4), yieldmax(4);
for (int cas = 0; cas < 4; cas++) {
  ps = cas % 2;
  if (cas < 2) { spEta = 0; spEtaB = 0; spKy = 8.; } else { spEta = 0.4; spEtaB = 0.2; spKy = 5.; }
  setE(0, 0, 0)
  int itl = solveLocal();
  ezz0 = spEzz;
  spTangentInPlane(ps)
  plastic[cas] = spPl[].sum / Qh.ndof;
  szzmax[cas] = ps * spSzz[].linfty;
  Qh fyv = spYieldFn(spSxx, spSyy, spSzz, spSxy, spEta, spKy);
  yieldmax[cas] = fyv[].max;
  Qh K11 = spK11, K12 = spK12, K14 = spK14, K21 = spK21, K22 = spK22, K24 = spK24, K41 = spK41, K42 = spK42, K44 = spK44;
  real h = 1e-8, err = 0, ref = K11[].linfty;
  for (int j = 0; j < 3; j++) {
    real d1 = (j == 0) * h, d2 = (j == 1) * h, d4 = (j == 2) * h;
    setE(d1, d2, d4) itl = solveLocal();
    Qh sp1 = spSxx, sp2 = spSyy, sp4 = spSxy;
    setE(-d1, -d2, -d4) itl = solveLocal();
    Qh r1, r2, r4;
    if (j == 0) { r1 = (sp1 - spSxx) / (2 * h) - K11; r2 = (sp2 - spSyy) / (2 * h) - K21; r4 = (sp4 - spSxy) / (2 * h) - K41; }
    if (j == 1) { r1 = (sp1 - spSxx) / (2 * h) - K12; r2 = (sp2 - spSyy) / (2 * h) - K22; r4 = (sp4 - spSxy) / (2 * h) - K42; }
    if (j == 2) { r1 = (sp1 - spSxx) / (2 * h) - K14; r2 = (sp2 - spSyy) / (2 * h) - K24; r4 = (sp4 - spSxy) / (2 * h) - K44; }
    err = max(err, r1[].linfty, r2[].linfty, r4[].linfty);
  }
  errs[cas] = err / ref;
}
// Drucker-Prager apex: large hydrostatic tension returns to p = kY/eta, s = 0
spEta = 0.4; spEtaB = 0.4; spKy = 5.;
spPxx = 0; spPyy = 0; spPzz = 0; spPxy = 0;
spExx = 1e-2; spEyy = 1e-2; spEzz = 1e-2; spExy = 1e-5;
spReturnMap
real apexFrac = spApex[].sum / Qh.ndof, apexP = spSxx[].max, apexDev = abs(spSxx[].max - spSzz[].min) + spSxy[].linfty;
ofstream jf("result.json"); jsonBegin(jf);
jsonArray(jf, "fd_error", errs); jsonArray(jf, "plastic_fraction", plastic);
jsonArray(jf, "szz_max", szzmax); jsonArray(jf, "yield_max", yieldmax);
jsonNumber(jf, "apex_fraction", apexFrac); jsonNumber(jf, "apex_p", apexP); jsonNumber(jf, "apex_dev", apexDev);
jsonEnd(jf, "tangent-check");
"""


def test_consistent_tangent_matches_finite_differences(tmp_path):
    """Return mapping + consistent tangent of lib/solid_plasticity.idp, at 24 points with mixed
    elastic/plastic states: von Mises and non-associative Drucker-Prager, plane strain and plane
    stress (condensed tangent after the local szz = 0 iteration). Central differences, h = 1e-8:
    relative error < 1e-6 (measured ~1e-10). Returned stresses lie on the yield surface
    (Phi <= 1e-9 * scale), szz = 0 in plane stress, apex return gives p = kY/eta, s = 0."""
    src, run = tmp_path / "src", tmp_path / "run"
    src.mkdir()
    (src / "check.edp").write_text(TANGENT_CHECK_EDP)
    run_script("check.edp", run, timeout=60, override_dirs=[src])
    r = json.loads((run / "result.json").read_text())
    for cas, err in enumerate(r["fd_error"]):
        assert err < 1e-6, f"case {cas}: tangent differs from finite differences by {err:.2e}"
    # plasticity exercised everywhere, elastic points present in most cases
    assert all(f > 0.3 for f in r["plastic_fraction"]), r["plastic_fraction"]
    assert sum(f < 1.0 for f in r["plastic_fraction"]) >= 3
    assert max(r["szz_max"]) < 1e-9 * 10.0
    assert max(r["yield_max"]) < 1e-9 * 10.0
    assert r["apex_fraction"] == 1.0
    assert r["apex_p"] == pytest.approx(5.0 / 0.4, rel=1e-12)
    assert r["apex_dev"] < 1e-9


# ---------------------------------------------------------------------------------------------
# 2. elastic cantilever wall (Timoshenko)
# ---------------------------------------------------------------------------------------------
def _cantilever(tmp_path, plane_mode, H=3.0, t=0.3, b=0.5, E=30e9, nu=0.2, q=10e3):
    g = sf.cantilever_wall(tmp_path / "mesh.msh", height=H, t=t, lc=t / 4)
    p = sf.params(g["regions"], [sf.material(0, E=E, nu=nu, thickness=b)],
                  structPlaneMode=plane_mode, structFixedLabels=[g["base"]], structImpactLabel=g["face"],
                  structImpactY=[-1.0, H + 1.0], structImpactP=[q, q], structCtrlX=g["ctrl"][0], structCtrlY=g["ctrl"][1],
                  structDispMax=0.01, structNSteps=2, structPeakForce=q * H * b)
    return sf.run_structure(tmp_path, p)


def test_elastic_cantilever_wall_timoshenko(tmp_path):
    """Wall H = 3 m, t = 0.3 m (H/t = 10), out-of-plane thickness b = 0.5 m, fixed base, uniform
    pressure q = 10 kPa on one face, plane stress. Tip deflection of the centre line at the peak
    force q H b vs q b H^4/(8 E I) + q b H^2/(2 kappa G A), I = b t^3/12, kappa = 5/6: within 3 %
    (measured -0.06 %). Equilibrium: reaction = -force to 1e-9; no yield for an elastic material;
    the same wall in plane strain is stiffer by 1/(1-nu^2) (within 0.5 %)."""
    H, t, b, E, nu, q = 3.0, 0.3, 0.5, 30e9, 0.2, 10e3
    (tmp_path / "ps").mkdir()
    r = _cantilever(tmp_path / "ps", 0)
    ref = sf.timoshenko_cantilever_tip(q, H, t, b, E, nu)
    assert r["plane_mode"] == "plane_stress"
    assert r["impact_force_ref"] == pytest.approx(q * H * b, rel=1e-9)
    assert rel(r["peak_displacement"], ref) < 0.03, (r["peak_displacement"], ref)
    assert r["first_yield_force"] is None and r["damage_class"] == 0
    for f, rx in zip(r["force"], r["reaction_x"]):
        assert abs(f + rx) <= 1e-9 * max(1.0, abs(f))
    (tmp_path / "pe").mkdir()
    r2 = _cantilever(tmp_path / "pe", 1)
    assert r2["plane_mode"] == "plane_strain"
    assert rel(r2["peak_displacement"], r["peak_displacement"] * (1 - nu * nu)) < 0.005


def test_cantilever_on_elastic_springs(tmp_path):
    """Same wall on base springs (Robin term) instead of a fixed base: kn = 1e9 Pa/m (vertical),
    ks = 5e8 Pa/m (horizontal). Extra tip deflection over the fixed-base run vs rigid-base
    closed form theta*H + u_s, theta = M/(kn b t^3/12), u_s = V/(ks b t), M = q b H^2/2,
    V = q b H: within 2 %. Vertical reaction stays 0, horizontal = -force."""
    H, t, b, q, kn, ks = 3.0, 0.3, 0.5, 10e3, 1e9, 5e8
    (tmp_path / "fixed").mkdir()
    fixed = _cantilever(tmp_path / "fixed", 0)
    g = sf.cantilever_wall(tmp_path / "mesh.msh", height=H, t=t, lc=t / 4)
    p = sf.params(g["regions"], [sf.material(0, E=30e9, nu=0.2, thickness=b)], structPlaneMode=0,
                  structSpringLabels=[g["base"]], structSpringKn=[kn], structSpringKs=[ks], structImpactLabel=g["face"],
                  structImpactY=[-1.0, H + 1.0], structImpactP=[q, q], structCtrlX=g["ctrl"][0], structCtrlY=g["ctrl"][1],
                  structDispMax=0.1, structNSteps=2, structPeakForce=q * H * b)
    r = sf.run_structure(tmp_path, p)
    theta = (q * b * H * H / 2) / (kn * b * t ** 3 / 12)
    u_s = q * b * H / (ks * b * t)
    extra = r["peak_displacement"] - fixed["peak_displacement"]
    assert rel(extra, theta * H + u_s) < 0.02, (extra, theta * H + u_s)
    assert abs(r["reaction_y"][-1]) < 1e-6 * r["force"][-1]
    assert r["reaction_x"][-1] == pytest.approx(-r["force"][-1], rel=1e-9)


# ---------------------------------------------------------------------------------------------
# 3. moment-curvature of a rectangular section (von Mises, plane stress)
# ---------------------------------------------------------------------------------------------
def test_moment_curvature_rectangular_section(tmp_path):
    """Beam L = 1 m, h = 0.2 m, b = 0.1 m, von Mises sigma_y = 250 MPa, plane stress; symmetry face
    x = 0 (ux = 0, a soft vertical spring removes the rigid mode), pure bending applied through an
    elastic block (same E, nu) by a linear end traction of resultant M = lambda * My.
    Curvature kappa = u_x(top fibre at x = L) / (L h/2).
    Checks: first yield at M/My = 1 (0.5 %); elastic slope kappa_y = 2 sigma_y/(E h) (0.5 %);
    M/My vs 3/2 - (kappa_y/kappa)^2/2 within 1.5 % for kappa > 1.5 kappa_y (measured <= 0.46 %);
    M/My at kappa = 10 kappa_y in [1.48, 1.51]; the cut moment at x = L/2 agrees with the applied
    moment to 0.1 % at first yield and within 3 % in the plastic range (measured <= 1.5 %), and its
    axial force is < 3 % of sigma_y b h (measured <= 1.7 %)."""
    L, h, E, nu, sy, b = 1.0, 0.2, 200e9, 0.3, 250e6, 0.1
    g = sf.bending_beam(tmp_path / "mesh.msh", length=L, h=h, block=h, lc=0.04)
    mats = [sf.material(1, E=E, nu=nu, sy=sy, thickness=b), sf.material(0, E=E, nu=nu, thickness=b)]
    p = sf.params(g["regions"], mats, structPlaneMode=0, structRollerXLabels=[g["sym"]],
                  structSpringLabels=[g["sym"]], structSpringKn=[0.0], structSpringKs=[1e6],
                  structImpactLabel=g["end"], structImpactY=[-h / 2, h / 2], structImpactP=[sy, -sy],
                  structCtrlX=L, structCtrlY=h / 2, structDispMax=-10.0, structNSteps=12,
                  structCutX0=[L / 2], structCutY0=[-h / 2], structCutX1=[L / 2], structCutY1=[h / 2])
    r = sf.run_structure(tmp_path, p)
    My = sf.section_My(sy, b, h)
    ky = 2 * sy / (E * h)
    lam = np.array(r["load_factor"])
    kappa = np.array(r["displacement"]) / (L * h / 2) / ky
    assert rel(r["first_yield_load_factor"], 1.0) < 0.005
    assert rel(kappa[1], 1.0) < 0.005  # the first step lands on first yield
    theory = np.where(kappa <= 1, kappa, 1.5 - 0.5 / np.maximum(kappa, 1e-12) ** 2)
    plastic = kappa > 1.5
    assert plastic.sum() >= 8
    err = np.abs(lam[plastic] / theory[plastic] - 1)
    assert err.max() < 0.015, list(zip(kappa[plastic], lam[plastic], theory[plastic]))
    assert kappa[-1] == pytest.approx(10.0, rel=1e-6)
    assert 1.48 <= lam[-1] <= 1.51
    # cut at L/2 from bottom to top: N = int sigma_nn, M = int sigma_nn * (s - len/2), i.e.
    # positive with the top fibre (towards the cut's end point) in tension
    m_cut = np.array(r["cut0_M"]) / My
    assert abs(m_cut[1] / lam[1] - 1) < 1e-3          # elastic: P1dc recovery exact
    assert np.max(np.abs(m_cut[1:] / lam[1:] - 1)) < 0.03   # plastic: measured <= 1.5 %
    # no axial force: elastic steps exact, plastic steps within 3 % of Np = sigma_y b h (the P1dc
    # recovery is inexact in elements crossed by the elastic-plastic boundary)
    assert abs(r["cut0_N"][1]) < 1e-6 * sy * b * h
    assert np.max(np.abs(r["cut0_N"])) < 0.03 * sy * b * h
    assert r["all_steps_converged"]


# ---------------------------------------------------------------------------------------------
# 4. thick cylinder under internal pressure (von Mises, plane strain)
# ---------------------------------------------------------------------------------------------
def test_thick_cylinder_limit_pressure(tmp_path):
    """Quarter ring a = 0.1 m, b = 0.2 m with symmetry rollers, von Mises sigma_y = 240 MPa,
    E = 200 GPa, nu = 0.3, plane strain, internal pressure. Limit pressure within 2 % of
    (2/sqrt 3) sigma_y ln(b/a) (measured -0.17 %); first yield within 1 % of the elastic value
    (sigma_y/sqrt 3)(1 - a^2/b^2)/sqrt(1 + k^2(1-2nu)^2/3), k = a^2/b^2 (measured +0.44 %), and within
    1.5 % of the textbook (sigma_y/sqrt 3)(1 - a^2/b^2); the whole ring is plastic at the end;
    a peak force above capacity is classified as collapse."""
    a, b, E, nu, sy, p0 = 0.1, 0.2, 200e9, 0.3, 240e6, 100e6
    g = sf.quarter_cylinder(tmp_path / "mesh.msh", a=a, b=b, lc=0.0125)
    p = sf.params(g["regions"], [sf.material(1, E=E, nu=nu, sy=sy)], structPlaneMode=1,
                  structRollerXLabels=[g["xsym"]], structRollerYLabels=[g["ysym"]], structImpactLabel=g["inner"],
                  structImpactY=[-0.01, a + 0.01], structImpactP=[p0, p0], structCtrlX=a, structCtrlY=0.0,
                  structDispMax=-8.0, structNSteps=20, structCapTol=0.01, structStopAtCapacity=True,
                  structPeakForce=1.2 * sf.thick_cylinder_limit(sy, a, b) * math.pi * a / 2)
    r = sf.run_structure(tmp_path, p)
    assert r["plane_mode"] == "plane_strain"
    p_lim = r["capacity_load_factor"] * p0
    p_fy = r["first_yield_load_factor"] * p0
    assert r["capacity_reached"]
    assert rel(p_lim, sf.thick_cylinder_limit(sy, a, b)) < 0.02, p_lim
    assert rel(p_fy, sf.thick_cylinder_first_yield(sy, a, b, nu)) < 0.01, p_fy
    assert rel(p_fy, sf.thick_cylinder_first_yield(sy, a, b)) < 0.015
    assert r["plastic_fraction"][-1] > 0.99
    assert r["damage_class"] == 2 and r["peak_displacement"] is None
    # force = pressure * inner arc length (polygonal arc: 0.1 %)
    assert rel(r["impact_force_ref"], p0 * math.pi * a / 2) < 2e-3


# ---------------------------------------------------------------------------------------------
# 5. homogeneous uniaxial blocks: plane mode, von Mises and Drucker-Prager matching
# ---------------------------------------------------------------------------------------------
C, PHI = 1e6, 35.0
_S, _C = math.sin(math.radians(PHI)), math.cos(math.radians(PHI))
FC_MC, FT_MC = 2 * C * _C / (1 - _S), 2 * C * _C / (1 + _S)
BLOCKS = [
    # id, structPlaneMode, material, structDpMatch, sign (-1 compression, +1 tension), limit stress
    ("vm-plane-stress", 0, sf.material(1, E=10e9, nu=0.25, sy=10e6), 0, -1, 10e6),
    ("vm-plane-strain", 1, sf.material(1, E=10e9, nu=0.25, sy=10e6), 0, -1, 2 / math.sqrt(3) * 10e6),
    ("dp-plane-strain-match", 1, sf.material(2, E=10e9, nu=0.25, c=C, phi=PHI), 0, -1, FC_MC),
    ("dp-plane-stress-compression", 0, sf.material(2, E=10e9, nu=0.25, c=C, phi=PHI), 3, -1, FC_MC),
    ("dp-plane-stress-tension", 0, sf.material(2, E=10e9, nu=0.25, c=C, phi=PHI), 3, +1, FT_MC),
    ("dp-plane-stress-psi0", 0, sf.material(2, E=10e9, nu=0.25, c=C, phi=PHI, psi=0.0), 3, -1, FC_MC),
]


@pytest.mark.parametrize("case", BLOCKS, ids=[c[0] for c in BLOCKS])
def test_uniaxial_block_limit_stress(tmp_path, case):
    """1 m square block on rollers (uy = 0 bottom, ux = 0 left), uniform pressure or tension on
    top, control = vertical displacement of the top corner. Limit stress within 0.5 % of:
    von Mises plane stress sigma_y; von Mises plane strain (2/sqrt 3) sigma_y (the out-of-plane
    stress builds up to the mean); Drucker-Prager with the plane-strain match in plane strain:
    Mohr-Coulomb fc = 2c cos(phi)/(1 - sin(phi)) (only reached once szz has evolved); with the
    uniaxial match in plane stress: fc in compression, ft = 2c cos(phi)/(1 + sin(phi)) in tension,
    also for non-associative flow (psi = 0). (phi = 35 deg: with phi = 30 deg the uniaxial match
    gives zero lateral plastic flow and a singular plateau, see the docs.)"""
    _, mode, mat, match, sign, limit = case
    g = sf.block(tmp_path / "mesh.msh", lc=0.5)
    p = sf.params(g["regions"], [mat], structPlaneMode=mode, structDpMatch=match,
                  structRollerXLabels=[g["left"]], structRollerYLabels=[g["bottom"]], structImpactLabel=g["top"],
                  structImpactY=[0.5, 1.5], structImpactP=[-sign * 1e6, -sign * 1e6],
                  structCtrlX=1.0, structCtrlY=1.0, structCtrlDirX=0.0, structCtrlDirY=float(sign),
                  structDispMax=-5.0, structNSteps=10)
    r = sf.run_structure(tmp_path, p)
    stress = r["capacity_load_factor"] * 1e6
    assert rel(stress, limit) < 0.005, (stress, limit)
    assert r["capacity_reached"] and r["all_steps_converged"]
    assert r["first_yield_load_factor"] * 1e6 <= stress * (1 + 1e-9)
    assert r["local_iteration_failures"] == 0


def test_dead_load_is_kept_during_impact(tmp_path):
    """von Mises block (plane stress, rollers) with a dead load of 0.4 sigma_y on top applied in 3
    steps, then the impact pressure on the same face: first yield and capacity of the impact are
    (1 - 0.4) sigma_y * w * t (0.5 %); the vertical reaction includes the dead load."""
    sy, t = 10e6, 0.2
    g = sf.block(tmp_path / "mesh.msh", lc=0.5)
    p = sf.params(g["regions"], [sf.material(1, E=10e9, nu=0.25, sy=sy, thickness=t)], structPlaneMode=0,
                  structRollerXLabels=[g["left"]], structRollerYLabels=[g["bottom"]], structSlabLabels=[g["top"]],
                  structSlabLoads=[0.4 * sy], structNDeadSteps=3, structImpactLabel=g["top"], structImpactY=[0.5, 1.5],
                  structImpactP=[1e6, 1e6], structCtrlX=1.0, structCtrlY=1.0, structCtrlDirX=0.0, structCtrlDirY=-1.0,
                  structDispMax=-5.0, structNSteps=5)
    r = sf.run_structure(tmp_path, p)
    expected = 0.6 * sy * g["w"] * t
    assert rel(r["first_yield_force"], expected) < 0.005
    assert rel(r["capacity"], expected) < 0.005
    assert not r["yield_under_dead_load"]
    assert r["dead_reaction_y"] == pytest.approx(0.4 * sy * g["w"] * t, rel=1e-9)
    assert r["reaction_y"][-1] == pytest.approx(0.4 * sy * g["w"] * t + r["force"][-1], rel=1e-6)


# ---------------------------------------------------------------------------------------------
# 6. portal frame: dead loads, capacity, mesh refinement, output files
# ---------------------------------------------------------------------------------------------
FRAME_MESHES = (0.15, 0.10, 0.075)


def _frame(workdir: Path, lc: float, peak=150e3):
    E, nu, sy, b = 30e9, 0.2, 20e6, 0.3
    g = sf.portal_frame(workdir / "mesh.msh", lc=lc)
    m = sf.material(1, E=E, nu=nu, rho=2500.0, sy=sy, thickness=b)
    p = sf.params(g["regions"], [m, m, m], structPlaneMode=0, structGravity=9.81, structFixedLabels=[g["base"]],
                  structSlabLabels=[g["slab"]], structSlabLoads=[10e3], structImpactLabel=g["impact"],
                  structImpactY=[g["hc"], g["hc"] + g["db"]], structImpactP=[1e5, 1e5],
                  structCtrlX=g["ctrl"][0], structCtrlY=g["ctrl"][1], structDispMax=-15.0, structNSteps=20,
                  structCapTol=0.02, structStopAtCapacity=True, structPeakForce=peak,
                  structCutX0=[0.0], structCutY0=[g["hc"] / 2], structCutX1=[g["wc"]], structCutY1=[g["hc"] / 2])
    r = sf.run_structure(workdir, p)
    return g, r, sy * b * g["wc"] ** 2 / g["hc"]   # sway mechanism 4 Mp / hc, Mp = sy b wc^2/4


def test_portal_frame_capacity_and_refinement(tmp_path):
    """Fixed-base portal frame (columns 0.3 x 2.5 m, beam 3 x 0.5 m, thickness 0.3 m, von Mises
    20 MPa, self-weight + 10 kPa slab load kept constant), lateral impact pressure on the beam end.
    Checks at 3 mesh sizes: dead-load reaction = total weight (1e-9); reaction_x = -force; capacity
    (plateau) within 10 % of the beam-theory sway mechanism 4 Mp/hc (the continuum is stiffer at
    the clamped base and the beam joint: measured +5.8 ... +6.9 %); the two finer meshes differ by
    < 1.5 %; the column shear at mid-height equals half the lateral force within 3 % at the end
    (measured 0.1 %); peak force 150 kN classified plastic; VTU files hold the fields."""
    caps = []
    for lc in FRAME_MESHES:
        wd = tmp_path / f"lc{lc}"
        wd.mkdir()
        g, r, ref = _frame(wd, lc)
        weight = 2500.0 * 9.81 * (2 * g["wc"] * g["hc"] + g["span"] * g["db"]) * 0.3 + 10e3 * g["span"] * 0.3
        assert r["dead_load_total_y"] == pytest.approx(-weight, rel=1e-9)
        assert r["dead_reaction_y"] == pytest.approx(weight, rel=1e-9)
        assert abs(r["dead_reaction_x"]) < 1e-6 * weight
        for f, rx in zip(r["force"], r["reaction_x"]):
            assert abs(f + rx) <= 1e-6 * max(1.0, abs(f))
        assert r["capacity_reached"], r["termination"]
        assert 0.0 < rel(r["capacity"], ref) < 0.10 and r["capacity"] > ref
        assert r["first_yield_force"] < 150e3 < r["capacity"]
        # structural yield (secant stiffness down 5 %) lies between local first yield and capacity;
        # the damage class compares the demand with it
        assert r["first_yield_force"] < r["structural_yield_force"] < r["capacity"]
        expected = 0 if 150e3 < r["structural_yield_force"] else 1
        assert r["damage_class"] == expected
        # mid-height cut of the left column (left -> right, t = +x, n = +y): V = int sigma_xy,
        # the force the part below the cut receives from above; at collapse both columns carry
        # the plastic-hinge shear 2 Mp/hc, i.e. half the lateral force
        v_left = r["cut0_V"][-1]
        assert rel(v_left, r["force"][-1] / 2) < 0.03
        caps.append(r["capacity"])
    assert rel(caps[2], caps[1]) < 0.015, caps
    # output files of the last run
    import meshio
    wd = tmp_path / f"lc{FRAME_MESHES[-1]}"
    for name in ("structure_final.vtu", "structure_peak.vtu"):
        m = meshio.read(wd / name)
        assert "displacement" in m.point_data
        for field in ("von_mises", "eq_plastic_strain", "yielded"):
            assert field in m.cell_data
        vm = m.cell_data["von_mises"][0]
        assert vm.max() <= 20e6 * (1 + 1e-6)
    peak = meshio.read(wd / "structure_peak.vtu")
    final = meshio.read(wd / "structure_final.vtu")
    assert peak.cell_data["eq_plastic_strain"][0].max() < final.cell_data["eq_plastic_strain"][0].max()
    rows = list(csv.DictReader(open(wd / "curve.csv")))
    r = json.loads((wd / "result.json").read_text())
    assert len(rows) == len(r["force"])
    assert float(rows[-1]["force_N"]) == pytest.approx(r["force"][-1], rel=1e-9)
    # the peak force lands on a step (secant landing within 0.1 %)
    assert min(abs(f - 150e3) for f in r["force"]) < 150.0


# ---------------------------------------------------------------------------------------------
# 6b. textbook members against plastic hinge theory: fixed base against plane-section supports
# ---------------------------------------------------------------------------------------------
MEMBER_SY, MEMBER_T, MEMBER_H = 20e6, 0.25, 3.0
MEMBER_MP = MEMBER_SY * MEMBER_T ** 2 / 4.0   # N m per m of width


def _member(workdir: Path, kind: str, support: str, n: int) -> tuple[dict, float]:
    """Wall 3 m x 0.25 m, plane stress, von Mises 20 MPa, unit thickness, under a lateral pressure
    on its face x = 0, n elements through its thickness; run to the plateau. Returns the result
    and the plastic hinge collapse force of beam theory (N per m of width).
    kind: cantilever (uniform), triangular (cantilever, pressure largest at the base),
    propped (base clamped, top held sideways), fixed_fixed (clamped at both ends)."""
    t, H, Mp = MEMBER_T, MEMBER_H, MEMBER_MP
    workdir.mkdir(parents=True, exist_ok=True)
    g = sf.supported_wall(workdir / "mesh.msh", height=H, t=t, lc=t / n)
    clamps = [g["base"], g["top"]] if kind == "fixed_fixed" else [g["base"]]
    over = dict(structPlaneMode=0, structImpactLabel=g["face"], structImpactY=[0.0, H],
                structImpactP=[1e4, 0.0] if kind == "triangular" else [1e4, 1e4],
                structCtrlX=t / 2, structCtrlY=H, structDispMax=-15.0, structNSteps=20,
                structCapTol=0.01, structStopAtCapacity=True)
    over["structFixedLabels" if support == "fixed" else "structSectionLabels"] = clamps
    if kind == "propped":
        over.update(structRollerXLabels=[g["top"]], structCtrlY=0.6 * H)
    elif kind == "fixed_fixed":
        over.update(structCtrlY=0.5 * H)
    ref = {"cantilever": 2 * Mp / H,                        # q H^2 / 2 = Mp
           "triangular": 3 * Mp / H,                        # resultant at H / 3
           "propped": 2 * (3 + 2 * math.sqrt(2)) * Mp / H,  # q_c = 11.66 Mp / H^2
           "fixed_fixed": 16 * Mp / H}[kind]                # q_c = 16 Mp / H^2
    m = sf.material(1, E=30e9, nu=0.2, sy=MEMBER_SY, thickness=1.0)
    r = sf.run_structure(workdir, sf.params(g["regions"], [m], **over))
    assert r["capacity_reached"], r["termination"]
    for f, rx in zip(r["force"], r["reaction_x"]):
        assert abs(f + rx) <= 1e-6 * max(1.0, abs(f))
    return r, ref


def test_plane_section_support_against_plastic_hinge_theory(tmp_path):
    """Cantilever wall under a uniform pressure, 4 elements through its thickness: bonded to a
    rigid base (u = 0) its collapse force lies 4.9 % above the hinge mechanism 2 Mp/H, because the
    bond stops the hinge zone's lateral expansion; on a plane-section support (uy = 0, mean ux = 0,
    free to expand along the base) 3.1 % (docs/structure-solver.md, Textbook members). A solver
    that ties every base node sideways gives the fixed value for both, and one that frees the base
    (no tie) has no equilibrium."""
    fixed, ref = _member(tmp_path / "fixed", "cantilever", "fixed", 4)
    section, _ = _member(tmp_path / "section", "cantilever", "plane_section", 4)
    assert section["section_tied_pieces"] == 1 and fixed["section_tied_pieces"] == 0
    assert 0.0 < section["capacity"] / ref - 1.0 < 0.035, section["capacity"] / ref
    assert fixed["capacity"] / section["capacity"] - 1.0 > 0.01, (fixed["capacity"], section["capacity"])
    # the same elastic stiffness to within the base's lateral freedom (it is no softer support)
    assert rel(section["initial_stiffness"], fixed["initial_stiffness"]) < 0.03


def test_plane_section_ties_each_footing_apart(tmp_path):
    """The portal frame's two column bases share one label: each is tied on its own (2 pieces),
    and the collapse force lies above the sway mechanism 4 Mp/hc by less than on a bonded base."""
    E, nu, sy, b = 30e9, 0.2, 20e6, 0.3
    caps = {}
    for support in ("fixed", "plane_section"):
        wd = tmp_path / support
        wd.mkdir()
        g = sf.portal_frame(wd / "mesh.msh", lc=0.15)
        m = sf.material(1, E=E, nu=nu, sy=sy, thickness=b)
        key = "structFixedLabels" if support == "fixed" else "structSectionLabels"
        p = sf.params(g["regions"], [m, m, m], **{key: [g["base"]]}, structImpactLabel=g["impact"],
                      structImpactY=[g["hc"], g["hc"] + g["db"]], structImpactP=[1e5, 1e5],
                      structCtrlX=g["ctrl"][0], structCtrlY=g["ctrl"][1], structDispMax=-15.0,
                      structNSteps=20, structCapTol=0.01, structStopAtCapacity=True)
        r = sf.run_structure(wd, p)
        assert r["capacity_reached"], r["termination"]
        assert r["section_tied_pieces"] == (2 if support == "plane_section" else 0)
        caps[support] = r["capacity"] / (sy * b * g["wc"] ** 2 / g["hc"])
    assert 1.0 < caps["plane_section"] < caps["fixed"] < 1.10, caps


@pytest.mark.slow
def test_textbook_members_converge_above_plastic_hinge_theory(tmp_path):
    """Plane-section supports, 4 and 8 elements through the thickness (measured at 8, ratio to
    beam theory): cantilever 1.029, propped 1.024, triangular 1.040, fixed-fixed 1.041. The
    continuum's hinge is not uniaxial: its zone is held plane by the support and by the
    material beside it, which beam theory ignores. The excess shrinks with the mesh, more slowly
    where the moment falls off steeply from the hinge (triangular pressure, clamped ends)."""
    bounds = {"cantilever": 0.03, "propped": 0.03, "triangular": 0.045, "fixed_fixed": 0.045}
    for kind, bound in bounds.items():
        ratios = []
        for n in (4, 8):
            r, ref = _member(tmp_path / f"{kind}-{n}", kind, "plane_section", n)
            ratios.append(r["capacity"] / ref)
        assert 1.0 < ratios[1] < 1.0 + bound, (kind, ratios)
        assert abs(ratios[1] - ratios[0]) < 0.01, (kind, ratios)


# ---------------------------------------------------------------------------------------------
# 7. input checks
# ---------------------------------------------------------------------------------------------
def test_missing_material_region_is_an_error(tmp_path):
    g = sf.block(tmp_path / "mesh.msh", lc=0.5)
    p = sf.params([7], [sf.material(0)], structRollerXLabels=[g["left"]], structRollerYLabels=[g["bottom"]],
                  structImpactLabel=g["top"], structImpactY=[0.5, 1.5], structImpactP=[1e6, 1e6],
                  structCtrlX=1.0, structCtrlY=1.0, structCtrlDirX=0.0, structCtrlDirY=-1.0, structDispMax=0.001, structNSteps=1)
    with pytest.raises(FreeFemRuntimeError, match="no material"):
        sf.run_structure(tmp_path, p)
