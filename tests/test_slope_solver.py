"""Verification of the stage-1 slope solver (freefem_scripts/slope.edp, lib/mohr_coulomb.idp).

References: /work/shared/reference/README.md, "Slope plasticity". Each test states its tolerance.
Run: .venv/bin/python -m pytest tests/test_slope_solver.py -q
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from orchestrator import freefem

import slope_fixtures as sf

pytestmark = pytest.mark.skipif(
    shutil.which("FreeFem++") is None and shutil.which("freefem++") is None,
    reason="FreeFem++ is not installed",
)

G = 9.81
BETA, Z_SLIP = 30.0, 5.0                     # infinite slope of the reference README
H_STRIP = Z_SLIP * math.cos(math.radians(BETA))  # slip depth measured normal to the slope
RHO_20KN = 20.0e3 / G                        # gamma = 20 kN/m3
C_REF, PHI_REF = 5.0e3, 35.0


# ---------------------------------------------------------------------------------------------
# 1. The stress update itself (lib/mohr_coulomb.idp), point by point
# ---------------------------------------------------------------------------------------------
RETURN_DRIVER = r"""
load "Element_QF"
load "slidepm_slope"
include "json.idp"
include "mohr_coulomb.idp"
mesh Th = square(20, 20);
fespace Qh(Th, FEQF2);
int nq = Qh.ndof;
randinit(11);
Qh sx, sy, sxy, sz, kb, gm, co, sf, cf, sp, md, ee, nn;
Qh d11, d12, d13, d21, d22, d23, d31, d32, d33;
int[int] assoc(nq); assoc = 0;
for (int i = 0; i < nq; i++) {
  real e = 1e7 * (1 + 9 * randreal1()), nu = 0.45 * randreal1();
  ee[][i] = e; nn[][i] = nu;
  kb[][i] = e / (3 * (1 - 2 * nu)); gm[][i] = e / (2 * (1 + nu));
  int kind = i % 5;
  real phi = 45 * randreal1(), psi = phi * randreal1();
  if (kind == 0) { phi = 0; psi = 0; }
  if (kind == 1) { psi = phi; }
  co[][i] = 2e4 * randreal1();
  if (kind == 4 && randreal1() < 0.2) { co[][i] = 1e20; phi = 0; psi = 0; }
  if (kind <= 1) assoc[i] = 1;
  sf[][i] = sin(phi * pi / 180); cf[][i] = cos(phi * pi / 180); sp[][i] = sin(psi * pi / 180);
  real sc = 1e5;
  sx[][i] = sc * (randreal1() - 0.7); sy[][i] = sc * (randreal1() - 0.7);
  sxy[][i] = 0.5 * sc * (randreal1() - 0.5); sz[][i] = sc * (randreal1() - 0.7);
  if (i % 7 == 0) sxy[][i] = 0;
  if (i % 11 == 0) { sy[][i] = sx[][i]; sxy[][i] = 0; }
}
Qh tx = sx, ty = sy, txy = sxy, tz = sz;
d11 = 1; d12 = 2; d13 = 3; d21 = 4; d22 = 5; d23 = 6; d31 = 7; d32 = 8; d33 = 9;
// the compiled twin (plugins/slidepm_slope.cpp) on the same trial states, the tangent prefilled
real[int] kS(4 * nq), kM(6 * nq), kD(9 * nq), kOut(1), kPar = [1e-10];
kS(0:nq - 1) = sx[]; kS(nq:2 * nq - 1) = sy[]; kS(2 * nq:3 * nq - 1) = sxy[]; kS(3 * nq:4 * nq - 1) = sz[];
kM(0:nq - 1) = kb[]; kM(nq:2 * nq - 1) = gm[]; kM(2 * nq:3 * nq - 1) = co[];
kM(3 * nq:4 * nq - 1) = sf[]; kM(4 * nq:5 * nq - 1) = cf[]; kM(5 * nq:6 * nq - 1) = sp[];
for (int j = 0; j < 9; j++) kD(j * nq:(j + 1) * nq - 1) = j + 1;
int kYielded = slpmMohrCoulombReturn(kS, kM, kD, kOut, kPar);
mcReturnVec(Qh, sx, sy, sxy, sz, kb, gm, co, sf, cf, sp, 1e-10, d11, d12, d13, d21, d22, d23, d31, d32, d33, md)

