// SLIDE-PM: compiled kernels for the propagation stage's boundary lines.
//
// Each function here is the compiled twin of a FreeFEM function or loop of
// lib/propagation_lines.idp (named at each function), which stays the readable definition and
// is what the script runs with `propLinesKernel = 0`. Written as P1 expressions over every line,
// those loops took most of a step's time (docs/propagation-solver.md, "Compiled one-phase
// step"; the measurements in docs/performance.md). The arithmetic is written in the same order as
// the FreeFEM expressions, without fused multiply-adds, so that both give the same bits
// (tests/test_propagation_kernels.py runs a flume with each and compares).
//
// Lines are passed packed, LINE_PACK numbers per line (lib/propagation_lines.idp, propLinePack):
//   x0 y0 x1 y1 tx ty nx ny length prev_convex next_convex type
// with (nx, ny) the unit normal into the fluid, prev_convex / next_convex the index of the
// neighbouring line at a convex solid corner at the start / end of the line, -1 if none, and
// type 0 frictional, 1 frictionless (propLineType).
// Node arrays X, Y are the vertex coordinates (m); lengths are in m.
// Built with ff-c++ by orchestrator.freefem.build_plugin (make setup, or the first run that loads
// it) into plugins/build/, and copied into each run folder's lib/.
#pragma GCC optimize("fp-contract=off")
#include <algorithm>
#include <cmath>
#include <vector>
#include "ff++.hpp"
#include "AFunction_ext.hpp"

using namespace Fem2D;

namespace {

const int LINE_PACK = 12;

struct Line {
  double x0, y0, x1, y1, tx, ty, nx, ny, len;
  long prevConvex, nextConvex;
  int type;
};

Line lineAt(const KN<double> &pack, long k) {
  const double *p = &pack[LINE_PACK * k];
  Line l;
  l.x0 = p[0]; l.y0 = p[1]; l.x1 = p[2]; l.y1 = p[3];
  l.tx = p[4]; l.ty = p[5]; l.nx = p[6]; l.ny = p[7]; l.len = p[8];
  l.prevConvex = long(p[9] < 0 ? -1 : p[9] + 0.5);
  l.nextConvex = long(p[10] < 0 ? -1 : p[10] + 0.5);
  l.type = int(p[11] + 0.5);
  return l;
}

long lineCount(const KN<double> &pack) { return pack.N() / LINE_PACK; }

// propDist / propAlong
inline double distOf(const Line &l, double x, double y) { return (x - l.x0) * l.nx + (y - l.y0) * l.ny; }
inline double alongOf(const Line &l, double x, double y) { return (x - l.x0) * l.tx + (y - l.y0) * l.ty; }

void checkSizes(const KN<double> &X, const KN<double> &Y, const KN<double> &pack, const char *who) {
  if (X.N() != Y.N()) ExecError((std::string(who) + ": X and Y differ in size").c_str());
  if (pack.N() % LINE_PACK != 0) ExecError((std::string(who) + ": line pack size is not a multiple of 12").c_str());
}

// One pass of propProjectCrossed: for every vertex on the solid side of some line (deeper than
// tolOn, within solidDepth, within the segment extended by ext; beyond an end at a convex solid
// corner only if behind the neighbour too), the displacement onto the nearest such line.
// par = [tolOn, solidDepth, ext]. Output: CX, CY (m), info[0] = vertices caught beyond a segment
// end. Returns the number of vertices to move.
long projectPass(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pL,
                 KN<double> *const &pPar, KN<double> *const &pCX, KN<double> *const &pCY,
                 KN<double> *const &pInfo) {
  const KN<double> &X = *pX, &Y = *pY, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmProjectPass");
  const double tolOn = par[0], solidDepth = par[1], ext = par[2];
  const long n = X.N(), nl = lineCount(L);
  pCX->resize(n); pCY->resize(n); pInfo->resize(1);
  long nhit = 0, nslip = 0;
  for (long i = 0; i < n; i++) {
    const double x = X[i], y = Y[i];
    long best = -1;
    double bestPen = 1.0e30, bestDist = 0;
    int slip = 0;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, x, y), ss = alongOf(l, x, y);
      bool cand = (dd < -tolOn) && (dd > -solidDepth) && (ss > -ext) && (ss < l.len + ext);
      if (cand && l.prevConvex >= 0 && ss < 0) cand = distOf(lineAt(L, l.prevConvex), x, y) < -tolOn;
      if (cand && l.nextConvex >= 0 && ss > l.len) cand = distOf(lineAt(L, l.nextConvex), x, y) < -tolOn;
      if (cand && -dd < bestPen) {
        best = k; bestPen = -dd; bestDist = dd;
        slip = (ss < 0) + (ss > l.len);
      }
    }
    if (best >= 0) {
      const Line l = lineAt(L, best);
      (*pCX)[i] = (-bestDist) * l.nx;
      (*pCY)[i] = (-bestDist) * l.ny;
      nhit++;
      nslip += slip;
    } else {
      (*pCX)[i] = 0; (*pCY)[i] = 0;
    }
  }
  (*pInfo)[0] = double(nslip);
  return nhit;
}

