// SLIDE-PM: one kept MUMPS factorisation, whose analysis is reused while the sparsity pattern
// stays the same.
//
// FreeFEM's `set(A, solver = sparsesolver)` with MUMPS_seq analyses and factorises every new
// matrix again, in unsymmetric LU. A propagation step on an unchanged mesh, or a Newton
// iteration of the slope, gives a matrix with the pattern of the last one: its ordering and
// symbolic factorisation (MUMPS's analysis) hold, and only the numerical factorisation is
// needed. A matrix that is symmetric (to 1e-13 of its entries) is factorised as symmetric
// indefinite (LDL^T with 2x2 pivots, MUMPS SYM = 2), half the work of LU; another in LU.
//
// Script interface (one factorisation per FreeFem++ process):
//   slpmMumpsAvailable()          1 when this plugin was built with MUMPS's headers, else 0 (the
//                                 script then uses FreeFEM's solver; see below)
//   slpmFactorise(A)              factorise the matrix A (n x n, FreeFEM's `matrix`); returns 1
//                                 when the last analysis was reused, 0 when it was redone
//   slpmFactoriseTriplets(I, J, V, n)  the same for the n x n matrix of the triplets (duplicates
//                                 summed), without a FreeFEM matrix (slpmTangent's rows)
//   slpmFactorisedSolve(b, x)     x = A^-1 b with the kept factorisation
//   slpmFactorisationCounts(c)    c = [analyses, factorisations, symmetric ones, solves, the
//                                 largest relative residual |A x - b| / |b| of a solve]
// Built by orchestrator.freefem.build_plugin with SLPM_WITH_MUMPS and the MUMPS link flags when
// MUMPS's header and sequential library are installed (Debian: libmumps-seq-dev); without them,
// slpmMumpsAvailable() is 0 and the other functions stop the script with an error.
#include "ff++.hpp"
#include "AFunction_ext.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#ifdef SLPM_WITH_MUMPS   // set by the build with MUMPS's headers and libraries
#define SLPM_HAVE_MUMPS 1
#include "mpi.h"
#include <dmumps_c.h>
#else
#define SLPM_HAVE_MUMPS 0
#endif

namespace {

typedef HashMatrix<int, double> HMat;

// the matrix of A in compressed rows (sorted columns)
struct Rows {
  long n = 0;
  const int *p = nullptr, *j = nullptr;
  const double *a = nullptr;
};

Rows rowsOf(Matrice_Creuse<double> *A) {
  HMat *H = A ? A->pHM() : nullptr;
  if (!H || H->n != H->m || H->n <= 0) ExecError("slpmFactorise: the matrix is empty or not square");
  if (H->half) ExecError("slpmFactorise: a matrix stored by half is not supported");
  H->CSR();   // no sort when the matrix was handed over sorted (slpmStokesAssemble)
  Rows r;
  r.n = H->n; r.p = H->p; r.j = H->j; r.a = H->aij;
  return r;
}

// a_ji of the compressed rows, 0 when not stored
double entry(const Rows &r, int i, int j) {
  const int *first = r.j + r.p[i], *last = r.j + r.p[i + 1];
  const int *q = std::lower_bound(first, last, j);
  return (q != last && *q == j) ? r.a[q - r.j] : 0.0;
}

// The n x n matrix of triplets in compressed rows, held by the arrays here: the triplets as they
// are when they come sorted by row and column without duplicates (slpmTangent's), else sorted
// and summed.
struct OwnedRows {
  std::vector<int> p, j;
  std::vector<double> a;
  Rows rows(long n) const {
    Rows r;
    r.n = n; r.p = p.data(); r.j = j.data(); r.a = a.data();
    return r;
  }
};

OwnedRows rowsOfTriplets(const KN<long> &I, const KN<long> &J, const KN<double> &V, long n) {
  const long m = I.N();
  if (J.N() != m || V.N() != m) ExecError("slpmFactoriseTriplets: I, J and V differ in length");
  std::vector<long> order(m);
  bool sorted = true;
  for (long k = 0; k < m; k++) {
    order[k] = k;
    if (I[k] < 0 || I[k] >= n || J[k] < 0 || J[k] >= n)
      ExecError("slpmFactoriseTriplets: an index is outside the n x n matrix");
    if (k > 0 && (I[k] < I[k - 1] || (I[k] == I[k - 1] && J[k] <= J[k - 1]))) sorted = false;
  }
  if (!sorted)
    std::stable_sort(order.begin(), order.end(), [&](long x, long y) {
      return I[x] != I[y] ? I[x] < I[y] : J[x] < J[y];
    });
  OwnedRows o;
  o.p.assign(n + 1, 0);
  o.j.reserve(m); o.a.reserve(m);
  long lastI = -1, lastJ = -1;
  for (const long k : order) {
    if (I[k] == lastI && J[k] == lastJ) { o.a.back() += V[k]; continue; }
    o.j.push_back(int(J[k])); o.a.push_back(V[k]);
    o.p[I[k] + 1]++;
    lastI = I[k]; lastJ = J[k];
  }
  for (long r = 0; r < n; r++) o.p[r + 1] += o.p[r];
  return o;
}

bool symmetric(const Rows &r) {
  double scale = 0;
  for (long k = 0; k < r.p[r.n]; k++) scale = std::max(scale, std::fabs(r.a[k]));
  const double tol = 1e-13 * scale;
  for (int i = 0; i < r.n; i++)
    for (int k = r.p[i]; k < r.p[i + 1]; k++) {
      const int j = r.j[k];
      if (j > i && std::fabs(r.a[k] - entry(r, j, i)) > tol) return false;
    }
  return true;
}

#if SLPM_HAVE_MUMPS
class Kept {
 public:
  ~Kept() { end(); }