real[int] st(4), dt(9), wk(15), sp2(4), sm2(4), dtmp(9);
real[int] modes(5); modes = 0;
real errVec = 0, errVecD = 0, maxYield = 0, errFD = 0, maxVI = 0, maxRe = 0, errKer = 0, errKerD = 0;
int mismatch = 0, nFD = 0, nVI = 0, kerMismatch = 0, nYielded = 0;
func int trial(int i, real[int] & eps, real[int] & out) {
  real lam = kb[][i] - 2 * gm[][i] / 3;
  out[0] = tx[][i] + (lam + 2 * gm[][i]) * eps[0] + lam * eps[1];
  out[1] = ty[][i] + lam * eps[0] + (lam + 2 * gm[][i]) * eps[1];
  out[2] = txy[][i] + gm[][i] * eps[2];
  out[3] = tz[][i] + lam * (eps[0] + eps[1]);
  return 0;
}
// (a - b) : C : (c - b) with the isotropic compliance C (plane strain stress vectors)
func real energyDot(int i, real[int] & a, real[int] & b, real[int] & c) {
  real e = ee[][i], nu = nn[][i];
  real u0 = a[0] - b[0], u1 = a[1] - b[1], u2 = a[2] - b[2], u3 = a[3] - b[3];
  real v0 = c[0] - b[0], v1 = c[1] - b[1], v2 = c[2] - b[2], v3 = c[3] - b[3];
  return ((1 + nu) * (u0 * v0 + u1 * v1 + u3 * v3 + 2 * u2 * v2) - nu * (u0 + u1 + u3) * (v0 + v1 + v3)) / e;
}
real[int] eps0 = [0, 0, 0];
for (int i = 0; i < nq; i++) {
  trial(i, eps0, st);
  dt = 0;
  int m = mcReturn(st, dt, wk, kb[][i], gm[][i], co[][i], sf[][i], cf[][i], sp[][i], 1e-10);
  modes[m] += 1;
  if (abs(m - md[][i]) > 0.1) mismatch++;
  if (abs(m - kOut[i]) > 0.1 || abs((m == 4) - kOut[nq + i]) > 0.1) kerMismatch++;
  if (m > 0) nYielded++;
  real sc = abs(tx[][i]) + abs(ty[][i]) + abs(txy[][i]) + abs(tz[][i]) + min(co[][i], 1e6);
  real[int] sv = [sx[][i], sy[][i], sxy[][i], sz[][i]];
  for (int j = 0; j < 4; j++) errVec = max(errVec, abs(sv[j] - st[j]) / sc);
  for (int j = 0; j < 4; j++) errKer = max(errKer, abs(kS[j * nq + i] - st[j]) / sc);
  for (int j = 0; j < 9; j++) errKerD = max(errKerD, abs(kD[j * nq + i] - (m > 0 ? dt[j] : j + 1.0)) / gm[][i]);
  if (m > 0) {
    real[int] dv = [d11[][i], d12[][i], d13[][i], d21[][i], d22[][i], d23[][i], d31[][i], d32[][i], d33[][i]];
    for (int j = 0; j < 9; j++) errVecD = max(errVecD, abs(dv[j] - dt[j]) / gm[][i]);
    maxYield = max(maxYield, mcYield(st, co[][i], sf[][i], cf[][i]) / sc);
    // returning the returned stress again changes nothing
    real[int] again = st;
    int m2 = mcReturn(again, dtmp, wk, kb[][i], gm[][i], co[][i], sf[][i], cf[][i], sp[][i], 1e-10);
    for (int j = 0; j < 4; j++) maxRe = max(maxRe, abs(again[j] - st[j]) / sc);
    // consistent tangent against central differences of the whole update
    real hh = 1e-8;
    for (int j = 0; j < 3; j++) {
      real[int] ep = eps0, em = eps0;
      ep[j] = hh; em[j] = -hh;
      trial(i, ep, sp2); trial(i, em, sm2);
      int mp = mcReturn(sp2, dtmp, wk, kb[][i], gm[][i], co[][i], sf[][i], cf[][i], sp[][i], 1e-10);
      int mm = mcReturn(sm2, dtmp, wk, kb[][i], gm[][i], co[][i], sf[][i], cf[][i], sp[][i], 1e-10);
      if (mp != m || mm != m) continue;
      nFD++;
      for (int k = 0; k < 3; k++) errFD = max(errFD, abs((sp2[k] - sm2[k]) / (2 * hh) - dt[3 * k + j]) / gm[][i]);
    }
    // associated flow: closest point in the energy norm, (trial - s) : C : (s* - s) <= 0 for
    // admissible s* (here: returns of random stresses with the same material)
    if (assoc[i] && co[][i] < 1e10) {
      real[int] tr(4);
      trial(i, eps0, tr);
      for (int k = 0; k < 20; k++) {
        real[int] ss = [1e5 * (randreal1() - 0.7), 1e5 * (randreal1() - 0.7), 5e4 * (randreal1() - 0.5), 1e5 * (randreal1() - 0.7)];
        int mk = mcReturn(ss, dtmp, wk, kb[][i], gm[][i], co[][i], sf[][i], cf[][i], sp[][i], 1e-10);
        real vi = energyDot(i, tr, st, ss);
        real nt = sqrt(abs(energyDot(i, tr, st, tr))), ns = sqrt(abs(energyDot(i, ss, st, ss)));
        maxVI = max(maxVI, vi / (nt * ns + 1e-300));
        nVI++;
      }
    }
  }
}
ofstream jf("result.json");
jsonBegin(jf);
jsonArray(jf, "modes", modes);
jsonInt(jf, "mismatch", mismatch);
jsonInt(jf, "kernel_mismatch", kerMismatch);
jsonInt(jf, "kernel_yielded", kYielded);
jsonInt(jf, "yielded", nYielded);
jsonNumber(jf, "err_kernel_stress", errKer);
jsonNumber(jf, "err_kernel_tangent", errKerD);
jsonNumber(jf, "err_vec_stress", errVec);
jsonNumber(jf, "err_vec_tangent", errVecD);
jsonNumber(jf, "max_yield_after_return", maxYield);
jsonNumber(jf, "max_change_on_second_return", maxRe);
jsonNumber(jf, "err_tangent_fd", errFD);
jsonInt(jf, "n_fd", nFD);
jsonNumber(jf, "max_variational_inequality", maxVI);
jsonInt(jf, "n_vi", nVI);
jsonEnd(jf, "mohr_coulomb_check");
"""


def test_return_mapping_point_by_point(tmp_path):
    """mcReturn / mcReturnVec / the compiled slpmMohrCoulombReturn on ~2400 random trial states
    (Tresca, associated and non-associated Mohr-Coulomb, elastic layer): all five branches
    occur; the vectorised and the compiled updates agree with the scalar one to 1e-12 (the
    compiled one in every branch, its tangent left as given where the point is elastic); returned stresses lie on the yield surface (1e-10); the
    consistent tangent matches central differences (1e-5 of G); for associated flow the result
    is the closest point in the energy norm (variational inequality, 1e-8)."""
    scripts = tmp_path / "scripts"
    scripts.mkdir()
    (scripts / "mc_check.edp").write_text(RETURN_DRIVER)
    work = tmp_path / "run"
    work.mkdir()
    freefem.run_script("mc_check.edp", work, timeout=120, override_dirs=[scripts])
    r = json.loads((work / "result.json").read_text())
    modes = r["modes"]
    assert all(n >= 10 for n in modes), f"every branch must be exercised: {modes}"
    assert r["mismatch"] == 0
    assert r["kernel_mismatch"] == 0 and r["kernel_yielded"] == r["yielded"] > 0
    assert r["err_kernel_stress"] < 1e-12
    assert r["err_kernel_tangent"] < 1e-10
    assert r["err_vec_stress"] < 1e-12
    assert r["err_vec_tangent"] < 1e-10
    assert r["max_yield_after_return"] < 1e-10
    assert r["max_change_on_second_return"] < 1e-10
    assert r["n_fd"] > 1000
    assert r["err_tangent_fd"] < 1e-5
    assert r["n_vi"] > 1000
    assert r["max_variational_inequality"] < 1e-8


# ---------------------------------------------------------------------------------------------
# 2. Elastic soil column under gravity
# ---------------------------------------------------------------------------------------------
def _column(tmp_path, layer, **kw):
    params = sf.slope_params([layer], slopeWriteQuadrature=True, slopeMaxSteps=1, **kw)
    r = sf.run_slope(tmp_path, lambda p: sf.rectangle_mesh(p, 2.0, 10.0, 3, 12, structured=False),
                     params)
    return r, sf.read_quadrature(tmp_path)


@pytest.mark.parametrize("model", [0, 1])
def test_elastic_column_dry(tmp_path, model):
    """Laterally constrained column (rollers at the sides, fixed base), gravity switch-on, dry:
    sigma_v = -gamma z and sigma_h = sigma_zz = nu / (1 - nu) sigma_v at every quadrature point
    to 1e-9 of gamma H (P2 displacements represent the exact linear stress field). model 1 is
    a Mohr-Coulomb layer too strong to yield: it must give the same."""
    rho, nu, height = 1900.0, 0.3, 10.0
    layer = sf.soil_layer(model=model, young=3e7, poisson=nu, density=rho, cohesion=1e6,
                          friction=30.0)
    r, q = _column(tmp_path, layer, slopeWaterDepthStart=100.0)
    assert r["initial_state_converged"] and r["initial_stress"] == "gravity_switch_on"
    scale = rho * G * height
    sv = -rho * G * (height - q["y"])
    assert np.max(np.abs(q["syy"] - sv)) < 1e-9 * scale
    assert np.max(np.abs(q["sxx"] - nu / (1 - nu) * sv)) < 1e-9 * scale
    assert np.max(np.abs(q["szz"] - nu / (1 - nu) * sv)) < 1e-9 * scale
    assert np.max(np.abs(q["sxy"])) < 1e-9 * scale
    assert np.max(q["plastic_strain"]) == 0.0
    # the weight carried by the base: integral of sigma_v is gamma H^2 / 2 per m width
    assert abs(np.sum(q["weight"] * q["syy"]) / 2.0 + rho * G * height**2 / 2) < 1e-9 * scale * height


def test_elastic_column_with_water_table(tmp_path):
    """Same column, hydrostatic water table 4 m below the top, saturated density below it:
    effective sigma'_v = -(integral of gamma) + u, sigma'_h = nu/(1-nu) sigma'_v (1e-6 of the
    scale: the kink of u at the table lies inside elements), total = effective - u."""
    rho, rho_sat, nu, height, depth = 1800.0, 2100.0, 0.25, 10.0, 4.0
    layer = sf.soil_layer(model=0, young=3e7, poisson=nu, density=rho, density_sat=rho_sat)
    r, q = _column(tmp_path, layer, slopeWaterDepthStart=depth)
    yw = height - depth
    u = 1000.0 * G * np.maximum(yw - q["y"], 0.0)
    total_v = -G * (rho * np.minimum(height - q["y"], depth) + rho_sat * np.maximum(yw - q["y"], 0.0))
    scale = rho_sat * G * height
    assert np.max(np.abs(q["pore_pressure"].clip(min=0) - u)) < 1e-6 * scale
    # The FE solution is the projection of a field with a kink: compare in the mean (weighted
    # L2) and pointwise with a looser bound.
    err_v = q["syy"] - (total_v + u)
    err_h = q["sxx"] - nu / (1 - nu) * (total_v + u)
    l2 = lambda e: math.sqrt(np.sum(q["weight"] * e**2) / np.sum(q["weight"]))
    assert l2(err_v) < 1e-3 * scale and l2(err_h) < 2e-3 * scale
    assert np.max(np.abs(err_v)) < 1e-2 * scale
    # Discrete equilibrium with the test function v = (0, y): sum_q w (sigma'_yy - u) =
    # -g sum_q w rho_q y_q, rho_q the density used at each point (saturated where u > 0).
    rho_q = np.where(q["pore_pressure"] > 0, rho_sat, rho)
    lhs = np.sum(q["weight"] * (q["syy"] - q["pore_pressure"].clip(min=0)))
    rhs = -G * np.sum(q["weight"] * rho_q * q["y"])
    assert abs(lhs - rhs) < 1e-6 * abs(rhs)


def test_k0_procedure_column(tmp_path):
    """K0 procedure on a dry level column: sigma'_h = K0 sigma'_v with K0 = 0.6 (not the
    elastic nu/(1-nu) = 0.43), already in equilibrium: no displacement (< 1e-9 m)."""
    rho = 2000.0
    layer = sf.soil_layer(model=1, young=1e7, poisson=0.3, density=rho, cohesion=2e4,
                          friction=30.0, k0=0.6)
    r, q = _column(tmp_path, layer, slopeInitialStress=1, slopeWaterDepthStart=100.0)
    assert r["initial_stress"] == "k0_procedure" and r["initial_state_converged"]
    sv = -rho * G * (10.0 - q["y"])
    scale = rho * G * 10.0
    assert np.max(np.abs(q["syy"] - sv)) < 1e-6 * scale
    assert np.max(np.abs(q["sxx"] - 0.6 * sv)) < 1e-6 * scale
    assert r["max_displacement_converged"] < 1e-9


# ---------------------------------------------------------------------------------------------
# 3. Infinite slope, strength reduction and water rise
# ---------------------------------------------------------------------------------------------
def _strip_params(m, dilation=None, **kw):
    layer = sf.soil_layer(young=2e7, poisson=0.3, density=RHO_20KN, cohesion=C_REF,
                          friction=PHI_REF, dilation=dilation)
    base = dict(slopeMode=1, slopeGravityAngle=BETA, slopePeriodic=True, slopePoreMode=1,
                slopePoreFactor=math.cos(math.radians(BETA)), slopeWaterDepthStart=(1 - m) * H_STRIP,
                slopeSrfStart=0.5, slopeSrfStep=0.1, slopeSrfTol=0.005)
    base.update(kw)
    return sf.slope_params([layer], **base)


def _strip_mesh(ny):
    return lambda p: sf.rectangle_mesh(p, 1.0, H_STRIP, 2, ny)


@pytest.mark.parametrize("m, reference", [(0.0, 1.328), (0.5, 1.031), (1.0, 0.733)])
def test_infinite_slope_strength_reduction(tmp_path, m, reference):
    """Slope-parallel strip (depth z = 5 m vertical, beta = 30 deg, periodic along the slope,
    rigid rough base, gravity turned by beta, parallel seepage u = gamma_w cos(beta) (m H - n)),
    associated flow: the factor of safety found by strength reduction is within 5 % of the
    limit-equilibrium value (README: 1.328, 1.031, 0.733), and the bracket is narrower than
    the tolerance."""
    assert abs(sf.infinite_slope_fs(C_REF, PHI_REF, 20e3, Z_SLIP, BETA, m) - reference) < 1e-3
    r = sf.run_slope(tmp_path, _strip_mesh(16), _strip_params(m))
    assert r["analysis_mode"] == "strength_reduction" and r["failed"]
    lo, hi = r["factor_of_safety_converged"], r["factor_of_safety_diverged"]
    assert 0 < hi - lo <= 0.005 + 1e-9
    fs = 0.5 * (lo + hi)
    assert abs(fs - reference) / reference < 0.05, (fs, reference)


def _davis_fs(m):
    """Strength reduction with psi = 0: in simple shear (the strip cannot stretch along the
    slope) a non-associated Mohr-Coulomb layer fails at the Davis (1968) strength
    c* = c cos(phi), tan(phi*) = sin(phi) (for psi = 0), applied to the reduced c/F, phi_F."""
    from scipy.optimize import brentq

    b = math.radians(BETA)

    def g(f):
        pf = math.atan(math.tan(math.radians(PHI_REF)) / f)
        cs, ts = C_REF / f * math.cos(pf), math.sin(pf)
        return cs / (20e3 * Z_SLIP * math.sin(b) * math.cos(b)) + (1 - m * 9.81e3 / 20e3) * ts / math.tan(b) - 1

    return brentq(g, 0.3, 3.0)


def test_infinite_slope_non_associated(tmp_path):
    """psi = 0 (non-associated): the strip must fail near the Davis value (1.129 for m = 0,
    within 5 %), clearly below the associated / limit-equilibrium 1.328. This exercises the
    non-associated return and tangent; the answer depends on the iteration cap (see docs)."""
    davis = _davis_fs(0.0)
    r = sf.run_slope(tmp_path, _strip_mesh(8), _strip_params(0.0, dilation=0.0))
    fs = 0.5 * (r["factor_of_safety_converged"] + r["factor_of_safety_diverged"])
    assert abs(fs - davis) / davis < 0.05, (fs, davis)
    assert fs < 0.9 * 1.328


def test_infinite_slope_water_rise(tmp_path):
    """Water-rise mode on the same strip (associated): the water table (parallel to the slope)
    rises from the slip plane; the critical height ratio m_crit = 1 - d_crit / H must give a
    limit-equilibrium factor of safety of 1 within 3 % (m_crit exact = 0.552)."""
    params = _strip_params(0.0, slopeMode=0, slopeWaterDepthStart=H_STRIP,
                           slopeWaterDepthStep=0.5, slopeWaterDepthTol=0.02)
    r = sf.run_slope(tmp_path, _strip_mesh(16), params)
    assert r["analysis_mode"] == "water_rise" and r["failed"]
    d_lo, d_hi = r["critical_water_depth_diverged"], r["critical_water_depth_converged"]
    assert 0 < d_hi - d_lo <= 0.02 + 1e-9
    m_crit = 1 - 0.5 * (d_lo + d_hi) / H_STRIP
    m_exact = sf.infinite_slope_critical_m(C_REF, PHI_REF, 20e3, Z_SLIP, BETA)
    assert abs(m_exact - 0.552) < 1e-3
    f_at_m = sf.infinite_slope_fs(C_REF, PHI_REF, 20e3, Z_SLIP, BETA, m_crit)
    assert abs(f_at_m - 1.0) < 0.03, (m_crit, m_exact)
    # outputs of a failure: both fields and the jump table
    work = Path(r["_workdir"])
    jump = np.genfromtxt(work / "displacement_jump.csv", delimiter=",", names=True)
    assert jump.dtype.names == ("x_m", "y_m", "ux_jump_m", "uy_jump_m", "jump_m")
    # the strip slides as a block over the base: the jump grows from the base to the top
    top = jump["jump_m"][jump["y_m"] > 0.9 * H_STRIP].mean()
    bottom = jump["jump_m"][jump["y_m"] < 0.05 * H_STRIP].mean()
    assert top > 10 * bottom and top > 0


@pytest.mark.parametrize("setup", ["periodic strip, strength reduction",
                                   "footing, displacement control"])
def test_the_compiled_kernels_give_the_scripts_answers(tmp_path, setup):
    """plugins/slidepm_slope.cpp: the compiled stress update and Newton matrix
    (slopeStressKernel, slopeTangentKernel = 1) against the script's mcReturnVec and varf vTan
    (= 0), on a periodic strip with psi = 0 (the strain matrices carry the periodic dofs; the
    tangent is not symmetric) taken to failure by strength reduction, and on the Prandtl
    footing's prescribed displacements (constrained rows): the same bracket, step by step the
    same iterations, the answers to 1e-9. A tangent 1 % off, or transposed, changes the
    iterations. The compiled path is run with FreeFEM's MUMPS solver and with the kept analysis
    of plugins/slidepm_mumps.cpp (one analysis for the whole run, in LU: the constrained rows
    are identity rows, so even the footing's associated flow gives an unsymmetric matrix)."""
    if setup.startswith("periodic"):
        params, mesh = _strip_params(0.5, dilation=0.0), _strip_mesh(8)   # psi = 0: D not symmetric
        keys = ["factor_of_safety_converged", "factor_of_safety_diverged"]
    else:
        layer = sf.soil_layer(young=1e8, poisson=0.3, density=0.0, cohesion=1.0e5, friction=0.0,
                              dilation=0.0)
        params = sf.slope_params([layer], slopeMode=2, slopePoreMode=1, slopePoreFactor=0.0,
                                 slopeFootingDisp=0.02, slopeFootingSteps=2)
        mesh = lambda p: sf.footing_mesh(p, 1.0, 6.0, 4.0, 0.1, 0.8)
        keys = ["footing_pressure"]
    runs = {}
    paths = {"script": (0, 0), "compiled": (1, 0)}
    if freefem.plugin_build_arguments("slidepm_mumps"):
        paths["kept analysis"] = (1, 1)
    for name, (kernel, kept) in paths.items():
        runs[name] = sf.run_slope(tmp_path / name.replace(" ", "-"), mesh,
                                  dict(params, slopeStressKernel=kernel, slopeTangentKernel=kernel,
                                       slopeKeptAnalysis=kept))
    r0 = runs["script"]
    assert len(r0["step_iterations"]) > 2 and r0["n_analyses"] == r0["n_kept_factorisations"] == 0
    for name, r1 in runs.items():
        assert r0["step_iterations"] == r1["step_iterations"], name
        for key in keys:
            assert np.allclose(r1[key], r0[key], rtol=1e-9, atol=0), (name, key)
        assert r1["max_displacement_converged"] == pytest.approx(
            r0["max_displacement_converged"], rel=1e-8), name
    if "kept analysis" in runs:
        kept = runs["kept analysis"]
        assert kept["n_analyses"] == 1
        assert kept["n_kept_factorisations"] >= sum(kept["step_iterations"])


# ---------------------------------------------------------------------------------------------
# 4. Prandtl strip footing
# ---------------------------------------------------------------------------------------------
def test_prandtl_footing(tmp_path):
    """Smooth rigid strip footing (half width 1 m, half model 6 m x 4 m, refined to 0.05 m at
    the footing edge, 650 P2 triangles) on weightless Tresca soil (phi = psi = 0,
    c = 100 kPa, E = 1000 c), pushed down 0.05 m in 5 displacement-controlled steps: the mean
    pressure reaches (2 + pi) c within 5 % and has levelled off (last step < 0.5 % change)."""
    c = 1.0e5
    layer = sf.soil_layer(young=1e8, poisson=0.3, density=0.0, cohesion=c, friction=0.0,
                          dilation=0.0)
    params = sf.slope_params([layer], slopeMode=2, slopePoreMode=1, slopePoreFactor=0.0,
                             slopeFootingDisp=0.05, slopeFootingSteps=5)
    r = sf.run_slope(tmp_path, lambda p: sf.footing_mesh(p, 1.0, 6.0, 4.0, 0.05, 0.5), params)
    q = np.array(r["footing_pressure"]) / c
    assert len(q) == 5 and not r["failed"]
    assert abs(q.max() - (2 + math.pi)) / (2 + math.pi) < 0.05, q
    assert abs(q[-1] - q[-2]) / q[-1] < 0.005
    assert np.all(np.diff(q) >= -1e-6)


# ---------------------------------------------------------------------------------------------
# 5. A slope with seepage: the paper's water-rise method end to end
# ---------------------------------------------------------------------------------------------
SLOPE_SOIL = dict(young=2e7, poisson=0.3, density=2000.0, density_sat=2100.0, cohesion=5.0e3,
                  friction=22.0)


def _slope_params(**kw):
    base = dict(slopeMode=0, slopePoreMode=0, slopeWaterDepthStart=8.0, slopeWaterDepthStep=2.0,
                slopeWaterDepthTol=0.1, slopeDivergeDisp=10.0)
    base.update(kw)
    return sf.slope_params([sf.soil_layer(**SLOPE_SOIL)], **base)


def test_slope_water_rise_with_seepage(tmp_path):
    """2:1 slope, 10 m high, c' = 5 kPa, phi' = 22 deg, water table raised from 8 m below the
    ground at both sides (seepage analysis by lib/seepage.idp at every step): it fails, the
    bracket is no wider than 0.1 m, and the displacement jump between the last converged and the
    first diverged state is concentrated in the slope (the nodes above 10 % of the largest jump
    lie between the toe and the crest and above the base), as the paper's Fig. 2."""
    r = sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=2.0), _slope_params(), timeout=300)
    assert r["failed"] and not r["reached_surface_without_failure"] and r["search_complete"]
    lo, hi = r["critical_water_depth_diverged"], r["critical_water_depth_converged"]
    assert 0 < hi - lo <= 0.1 + 1e-9
    assert 0.5 < lo < 4.0
    assert all(n > 0 for n in r["step_seepage_iterations"][1:])
    work = Path(r["_workdir"])
    for name in ("slope_converged.vtu", "slope_diverged.vtu", "displacement_jump.csv"):
        assert (work / name).is_file()
    jump = np.genfromtxt(work / "displacement_jump.csv", delimiter=",", names=True)
    moving = jump[jump["jump_m"] > 0.1 * jump["jump_m"].max()]
    run = 10.0 / math.tan(math.radians(26.57))
    assert len(moving) > 20
    assert moving["x_m"].min() > 20.0 - 10.0 and moving["x_m"].max() < 20.0 + run + 10.0
    assert moving["y_m"].min() > -6.0
    still = jump[(jump["x_m"] < 5.0) | (jump["y_m"] < -8.0)]
    assert still["jump_m"].max() < 0.05 * jump["jump_m"].max()
    import meshio

    mesh = meshio.read(work / "slope_diverged.vtu")
    for key in ("displacement", "displacement_jump", "pore_pressure"):
        assert key in mesh.point_data
    assert "plastic_strain" in mesh.cell_data