// propSnapApproaching: free vertices (LA < 0) within tolSnap on the fluid side of a line, within
// the segment, moving towards it this step (UX, UY: the step's displacement) or any with
// snapAll, are moved onto the first such line. par = [tolOn, tolSnap, snapAll].
// Output CXY (m): the n x-displacements, then the n y-displacements (FreeFEM's operators take at
// most 8 arguments). Returns the number of vertices to snap.
long snapApproaching(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pUX,
                     KN<double> *const &pUY, KN<double> *const &pLA, KN<double> *const &pL,
                     KN<double> *const &pPar, KN<double> *const &pCXY) {
  const KN<double> &X = *pX, &Y = *pY, &UX = *pUX, &UY = *pUY, &LA = *pLA, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmSnap");
  const double tolOn = par[0], tolSnap = par[1], snapAll = par[2];
  const long n = X.N(), nl = lineCount(L);
  pCXY->resize(2 * n);
  KN<double> &C = *pCXY;
  long count = 0;
  for (long i = 0; i < n; i++) {
    C[i] = 0; C[n + i] = 0;
    if (!(LA[i] < -0.5)) continue;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, X[i], Y[i]), ss = alongOf(l, X[i], Y[i]);
      const bool towards = ((UX[i] * l.nx + UY[i] * l.ny) < 0) + snapAll > 0.5;
      if (dd >= 0 && dd < tolSnap && ss > -tolOn && ss < l.len + tolOn && towards) {
        C[i] = (-dd) * l.nx; C[n + i] = (-dd) * l.ny;
        count++;
        break;
      }
    }
  }
  return count;
}

// A snap moves a boundary vertex along a line's normal onto the line, and the sliver between
// its old and its new place enters or leaves the fluid: at each landing of a flow front on a bed
// it closed the air wedge under the front's last edge (decision 0015).
// slpmAreaNeutralShift(Th, CX, CY, L, par = [tolOn, capFraction, longest]): the boundary vertices
// whose displacement C = (CX, CY), at most longest [m] and along the normal of one line, puts
// them on that line, one after the other, each with the vertices before it at their new places
// (the area is linear in one vertex, so each step is exact):
// - a shift s along the line with grad_i(area) . (C + s t) = 0, when |s| is at most capFraction
//   x the vertex's shortest boundary edge, the new place lies within the segment and on no other
//   line (else s = 0);
// - what the shift leaves is taken back by a free boundary vertex (not moved, on no line), the
//   one with the largest area gradient in the first ring of the boundary (up to three edges away)
//   that has one, moved along that gradient by at most capFraction x its shortest edge in all,
//   and not behind any line.
// No FreeFEM twin: propLinesKernel = 0 calls it too. Returns the vertices shifted.
long areaNeutralShift(pmesh const &pTh, KN<double> *const &pCX, KN<double> *const &pCY,
                      KN<double> *const &pL, KN<double> *const &pPar) {
  const Mesh &Th = *pTh;
  KN<double> &CX = *pCX, &CY = *pCY;
  const KN<double> &L = *pL, &par = *pPar;
  const long n = Th.nv, nl = lineCount(L);
  if (CX.N() != n || CY.N() != n || par.N() < 3)
    ExecError("slpmAreaNeutralShift: array sizes differ from the vertex count, or par is not [tolOn, cap, longest]");
  const double tol = 10 * par[0], cap = par[1], longest = par[2];
  std::vector<char> moved(n, 0);
  bool any = false;
  for (long i = 0; i < n; i++) { moved[i] = (CX[i] != 0 || CY[i] != 0); any = any || moved[i]; }
  if (!any) return 0;
  std::vector<double> shortest(n, 1e300);
  std::vector<std::vector<long>> neighbours(n), triangles(n);
  for (long e = 0; e < Th.neb; e++) {
    const BoundaryEdge &be = Th.be(e);
    const long a = Th(be[0]), b = Th(be[1]);
    const double len = Norme2(R2(be[0]) - R2(be[1]));
    shortest[a] = std::min(shortest[a], len);
    shortest[b] = std::min(shortest[b], len);
    neighbours[a].push_back(b);
    neighbours[b].push_back(a);
  }
  std::vector<double> orient(Th.nt);
  for (long t = 0; t < Th.nt; t++) {
    const Triangle &T = Th[t];
    const R2 p0 = T[0], p1 = T[1], p2 = T[2];
    orient[t] = ((p1 - p0) ^ (p2 - p0)) > 0 ? 1.0 : -1.0;
    for (int j = 0; j < 3; j++) {
      const long i = Th(T[j]);
      if (shortest[i] < 1e299) triangles[i].push_back(t);
    }
  }
  // the vertices' current places: the moved ones at theirs once they are processed
  std::vector<double> px(n), py(n);
  for (long i = 0; i < n; i++) { px[i] = Th(i).x; py[i] = Th(i).y; }
  auto gradient = [&](long i, double &gx, double &gy) {
    gx = 0; gy = 0;
    for (long t : triangles[i]) {
      const Triangle &T = Th[t];
      int j = 0;
      while (Th(T[j]) != i) j++;
      const long b = Th(T[(j + 1) % 3]), c = Th(T[(j + 2) % 3]);
      gx += 0.5 * orient[t] * (py[b] - py[c]);
      gy += 0.5 * orient[t] * (px[c] - px[b]);
    }
  };
  auto linesAt = [&](double x, double y, long &first) {
    int count = 0;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, x, y), ss = alongOf(l, x, y);
      if (std::abs(dd) < tol && ss > -tol && ss < l.len + tol) { if (!count) first = k; count++; }
    }
    return count;
  };
  auto behindALine = [&](double x, double y, double depth) {
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, x, y), ss = alongOf(l, x, y);
      if (dd < -tol && dd > -depth - tol && ss > 0 && ss < l.len) return true;
    }
    return false;
  };
  std::vector<double> used(n, 0.0);
  long shifted = 0;
  for (long i = 0; i < n; i++) {
    if (!moved[i] || shortest[i] > 1e299) continue;
    const double cn = std::sqrt(CX[i] * CX[i] + CY[i] * CY[i]);
    if (cn > longest) continue;
    const double tx = px[i] + CX[i], ty = py[i] + CY[i];
    long k = -1;
    const int on = linesAt(tx, ty, k);
    if (on < 1) continue;
    const Line l = lineAt(L, k);
    if (std::abs(CX[i] * l.ny - CY[i] * l.nx) > 1e-9 * cn) continue;   // not a snap onto line k
    double gx, gy;
    gradient(i, gx, gy);
    const double gt = gx * l.tx + gy * l.ty, gc = gx * CX[i] + gy * CY[i];
    // no shift where it would exceed the cap or leave the segment: near a chord parallel to
    // the line (gt -> 0) a clamped shift flipped between +cap and -cap with the rounding
    double s = 0;
    if (on == 1 && std::abs(gc) < cap * shortest[i] * std::abs(gt)) s = -gc / gt;
    const double ss = alongOf(l, tx, ty);
    if (ss + s < std::min(ss, 0.0) || ss + s > std::max(ss, l.len)) s = 0;
    if (s != 0) {
      long k2 = -1;
      if (linesAt(tx + s * l.tx, ty + s * l.ty, k2) > 1 || behindALine(tx + s * l.tx, ty + s * l.ty, std::abs(s))) s = 0;
    }
    if (s != 0) { CX[i] += s * l.tx; CY[i] += s * l.ty; shifted++; }
    const double rest = gx * CX[i] + gy * CY[i];
    px[i] += CX[i]; py[i] += CY[i];
    if (s != 0 || std::abs(rest) <= 1e-12 * std::abs(gc)) continue;
    // the free boundary vertex that takes the rest back
    long best = -1;
    double bgx = 0, bgy = 0, bestG = 0;
    std::vector<long> ring(1, i), seen(1, i);
    for (int depth = 0; depth < 3 && best < 0; depth++) {
      std::vector<long> next;
      for (long v : ring)
        for (long j : neighbours[v]) {
          if (std::find(seen.begin(), seen.end(), j) != seen.end()) continue;
          seen.push_back(j);
          next.push_back(j);
          if (moved[j] || used[j] >= cap * shortest[j]) continue;
          long kj = -1;
          if (linesAt(px[j], py[j], kj) > 0) continue;
          double jx, jy;
          gradient(j, jx, jy);
          const double g2 = jx * jx + jy * jy;
          if (g2 > bestG) { best = j; bestG = g2; bgx = jx; bgy = jy; }
        }
      ring.swap(next);
    }
    if (best < 0) continue;
    double f = -rest / bestG;
    const double reach = (cap * shortest[best] - used[best]) / std::sqrt(bestG);
    f = std::max(-reach, std::min(reach, f));
    const double nx = px[best] + f * bgx, ny = py[best] + f * bgy;
    if (behindALine(nx, ny, std::abs(f) * std::sqrt(bestG))) continue;
    CX[best] += f * bgx; CY[best] += f * bgy;
    px[best] = nx; py[best] = ny;
    used[best] += std::abs(f) * std::sqrt(bestG);
  }
  return shifted;
}