  // returns 1 when the analysis was reused
  long factorise(const Rows &r) {
    const int sym = symmetric(r) ? 2 : 0;
    bool same = live_ && sym == sym_ && r.n == n_ && std::equal(r.p, r.p + r.n + 1, rowPtr_.begin())
                && std::equal(r.j, r.j + r.p[r.n], col_.begin());
    if (!same) {
      end();
      start(sym);
      rowPtr_.assign(r.p, r.p + r.n + 1);
      col_.assign(r.j, r.j + r.p[r.n]);
      n_ = r.n;
      irn_.clear(); jcn_.clear();
      for (int i = 0; i < r.n; i++)
        for (int k = r.p[i]; k < r.p[i + 1]; k++)
          if (sym == 0 || r.j[k] >= i) { irn_.push_back(i + 1); jcn_.push_back(r.j[k] + 1); }
    }
    full_.assign(r.a, r.a + r.p[r.n]);
    a_.clear();
    for (int i = 0; i < r.n; i++)
      for (int k = r.p[i]; k < r.p[i + 1]; k++)
        if (sym == 0 || r.j[k] >= i) a_.push_back(r.a[k]);
    id_.n = int(r.n);
    id_.nnz = int64_t(a_.size());
    id_.irn = irn_.data(); id_.jcn = jcn_.data(); id_.a = a_.data();
    if (!same) {
      run(1, "analysis");
      analyses_++;
    }
    // the workspace estimate of the analysis can fall short once pivots are delayed: grow it
    for (int attempt = 0;; attempt++) {
      id_.job = 2;
      dmumps_c(&id_);
      if (id_.infog[0] >= 0) break;
      if ((id_.infog[0] == -8 || id_.infog[0] == -9) && attempt < 4) { id_.icntl[13] *= 2; continue; }
      fail("factorisation");
    }
    factorisations_++;
    if (sym) symmetricOnes_++;
    factorised_ = true;
    return same ? 1 : 0;
  }

  void solve(const KN<double> &b, KN<double> &x) {
    if (!factorised_) ExecError("slpmFactorisedSolve: nothing is factorised (call slpmFactorise first)");
    if (b.N() != n_) ExecError("slpmFactorisedSolve: the right-hand side does not match the factorised matrix");
    x.resize(n_);
    for (long i = 0; i < n_; i++) x[i] = b[i];
    id_.rhs = &x[0];
    id_.nrhs = 1;
    id_.lrhs = int(n_);
    run(3, "solve");
    solves_++;
    // the relative residual |A x - b| / |b| (max norms), the worst kept for the counts
    double rmax = 0, bmax = 0;
    for (long i = 0; i < n_; i++) {
      double s = -b[i];
      for (int k = rowPtr_[i]; k < rowPtr_[i + 1]; k++) s += full_[k] * x[col_[k]];
      rmax = std::max(rmax, std::fabs(s));
      bmax = std::max(bmax, std::fabs(b[i]));
    }
    if (bmax > 0) worstResidual_ = std::max(worstResidual_, rmax / bmax);
  }