def test_slope_strength_reduction_at_critical_level(tmp_path):
    """Cross-check of the two modes: with the water table held at the critical depth found by
    the water-rise run of the test above (mesh h = 2 m: 1.56 to 1.63 m below the ground at the
    sides), strength reduction gives a factor of safety within 3 % of 1."""
    params = _slope_params(slopeMode=1, slopeWaterDepthStart=1.6, slopeSrfStart=0.8,
                           slopeSrfStep=0.1, slopeSrfTol=0.01)
    r = sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=2.0), params, timeout=300)
    fs = 0.5 * (r["factor_of_safety_converged"] + r["factor_of_safety_diverged"])
    assert abs(fs - 1.0) < 0.03, fs


def test_submerged_slope_carries_its_buoyant_weight(tmp_path):
    """A slope under water (external level 2 m above the crest, seepage solved: the head is 12 m
    everywhere) has the factor of safety of the same slope dry with the buoyant density
    rho_sat - rho_w: the water's pressure on the ground and the pore pressure together leave the
    buoyant weight, as in the submerged infinite slope FS = [c' + gamma' z cos^2(b) tan(phi')] /
    [gamma' z sin(b) cos(b)]. Discretely the two problems are the same (linear pore pressure,
    exact quadratures), so the factors agree to the bisection (measured: 1.5563 - 1.5594 both).
    Without the surface load the submerged slope would be pushed by its pore pressure alone and
    fail far earlier; without the pore pressure it would be pressed down by the water above it."""
    soil = dict(SLOPE_SOIL, density=2000.0, density_sat=2000.0)
    common = dict(slopeMode=1, slopeSrfStart=1.0, slopeSrfStep=0.2, slopeSrfTol=0.005)
    wet = sf.slope_params([sf.soil_layer(**soil)], slopePoreMode=0, slopeWaterDepthStart=1.0,
                          seepExternalWater=True, seepExternalLevel=12.0, **common)
    dry = sf.slope_params([sf.soil_layer(**dict(soil, density=1000.0, density_sat=1000.0))],
                          slopePoreMode=1, slopeWaterDepthStart=40.0, **common)
    mesh = lambda p: sf.slope_mesh(p, h=3.0)  # noqa: E731
    r_wet = sf.run_slope(tmp_path / "wet", mesh, wet, timeout=300)
    r_dry = sf.run_slope(tmp_path / "dry", mesh, dry, timeout=300)
    assert r_wet["external_level"] == 12.0 and r_dry["external_level"] is None
    assert r_wet["failed"] and r_dry["failed"]
    fs_wet = 0.5 * (r_wet["factor_of_safety_converged"] + r_wet["factor_of_safety_diverged"])
    fs_dry = 0.5 * (r_dry["factor_of_safety_converged"] + r_dry["factor_of_safety_diverged"])
    assert abs(fs_wet - fs_dry) <= 0.005 + 1e-9, (fs_wet, fs_dry)
    # the water's push on the ground: its vertical resultant is the weight of the water above
    # the ground (the toe flat 20 m x 12 m, the face 20 m x (12 - 5) m mean, the crest 20 m x 2 m)
    weight = 1000.0 * 9.81 * (20.0 * 12.0 + 10.0 / math.tan(math.radians(26.57)) * 7.0 + 20.0 * 2.0)
    assert r_wet["external_water_force_y"] == pytest.approx(-weight, rel=1e-3)
    # horizontally the pushes on the face and on the sides' tops cancel only with the sides: the
    # ground alone gets the face's push towards -x (rising to the right: the face looks left),
    # rho_w g (12^2 - 2^2) / 2 over the face's height
    assert r_wet["external_water_force_x"] == pytest.approx(1000.0 * 9.81 * (144.0 - 4.0) / 2.0,
                                                            rel=1e-3)