// propAssignLines (its first loop): a vertex within 10 tolOn of a line and within its segment
// (extended by 10 tolOn) is on it; the first such line goes to LA, the second to LB, -1 if
// none; vertices with KF >= 0.5 (released this step) stay free. par = [tolOn].
long assignLines(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pKF,
                 KN<double> *const &pL, KN<double> *const &pPar, KN<double> *const &pLA,
                 KN<double> *const &pLB) {
  const KN<double> &X = *pX, &Y = *pY, &KF = *pKF, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmAssignLines");
  const double tol = 10 * par[0];
  const long n = X.N(), nl = lineCount(L);
  pLA->resize(n); pLB->resize(n);
  long onAny = 0;
  for (long i = 0; i < n; i++) {
    double la = -1, lb = -1;
    if (KF[i] < 0.5)
      for (long k = 0; k < nl; k++) {
        const Line l = lineAt(L, k);
        const double dd = distOf(l, X[i], Y[i]), ss = alongOf(l, X[i], Y[i]);
        if (std::abs(dd) < tol && ss > -tol && ss < l.len + tol) {
          if (la < -0.5) la = double(k);
          else if (lb < -0.5) lb = double(k);
        }
      }
    (*pLA)[i] = la; (*pLB)[i] = lb;
    onAny += (la > -0.5);
  }
  return onAny;
}