  void counts(KN<double> &c) const {
    c.resize(5);
    c[0] = analyses_; c[1] = factorisations_; c[2] = symmetricOnes_; c[3] = solves_;
    c[4] = worstResidual_;
  }

 private:
  void start(int sym) {
    id_ = DMUMPS_STRUC_C();
    id_.job = -1;
    id_.par = 1;
    id_.sym = sym;
    id_.comm_fortran = -987654;   // MPI_COMM_WORLD of the sequential MPI stub
    dmumps_c(&id_);
    if (id_.infog[0] < 0) fail("initialisation");
    id_.icntl[0] = -1; id_.icntl[1] = -1; id_.icntl[2] = -1; id_.icntl[3] = 0;   // silent
    live_ = true;
    sym_ = sym;
  }

  void end() {
    if (!live_) return;
    id_.job = -2;
    dmumps_c(&id_);
    live_ = false;
    factorised_ = false;
  }

  void run(int job, const char *what) {
    id_.job = job;
    dmumps_c(&id_);
    if (id_.infog[0] < 0) fail(what);
  }

  void fail(const char *what) {   // throws (ExecError)
    const int code = id_.infog[0], detail = id_.infog[1];
    factorised_ = false;
    std::string msg = std::string("slpmFactorise: MUMPS ") + what + " failed (INFOG(1) = " + std::to_string(code) +
                      ", INFOG(2) = " + std::to_string(detail) + ")";
    if (code == -10) msg += ": the matrix is singular";
    ExecError(msg.c_str());
  }

  DMUMPS_STRUC_C id_ = DMUMPS_STRUC_C();
  bool live_ = false, factorised_ = false;
  int sym_ = -1;
  long n_ = 0;
  std::vector<int> rowPtr_, col_, irn_, jcn_;
  std::vector<double> a_, full_;
  double worstResidual_ = 0;
  long analyses_ = 0, factorisations_ = 0, symmetricOnes_ = 0, solves_ = 0;
};

Kept &kept() {
  static Kept k;
  return k;
}
#endif

long mumpsAvailable() { return SLPM_HAVE_MUMPS; }

long factoriseMatrix(Matrice_Creuse<double> *const &A) {
#if SLPM_HAVE_MUMPS
  return kept().factorise(rowsOf(A));
#else
  (void)A;
  ExecError("slpmFactorise: this plugin was built without MUMPS's headers (Debian: libmumps-seq-dev)");
  return -1;
#endif
}

long factoriseTriplets(KN<long> *const &I, KN<long> *const &J, KN<double> *const &V, long const &n) {
  if (n <= 0) ExecError("slpmFactoriseTriplets: the matrix size must be positive");
#if SLPM_HAVE_MUMPS
  const OwnedRows o = rowsOfTriplets(*I, *J, *V, n);
  return kept().factorise(o.rows(n));
#else
  (void)I; (void)J; (void)V;
  ExecError("slpmFactoriseTriplets: this plugin was built without MUMPS's headers (Debian: libmumps-seq-dev)");
  return -1;
#endif
}

long factorisedSolve(KN<double> *const &b, KN<double> *const &x) {
#if SLPM_HAVE_MUMPS
  kept().solve(*b, *x);
  return x->N();
#else
  (void)b; (void)x;
  ExecError("slpmFactorisedSolve: this plugin was built without MUMPS's headers");
  return -1;
#endif
}

long factorisationCounts(KN<double> *const &c) {
#if SLPM_HAVE_MUMPS
  kept().counts(*c);
#else
  c->resize(5);
  *c = 0.0;
#endif
  return 5;
}

}  // namespace

static void InitSlidepmMumps() {
  typedef Matrice_Creuse<double> *pM;
  typedef KN<double> *pA;
  Global.Add("slpmMumpsAvailable", "(", new OneOperator0<long>(mumpsAvailable));
  Global.Add("slpmFactorise", "(", new OneOperator1_<long, pM>(factoriseMatrix));
  Global.Add("slpmFactoriseTriplets", "(", new OneOperator4_<long, KN<long> *, KN<long> *, pA, long>(factoriseTriplets));
  Global.Add("slpmFactorisedSolve", "(", new OneOperator2_<long, pA, pA>(factorisedSolve));
  Global.Add("slpmFactorisationCounts", "(", new OneOperator1_<long, pA>(factorisationCounts));
}

LOADFUNC(InitSlidepmMumps)