def test_two_layer_slope_mechanism_stays_in_weak_layer(tmp_path):
    """Two layers (region 1 Mohr-Coulomb above y = -1 m, region 2 stiff elastic below): strength
    reduction (dry) fails, the displacement jump below the interface is < 1e-3 of its maximum,
    and the factor of safety is that of the single-layer slope within 3 % (the mechanism of the
    single-layer slope passes above y = -1 m at the toe: 1.256 to 1.263 with h = 2 m)."""
    top = sf.soil_layer(**SLOPE_SOIL)
    bottom = sf.soil_layer(model=0, young=1e8, poisson=0.3, density=2200.0)
    params = sf.slope_params([top, bottom], slopeMode=1, slopePoreMode=1,
                             slopeWaterDepthStart=30.0, slopeSrfStart=0.8, slopeSrfStep=0.2,
                             slopeSrfTol=0.01)
    r = sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=2.0, layer_depth=1.0), params,
                     timeout=300)
    assert r["failed"]
    fs = 0.5 * (r["factor_of_safety_converged"] + r["factor_of_safety_diverged"])
    assert abs(fs - 1.259) / 1.259 < 0.03, fs
    jump = np.genfromtxt(Path(r["_workdir"]) / "displacement_jump.csv", delimiter=",", names=True)
    assert jump["jump_m"][jump["y_m"] < -1.5].max() < 1e-3 * jump["jump_m"].max()