// propCountInside: vertices strictly inside an obstacle (deeper than insideTol behind a line,
// within solidDepth, strictly within its segment). par = [insideTol, solidDepth].
long countInside(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pL,
                 KN<double> *const &pPar) {
  const KN<double> &X = *pX, &Y = *pY, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmCountInside");
  const double insideTol = par[0], solidDepth = par[1];
  const long n = X.N(), nl = lineCount(L);
  long count = 0;
  for (long i = 0; i < n; i++)
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, X[i], Y[i]), ss = alongOf(l, X[i], Y[i]);
      if (dd < -insideTol && dd > -solidDepth && ss > insideTol && ss < l.len - insideTol) { count++; break; }
    }
  return count;
}

// propEdgeLabel: the label of a boundary edge from its midpoint (xm, ym): 10 + k for the last
// line k within tolSnap of it (within the segment, extended by tolOn), else 1 (free surface).
// par = [tolSnap, tolOn].
long edgeLabel(const double &xm, const double &ym, KN<double> *const &pL, KN<double> *const &pPar) {
  const KN<double> &L = *pL, &par = *pPar;
  const double tolSnap = par[0], tolOn = par[1];
  long lab = 1;
  for (long k = 0, nl = lineCount(L); k < nl; k++) {
    const Line l = lineAt(L, k);
    const double dm = distOf(l, xm, ym), sm = alongOf(l, xm, ym);
    if (std::abs(dm) < tolSnap && sm > -tolOn && sm < l.len + tolOn) lab = 10 + k;
  }
  return lab;
}

// propFindEdgeCuts: boundary edges (E: x0 y0 x1 y1 per edge) whose quarter points or midpoint
// lie inside an obstacle (deeper than cutDepthTol behind a line, within solidDepth, strictly
// within the segment by insideTol); for each, the line end point nearest to the edge midpoint
// goes to CX, CY. par = [cutDepthTol, solidDepth, insideTol]. Returns the number of such edges.
long edgeCuts(KN<double> *const &pE, KN<double> *const &pL, KN<double> *const &pPar,
              KN<double> *const &pCX, KN<double> *const &pCY) {
  const KN<double> &E = *pE, &L = *pL, &par = *pPar;
  if (E.N() % 4 != 0) ExecError("slpmEdgeCuts: the edge pack size is not a multiple of 4");
  const double cutDepthTol = par[0], solidDepth = par[1], insideTol = par[2];
  const long ne = E.N() / 4, nl = lineCount(L);
  std::vector<double> cx, cy;
  for (long e = 0; e < ne; e++) {
    const double x0 = E[4 * e], y0 = E[4 * e + 1], x1 = E[4 * e + 2], y1 = E[4 * e + 3];
    bool cut = false;
    for (int q = 1; q < 4 && !cut; q++) {
      const double xm = x0 + 0.25 * q * (x1 - x0), ym = y0 + 0.25 * q * (y1 - y0);
      for (long k = 0; k < nl && !cut; k++) {
        const Line l = lineAt(L, k);
        const double dm = distOf(l, xm, ym), sm = alongOf(l, xm, ym);
        cut = dm < -cutDepthTol && dm > -solidDepth && sm > insideTol && sm < l.len - insideTol;
      }
    }
    if (!cut) continue;
    const double xm = 0.5 * (x0 + x1), ym = 0.5 * (y0 + y1);
    double bd = 1e30, bx = 0, by = 0;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double d0 = (l.x0 - xm) * (l.x0 - xm) + (l.y0 - ym) * (l.y0 - ym);
      const double d1 = (l.x1 - xm) * (l.x1 - xm) + (l.y1 - ym) * (l.y1 - ym);
      if (d0 < bd) { bd = d0; bx = l.x0; by = l.y0; }
      if (d1 < bd) { bd = d1; bx = l.x1; by = l.y1; }
    }
    cx.push_back(bx); cy.push_back(by);
  }
  const long n = long(cx.size());
  pCX->resize(n); pCY->resize(n);
  for (long j = 0; j < n; j++) { (*pCX)[j] = cx[j]; (*pCY)[j] = cy[j]; }
  return n;
}

// The volume correction's guard (propagation.edp): a free vertex within h on the fluid side of
// a line (within the segment extended by h) is not pushed towards it: the component of its
// corrective move (CX, CY, modified in place) along the line's normal is removed when it points
// into the line, line after line. par = [h, tolOn]. Returns the number of components removed.
long keepOffLines(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pCX,
                  KN<double> *const &pCY, KN<double> *const &pL, KN<double> *const &pPar) {
  const KN<double> &X = *pX, &Y = *pY, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmKeepOffLines");
  KN<double> &CX = *pCX, &CY = *pCY;
  if (CX.N() != X.N() || CY.N() != X.N()) ExecError("slpmKeepOffLines: CX, CY differ in size from X");
  const double h = par[0], tolOn = par[1];
  const long n = X.N(), nl = lineCount(L);
  long removed = 0;
  for (long k = 0; k < nl; k++) {
    const Line l = lineAt(L, k);
    for (long i = 0; i < n; i++) {
      const double dd = distOf(l, X[i], Y[i]), ss = alongOf(l, X[i], Y[i]);
      const double cn = CX[i] * l.nx + CY[i] * l.ny;
      if (dd < h && dd > -tolOn && ss > -h && ss < l.len + h && cn < 0) {
        CX[i] = CX[i] - cn * l.nx; CY[i] = CY[i] - cn * l.ny;
        removed++;
      }
    }
  }
  return removed;
}

// The nodal fields of the constraint state for propSolve: for vertices with the line indices LA
// and LB (-1 = free), F[0 .. n) = 1 on a frictional line (else 0), F[n ..) = on a frictionless
// line through LA, F[2n ..) through LB, then the normals of LA (x, y) and of LB (x, y): 7 n
// values, zero where there is no line. Returns the number of constrained vertices.
long lineFields(KN<double> *const &pLA, KN<double> *const &pLB, KN<double> *const &pL,
                KN<double> *const &pF) {
  const KN<double> &LA = *pLA, &LB = *pLB, &L = *pL;
  if (LA.N() != LB.N()) ExecError("slpmLineFields: LA and LB differ in size");
  const long n = LA.N(), nl = lineCount(L);
  pF->resize(7 * n);
  KN<double> &F = *pF;
  long constrained = 0;
  for (long i = 0; i < n; i++) {
    double fr = 0, sa = 0, sb = 0, nax = 0, nay = 0, nbx = 0, nby = 0;
    const long a = LA[i] > -0.5 ? long(LA[i] + 0.5) : -1, b = LB[i] > -0.5 ? long(LB[i] + 0.5) : -1;
    if (a >= nl || b >= nl) ExecError("slpmLineFields: a line index beyond the lines");
    if (a >= 0) {
      const Line l = lineAt(L, a);
      if (l.type == 0) fr = 1; else sa = 1;
      nax = l.nx; nay = l.ny;
    }
    if (b >= 0) {
      const Line l = lineAt(L, b);
      if (l.type == 0) fr = 1; else sb = 1;
      nbx = l.nx; nby = l.ny;
    }
    constrained += (a >= 0 || b >= 0);
    F[i] = fr; F[n + i] = sa; F[2 * n + i] = sb;
    F[3 * n + i] = nax; F[4 * n + i] = nay; F[5 * n + i] = nbx; F[6 * n + i] = nby;
  }
  return constrained;
}

// propSolve's active set (propagation.edp): a vertex on one line is released when its solved
// velocity V = [vx, vy] leaves the line, a vertex on two lines only when it leaves both; N =
// [nax, nay, nbx, nby] are the normals of the solve's lines (lineFields). Released vertices get
// LA = LB = -1 and KF = 1, in place. Returns the number released.
long releaseNodes(KN<double> *const &pLA, KN<double> *const &pLB, KN<double> *const &pKF,
                  KN<double> *const &pV, KN<double> *const &pN) {
  KN<double> &LA = *pLA, &LB = *pLB, &KF = *pKF;
  const KN<double> &V = *pV, &N = *pN;
  const long n = LA.N();
  if (LB.N() != n || KF.N() != n || V.N() != 2 * n || N.N() != 4 * n)
    ExecError("slpmReleaseNodes: array sizes differ from the vertex count");
  long released = 0;
  for (long i = 0; i < n; i++) {
    const double vx = V[i], vy = V[n + i];
    const double onA = LA[i] > -0.5, onB = LB[i] > -0.5;
    const double relA = onA * double((vx * N[i] + vy * N[n + i]) > 0);
    const double relB = onB * double((vx * N[2 * n + i] + vy * N[3 * n + i]) > 0);
    const double two = onA * onB;
    const double rel = double((1 - two) * (relA + relB) + two * relA * relB > 0.5);
    if (rel > 0 && KF[i] > -0.5) { LA[i] = -1; LB[i] = -1; KF[i] = 1; released++; }
  }
  return released;
}

// propAttachApproaching: a free boundary vertex of Th (on no line) on a line or within tolSnap of
// it (within the segment), whose velocity V = [vx, vy] would carry it through the line within the
// step dt, goes on it: LA = the line, KF = -1 (attached this step: not released again in it).
// par = [tolOn, tolSnap, dt]. Returns the number attached.
long attachNodes(pmesh const &pTh, KN<double> *const &pV, KN<double> *const &pLA,
                 KN<double> *const &pLB, KN<double> *const &pKF, KN<double> *const &pL,
                 KN<double> *const &pPar) {
  const Mesh &Th = *pTh;
  const KN<double> &V = *pV, &LB = *pLB, &L = *pL, &par = *pPar;
  KN<double> &LA = *pLA, &KF = *pKF;
  const long n = Th.nv, nl = lineCount(L);
  if (LA.N() != n || LB.N() != n || KF.N() != n || V.N() != 2 * n)
    ExecError("slpmAttachNodes: array sizes differ from the vertex count");
  const double tol = 10 * par[0], tolSnap = par[1], dt = par[2];
  std::vector<char> onBoundary(n, 0);
  for (long e = 0; e < Th.neb; e++) {
    const BoundaryEdge &be = Th.be(e);
    onBoundary[Th(be[0])] = 1; onBoundary[Th(be[1])] = 1;
  }
  long attached = 0;
  for (long i = 0; i < n; i++) {
    if (!onBoundary[i] || !(LA[i] < -0.5) || !(LB[i] < -0.5)) continue;
    const double px = Th(i).x, py = Th(i).y;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, px, py), ss = alongOf(l, px, py);
      const double un = (V[i] * l.nx + V[n + i] * l.ny) * dt;
      if (dd > -tol && dd < tolSnap && ss > -tol && ss < l.len + tol && un < -std::max(dd, tol)) {
        LA[i] = double(k); KF[i] = -1; attached++;
        break;
      }
    }
  }
  return attached;
}