def test_strong_slope_reaches_surface(tmp_path):
    """A slope that does not fail with the water table at the ground says so and writes no
    diverged state."""
    soil = dict(SLOPE_SOIL, cohesion=40e3, friction=35.0)
    params = sf.slope_params([sf.soil_layer(**soil)], slopeMode=0, slopePoreMode=0,
                             slopeWaterDepthStart=4.0, slopeWaterDepthStep=2.0)
    r = sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=3.0), params, timeout=300)
    assert r["reached_surface_without_failure"] and not r["failed"]
    assert r["step_value"][-1] == 0 and all(r["step_converged"])
    assert r["critical_water_depth"] is None
    work = Path(r["_workdir"])
    assert (work / "slope_converged.vtu").is_file()
    assert not (work / "slope_diverged.vtu").exists()
    assert not (work / "displacement_jump.csv").exists()


def test_slope_failing_under_its_own_weight(tmp_path):
    """A slope too weak to stand dry (c' = 1 kPa, phi' = 10 deg) fails in the initial gravity
    step: failed, no converged bound, the start depth as the diverged bound, and a diverged
    state written."""
    soil = dict(SLOPE_SOIL, cohesion=1e3, friction=10.0)
    params = sf.slope_params([sf.soil_layer(**soil)], slopeMode=0, slopePoreMode=1,
                             slopeWaterDepthStart=30.0, slopeMaxIter=30)
    r = sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=3.0), params, timeout=300)
    assert r["failed"] and not r["initial_state_converged"]
    assert r["critical_water_depth_converged"] is None
    assert r["critical_water_depth_diverged"] == 30.0
    assert (Path(r["_workdir"]) / "slope_diverged.vtu").is_file()


def test_region_without_layer_is_an_error(tmp_path):
    """A mesh region with no layer parameters stops the run with a FreeFEM runtime error."""
    params = sf.slope_params([sf.soil_layer(**SLOPE_SOIL)], slopeMode=0, slopeMaxSteps=1)
    with pytest.raises(freefem.FreeFemRuntimeError, match="region 2"):
        sf.run_slope(tmp_path, lambda p: sf.slope_mesh(p, h=4.0, layer_depth=5.0), params)