// propSolve's removal of the penalty residual: the velocities V = [a1, a2] (one phase) or
// [a1, a2, b1, b2] (two), in place, lose their normal components on the lines LA, LB (after the
// releases) with the solve's normals N (as releaseNodes); vertices on a frictional line, and
// held corners when par[0] > 0 (two lines whose normals' cross product exceeds par[1], the sine
// of propCornerHoldAngle), are stopped. The same expressions as the FreeFEM version, in the
// same order. Returns the number of stopped vertices.
long projectVelocity(KN<double> *const &pLA, KN<double> *const &pLB, KN<double> *const &pL,
                     KN<double> *const &pV, KN<double> *const &pN, KN<double> *const &pPar) {
  const KN<double> &LA = *pLA, &LB = *pLB, &L = *pL, &N = *pN, &par = *pPar;
  KN<double> &V = *pV;
  const long n = LA.N(), nl = lineCount(L);
  const bool twoPhases = V.N() == 4 * n;
  if (LB.N() != n || N.N() != 4 * n || !(V.N() == 2 * n || twoPhases))
    ExecError("slpmProjectVelocity: array sizes differ from the vertex count");
  const bool hold = par[0] > 0;
  const double holdSin = par[1];
  long stopped = 0;
  for (long i = 0; i < n; i++) {
    const long a = LA[i] > -0.5 ? long(LA[i] + 0.5) : -1, b = LB[i] > -0.5 ? long(LB[i] + 0.5) : -1;
    if (a >= nl || b >= nl) ExecError("slpmProjectVelocity: a line index beyond the lines");
    const double ca = a >= 0, cb = b >= 0;
    double fr = 0, ax = 0, ay = 0, bx = 0, by = 0;
    if (a >= 0) { const Line l = lineAt(L, a); if (l.type == 0) fr = 1; ax = l.nx; ay = l.ny; }
    if (b >= 0) { const Line l = lineAt(L, b); if (l.type == 0) fr = 1; bx = l.nx; by = l.ny; }
    if (hold) {
      const double h = ca * cb * double(std::fabs(ax * by - ay * bx) > holdSin);
      fr = double(fr + h > 0.5);
    }
    const double nax = N[i], nay = N[n + i], nbx = N[2 * n + i], nby = N[3 * n + i];
    const long phases = twoPhases ? 2 : 1;
    for (long ph = 0; ph < phases; ph++) {
      double &u1 = V[2 * ph * n + i], &u2 = V[(2 * ph + 1) * n + i];
      const double an = ca * (u1 * nax + u2 * nay);
      u1 = u1 - an * nax; u2 = u2 - an * nay;
      const double bn = cb * (u1 * nbx + u2 * nby);
      u1 = (1 - fr) * (u1 - bn * nbx); u2 = (1 - fr) * (u2 - bn * nby);
    }
    stopped += (fr > 0.5);
  }
  return stopped;
}

// propHAt (propagation.edp): the target element size [m] at (px, py), from the packed size
// field S = [refine, h, hWall, ax, ay, tx, ty, l2, dist] (propSzAx .. propSzDist).
double sizeAt(const KN<double> &S, long o, double px, double py) {
  if (S[o] < 0.5) return S[o + 1];
  const double h = S[o + 1], hw = S[o + 2], ax = S[o + 3], ay = S[o + 4], tx = S[o + 5],
               ty = S[o + 6], l2 = S[o + 7], dist = S[o + 8];
  const double s = std::max(0.0, std::min(1.0, ((px - ax) * tx + (py - ay) * ty) / l2));
  const double ex = px - ax - s * tx, ey = py - ay - s * ty;
  return hw + (h - hw) * std::min(1.0, std::sqrt(ex * ex + ey * ey) / dist);
}

// The merge of propRetriangulate (lib/propagation_remesh.idp): of the two ends of an edge of Th
// shorter than par[0] x propHAt at its midpoint, the less constrained one (on fewer of the lines
// LA, LB) is marked in REM (the higher index between equals), triangle by triangle, edge by
// edge. par = [mergeTol, size field (sizeAt)]. Returns the number marked.
long mergeShortEdges(pmesh const &pTh, KN<double> *const &pLA, KN<double> *const &pLB,
                     KN<double> *const &pPar, KN<double> *const &pRem) {
  const Mesh &Th = *pTh;
  const KN<double> &LA = *pLA, &LB = *pLB, &par = *pPar;
  if (LA.N() != Th.nv || LB.N() != Th.nv) ExecError("slpmMergeShortEdges: line arrays differ from the mesh");
  KN<double> &rem = *pRem;
  rem.resize(Th.nv);
  rem = 0.;
  const double tol = par[0];
  long marked = 0;
  for (long t = 0; t < Th.nt; t++) for (int e = 0; e < 3; e++) {
    const long i = Th(Th[t][e]), j = Th(Th[t][(e + 1) % 3]);
    if (rem[i] != 0 || rem[j] != 0) continue;
    const double xi = Th(i).x, yi = Th(i).y, xj = Th(j).x, yj = Th(j).y;
    const double le = std::sqrt((xi - xj) * (xi - xj) + (yi - yj) * (yi - yj));
    const double lmin = tol * sizeAt(par, 1, 0.5 * (xi + xj), 0.5 * (yi + yj));
    if (le < lmin) {
      const int si = (LA[i] > -0.5) + (LB[i] > -0.5), sj = (LA[j] > -0.5) + (LB[j] > -0.5);
      if (si > sj) rem[j] = 1;
      else if (sj > si) rem[i] = 1;
      else rem[std::max(i, j)] = 1;
      marked++;
    }
  }
  return marked;
}

// The alpha test of propRetriangulate: KEEP (one per triangle of the Delaunay mesh Td) is 0 for
// a triangle whose circumradius exceeds par[0] x propHAt at its centroid (par[1] = 1: unless its
// centroid is inside the old fluid mesh Told, and then none longer than par[2]), or whose
// centroid lies behind a line (deeper than par[3], within par[4], within the segment), else 1.
// par = [alpha, alphaMode, lcap, insideTol, solidDepth, size field]. Returns the number kept.
long alphaKeep(pmesh const &pTd, pmesh const &pTold, KN<double> *const &pL,
               KN<double> *const &pPar, KN<double> *const &pKeep) {
  const Mesh &Td = *pTd, &Told = *pTold;
  const KN<double> &L = *pL, &par = *pPar;
  const double alpha = par[0], lcap = par[2], insideTol = par[3], solidDepth = par[4];
  const bool keepInside = par[1] > 0.5;
  const long nl = lineCount(L);
  KN<double> &keep = *pKeep;
  keep.resize(Td.nt);
  long kept = 0;
  for (long t = 0; t < Td.nt; t++) {
    const double ax = Td[t][0].x, ay = Td[t][0].y, bx = Td[t][1].x, by = Td[t][1].y,
                 cx = Td[t][2].x, cy = Td[t][2].y;
    const double la = std::sqrt((bx - cx) * (bx - cx) + (by - cy) * (by - cy));
    const double lb = std::sqrt((ax - cx) * (ax - cx) + (ay - cy) * (ay - cy));
    const double lc = std::sqrt((ax - bx) * (ax - bx) + (ay - by) * (ay - by));
    const double ar = 0.5 * std::fabs((bx - ax) * (cy - ay) - (cx - ax) * (by - ay));
    const double rc = la * lb * lc / (4.0 * std::max(ar, 1.0e-300));
    const double gx = (ax + bx + cx) / 3.0, gy = (ay + by + cy) / 3.0;
    const double rmax = alpha * sizeAt(par, 5, gx, gy);
    double k = 1;
    if (keepInside) {
      // inside the old mesh: the barycentric test in the triangle its search ends in (the
      // nearest one when the point is outside, as Told(x, y) in the script)
      R2 phat;
      bool outside = false;
      const Triangle *K = Told.Find(R2(gx, gy), phat, outside);
      bool inOld = false;
      if (K) {
        const double px = (*K)[0].x, py = (*K)[0].y, qx = (*K)[1].x, qy = (*K)[1].y,
                     ux = (*K)[2].x, uy = (*K)[2].y;
        const double det = (qx - px) * (uy - py) - (ux - px) * (qy - py);
        const double l1 = ((gx - px) * (uy - py) - (ux - px) * (gy - py)) / det;
        const double l2 = ((qx - px) * (gy - py) - (gx - px) * (qy - py)) / det;
        inOld = l1 > -1e-9 && l2 > -1e-9 && 1 - l1 - l2 > -1e-9;
      }
      if (!inOld && rc > rmax) k = 0;
      if (std::max(la, std::max(lb, lc)) > lcap) k = 0;
    } else if (rc > rmax) k = 0;
    for (long q = 0; q < nl; q++) {
      const Line l = lineAt(L, q);
      const double dm = (gx - l.x0) * l.nx + (gy - l.y0) * l.ny;
      const double sm = (gx - l.x0) * l.tx + (gy - l.y0) * l.ty;
      if (dm < -insideTol && dm > -solidDepth && sm > 0 && sm < l.len) k = 0;
    }
    keep[t] = k;
    kept += (k > 0.5);
  }
  return kept;
}

// propHash of lib/propagation_lines.idp: a pseudo-random number in [0, 1) from two coordinates.
inline double hashOf(double a, double b) {
  const double s = std::sin(a * 12.9898e3 + b * 78.233e3 + 0.5) * 43758.5453;
  return s - std::floor(s);
}

// The jittered node positions of propRetriangulate (lib/propagation_remesh.idp): a node on a line
// (within 10 tolOn of it, along the segment) moves by jit (1 + r1) along the line's normal into
// the fluid (summed over the lines it is on), any other node by jit (r1 - 1/2, r2 - 1/2), with
// r1, r2 = propHash of its coordinates. par = [tolOn, jit]. Output: XS, YS (m). Returns the
// number of nodes on a line.
long retriangulationJitter(KN<double> *const &pX, KN<double> *const &pY, KN<double> *const &pL,
                           KN<double> *const &pPar, KN<double> *const &pXS, KN<double> *const &pYS) {
  const KN<double> &X = *pX, &Y = *pY, &L = *pL, &par = *pPar;
  checkSizes(X, Y, L, "slpmRetriangulationJitter");
  const double tolOn = par[0], jit = par[1];
  const long n = X.N(), nl = lineCount(L);
  pXS->resize(n); pYS->resize(n);
  long nOn = 0;
  for (long i = 0; i < n; i++) {
    const double x = X[i], y = Y[i];
    double jx = 0, jy = 0, onAny = 0;
    for (long k = 0; k < nl; k++) {
      const Line l = lineAt(L, k);
      const double dd = distOf(l, x, y), ss = alongOf(l, x, y);
      const double on = double(std::fabs(dd) < 10 * tolOn) * double(ss > -10 * tolOn) * double(ss < l.len + 10 * tolOn);
      jx = jx + on * l.nx; jy = jy + on * l.ny; onAny = onAny + on;
    }
    const double r1 = hashOf(x, y), r2 = hashOf(y + 0.37, x), free = double(onAny < 0.5);
    (*pXS)[i] = x + jit * (jx * (1 + r1) + free * (r1 - 0.5));
    (*pYS)[i] = y + jit * (jy * (1 + r1) + free * (r2 - 0.5));
    nOn += (onAny >= 0.5);
  }
  return nOn;
}

// The smallest ratio, over the elements, of an element's signed area after the vertices move by
// (CX, CY) (m) to its area before; <= 0 where an element inverts. FreeFEM's movemesh refuses a
// move in which any element keeps less than 1e-6 of its own area (lgmesh.cpp, MoveMesh), and its
// checkmovemesh only gives the smallest new area in m^2, which a large element can pass while it
// collapses: the move checks of lib/propagation_lines.idp (propMoveValid) test both.
double moveAreaRatio(pmesh const &pTh, KN<double> *const &pCX, KN<double> *const &pCY) {
  const Mesh &Th = *pTh;
  const KN<double> &CX = *pCX, &CY = *pCY;
  if (CX.N() != Th.nv || CY.N() != Th.nv)
    ExecError("slpmMoveAreaRatio: the move arrays' sizes differ from the vertex count");
  double ratio = 1e300;
  for (long t = 0; t < Th.nt; t++) {
    const Triangle &K = Th[t];
    const long i0 = Th(K[0]), i1 = Th(K[1]), i2 = Th(K[2]);
    const R2 p0(K[0].x + CX[i0], K[0].y + CY[i0]), p1(K[1].x + CX[i1], K[1].y + CY[i1]),
        p2(K[2].x + CX[i2], K[2].y + CY[i2]);
    const double before = ((R2(K[1]) - R2(K[0])) ^ (R2(K[2]) - R2(K[0])));
    const double after = ((p1 - p0) ^ (p2 - p0));
    ratio = std::min(ratio, after / before);
  }
  return ratio;
}

// 1 if every element keeps more than 1e-5 of its own area after the move (CX, CY) (m), a
// margin of ten over movemesh's own 1e-6; else 0 (propMoveValid).
long moveKeepsElements(pmesh const &pTh, KN<double> *const &pCX, KN<double> *const &pCY) {
  return moveAreaRatio(pTh, pCX, pCY) > 1.0e-5 ? 1 : 0;
}

}  // namespace

static void InitSlidepmLines() {
  typedef KN<double> *pA;
  Global.Add("slpmProjectPass", "(", new OneOperator7_<long, pA, pA, pA, pA, pA, pA, pA>(projectPass));
  Global.Add("slpmSnap", "(", new OneOperator8_<long, pA, pA, pA, pA, pA, pA, pA, pA>(snapApproaching));
  Global.Add("slpmAssignLines", "(", new OneOperator7_<long, pA, pA, pA, pA, pA, pA, pA>(assignLines));
  Global.Add("slpmCountInside", "(", new OneOperator4_<long, pA, pA, pA, pA>(countInside));
  Global.Add("slpmEdgeLabel", "(", new OneOperator4_<long, double, double, pA, pA>(edgeLabel));
  Global.Add("slpmEdgeCuts", "(", new OneOperator5_<long, pA, pA, pA, pA, pA>(edgeCuts));
  Global.Add("slpmLineFields", "(", new OneOperator4_<long, pA, pA, pA, pA>(lineFields));
  Global.Add("slpmKeepOffLines", "(", new OneOperator6_<long, pA, pA, pA, pA, pA, pA>(keepOffLines));
  Global.Add("slpmAreaNeutralShift", "(", new OneOperator5_<long, pmesh, pA, pA, pA, pA>(areaNeutralShift));
  Global.Add("slpmMoveAreaRatio", "(", new OneOperator3_<double, pmesh, pA, pA>(moveAreaRatio));
  Global.Add("slpmMoveKeepsElements", "(", new OneOperator3_<long, pmesh, pA, pA>(moveKeepsElements));
  Global.Add("slpmReleaseNodes", "(", new OneOperator5_<long, pA, pA, pA, pA, pA>(releaseNodes));
  Global.Add("slpmAttachNodes", "(", new OneOperator7_<long, pmesh, pA, pA, pA, pA, pA, pA>(attachNodes));
  Global.Add("slpmMergeShortEdges", "(", new OneOperator5_<long, pmesh, pA, pA, pA, pA>(mergeShortEdges));
  Global.Add("slpmAlphaKeep", "(", new OneOperator5_<long, pmesh, pmesh, pA, pA, pA>(alphaKeep));
  Global.Add("slpmRetriangulationJitter", "(", new OneOperator6_<long, pA, pA, pA, pA, pA, pA>(retriangulationJitter));
  Global.Add("slpmProjectVelocity", "(", new OneOperator6_<long, pA, pA, pA, pA, pA, pA>(projectVelocity));
}

LOADFUNC(InitSlidepmLines)
