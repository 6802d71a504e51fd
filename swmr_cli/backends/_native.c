/*
 * _native: a compiled primal-dual interior-point solver for swmr's conic subproblems.
 *
 *     min 1/2 x'Px + q'x   s.t.   A x + s = b,   s in K = {0}^p x R+^l x SOC(d1) x ...
 *
 * Method: the homogeneous self-dual embedding of Clarabel (Goulart & Chen, "Clarabel: an
 * interior-point solver for conic programs with quadratic objectives", 2024; variables
 * x, z, s, tau, kappa), Nesterov-Todd scaling of the second-order cones, Mehrotra's
 * predictor-corrector, and normal equations factorised by a symmetric envelope ("skyline")
 * LDL' with static and dynamic regularisation and iterative refinement.
 *
 * Python (swmr_cli/backends/native_plan.py, for native.py) analyses the program's pattern
 * once (set-up) and hands this module a "core" description made of index arrays; this module
 * never sees scipy or numpy objects, only float64 / int64 buffers (buffer protocol: no numpy
 * C API, so numpy is not a build dependency).
 *
 * The core problem (what the iterations solve) has nr variables, pe equality rows and mc
 * cone rows. It is the program itself (nr = n, pe = p) or, when Python found equality-defined
 * variables (the planner's error variables: columns that appear in equality rows and P only,
 * with a square invertible block E on the equality rows that touch them), the program with
 * those variables substituted out at every solve:
 *
 *     x_E = d - M y,   d = E^-1 b_E,   M = E^-1 B     (y: the other variables)
 *
 * so that P_r = P_RR - P_RE M - M'P_ER + M'P_EE M and q_r = q_R + P_RE d - M'(P_EE d + q_E).
 * The substituted rows touch no cone row (Python checks it), so the cone rows keep their
 * pattern in y and their right-hand side.
 *
 * Cone rows are partitioned into "blocks" that cover them in order: an SOC block is one whole
 * cone; a nonnegative block is a run of consecutive rows with one column set (possibly
 * empty). Each block keeps the dense column-major (rows x cols) array of its entries of A,
 * zero-filled before every gather, so entries outside A's pattern are exact zeros (never
 * stale values). Every pass of an iteration over the cones is one loop over the blocks that
 * does all the work of that stage for a block while its numbers are in registers (the solver
 * spends its time in these passes: 64 small cones in the planner's paper scenario).
 *
 * Invariants kept throughout (checked by Python at set-up, re-checked in ws_init where they
 * address memory):
 *   - every int64 index array addresses inside its target;
 *   - blocks partition the cone rows in order (row0[0] = 0, row0[b+1] = row0[b] + rows[b]);
 *   - the envelope of the KKT matrix (after Python's permutation) contains every entry that
 *     P_r, a block's column pairs or an equality entry touches, so the factorisation never
 *     writes outside it (an envelope holds its own fill-in);
 *   - every vector an iteration reads is written earlier in the same solve; update() copies
 *     numbers in only after checking them all finite.
 *
 * The GIL is released while solving; a workspace refuses a second concurrent call rather
 * than racing it. Nothing calls back into Python while solving: SIGINT/SIGTERM during a
 * budgeted solve (main thread) are recorded by a C handler chained to the previous one
 * (Python's own handler, which queues the Python-level handler for when this module
 * returns), and the solve stops at the next iteration.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

#if defined(__unix__) || defined(__APPLE__)
#include <signal.h>
#define NATIVE_SIGNALS 1
#else
#define NATIVE_SIGNALS 0
#endif

#if defined(__GNUC__)
#define INLINE static inline __attribute__((always_inline))
#else
#define INLINE static inline
#endif

typedef int64_t idx;

/* Status codes returned to Python (native.py maps them onto SolveStatus). */
enum {
    ST_SOLVED = 0,
    ST_ALMOST_SOLVED = 1,
    ST_MAX_ITERATIONS = 2,
    ST_MAX_TIME = 3,
    ST_PRIMAL_INFEASIBLE = 4,
    ST_DUAL_INFEASIBLE = 5,
    ST_NUMERICAL_ERROR = 6,
    ST_INSUFFICIENT_PROGRESS = 7,
    ST_SUBSTITUTION_FAILED = 8, /* the block E is singular at these numbers: use the full path */
};

enum { CONE_NONNEG = 0, CONE_SOC = 1 };

/* ------------------------------------------------------------------------------------------ */
/* Signals and the clock                                                                        */
/* ------------------------------------------------------------------------------------------ */

#if NATIVE_SIGNALS
static volatile sig_atomic_t g_caught = 0; /* signal number seen during a solve, or 0 */
static struct sigaction g_prev_int, g_prev_term;

/* Record the signal, then run what was installed before (Python's C-level handler, which
 * only sets flags and writes the wakeup fd: async-signal-safe), so that Python runs its own
 * handler once the solve has returned. SIG_DFL/SIG_IGN are not run here: native.py raises a
 * recorded signal whose Python-level handler is SIG_DFL again after the solve. */
static void on_signal(int sig, siginfo_t *info, void *ctx) {
    struct sigaction *prev = (sig == SIGINT) ? &g_prev_int : &g_prev_term;
    g_caught = sig;
    if (prev->sa_flags & SA_SIGINFO) {
        if (prev->sa_sigaction != NULL) prev->sa_sigaction(sig, info, ctx);
    } else if (prev->sa_handler != SIG_DFL && prev->sa_handler != SIG_IGN &&
               prev->sa_handler != NULL) {
        prev->sa_handler(sig);
    }
}

static int signals_install(void) {
    struct sigaction act;
    memset(&act, 0, sizeof act);
    act.sa_sigaction = on_signal;
    act.sa_flags = SA_SIGINFO | SA_RESTART;
    sigemptyset(&act.sa_mask);
    g_caught = 0;
    if (sigaction(SIGINT, &act, &g_prev_int) != 0) return 0;
    if (sigaction(SIGTERM, &act, &g_prev_term) != 0) {
        sigaction(SIGINT, &g_prev_int, NULL);
        return 0;
    }
    return 1;
}

static void signals_restore(void) {
    sigaction(SIGTERM, &g_prev_term, NULL);
    sigaction(SIGINT, &g_prev_int, NULL);
}
#endif

/* Monotonic wall clock [s] (CLOCK_MONOTONIC: the clock of Python's time.perf_counter on
 * Linux); only differences are used. */
static double now_s(void) {
#if defined(CLOCK_MONOTONIC)
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#else
    return (double)clock() / CLOCKS_PER_SEC;
#endif
}

/* ------------------------------------------------------------------------------------------ */
/* Workspace                                                                                    */
/* ------------------------------------------------------------------------------------------ */

typedef struct {
    PyObject_HEAD
    /* sizes of the program */
    idx n, m, nnz;
    /* sizes of the core: variables, equality rows, cone rows, KKT order (nr + pe) */
    idx nr, pe, mc, nk;
    idx nblk, ncone, ncols, nvals, npairs, ngg, ngath, neq, npr, nenv;
    idx ps, nE, nB; /* substitution: substituted variables (0: none), E and B gathers */
    idx maxblk;     /* largest block (rows x cols, or cones x cols), for its scaled copy */
    double nu;      /* degree of the cone: nonnegative rows + second-order cones */
    int has_P;      /* P_r has a nonzero (else the LP start of ECOS is used) */

    /* settings */
    double tol_gap_abs, tol_gap_rel, tol_feas, tol_infeas_abs, tol_infeas_rel, tol_ktratio;
    double red_gap, red_feas; /* reduced tolerances of ALMOST_SOLVED */
    double ref_reltol, ref_abstol, static_reg, dyn_eps, dyn_delta;
    idx max_iter, refine_max;

    /* structure (copied from Python at construction) */
    idx *blk_kind, *blk_dim, *blk_k, *blk_row0, *blk_cone0; /* nblk */
    idx *blk_t0; /* nblk: the SOCs' first rows (t) have entries; 0: norm balls */
    idx *blk_coloff, *blk_valoff, *blk_pairoff, *blk_ggoff; /* nblk + 1 */
    idx *blk_cols, *blk_pairs;                       /* ncols, npairs */
    idx *gath_src, *gath_dst;                        /* ngath: A.data index, block slot */
    idx *eq_src, *eq_row, *eq_col, *eq_env;          /* neq */
    idx *pr_i, *pr_j, *pr_env;                       /* npr */
    idx *kkt_pos, *env_first, *env_rowptr;           /* nk, nk, nk + 1 */
    idx *row_eq, *row_cone, *col_core;               /* pe, mc, nr */
    idx *sub_cols, *sub_rows, *E_src, *E_dst, *B_src, *B_dst; /* ps, ps, nE, nE, nB, nB */
    double *pr_const;                                /* npr (full path: P's values) */
    double *PRR, *PRE, *PEE;                         /* nr*nr, nr*ps, ps*ps (substitution) */

    /* numbers of the program as last updated */
    double *Adata, *borig, *qorig; /* nnz, m, n */
    int dirty;                      /* numbers changed since the last prepared solve */

    /* the core's numbers */
    double *blkval, *eqval, *prval, *qc, *bc; /* nvals, neq, npr, nr, pe + mc */
    double *gh;                               /* nr: G' W^-2 h at the current scaling */
    double *blk_gg; /* ngg: G1'G1 of each norm ball (rows 1.., at these numbers) */
    double *Gx, *Gx1, *Gx2; /* mc: G x (kept up to date), G x1, the corrector's G x2 */
    double normq, normb;

    /* substitution work */
    double *Em, *Mm, *dv, *T1, *T2; /* ps*ps (LU), ps*nr (B, then M), ps, ps*nr, nr*nr */
    idx *piv;

    /* KKT */
    double *env_base, *env_kkt, *env_fac, *dsign; /* nenv x3, nk */
    double *dinv;                                 /* nk: inverse pivots of env_fac */
    int refine_now;                               /* this factorisation needs refinement */
    int dense;                                    /* the envelope is the full lower triangle */
    double *kr, *ks, *kt;                         /* nk: rhs, solution, residual work */

    /* iterates and directions (length big = max(nr, pe + mc, ps, nk)) */
    double *x, *z, *s, *dx, *dz, *ds, *x1, *z1, *x2, *z2, *rx, *rz, *Px, *tx, *tmp;
    /* per cone row (mc): scaling, scaled point, and the direction's scaled parts */
    double *wv, *aux, *lam, *linv, *u, *dst, *dzt, *bzc;
    /* per SOC: scaling constants (eta, 1/eta, 1/(1+w0), gamma of lam, 1/(1+lbar0), 1/lam0,
     * 1/det(lam)) */
    double *c_eta, *c_ieta, *c_c1, *c_lg, *c_lc1, *c_il0, *c_idet;
    double *ghat;     /* maxblk */
    double *sc1, *scr[3]; /* mc each: scratch of blocks over MAXD rows */
    double tau, kappa;
    double *px, *pz, *pS, *pGx, ptau, pkappa; /* the point before the last step */
    double *rfa, *rfe, *rfg; /* refinement: residuals (big each) */
    int refine_dual;         /* refine the corrector's dual rows (see ipm_refine) */
    idx refined;             /* refinement steps taken, over the workspace's life */

    /* last solve's report */
    double info_pcost, info_dcost, info_gap, info_resp, info_resd;
    int busy;
} Workspace;

/* ------------------------------------------------------------------------------------------ */
/* Small vector helpers                                                                         */
/* ------------------------------------------------------------------------------------------ */

INLINE double dot(const double *a, const double *b, idx n) {
    double s = 0.0;
    for (idx i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

/* The larger of two numbers (no libm call; neither is NaN where it is used). */
INLINE double fmax2(double a, double b) { return a > b ? a : b; }

static double norminf(const double *a, idx n) {
    double s = 0.0;
    for (idx i = 0; i < n; i++) {
        double v = fabs(a[i]);
        if (v > s) s = v;
    }
    return s;
}

/* sqrt(v0^2 - ||v1||^2) as sqrt((v0 - |v1|)(v0 + |v1|)), or 0 outside the cone's interior */
INLINE double soc_det(const double *v, idx d) {
    double n1 = sqrt(dot(v + 1, v + 1, d - 1));
    double a = v[0] - n1, b = v[0] + n1;
    if (!(a > 0.0) || !(b > 0.0)) return 0.0;
    return sqrt(a * b);
}

/* Run the body (__VA_ARGS__) with the constant D equal to the block's row count R, specialised (unrolled by
 * the compiler) for the small second-order cones the planner uses. */
#define SOC_DISPATCH(R, ...)                                                                   \
    switch (R) {                                                                               \
    case 2: { const idx D = 2; __VA_ARGS__; } break;                                          \
    case 3: { const idx D = 3; __VA_ARGS__; } break;                                          \
    case 4: { const idx D = 4; __VA_ARGS__; } break;                                          \
    case 5: { const idx D = 5; __VA_ARGS__; } break;                                          \
    default: { const idx D = (R); __VA_ARGS__; } break;                                       \
    }

/* ------------------------------------------------------------------------------------------ */
/* Second-order cone kernels (one cone of dimension D; w: its w-bar, W = eta W-bar,             */
/* W-bar = [w0 w1'; w1 I + w1 w1'/(1 + w0)], W-bar^-1 = J W-bar J, W-bar^-2 = 2 Jw (Jw)' - J)  */
/* ------------------------------------------------------------------------------------------ */

/* o = W v (o may alias v) */
INLINE void soc_W(const double *w, double eta, double c1, const double *v, double *o, idx D) {
    double t = dot(w + 1, v + 1, D - 1), v0 = v[0];
    double f = v0 + t * c1;
    o[0] = eta * (w[0] * v0 + t);
    for (idx i = 1; i < D; i++) o[i] = eta * (v[i] + f * w[i]);
}

/* o = W^-1 v (o may alias v) */
INLINE void soc_Winv(const double *w, double ieta, double c1, const double *v, double *o,
                     idx D) {
    double t = dot(w + 1, v + 1, D - 1), v0 = v[0];
    double f = t * c1 - v0;
    o[0] = ieta * (w[0] * v0 - t);
    for (idx i = 1; i < D; i++) o[i] = ieta * (v[i] + f * w[i]);
}

/* o = W^-2 v = eta^-2 (2 (Jw)'v Jw - J v) (o may alias v) */
INLINE void soc_W2inv(const double *w, double ieta, const double *v, double *o, idx D) {
    double a = w[0] * v[0] - dot(w + 1, v + 1, D - 1), f = ieta * ieta;
    double v0 = v[0];
    for (idx i = 1; i < D; i++) o[i] = f * (v[i] - 2.0 * a * w[i]);
    o[0] = f * (2.0 * a * w[0] - v0);
}

/* Largest a with lam + a d in the cone, read after the Lorentz transformation H(lbar)^-1
 * that takes lbar = lam / lg to e: rho = H^-1 d, and lg + a rho0 >= a ||rho1||. */
INLINE double soc_step(const double *lbar, double lg, double lc1, const double *dv, idx D) {
    double r0 = lbar[0] * dv[0] - dot(lbar + 1, dv + 1, D - 1);
    double f = (r0 + dv[0]) * lc1, n2 = 0.0;
    for (idx i = 1; i < D; i++) {
        double t = dv[i] - f * lbar[i];
        n2 += t * t;
    }
    double den = sqrt(n2) - r0;
    return den > 0.0 ? lg / den : INFINITY;
}

/* ------------------------------------------------------------------------------------------ */
/* Passes over the cone blocks                                                                  */
/*                                                                                              */
/* A block is a group of k cones of one kind and dimension D that touch the same columns: k   */
/* SOCs of dimension D, or k nonnegative rows (D = 1). Its k D rows are consecutive in the     */
/* core's row order (Python orders them so) and its values are the dense column-major          */
/* (k D) x C box of A (zero-filled before every gather), so a column's entries over the whole  */
/* group are contiguous: one load of x and one scatter per column serve the group. Per-cone   */
/* work is instantiated for D = 1..5 by BLOCK_DISPATCH (a literal D lets the compiler unroll   */
/* the cone's row loops; the planner's cones have 1, 3, 4 or 5 rows), with a generic copy     */
/* for larger cones (more instances cost build time: 15 s of gcc -O3 for these).              */
/* ------------------------------------------------------------------------------------------ */

#define MAXD 8 /* cones up to this dimension use stack scratch */

#define BLOCK_DISPATCH(R, F, ...)                                                              \
    switch (R) {                                                                               \
    case 1: F(__VA_ARGS__, 1); break;                                                          \
    case 2: F(__VA_ARGS__, 2); break;                                                          \
    case 3: F(__VA_ARGS__, 3); break;                                                          \
    case 4: F(__VA_ARGS__, 4); break;                                                          \
    case 5: F(__VA_ARGS__, 5); break;                                                          \
    default: F(__VA_ARGS__, R); break;                                                         \
    }

/* The same, for functions that return a value into `out`. */
#define BLOCK_DISPATCH_RET(out, R, F, ...)                                                     \
    switch (R) {                                                                               \
    case 1: out = F(__VA_ARGS__, 1); break;                                                    \
    case 2: out = F(__VA_ARGS__, 2); break;                                                    \
    case 3: out = F(__VA_ARGS__, 3); break;                                                    \
    case 4: out = F(__VA_ARGS__, 4); break;                                                    \
    case 5: out = F(__VA_ARGS__, 5); break;                                                    \
    default: out = F(__VA_ARGS__, R); break;                                                   \
    }

#define BLOCK_VARS(w, b)                                                                       \
    const idx r0 = (w)->blk_row0[b], k = (w)->blk_k[b], cone0 = (w)->blk_cone0[b];           \
    const idx C = (w)->blk_coloff[(b) + 1] - (w)->blk_coloff[b];                               \
    const idx *cols = (w)->blk_cols + (w)->blk_coloff[b];                                      \
    const double *G = (w)->blkval + (w)->blk_valoff[b];                                        \
    const int soc = (w)->blk_kind[b] == CONE_SOC;                                              \
    const int sk = soc && !(w)->blk_t0[b]; /* norm balls: each cone's first row is empty */    \
    (void)r0;                                                                                  \
    (void)k;                                                                                   \
    (void)cone0;                                                                               \
    (void)C;                                                                                   \
    (void)cols;                                                                                \
    (void)G;                                                                                   \
    (void)soc;                                                                                 \
    (void)sk

/* A dot product with two accumulators (long, variable-length vectors). */
INLINE double dot2(const double *a, const double *b, idx n) {
    double s0 = 0.0, s1 = 0.0;
    idx i = 0;
    for (; i + 1 < n; i += 2) {
        s0 += a[i] * b[i];
        s1 += a[i + 1] * b[i + 1];
    }
    if (i < n) s0 += a[i] * b[i];
    return s0 + s1;
}

/* o = G_b v (o: the block's NR rows) */
INLINE void blk_gx(const double *G, const idx *cols, idx C, const double *v, double *o,
                   idx NR) {
    if (C == 0) {
        for (idx i = 0; i < NR; i++) o[i] = 0.0;
        return;
    }
    /* the first column initialises o (no separate zeroing pass, which gcc makes a call) */
    double x0 = v[cols[0]];
    for (idx i = 0; i < NR; i++) o[i] = G[i] * x0;
    for (idx c = 1; c < C; c++) {
        double xc = v[cols[c]];
        const double *g = G + c * NR;
        for (idx i = 0; i < NR; i++) o[i] += g[i] * xc;
    }
}

/* out[cols] += G_b' t (t: the block's NR rows) */
INLINE void blk_gtx(const double *G, const idx *cols, idx C, const double *t, double *out,
                    idx NR) {
    for (idx c = 0; c < C; c++) out[cols[c]] += dot2(G + c * NR, t, NR);
}

/* o = W^-2 v on block b's rows (v, o: block-local; o may alias v). */
INLINE void blk_w2inv(const Workspace *w, idx b, const double *v, double *o, const idx D) {
    BLOCK_VARS(w, b);
    if (!soc) {
        const double *ac = w->aux + r0;
        for (idx i = 0; i < k; i++) o[i] = v[i] * ac[i] * ac[i];
        return;
    }
    for (idx j = 0; j < k; j++)
        soc_W2inv(w->wv + r0 + j * D, w->c_ieta[cone0 + j], v + j * D, o + j * D, D);
}

/* o = W v on block b's rows (block-local; o may alias v). */
INLINE void blk_w(const Workspace *w, idx b, const double *v, double *o, const idx D) {
    BLOCK_VARS(w, b);
    if (!soc) {
        const double *wc = w->wv + r0;
        for (idx i = 0; i < k; i++) o[i] = v[i] * wc[i];
        return;
    }
    for (idx j = 0; j < k; j++)
        soc_W(w->wv + r0 + j * D, w->c_eta[cone0 + j], w->c_c1[cone0 + j], v + j * D, o + j * D,
              D);
}

/* o = W^-1 v on block b's rows (block-local; o may alias v). */
INLINE void blk_winv(const Workspace *w, idx b, const double *v, double *o, const idx D) {
    BLOCK_VARS(w, b);
    if (!soc) {
        const double *ac = w->aux + r0;
        for (idx i = 0; i < k; i++) o[i] = v[i] * ac[i];
        return;
    }
    for (idx j = 0; j < k; j++)
        soc_Winv(w->wv + r0 + j * D, w->c_ieta[cone0 + j], w->c_c1[cone0 + j], v + j * D,
                 o + j * D, D);
}

/* The NT scaling of one SOC (rows sc, zc; constants of cone c) at (s, z), both strictly
 * inside: wv = w-bar, aux = lam / |lam| (lbar), lam = W z = W^-1 s. 0 if not inside. */
INLINE int soc_scale(Workspace *w, idx c, idx row, const double *sc, const double *zc,
                     const idx D) {
    double *wc = w->wv + row, *ac = w->aux + row, *lc = w->lam + row;
    double sd = soc_det(sc, D), zd = soc_det(zc, D);
    if (!(sd > 0.0) || !(zd > 0.0)) return 0;
    double isd = 1.0 / sd, izd = 1.0 / zd;
    double dsz = dot(sc, zc, D) * isd * izd;
    double g = sqrt(0.5 * (1.0 + dsz)), ig2 = 0.5 / g;
    double s0 = sc[0] * isd, z0 = zc[0] * izd;
    double root = sqrt(sd * zd), iden = 1.0 / (s0 + z0 + 2.0 * g);
    wc[0] = (s0 + z0) * ig2;
    ac[0] = g;
    for (idx i = 1; i < D; i++) {
        double si = sc[i] * isd, zi = zc[i] * izd;
        wc[i] = (si - zi) * ig2;
        ac[i] = ((g + z0) * si + (g + s0) * zi) * iden;
    }
    for (idx i = 0; i < D; i++) lc[i] = root * ac[i];
    double eta = sqrt(sd * izd);
    w->c_eta[c] = eta;
    w->c_ieta[c] = 1.0 / eta;
    w->c_c1[c] = 1.0 / (1.0 + wc[0]);
    w->c_lg[c] = root;
    w->c_lc1[c] = 1.0 / (1.0 + g);
    w->c_il0[c] = 1.0 / lc[0];
    w->c_idet[c] = izd * isd;
    return 1;
}

/* The NT scaling of block b at (s, z) (cone rows). Nonnegative rows: wv = sqrt(s/z),
 * aux = 1/wv, lam = sqrt(s z), linv = 1/lam. Returns 0 if an iterate is not inside. */
INLINE int blk_scale(Workspace *w, idx b, const double *s, const double *z, const idx D) {
    BLOCK_VARS(w, b);
    const double *sc = s + r0, *zc = z + r0;
    if (!soc) {
        double *wc = w->wv + r0, *ac = w->aux + r0, *lc = w->lam + r0, *li = w->linv + r0;
        for (idx i = 0; i < k; i++) {
            if (!(sc[i] > 0.0) || !(zc[i] > 0.0)) return 0;
            double l = sqrt(sc[i] * zc[i]);
            lc[i] = l;
            li[i] = 1.0 / l;
            wc[i] = l / zc[i];
            ac[i] = l / sc[i];
        }
        return 1;
    }
    for (idx j = 0; j < k; j++)
        if (!soc_scale(w, cone0 + j, r0 + j * D, sc + j * D, zc + j * D, D)) return 0;
    return 1;
}

/* Scaled Gram of block b, sum over its cones of (W^-1 G)'(W^-1 G), added into K. */
INLINE void blk_gram(Workspace *w, idx b, double *K, const idx D) {
    BLOCK_VARS(w, b);
    if (C == 0) return;
    const idx NR = k * D, np = C * (C + 1) / 2;
    const idx *pairs = w->blk_pairs + w->blk_pairoff[b];
    double *H = w->ghat;
    if (sk) {
        /* norm balls (first rows empty): with W-bar^-2 = 2 Jw (Jw)' - J, each cone's
         * G'W^-2 G = eta^-2 (G1'G1 + 2 t t'), t = G1'w1: a sum of PSD terms (no
         * cancellation), G1'G1 computed once per solve (blk_gg, cone-major) */
        const double *gg = w->blk_gg + w->blk_ggoff[b];
        for (idx j = 0; j < k; j++) {
            const double *wc = w->wv + r0 + j * D;
            for (idx c = 0; c < C; c++) H[j * C + c] = dot(G + c * NR + j * D + 1, wc + 1, D - 1);
        }
        idx p = 0;
        for (idx a = 0; a < C; a++)
            for (idx c = a; c < C; c++, p++) {
                double acc = 0.0;
                for (idx j = 0; j < k; j++) {
                    double f = w->c_ieta[cone0 + j];
                    acc += f * f * (gg[j * np + p] + 2.0 * H[j * C + a] * H[j * C + c]);
                }
                K[pairs[p]] += acc;
            }
        return;
    }
    if (soc) {
        for (idx c = 0; c < C; c++)
            for (idx j = 0; j < k; j++) {
                idx cj = cone0 + j;
                soc_Winv(w->wv + r0 + j * D, w->c_ieta[cj], w->c_c1[cj], G + c * NR + j * D,
                         H + c * NR + j * D, D);
            }
    } else {
        const double *ac = w->aux + r0;
        for (idx c = 0; c < C; c++)
            for (idx i = 0; i < NR; i++) H[c * NR + i] = G[c * NR + i] * ac[i];
    }
    idx p = 0;
    for (idx a = 0; a < C; a++) {
        const double *ha = H + a * NR;
        for (idx c = a; c < C; c++) K[pairs[p++]] += dot2(ha, H + c * NR, NR);
    }
}

/* Pass 1, one block: scaling, scaled Gram into K, gh += G_b' W^-2 h_b. */
INLINE int blk_pass1(Workspace *w, idx b, double *K, const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    if (!blk_scale(w, b, w->s + pe, w->z + pe, D)) return 0;
    if (C == 0) return 1;
    blk_gram(w, b, K, D);
    double *t = w->scr[0] + r0;
    blk_w2inv(w, b, w->bc + pe + r0, t, D);
    blk_gtx(G, cols, C, t, w->gh, NR);
    return 1;
}

/* Pass 1 of an iteration: the scaling at (s, z), the normal equations' matrix into env_kkt
 * (env_base + every block's scaled Gram) and gh = G' W^-2 h (the constant solve's
 * right-hand side, and the cone rows' part of b'z for any later solve). 0 if an iterate is
 * not strictly inside its cone. */
static int pass_scale_gram(Workspace *w) {
    double *K = w->env_kkt;
    memcpy(K, w->env_base, (size_t)w->nenv * sizeof(double));
    memset(w->gh, 0, (size_t)w->nr * sizeof(double));
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        int ok;
        BLOCK_DISPATCH_RET(ok, D, blk_pass1, w, b, K);
        if (!ok) return 0;
    }
    return 1;
}

/* The predictor's complementarity u = lam \ (-lam o lam) = -lam and its right-hand side
 * bzc = W^-2 (-eta rz_c - W u) = W^-2 (-eta rz_c + s) (W lam = s), stored for the back pass;
 * tx += G_b' bzc; returns h_b' bzc. */
INLINE double blk_rhs_pred(Workspace *w, idx b, double eta, double *tx, const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    const double *rz = w->rz + pe + r0, *s = w->s + pe + r0, *lc = w->lam + r0;
    double *u = w->u + r0, *bz = w->bzc + r0;
    for (idx i = 0; i < NR; i++) {
        u[i] = -lc[i];
        bz[i] = -eta * rz[i] + s[i];
    }
    blk_w2inv(w, b, bz, bz, D);
    blk_gtx(G, cols, C, bz, tx, NR);
    return dot2(w->bc + pe + r0, bz, NR);
}

/* The corrector's complementarity u = lam \ rc, rc = -lam o lam - dst o dzt + sm e (the
 * predictor's dst, dzt still in place): u = -lam + lam \ (-dst o dzt + sm e); its
 * right-hand side bzc = W^-2 (-eta rz_c - W u), stored; tx += G_b' bzc; returns h_b' bzc. */
INLINE double blk_rhs_corr(Workspace *w, idx b, double eta, double sm, double *tx,
                           const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    const double *rz = w->rz + pe + r0, *lc = w->lam + r0;
    const double *da = w->dst + r0, *za = w->dzt + r0;
    double *u = w->u + r0, *bz = w->bzc + r0;
    if (soc) {
        double vs[MAXD], *v = D <= MAXD ? vs : w->scr[1] + r0;
        for (idx j = 0; j < k; j++) {
            const idx o = j * D, c = cone0 + j;
            v[0] = sm - dot(da + o, za + o, D);
            for (idx i = 1; i < D; i++) v[i] = -(da[o] * za[o + i] + za[o] * da[o + i]);
            double u0 = (lc[o] * v[0] - dot(lc + o + 1, v + 1, D - 1)) * w->c_idet[c];
            double il0 = w->c_il0[c];
            u[o] = -lc[o] + u0;
            for (idx i = 1; i < D; i++) u[o + i] = -lc[o + i] + (v[i] - u0 * lc[o + i]) * il0;
            soc_W(w->wv + r0 + o, w->c_eta[c], w->c_c1[c], u + o, v, D);
            for (idx i = 0; i < D; i++) bz[o + i] = -eta * rz[o + i] - v[i];
        }
    } else {
        const double *li = w->linv + r0, *wc = w->wv + r0;
        for (idx i = 0; i < k; i++) {
            u[i] = -lc[i] + (sm - da[i] * za[i]) * li[i];
            bz[i] = -eta * rz[i] - u[i] * wc[i];
        }
    }
    blk_w2inv(w, b, bz, bz, D);
    blk_gtx(G, cols, C, bz, tx, NR);
    return dot2(w->bc + pe + r0, bz, NR);
}

/* Pass 2, one block: z1_c = W^-2 (G x1 - h) (the constant solve's back part, G x1 kept;
 * adds h'z1 to *hz1), then the predictor's right-hand side (returns its h_b' bzc). */
INLINE double blk_pass2(Workspace *w, idx b, double *hz1, double *tx, const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    const double *h = w->bc + pe + r0;
    double *o = w->z1 + pe + r0, *gx1 = w->Gx1 + r0;
    blk_gx(G, cols, C, w->x1, gx1, NR);
    for (idx i = 0; i < NR; i++) o[i] = gx1[i] - h[i];
    blk_w2inv(w, b, o, o, D);
    *hz1 += dot2(h, o, NR);
    return blk_rhs_pred(w, b, 1.0, tx, D);
}

INLINE double blk_finish(Workspace *w, idx b, const idx D);

/* A direction's back pass, one block, from dx = x2 + dtau x1: ds from the linearised primal
 * rows, ds = -eta rz_c - G dx + h dtau (so the primal residual falls exactly as intended,
 * however ill-conditioned W is near the solution), then dst = W^-1 ds, dzt = u - dst (the
 * linearised complementarity) and dz = W^-1 dzt: never W^2 W^-2, which loses cond(W)^2 of
 * accuracy there. Returns the largest step keeping lam + a dst and lam + a dzt in the
 * cones. keep: store G x2 (the corrector's, for G x after the step). */
INLINE double blk_back(Workspace *w, idx b, double dtau, double eta, int keep, const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    const double *lc = w->lam + r0, *u = w->u + r0, *gx1 = w->Gx1 + r0;
    const double *rz = w->rz + pe + r0, *h = w->bc + pe + r0;
    double *dz = w->dz + pe + r0, *ds = w->ds + pe + r0, *zt = w->dzt + r0, *st = w->dst + r0;
    double *g = keep ? w->Gx2 + r0 : w->scr[0] + r0;
    blk_gx(G, cols, C, w->x2, g, NR);
    for (idx i = 0; i < NR; i++) ds[i] = -eta * rz[i] - (g[i] + dtau * gx1[i]) + h[i] * dtau;
    (void)st, (void)zt, (void)dz, (void)u, (void)lc;
    return blk_finish(w, b, D);
}

/* The rest of a back pass, one block, from its ds: dst = W^-1 ds, dzt = u - dst,
 * dz = W^-1 dzt, and the largest step keeping lam + a dst and lam + a dzt in the cones. */
INLINE double blk_finish(Workspace *w, idx b, const idx D) {
    BLOCK_VARS(w, b);
    const idx pe = w->pe, NR = k * D;
    const double *lc = w->lam + r0, *u = w->u + r0;
    double *dz = w->dz + pe + r0, *ds = w->ds + pe + r0, *zt = w->dzt + r0, *st = w->dst + r0;
    blk_winv(w, b, ds, st, D);
    for (idx i = 0; i < NR; i++) zt[i] = u[i] - st[i];
    blk_winv(w, b, zt, dz, D);
    double amax = INFINITY;
    if (soc) {
        for (idx j = 0; j < k; j++) {
            const idx o = j * D, c = cone0 + j;
            const double *ac = w->aux + r0 + o;
            double a1 = soc_step(ac, w->c_lg[c], w->c_lc1[c], st + o, D);
            double a2 = soc_step(ac, w->c_lg[c], w->c_lc1[c], zt + o, D);
            if (a1 < amax) amax = a1;
            if (a2 < amax) amax = a2;
        }
        return amax;
    }
    for (idx i = 0; i < k; i++) {
        if (st[i] < 0.0) {
            double a = -lc[i] / st[i];
            if (a < amax) amax = a;
        }
        if (zt[i] < 0.0) {
            double a = -lc[i] / zt[i];
            if (a < amax) amax = a;
        }
    }
    return amax;
}

/* Residual of the cone rows and their part of A'z: rz_c = G x + s_c - h tau (G x kept up to
 * date by the steps), rx += G' z_c. */
static void pass_residual(Workspace *w) {
    const idx pe = w->pe;
    const double *sc = w->s + pe, *h = w->bc + pe, *zc = w->z + pe, *gx = w->Gx;
    double *rz = w->rz + pe, tau = w->tau;
    for (idx i = 0; i < w->mc; i++) rz[i] = gx[i] + sc[i] - h[i] * tau;
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        blk_gtx(G, cols, C, zc + r0, w->rx, k * w->blk_dim[b]);
    }
}

/* A general right-hand side, one block: tx += G_b' W^-2 bzc_b (the start's solves). */
INLINE void blk_rhs(Workspace *w, idx b, const double *bzc, double *tx, const idx D) {
    BLOCK_VARS(w, b);
    if (C == 0) return;
    double *t = w->scr[0] + r0;
    blk_w2inv(w, b, bzc + r0, t, D);
    blk_gtx(G, cols, C, t, tx, k * D);
}

/* A general back pass, one block: ozc = W^-2 (G ox - bzc); returns h_b'ozc. */
INLINE double blk_backsolve(Workspace *w, idx b, const double *ox, const double *bzc,
                            double *ozc, const idx D) {
    BLOCK_VARS(w, b);
    const idx NR = k * D;
    const double *h = w->bc + w->pe + r0;
    double *g = w->scr[0] + r0;
    blk_gx(G, cols, C, ox, g, NR);
    for (idx i = 0; i < NR; i++) g[i] -= bzc[r0 + i];
    blk_w2inv(w, b, g, ozc + r0, D);
    return dot2(h, ozc + r0, NR);
}

static void pass_rhs(Workspace *w, const double *bzc, double *tx) {
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        BLOCK_DISPATCH(D, blk_rhs, w, b, bzc, tx);
    }
}

static double pass_back(Workspace *w, const double *ox, const double *bzc, double *ozc) {
    double acc = 0.0, t = 0.0;
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        BLOCK_DISPATCH_RET(t, D, blk_backsolve, w, b, ox, bzc, ozc);
        acc += t;
    }
    return acc;
}

/* G v on the cone rows (out: mc entries). */
static void pass_G(const Workspace *w, const double *v, double *out) {
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        blk_gx(G, cols, C, v, out + r0, k * w->blk_dim[b]);
    }
}

/* out += G' v (v: mc entries). */
static void pass_Gt(const Workspace *w, const double *v, double *out) {
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        blk_gtx(G, cols, C, v + r0, out, k * w->blk_dim[b]);
    }
}

/* out = W v over all cone rows. */
static void pass_W(const Workspace *w, const double *v, double *out) {
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b], r0 = w->blk_row0[b];
        BLOCK_DISPATCH(D, blk_w, w, b, v + r0, out + r0);
    }
}

/* The identity scaling (for the starting point's systems). */
static void scale_identity(Workspace *w) {
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        idx D = w->blk_dim[b];
        double *wc = w->wv + r0, *ac = w->aux + r0;
        if (!soc) {
            for (idx i = 0; i < k; i++) wc[i] = ac[i] = 1.0;
            continue;
        }
        for (idx j = 0; j < k; j++) {
            wc[j * D] = 1.0;
            for (idx i = 1; i < D; i++) wc[j * D + i] = 0.0;
            w->c_eta[cone0 + j] = w->c_ieta[cone0 + j] = 1.0;
            w->c_c1[cone0 + j] = 0.5;
        }
    }
}

/* Smallest "eigenvalue" of v over the cones (min v_i; v0 - ||v1||), +inf without cones. */
static double cone_min(const Workspace *w, const double *v) {
    double mn = INFINITY;
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        idx D = w->blk_dim[b];
        const double *vb = v + r0;
        if (!soc) {
            for (idx i = 0; i < k; i++)
                if (vb[i] < mn) mn = vb[i];
            continue;
        }
        for (idx j = 0; j < k; j++) {
            const double *c = vb + j * D;
            double t = c[0] - sqrt(dot(c + 1, c + 1, D - 1));
            if (t < mn) mn = t;
        }
    }
    return mn;
}

/* v += a e (e: ones on nonnegative rows, (1, 0, ...) on each SOC). */
static void cone_add_e(const Workspace *w, double *v, double a) {
    for (idx b = 0; b < w->nblk; b++) {
        BLOCK_VARS(w, b);
        idx D = w->blk_dim[b];
        if (!soc)
            for (idx i = 0; i < k; i++) v[r0 + i] += a;
        else
            for (idx j = 0; j < k; j++) v[r0 + j * D] += a;
    }
}

/* out = P_r v (P_r kept as its upper triangle's entries). */
static void mul_P(const Workspace *w, const double *v, double *out) {
    memset(out, 0, (size_t)w->nr * sizeof(double));
    for (idx e = 0; e < w->npr; e++) {
        idx i = w->pr_i[e], j = w->pr_j[e];
        double a = w->prval[e];
        out[i] += a * v[j];
        if (i != j) out[j] += a * v[i];
    }
}

/* ------------------------------------------------------------------------------------------ */
/* Envelope LDL'                                                                                */
/* ------------------------------------------------------------------------------------------ */

/* y = K v for the symmetric envelope matrix K (lower rows stored, permuted order). */
static void env_mul(const Workspace *w, const double *K, const double *v, double *y) {
    idx N = w->nk;
    memset(y, 0, (size_t)N * sizeof(double));
    for (idx i = 0; i < N; i++) {
        idx f = w->env_first[i];
        const double *row = K + w->env_rowptr[i] - f; /* row[j] = K(i, j), f <= j <= i */
        double acc = row[i] * v[i];
        double vi = v[i];
        for (idx j = f; j < i; j++) {
            acc += row[j] * v[j];
            y[j] += row[j] * vi;
        }
        y[i] += acc;
    }
}

/* In-place LDL' of the envelope matrix F (row i: columns first[i]..i; the diagonal last).
 * Rows are computed in order: u_ij = L_ij D_j = F_ij - sum_{k<j} u_ik L_jk, then
 * L_ij = u_ij / D_j and D_i = F_ii - sum_j u_ij L_ij. A pivot whose sign disagrees with
 * dsign (+1 on variables, -1 on equality duals) or is tiny is replaced by dsign * dyn_delta
 * (dynamic regularisation, Clarabel's eps = 1e-13 and delta = 2e-7). The inverse pivots go
 * to dinv. Returns the number of pivots replaced, or -1 on a non-finite pivot. */
/* The dense case of env_ldl (every first[i] = 0: the substituted path's normal equations),
 * right-looking: after pivot k, row i > k takes -l_ik u_k on columns k+1..i, an axpy over
 * contiguous memory with u_k (column k before scaling) copied out first. Same arithmetic as
 * the envelope version up to the order of the sums. */
static idx dense_ldl(Workspace *w, double *F, double eps, double delta) {
    idx N = w->nk, bumped = 0;
    const idx *rp = w->env_rowptr;
    double *u = w->kt; /* nk scratch (not in use during a factorisation) */
    for (idx k = 0; k < N; k++) {
        double dk = F[rp[k] + k];
        if (!isfinite(dk)) return -1;
        if (dk * w->dsign[k] <= eps) {
            dk = w->dsign[k] * delta;
            bumped++;
        }
        F[rp[k] + k] = dk;
        double di = 1.0 / dk;
        w->dinv[k] = di;
        for (idx i = k + 1; i < N; i++) u[i] = F[rp[i] + k];
        for (idx i = k + 1; i < N; i++) {
            double *ri = F + rp[i];
            double l = u[i] * di;
            ri[k] = l;
            for (idx j = k + 1; j <= i; j++) ri[j] -= l * u[j];
        }
    }
    return bumped;
}

static idx env_ldl(Workspace *w, double *F, double eps, double delta) {
    if (w->dense) return dense_ldl(w, F, eps, delta);
    idx N = w->nk, bumped = 0;
    for (idx i = 0; i < N; i++) {
        idx fi = w->env_first[i];
        double *ri = F + w->env_rowptr[i] - fi;
        for (idx j = fi; j < i; j++) {
            idx fj = w->env_first[j];
            const double *rj = F + w->env_rowptr[j] - fj;
            idx k0 = fi > fj ? fi : fj;
            double acc = ri[j];
            for (idx k = k0; k < j; k++) acc -= ri[k] * rj[k];
            ri[j] = acc; /* u_ij for now */
        }
        double di = ri[i];
        for (idx j = fi; j < i; j++) {
            double lij = ri[j] * w->dinv[j];
            di -= ri[j] * lij;
            ri[j] = lij;
        }
        if (!isfinite(di)) return -1;
        if (di * w->dsign[i] <= eps) {
            di = w->dsign[i] * delta;
            bumped++;
        }
        ri[i] = di;
        w->dinv[i] = 1.0 / di;
    }
    return bumped;
}

/* Solve (L D L') v = b in place (v holds b on entry). */
static void env_solve(const Workspace *w, const double *F, double *v) {
    idx N = w->nk;
    for (idx i = 0; i < N; i++) {
        idx f = w->env_first[i];
        const double *ri = F + w->env_rowptr[i] - f;
        v[i] -= dot2(ri + f, v + f, i - f);
    }
    for (idx i = 0; i < N; i++) v[i] *= w->dinv[i];
    for (idx i = N - 1; i >= 0; i--) {
        idx f = w->env_first[i];
        const double *ri = F + w->env_rowptr[i] - f;
        double vi = v[i];
        for (idx j = f; j < i; j++) v[j] -= ri[j] * vi;
    }
}

/* ------------------------------------------------------------------------------------------ */
/* KKT assembly and solves                                                                      */
/* ------------------------------------------------------------------------------------------ */

/* env_fac = env_kkt (the normal equations' matrix, assembled by pass_scale_gram or the
 * start) regularised and factorised. Returns 0 on a failed factorisation. */
static int kkt_factor(Workspace *w) {
    const double *K = w->env_kkt;
    memcpy(w->env_fac, K, (size_t)w->nenv * sizeof(double));
    double maxd = 1.0;
    for (idx i = 0; i < w->nk; i++) {
        double v = fabs(K[w->env_rowptr[i + 1] - 1]);
        if (v > maxd) maxd = v;
    }
    /* Clarabel's static regularisation: a constant plus eps^2 of the largest diagonal */
    double reg = w->static_reg + DBL_EPSILON * DBL_EPSILON * maxd;
    for (idx i = 0; i < w->nk; i++) w->env_fac[w->env_rowptr[i + 1] - 1] += w->dsign[i] * reg;
    idx bumped = env_ldl(w, w->env_fac, w->dyn_eps, w->dyn_delta);
    /* refinement corrects what regularisation changed: the quasi-definite system's static
     * terms or a replaced pivot; the normal equations alone with their 1e-12 have nothing
     * for it to correct (a backward-stable solve), and skip its residual */
    w->refine_now = w->pe > 0 || bumped > 0 || w->static_reg > 1e-10;
    return bumped >= 0;
}

/* The envelope solve of the normal equations [H A_eq'; A_eq 0] [ox; oz_eq] = [tx; bz_eq]
 * (H = P_r + G'W^-2 G), refined against the unregularised matrix. */
static void kkt_core(Workspace *w, const double *tx, const double *bz_eq, double *ox,
                     double *oz_eq) {
    idx nr = w->nr, pe = w->pe, nk = w->nk;
    double *r = w->kr, *v = w->ks, *res = w->kt;
    for (idx i = 0; i < nr; i++) r[w->kkt_pos[i]] = tx[i];
    for (idx j = 0; j < pe; j++) r[w->kkt_pos[nr + j]] = bz_eq[j];
    memcpy(v, r, (size_t)nk * sizeof(double));
    env_solve(w, w->env_fac, v);
    if (w->refine_max > 0 && w->refine_now) {
        double bn = norminf(r, nk), prev = INFINITY;
        for (idx it = 0; it < w->refine_max; it++) {
            env_mul(w, w->env_kkt, v, res);
            for (idx i = 0; i < nk; i++) res[i] = r[i] - res[i];
            double rn = norminf(res, nk);
            if (!(rn > w->ref_abstol + w->ref_reltol * bn) || !(rn < 0.5 * prev)) break;
            prev = rn;
            env_solve(w, w->env_fac, res);
            for (idx i = 0; i < nk; i++) v[i] += res[i];
        }
    }
    for (idx i = 0; i < nr; i++) ox[i] = v[w->kkt_pos[i]];
    for (idx j = 0; j < pe; j++) oz_eq[j] = v[w->kkt_pos[nr + j]];
}

/* Solve the KKT system [P A_eq' G'; A_eq 0 0; G 0 -W^2] [ox; oz] = [bx; bz] (bz and oz:
 * pe + mc entries, equality rows first). Returns b'oz. */
static double kkt_solve(Workspace *w, const double *bx, const double *bz, double *ox,
                        double *oz) {
    idx nr = w->nr, pe = w->pe;
    memcpy(w->tx, bx, (size_t)nr * sizeof(double));
    pass_rhs(w, bz + pe, w->tx);
    kkt_core(w, w->tx, bz, ox, oz);
    double hz = pass_back(w, ox, bz + pe, oz + pe);
    return hz + dot(w->bc, oz, pe);
}

/* LU with partial pivoting of the ps x ps row-major Em in place; 0 if (near) singular. */
static int lu_factor(Workspace *w) {
    idx p = w->ps;
    double *E = w->Em, emax = 0.0;
    for (idx i = 0; i < p * p; i++)
        if (fabs(E[i]) > emax) emax = fabs(E[i]);
    if (!(emax > 0.0)) return 0;
    for (idx k = 0; k < p; k++) {
        idx best = k;
        double bv = fabs(E[k * p + k]);
        for (idx i = k + 1; i < p; i++)
            if (fabs(E[i * p + k]) > bv) {
                bv = fabs(E[i * p + k]);
                best = i;
            }
        /* a pivot this small would make M unreliable: the full path solves instead */
        if (!(bv > 1e-11 * emax)) return 0;
        w->piv[k] = best;
        if (best != k)
            for (idx j = 0; j < p; j++) {
                double t = E[k * p + j];
                E[k * p + j] = E[best * p + j];
                E[best * p + j] = t;
            }
        double inv = 1.0 / E[k * p + k];
        for (idx i = k + 1; i < p; i++) {
            double l = E[i * p + k] * inv;
            E[i * p + k] = l;
            if (l != 0.0)
                for (idx j = k + 1; j < p; j++) E[i * p + j] -= l * E[k * p + j];
        }
    }
    return 1;
}

/* X (p x ncol, row-major) = E^-1 X, using the LU of Em. */
static void lu_solve_rows(const Workspace *w, double *X, idx ncol) {
    idx p = w->ps;
    const double *E = w->Em;
    for (idx k = 0; k < p; k++) {
        idx b = w->piv[k];
        if (b != k)
            for (idx j = 0; j < ncol; j++) {
                double t = X[k * ncol + j];
                X[k * ncol + j] = X[b * ncol + j];
                X[b * ncol + j] = t;
            }
    }
    for (idx i = 0; i < p; i++)
        for (idx k = 0; k < i; k++) {
            double l = E[i * p + k];
            if (l != 0.0)
                for (idx j = 0; j < ncol; j++) X[i * ncol + j] -= l * X[k * ncol + j];
        }
    for (idx i = p - 1; i >= 0; i--) {
        for (idx k = i + 1; k < p; k++) {
            double u = E[i * p + k];
            if (u != 0.0)
                for (idx j = 0; j < ncol; j++) X[i * ncol + j] -= u * X[k * ncol + j];
        }
        double inv = 1.0 / E[i * p + i];
        for (idx j = 0; j < ncol; j++) X[i * ncol + j] *= inv;
    }
}

/* v = E^-T v, using the LU of Em (E = Pm' L U: E' = U' L' Pm). */
static void lu_solve_t(const Workspace *w, double *v) {
    idx p = w->ps;
    const double *E = w->Em;
    for (idx i = 0; i < p; i++) { /* U' a = v */
        double acc = v[i];
        for (idx k = 0; k < i; k++) acc -= E[k * p + i] * v[k];
        v[i] = acc / E[i * p + i];
    }
    for (idx i = p - 1; i >= 0; i--) { /* L' c = a */
        double acc = v[i];
        for (idx k = i + 1; k < p; k++) acc -= E[k * p + i] * v[k];
        v[i] = acc;
    }
    for (idx k = p - 1; k >= 0; k--) { /* undo the row swaps */
        idx b = w->piv[k];
        if (b != k) {
            double t = v[k];
            v[k] = v[b];
            v[b] = t;
        }
    }
}

/* Gather the core's numbers from the program's (and substitute, if set up so). Returns 0 if
 * the substitution's block E is singular at these numbers. */
static int prepare(Workspace *w) {
    idx nr = w->nr, pe = w->pe, mc = w->mc, ps = w->ps;
    memset(w->blkval, 0, (size_t)w->nvals * sizeof(double));
    for (idx g = 0; g < w->ngath; g++) w->blkval[w->gath_dst[g]] += w->Adata[w->gath_src[g]];
    for (idx b = 0; b < w->nblk; b++) { /* G1'G1 of each norm ball, for its Gram */
        if (w->blk_kind[b] != CONE_SOC || w->blk_t0[b]) continue;
        idx D = w->blk_dim[b], K = w->blk_k[b], NR = K * D;
        idx C = w->blk_coloff[b + 1] - w->blk_coloff[b], np = C * (C + 1) / 2;
        const double *G = w->blkval + w->blk_valoff[b];
        double *gg = w->blk_gg + w->blk_ggoff[b];
        for (idx j = 0; j < K; j++) {
            idx p = 0;
            for (idx a = 0; a < C; a++)
                for (idx c = a; c < C; c++)
                    gg[j * np + p++] = dot(G + a * NR + j * D + 1, G + c * NR + j * D + 1, D - 1);
        }
    }
    for (idx e = 0; e < w->neq; e++) w->eqval[e] = w->Adata[w->eq_src[e]];
    for (idx r = 0; r < pe; r++) w->bc[r] = w->borig[w->row_eq[r]];
    for (idx r = 0; r < mc; r++) w->bc[pe + r] = w->borig[w->row_cone[r]];
    for (idx i = 0; i < nr; i++) w->qc[i] = w->qorig[w->col_core[i]];
    if (ps > 0) {
        memset(w->Em, 0, (size_t)(ps * ps) * sizeof(double));
        memset(w->Mm, 0, (size_t)(ps * nr) * sizeof(double));
        for (idx e = 0; e < w->nE; e++) w->Em[w->E_dst[e]] += w->Adata[w->E_src[e]];
        for (idx e = 0; e < w->nB; e++) w->Mm[w->B_dst[e]] += w->Adata[w->B_src[e]];
        if (!lu_factor(w)) return 0;
        lu_solve_rows(w, w->Mm, nr); /* M = E^-1 B */
        for (idx k = 0; k < ps; k++) w->dv[k] = w->borig[w->sub_rows[k]];
        lu_solve_rows(w, w->dv, 1); /* d = E^-1 b_E */
        /* T1 = P_EE M (ps x nr) */
        double *T1 = w->T1, *T2 = w->T2, *M = w->Mm;
        memset(T1, 0, (size_t)(ps * nr) * sizeof(double));
        for (idx i = 0; i < ps; i++)
            for (idx k = 0; k < ps; k++) {
                double a = w->PEE[i * ps + k];
                if (a != 0.0)
                    for (idx j = 0; j < nr; j++) T1[i * nr + j] += a * M[k * nr + j];
            }
        /* T2 = P_RR + M' T1 - P_RE M - (P_RE M)' (nr x nr): the dense P_r */
        memcpy(T2, w->PRR, (size_t)(nr * nr) * sizeof(double));
        for (idx k = 0; k < ps; k++)
            for (idx i = 0; i < nr; i++) {
                double a = M[k * nr + i];
                if (a != 0.0)
                    for (idx j = 0; j < nr; j++) T2[i * nr + j] += a * T1[k * nr + j];
            }
        for (idx i = 0; i < nr; i++)
            for (idx k = 0; k < ps; k++) {
                double a = w->PRE[i * ps + k];
                if (a != 0.0)
                    for (idx j = 0; j < nr; j++) {
                        double t = a * M[k * nr + j];
                        T2[i * nr + j] -= t;
                        T2[j * nr + i] -= t;
                    }
            }
        for (idx e = 0; e < w->npr; e++) {
            idx i = w->pr_i[e], j = w->pr_j[e];
            w->prval[e] = 0.5 * (T2[i * nr + j] + T2[j * nr + i]);
        }
        /* q_r = q_R + P_RE d - M'(P_EE d + q_E) */
        double *g = w->tmp; /* ps <= big entries */
        for (idx i = 0; i < ps; i++) {
            double acc = w->qorig[w->sub_cols[i]];
            for (idx k = 0; k < ps; k++) acc += w->PEE[i * ps + k] * w->dv[k];
            g[i] = acc;
        }
        for (idx i = 0; i < nr; i++) {
            double acc = 0.0;
            for (idx k = 0; k < ps; k++) acc += w->PRE[i * ps + k] * w->dv[k];
            w->qc[i] += acc;
        }
        for (idx k = 0; k < ps; k++) {
            double gk = g[k];
            if (gk != 0.0)
                for (idx j = 0; j < nr; j++) w->qc[j] -= M[k * nr + j] * gk;
        }
    } else {
        memcpy(w->prval, w->pr_const, (size_t)w->npr * sizeof(double));
    }
    w->has_P = 0;
    for (idx e = 0; e < w->npr; e++)
        if (w->prval[e] != 0.0) {
            w->has_P = 1;
            break;
        }
    memset(w->env_base, 0, (size_t)w->nenv * sizeof(double));
    for (idx e = 0; e < w->npr; e++) w->env_base[w->pr_env[e]] += w->prval[e];
    for (idx e = 0; e < w->neq; e++) w->env_base[w->eq_env[e]] += w->eqval[e];
    w->normq = norminf(w->qc, nr);
    w->normb = norminf(w->bc, pe + mc);
    return 1;
}

/* ------------------------------------------------------------------------------------------ */
/* Interior-point iterations                                                                    */
/* ------------------------------------------------------------------------------------------ */

/* The starting point: x, z from the KKT systems at the identity scaling (Clarabel's start
 * for a QP: min 1/2 x'Px + q'x + 1/2 |s|^2, Ax + s = b; ECOS's pair of least-squares solves
 * for an LP), s = -z there, then s and z shifted into the cone's interior; tau = kappa = 1. */
static int ipm_start(Workspace *w) {
    idx nr = w->nr, pe = w->pe, mc = w->mc, nz = pe + mc;
    scale_identity(w);
    memcpy(w->env_kkt, w->env_base, (size_t)w->nenv * sizeof(double));
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        BLOCK_DISPATCH(D, blk_gram, w, b, w->env_kkt);
    }
    if (!kkt_factor(w)) return 0;
    double *mq = w->x2;
    for (idx i = 0; i < nr; i++) mq[i] = -w->qc[i];
    if (w->has_P) {
        kkt_solve(w, mq, w->bc, w->x, w->z);
        for (idx i = 0; i < pe; i++) w->s[i] = 0.0;
        for (idx i = 0; i < mc; i++) w->s[pe + i] = -w->z[pe + i];
    } else {
        double *zero = w->z2;
        memset(zero, 0, (size_t)(nr > nz ? nr : nz) * sizeof(double));
        kkt_solve(w, zero, w->bc, w->x, w->s);
        for (idx i = 0; i < pe; i++) w->s[i] = 0.0;
        for (idx i = 0; i < mc; i++) w->s[pe + i] = -w->s[pe + i];
        kkt_solve(w, mq, zero, w->x1, w->z);
    }
    for (int k = 0; k < 2; k++) {
        double *v = (k == 0 ? w->s : w->z) + pe;
        double mn = cone_min(w, v);
        if (mc > 0 && mn < 1e-8 * (1.0 + norminf(v, mc))) cone_add_e(w, v, 1.0 - mn);
    }
    w->tau = 1.0;
    w->kappa = 1.0;
    for (idx i = 0; i < nr; i++)
        if (!isfinite(w->x[i])) return 0;
    for (idx i = 0; i < nz; i++)
        if (!isfinite(w->z[i]) || !isfinite(w->s[i])) return 0;
    return 1;
}

typedef struct {
    double pcost, dcost, gap_abs, gap_rel, res_p, res_d, ktratio;
    double rtau, xPx;
} Metrics;

/* Residuals of the homogeneous system at the current iterate and the termination metrics
 * of the point x/tau, s/tau, z/tau (Clarabel's definitions, infinity norms):
 *   rx = P x + A'z + q tau,  rz = A x + s - b tau,  rtau = kappa + q'x + b'z + x'Px / tau. */
static void ipm_residuals(Workspace *w, Metrics *mt) {
    idx nr = w->nr, pe = w->pe, nz = pe + w->mc;
    double tau = w->tau;
    mul_P(w, w->x, w->Px);
    for (idx i = 0; i < nr; i++) w->rx[i] = w->Px[i] + w->qc[i] * tau;
    for (idx r = 0; r < pe; r++) w->rz[r] = -w->bc[r] * tau;
    for (idx e = 0; e < w->neq; e++) {
        w->rz[w->eq_row[e]] += w->eqval[e] * w->x[w->eq_col[e]];
        w->rx[w->eq_col[e]] += w->eqval[e] * w->z[w->eq_row[e]];
    }
    pass_residual(w);
    /* one pass over the variables and one over the rows for the dots and norms */
    /* (maxima by comparison: libm's fmax is a call per element; a NaN, which comparisons
     * drop, is caught by the sum of the residuals' magnitudes, which keeps it) */
    double xPx = 0.0, qx = 0.0, bz = 0.0, nx = 0.0, nrx = 0.0, ns = 0.0, nzv = 0.0, nrz = 0.0;
    double sum = 0.0;
    for (idx i = 0; i < nr; i++) {
        double a = fabs(w->x[i]), r = fabs(w->rx[i]);
        xPx += w->x[i] * w->Px[i];
        qx += w->qc[i] * w->x[i];
        nx = a > nx ? a : nx;
        nrx = r > nrx ? r : nrx;
        sum += r;
    }
    for (idx i = 0; i < nz; i++) {
        double a = fabs(w->s[i]), c = fabs(w->z[i]), r = fabs(w->rz[i]);
        bz += w->bc[i] * w->z[i];
        ns = a > ns ? a : ns;
        nzv = c > nzv ? c : nzv;
        nrz = r > nrz ? r : nrz;
        sum += r + a + c;
    }
    if (!isfinite(sum)) nrz = NAN;
    mt->xPx = xPx;
    mt->rtau = w->kappa + qx + bz + xPx / tau;
    mt->pcost = (0.5 * xPx / tau + qx) / tau;
    mt->dcost = (-0.5 * xPx / tau - bz) / tau;
    mt->gap_abs = fabs(mt->pcost - mt->dcost);
    double mn = fabs(mt->pcost) < fabs(mt->dcost) ? fabs(mt->pcost) : fabs(mt->dcost);
    mt->gap_rel = mt->gap_abs / (mn > 1.0 ? mn : 1.0);
    nx /= tau, ns /= tau, nzv /= tau;
    double dp = w->normb + nx + ns, dd = w->normq + nx + nzv;
    mt->res_p = nrz / tau / (dp > 1.0 ? dp : 1.0);
    mt->res_d = nrx / tau / (dd > 1.0 ? dd : 1.0);
    mt->ktratio = w->kappa / tau;
}

/* The point meets the gap (absolute or relative) and feasibility tolerances. */
static int meets(const Metrics *mt, double gap_abs, double gap_rel, double feas) {
    return (mt->gap_abs < gap_abs || mt->gap_rel < gap_rel) && mt->res_p < feas &&
           mt->res_d < feas;
}

/* Infeasibility certificates in the homogeneous variables (Clarabel's tests): 1 primal
 * (z in K*: A'z = 0, b'z < 0), 2 dual (x: Px = 0, Ax + s = 0 with s in K, q'x < 0), 0 none. */
static int ipm_certificate(Workspace *w) {
    idx nr = w->nr, pe = w->pe, mc = w->mc, nz = pe + mc;
    double *t = w->tmp;
    double bz = dot(w->bc, w->z, nz), zn = norminf(w->z, nz);
    if (zn > 0.0 && bz < -w->tol_infeas_abs * zn) {
        memset(t, 0, (size_t)nr * sizeof(double));
        for (idx e = 0; e < w->neq; e++) t[w->eq_col[e]] += w->eqval[e] * w->z[w->eq_row[e]];
        pass_Gt(w, w->z + pe, t);
        if (norminf(t, nr) < -w->tol_infeas_rel * bz) return 1;
    }
    double qx = dot(w->qc, w->x, nr), xn = norminf(w->x, nr);
    if (xn > 0.0 && qx < -w->tol_infeas_abs * xn && norminf(w->Px, nr) < -w->tol_infeas_rel * qx) {
        double *full = w->z1; /* scratch of pe + mc (z1 is rewritten later) */
        memset(full, 0, (size_t)pe * sizeof(double));
        for (idx e = 0; e < w->neq; e++) full[w->eq_row[e]] += w->eqval[e] * w->x[w->eq_col[e]];
        pass_G(w, w->x, full + pe);
        for (idx i = 0; i < nz; i++) full[i] += w->s[i];
        if (norminf(full, nz) < -w->tol_infeas_rel * qx) return 2;
    }
    return 0;
}

/* Write the program's x (n) and z (m) for the current iterate: the point x/tau, z/tau, or a
 * certificate (which = 1: z only, normalised; which = 2: x only, normalised). */
static void write_out(Workspace *w, double *xo, double *zo, int which) {
    idx nr = w->nr, pe = w->pe, mc = w->mc, ps = w->ps, nz = pe + mc;
    double fx = 1.0 / w->tau, fz = 1.0 / w->tau, dfac = 1.0;
    if (which == 1) {
        double zn = norminf(w->z, nz);
        fz = zn > 0.0 ? 1.0 / zn : 1.0;
        fx = NAN;
    } else if (which == 2) {
        double xn = norminf(w->x, nr);
        fx = xn > 0.0 ? 1.0 / xn : 1.0;
        fz = NAN;
        dfac = 0.0; /* a ray: no particular solution d */
    }
    for (idx i = 0; i < nr; i++) xo[w->col_core[i]] = w->x[i] * fx;
    for (idx r = 0; r < pe; r++) zo[w->row_eq[r]] = w->z[r] * fz;
    for (idx r = 0; r < mc; r++) zo[w->row_cone[r]] = w->z[pe + r] * fz;
    if (ps > 0) {
        /* x_E = d - M y */
        for (idx k = 0; k < ps; k++) {
            double acc = dfac * w->dv[k];
            const double *Mk = w->Mm + k * nr;
            for (idx i = 0; i < nr; i++) acc -= Mk[i] * w->x[i] * fx;
            xo[w->sub_cols[k]] = acc;
        }
        /* duals of the substituted rows: z_E = -E^-T (P x + q)_E (no other row touches E);
         * a primal certificate has z_E = 0 (its A'z = 0 needs nothing from them) */
        if (which == 0) {
            double *g = w->tmp;
            for (idx k = 0; k < ps; k++) {
                double acc = w->qorig[w->sub_cols[k]];
                for (idx i = 0; i < nr; i++) acc += w->PRE[i * ps + k] * xo[w->col_core[i]];
                for (idx j = 0; j < ps; j++) acc += w->PEE[k * ps + j] * xo[w->sub_cols[j]];
                g[k] = -acc;
            }
            lu_solve_t(w, g);
            for (idx k = 0; k < ps; k++) zo[w->sub_rows[k]] = g[k];
        } else {
            for (idx k = 0; k < ps; k++) zo[w->sub_rows[k]] = which == 1 ? 0.0 : NAN;
        }
    }
}

typedef struct {
    int status;
    idx iterations;
    int signal;
    int out; /* what write_out wrote: 0 point, 1 primal certificate, 2 dual, -1 nothing */
} Outcome;

/* The tau equation's solution for a direction whose (x2, z2) solve gave b'z2 = bz2:
 * dtau = (eta rtau + rk / tau + q'x2 + b'z2 + 2 (P x)'x2 / tau) / den. */
INLINE double dtau_of(const Workspace *w, double den, double eta, double rtau, double rk,
                      double bz2) {
    double tau = w->tau;
    double num = eta * rtau + rk / tau + dot(w->qc, w->x2, w->nr) + bz2 +
                 2.0 * dot(w->Px, w->x2, w->nr) / tau;
    return num / den;
}

/* One step of iterative refinement of a direction on the equations its construction does
 * not meet exactly: the dual rows P dx + A'dz + q dtau = -eta rx, the equality rows and the
 * tau equation (the cone rows' primal equation and the complementarity hold by
 * construction, see blk_back). Their residuals are evaluated directly (accurate: dz is of
 * the iterate's size), and the correction solves the same system for them, so the dual
 * residual keeps falling where the normal equations' rounding (cond(W)^2 at the active
 * cones) would stall it. Updates dx, dz, ds, dst, dzt, *dt, *dk and G x2; returns the
 * largest step to the cones' boundary. */
static double ipm_refine(Workspace *w, double den, double eta, double rk, double rtau,
                         double *dt, double *dk) {
    idx nr = w->nr, pe = w->pe, mc = w->mc;
    double tau = w->tau, t = *dt;
    double *ea = w->rfa, *ee = w->rfe, *g = w->rfg, *pdx = w->x2;
    w->refined++;
    /* residuals of the dual rows, the equality rows and the tau equation */
    mul_P(w, w->dx, pdx);
    for (idx i = 0; i < nr; i++) ea[i] = -eta * w->rx[i] - w->qc[i] * t - pdx[i];
    for (idx r = 0; r < pe; r++) ee[r] = -eta * w->rz[r] + w->bc[r] * t;
    for (idx e = 0; e < w->neq; e++) {
        ea[w->eq_col[e]] -= w->eqval[e] * w->dz[w->eq_row[e]];
        ee[w->eq_row[e]] -= w->eqval[e] * w->dx[w->eq_col[e]];
    }
    for (idx i = 0; i < nr; i++) g[i] = 0.0;
    pass_Gt(w, w->dz + pe, g);
    for (idx i = 0; i < nr; i++) ea[i] -= g[i];
    double bdz = dot(w->bc, w->dz, pe + mc), xp = dot(w->x, w->Px, nr);
    double ed = -eta * rtau -
                (*dk + dot(w->qc, w->dx, nr) + bdz + 2.0 * dot(w->Px, w->dx, nr) / tau -
                 xp / (tau * tau) * t);
    /* the correction: the same system with these residuals as its right-hand side (no
     * cone-row or complementarity part) */
    kkt_core(w, ea, ee, w->x2, w->z2);
    pass_G(w, w->x2, g); /* G dx2; then b'dz2 = b_eq'dz2_eq + gh'dx2 (dz2_c = W^-2 G dx2) */
    double bz2 = dot(w->bc, w->z2, pe) + dot(w->gh, w->x2, nr);
    double dd = (-ed + dot(w->qc, w->x2, nr) + bz2 + 2.0 * dot(w->Px, w->x2, nr) / tau) / den;
    for (idx i = 0; i < nr; i++) w->dx[i] += w->x2[i] + dd * w->x1[i];
    for (idx i = 0; i < pe; i++) w->dz[i] += w->z2[i] + dd * w->z1[i];
    const double *h = w->bc + pe;
    double *ds = w->ds + pe;
    for (idx i = 0; i < mc; i++) {
        ds[i] += -(g[i] + dd * w->Gx1[i]) + h[i] * dd;
        w->Gx2[i] += g[i]; /* G dx = G x2 + dtau G x1 still */
    }
    *dt = t + dd;
    *dk = (rk - w->kappa * *dt) / tau;
    double a = INFINITY;
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        double tb = INFINITY;
        BLOCK_DISPATCH_RET(tb, D, blk_finish, w, b);
        if (tb < a) a = tb;
    }
    return a;
}

/* A direction's solve and back pass, once its right-hand side (tx = w->dx, the equality
 * rows' in w->tmp, the cone rows' in bzc with h'bzc = hb) is in place: x2, z2 from the
 * normal equations, dtau, then dx, dz, ds, dst, dzt. Returns the largest step to the
 * boundary (cones, tau, kappa). */
static double ipm_direction(Workspace *w, double den, double eta, double rk, double rtau,
                            double hb, int keep, double *dtau, double *dkappa) {
    idx nr = w->nr, pe = w->pe;
    kkt_core(w, w->dx, w->tmp, w->x2, w->z2);
    /* b'z2 = b_eq'z2_eq + h'(W^-2 G x2 - bzc) = b_eq'z2_eq + gh'x2 - h'bzc */
    double bz2 = dot(w->bc, w->z2, pe) + dot(w->gh, w->x2, nr) - hb;
    double dt = dtau_of(w, den, eta, rtau, rk, bz2);
    for (idx i = 0; i < nr; i++) w->dx[i] = w->x2[i] + dt * w->x1[i];
    for (idx i = 0; i < pe; i++) {
        w->dz[i] = w->z2[i] + dt * w->z1[i];
        w->ds[i] = 0.0;
    }
    double a = INFINITY;
    for (idx b = 0; b < w->nblk; b++) {
        idx D = w->blk_dim[b];
        double t = INFINITY;
        BLOCK_DISPATCH_RET(t, D, blk_back, w, b, dt, eta, keep);
        if (t < a) a = t;
    }
    double dk = (rk - w->kappa * dt) / w->tau;
    if (w->refine_dual && keep) a = ipm_refine(w, den, eta, rk, rtau, &dt, &dk);
    if (dt < 0.0 && -w->tau / dt < a) a = -w->tau / dt;
    if (dk < 0.0 && -w->kappa / dk < a) a = -w->kappa / dk;
    *dtau = dt;
    *dkappa = dk;
    return a;
}

static Outcome ipm_run(Workspace *w, double limit, double started, double *xo, double *zo) {
    Outcome oc = {ST_NUMERICAL_ERROR, 0, 0, -1};
    idx nr = w->nr, pe = w->pe, mc = w->mc, nz = pe + mc;
    double deadline = started + limit, last = started;
    if (w->dirty) {
        if (!prepare(w)) {
            oc.status = ST_SUBSTITUTION_FAILED;
            return oc;
        }
        w->dirty = 0;
    }
    w->refine_dual = 0;
    if (!ipm_start(w)) return oc;
    pass_G(w, w->x, w->Gx);
    Metrics mt, prev;
    int have_point = 0;
    for (idx it = 0;; it++) {
        ipm_residuals(w, &mt);
        /* Near the solution of an ill-conditioned problem the normal equations' rounding
         * (cond(W)^2 at the active cones) can make a step worse than the point it left: a
         * residual ten times the last (and over the tolerance), or a non-finite one, takes
         * the last point back and ends the iterations there (Clarabel does the same). */
        int finite = isfinite(mt.rtau) && isfinite(mt.res_p) && isfinite(mt.res_d);
        if (it > 0 && (!finite || mt.res_p > 10.0 * fmax2(prev.res_p, w->tol_feas) ||
                       mt.res_d > 10.0 * fmax2(prev.res_d, w->tol_feas))) {
            memcpy(w->x, w->px, (size_t)nr * sizeof(double));
            memcpy(w->z, w->pz, (size_t)nz * sizeof(double));
            memcpy(w->s, w->pS, (size_t)nz * sizeof(double));
            memcpy(w->Gx, w->pGx, (size_t)mc * sizeof(double));
            w->tau = w->ptau;
            w->kappa = w->pkappa;
            mt = prev;
            oc.iterations = it - 1;
            oc.status = ST_INSUFFICIENT_PROGRESS;
            break;
        }
        if (!finite) {
            oc.status = ST_NUMERICAL_ERROR;
            break;
        }
        /* the gap or the dual residual, above its tolerance, no longer halves: the
         * directions' dual rows have hit the normal equations' rounding; refine them from
         * now on (the planner's subproblems rarely need it) */
        if (it > 0 && !w->refine_dual &&
            ((mt.res_d > w->tol_feas && mt.res_d > 0.5 * prev.res_d) ||
             (mt.gap_abs > w->tol_gap_abs && mt.gap_rel > w->tol_gap_rel &&
              mt.gap_rel > 0.5 * prev.gap_rel)))
            w->refine_dual = 1;
        have_point = 1;
        oc.iterations = it;
        w->info_pcost = mt.pcost;
        w->info_dcost = mt.dcost;
        w->info_gap = mt.gap_abs;
        w->info_resp = mt.res_p;
        w->info_resd = mt.res_d;
        if (mt.ktratio <= 1.0 && meets(&mt, w->tol_gap_abs, w->tol_gap_rel, w->tol_feas)) {
            oc.status = ST_SOLVED;
            break;
        }
        if (mt.ktratio > 1.0) {
            int cert = ipm_certificate(w);
            if (cert) {
                oc.status = cert == 1 ? ST_PRIMAL_INFEASIBLE : ST_DUAL_INFEASIBLE;
                write_out(w, xo, zo, cert);
                oc.out = cert;
                return oc;
            }
        }
        if (it >= w->max_iter) {
            oc.status = ST_MAX_ITERATIONS;
            break;
        }
        /* the budget: stop if one more iteration as long as the last would end past it */
        double t = now_s();
        double took = t - last;
        last = t;
        if (t + took > deadline) {
            oc.status = ST_MAX_TIME;
            break;
        }
#if NATIVE_SIGNALS
        if (g_caught) {
            oc.status = ST_MAX_TIME;
            oc.signal = (int)g_caught;
            break;
        }
#endif
        /* pass 1: scaling and normal equations at the current point; factorisation */
        if (!pass_scale_gram(w) || !kkt_factor(w)) {
            oc.status = ST_NUMERICAL_ERROR;
            break;
        }
        double tau = w->tau;
        /* the constant solve K [x1; z1] = [-q; b] (its cone rhs part G'W^-2 h is gh) */
        for (idx i = 0; i < nr; i++) w->tx[i] = -w->qc[i] + w->gh[i];
        kkt_core(w, w->tx, w->bc, w->x1, w->z1);
        /* pass 2: z1 on the cone rows, and the predictor's right-hand side (rc = -lam o lam,
         * residuals in full) */
        for (idx i = 0; i < nr; i++) w->dx[i] = -w->rx[i];
        for (idx i = 0; i < pe; i++) w->tmp[i] = -w->rz[i];
        double hz1 = 0.0, hb = 0.0;
        for (idx b = 0; b < w->nblk; b++) {
            idx D = w->blk_dim[b];
            double t = 0.0;
            BLOCK_DISPATCH_RET(t, D, blk_pass2, w, b, &hz1, w->dx);
            hb += t;
        }
        double bz1 = hz1 + dot(w->bc, w->z1, pe);
        double den = w->kappa / tau - dot(w->qc, w->x1, nr) - bz1 -
                     2.0 * dot(w->Px, w->x1, nr) / tau + mt.xPx / (tau * tau);
        if (!(den > 0.0) || !isfinite(den)) {
            /* the same quantity in its positive form (exact solves make them equal):
             * kappa/tau + (x1 - x/tau)'P(x1 - x/tau) + |W z1|^2 */
            double *wz = w->sc1, *d = w->kt, *Pd = w->ks;
            pass_W(w, w->z1 + pe, wz);
            for (idx i = 0; i < nr; i++) d[i] = w->x1[i] - w->x[i] / tau;
            mul_P(w, d, Pd);
            den = w->kappa / tau + dot(d, Pd, nr) + dot(wz, wz, mc);
            if (!(den > 0.0) || !isfinite(den)) {
                oc.status = ST_NUMERICAL_ERROR;
                break;
            }
        }
        /* pass 3: the predictor's solve and back pass */
        double dta, dka;
        double aa = ipm_direction(w, den, 1.0, -tau * w->kappa, mt.rtau, hb, 0, &dta, &dka);
        if (aa > 1.0) aa = 1.0;
        double sigma = (1.0 - aa) * (1.0 - aa) * (1.0 - aa);
        double mu = (dot(w->s + pe, w->z + pe, mc) + tau * w->kappa) / (w->nu + 1.0);
        /* passes 4, 5: the corrector, rc = -lam o lam - dst_a o dzt_a + sigma mu e,
         * residuals scaled by 1 - sigma */
        double eta = 1.0 - sigma, rk = -tau * w->kappa - dta * dka + sigma * mu;
        for (idx i = 0; i < nr; i++) w->dx[i] = -eta * w->rx[i];
        for (idx i = 0; i < pe; i++) w->tmp[i] = -eta * w->rz[i];
        hb = 0.0;
        for (idx b = 0; b < w->nblk; b++) {
            idx D = w->blk_dim[b];
            double t = 0.0;
            BLOCK_DISPATCH_RET(t, D, blk_rhs_corr, w, b, eta, sigma * mu, w->dx);
            hb += t;
        }
        double dtau, dkappa;
        double a = ipm_direction(w, den, eta, rk, mt.rtau, hb, 1, &dtau, &dkappa);
        a = 0.99 * a;
        if (a > 1.0) a = 1.0;
        if (!isfinite(a) || !isfinite(dtau) || !isfinite(dkappa)) {
            oc.status = ST_NUMERICAL_ERROR;
            break;
        }
        if (a < 1e-8) {
            oc.status = ST_INSUFFICIENT_PROGRESS;
            break;
        }
        /* keep the point for a step that turns out worse (see the top of the loop) */
        memcpy(w->px, w->x, (size_t)nr * sizeof(double));
        memcpy(w->pz, w->z, (size_t)nz * sizeof(double));
        memcpy(w->pS, w->s, (size_t)nz * sizeof(double));
        memcpy(w->pGx, w->Gx, (size_t)mc * sizeof(double));
        w->ptau = w->tau;
        w->pkappa = w->kappa;
        prev = mt;
        for (idx i = 0; i < nr; i++) w->x[i] += a * w->dx[i];
        for (idx i = 0; i < nz; i++) {
            w->z[i] += a * w->dz[i];
            w->s[i] += a * w->ds[i];
        }
        for (idx i = 0; i < mc; i++) w->Gx[i] += a * (w->Gx2[i] + dtau * w->Gx1[i]);
        w->tau += a * dtau;
        w->kappa += a * dkappa;
        oc.iterations = it + 1;
    }
    if (oc.status != ST_SOLVED && oc.status != ST_MAX_TIME && have_point &&
        meets(&mt, w->red_gap, w->red_gap, w->red_feas) && mt.ktratio <= 1.0)
        oc.status = ST_ALMOST_SOLVED;
    if (have_point && w->tau > 0.0) {
        write_out(w, xo, zo, 0);
        oc.out = 0;
    }
    return oc;
}

/* ------------------------------------------------------------------------------------------ */
/* Python glue                                                                                  */
/* ------------------------------------------------------------------------------------------ */

/* Every owned array, for ws_free (NULL-safe). */
#define OWNED(w)                                                                               \
    &(w)->blk_kind, &(w)->blk_t0, &(w)->blk_row0, &(w)->blk_dim, &(w)->blk_k, &(w)->blk_cone0, \
        &(w)->blk_ggoff, &(w)->blk_coloff, &(w)->blk_valoff,                                    \
        &(w)->blk_pairoff, &(w)->blk_cols, &(w)->blk_pairs, &(w)->gath_src, &(w)->gath_dst,    \
        &(w)->eq_src, &(w)->eq_row, &(w)->eq_col, &(w)->eq_env, &(w)->pr_i, &(w)->pr_j,        \
        &(w)->pr_env, &(w)->kkt_pos, &(w)->env_first, &(w)->env_rowptr, &(w)->row_eq,          \
        &(w)->row_cone, &(w)->col_core, &(w)->sub_cols, &(w)->sub_rows, &(w)->E_src,           \
        &(w)->E_dst, &(w)->B_src, &(w)->B_dst, &(w)->piv

#define OWNED_D(w)                                                                             \
    &(w)->pr_const, &(w)->PRR, &(w)->PRE, &(w)->PEE, &(w)->Adata, &(w)->borig, &(w)->qorig,    \
        &(w)->blkval, &(w)->eqval, &(w)->prval, &(w)->qc, &(w)->bc, &(w)->Em, &(w)->Mm,        \
        &(w)->dv, &(w)->T1, &(w)->T2, &(w)->env_base, &(w)->env_kkt, &(w)->env_fac,            \
        &(w)->dsign, &(w)->kr, &(w)->ks, &(w)->kt, &(w)->x, &(w)->z, &(w)->s, &(w)->dx,        \
        &(w)->dz, &(w)->ds, &(w)->x1, &(w)->z1, &(w)->x2, &(w)->z2, &(w)->rx, &(w)->rz,        \
        &(w)->Px, &(w)->tx, &(w)->tmp, &(w)->wv, &(w)->aux, &(w)->lam, &(w)->linv, &(w)->u,    \
        &(w)->dst, &(w)->dzt, &(w)->bzc, &(w)->c_eta, &(w)->c_ieta, &(w)->c_c1, &(w)->c_lg,    \
        &(w)->c_lc1, &(w)->c_il0, &(w)->c_idet, &(w)->ghat, &(w)->sc1, &(w)->scr[0], &(w)->scr[1], &(w)->scr[2], &(w)->gh, &(w)->blk_gg, &(w)->Gx, &(w)->Gx1, &(w)->Gx2, &(w)->dinv, &(w)->px, &(w)->pz, &(w)->pS, &(w)->pGx, &(w)->rfa, &(w)->rfe, &(w)->rfg

static void ws_free(Workspace *w) {
    idx **ip[] = {OWNED(w)};
    double **dp[] = {OWNED_D(w)};
    for (size_t i = 0; i < sizeof ip / sizeof ip[0]; i++) {
        PyMem_Free(*ip[i]);
        *ip[i] = NULL;
    }
    for (size_t i = 0; i < sizeof dp / sizeof dp[0]; i++) {
        PyMem_Free(*dp[i]);
        *dp[i] = NULL;
    }
}

static void ws_dealloc(Workspace *w) {
    ws_free(w);
    Py_TYPE(w)->tp_free((PyObject *)w);
}

/* A zero-filled array of at least one element (so that a 0-length array is never NULL). */
static void *zalloc(idx count, size_t size) {
    return PyMem_Calloc((size_t)(count > 0 ? count : 1), size);
}

/* A C-contiguous buffer of float64 ("d") or int64 ("q"/"l", 8 bytes) of exactly len items. */
static int get_buffer(PyObject *obj, Py_buffer *view, idx len, int is_float, int writable,
                      const char *name) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) != 0) return 0;
    const char *fmt = view->format ? view->format : "B";
    if (*fmt == '<' || *fmt == '=' || *fmt == '@') fmt++;
    int ok = is_float ? strcmp(fmt, "d") == 0 : (strcmp(fmt, "q") == 0 || strcmp(fmt, "l") == 0);
    if (!ok || view->itemsize != 8 || view->len != (Py_ssize_t)(len * 8) || view->ndim != 1) {
        PyErr_Format(PyExc_ValueError, "%s: expected %lld %s values", name, (long long)len,
                     is_float ? "float64" : "int64");
        PyBuffer_Release(view);
        return 0;
    }
    return 1;
}

/* Copy a buffer of exactly len items into a new array. */
static int take(PyObject *obj, idx len, int is_float, void **out, const char *name) {
    Py_buffer view;
    if (!get_buffer(obj, &view, len, is_float, 0, name)) return 0;
    *out = zalloc(len, 8);
    if (*out == NULL) {
        PyBuffer_Release(&view);
        PyErr_NoMemory();
        return 0;
    }
    if (len > 0) memcpy(*out, view.buf, (size_t)len * 8);
    PyBuffer_Release(&view);
    return 1;
}

/* Every entry of v lies in [lo, hi). */
static int in_range(const idx *v, idx len, idx lo, idx hi, const char *name) {
    for (idx i = 0; i < len; i++)
        if (v[i] < lo || v[i] >= hi) {
            PyErr_Format(PyExc_ValueError, "%s: index %lld out of range", name,
                         (long long)v[i]);
            return 0;
        }
    return 1;
}

/* Workspace(dims, opts, arrays): see native_plan.py's _analyse for the meaning and order. */
static int ws_init(Workspace *w, PyObject *args, PyObject *kwds) {
    (void)kwds;
    PyObject *dims, *opts, *arrays;
    if (!PyArg_ParseTuple(args, "O!O!O!", &PyTuple_Type, &dims, &PyTuple_Type, &opts,
                          &PyTuple_Type, &arrays))
        return -1;
    if (w->busy) {
        PyErr_SetString(PyExc_RuntimeError, "workspace busy");
        return -1;
    }
    ws_free(w);
    long long d[20];
    if (!PyArg_ParseTuple(dims, "LLLLLLLLLLLLLLLLLLLL", &d[0], &d[1], &d[2], &d[3], &d[4],
                          &d[5], &d[6], &d[7], &d[8], &d[9], &d[10], &d[11], &d[12], &d[13],
                          &d[14], &d[15], &d[16], &d[17], &d[18], &d[19]))
        return -1;
    for (int i = 0; i < 20; i++)
        if (d[i] < 0 || d[i] > ((long long)1 << 31)) {
            PyErr_SetString(PyExc_ValueError, "negative or huge dimension");
            return -1;
        }
    w->n = d[0], w->m = d[1], w->nnz = d[2], w->nr = d[3], w->pe = d[4], w->mc = d[5];
    w->nblk = d[6], w->ncone = d[7], w->ncols = d[8], w->nvals = d[9], w->npairs = d[10];
    w->ngg = d[11], w->ngath = d[12], w->neq = d[13], w->npr = d[14], w->nenv = d[15];
    w->ps = d[16], w->nE = d[17], w->nB = d[18], w->maxblk = d[19];
    w->nk = w->nr + w->pe;
    double o[12];
    long long mi, rm;
    if (!PyArg_ParseTuple(opts, "ddddddddddddLL", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5],
                          &o[6], &o[7], &o[8], &o[9], &o[10], &o[11], &mi, &rm))
        return -1;
    w->tol_gap_abs = o[0], w->tol_gap_rel = o[1], w->tol_feas = o[2];
    w->tol_infeas_abs = o[3], w->tol_infeas_rel = o[4], w->tol_ktratio = o[5];
    w->red_gap = o[6], w->red_feas = o[7], w->ref_reltol = o[8], w->ref_abstol = o[9];
    w->static_reg = o[10], w->dyn_delta = o[11];
    w->dyn_eps = 1e-13;
    w->max_iter = mi < 0 ? 0 : mi, w->refine_max = rm < 0 ? 0 : rm;

    idx n = w->n, m = w->m, nr = w->nr, pe = w->pe, mc = w->mc, nk = w->nk, ps = w->ps;
    idx nb = w->nblk, nc = w->ncone, nz = pe + mc;
    struct {
        void **dst;
        idx len;
        int is_float;
        const char *name;
    } spec[] = {
        {(void **)&w->blk_kind, nb, 0, "blk_kind"},
        {(void **)&w->blk_t0, nb, 0, "blk_t0"},
        {(void **)&w->blk_dim, nb, 0, "blk_dim"},
        {(void **)&w->blk_k, nb, 0, "blk_k"},
        {(void **)&w->blk_row0, nb, 0, "blk_row0"},
        {(void **)&w->blk_cone0, nb, 0, "blk_cone0"},
        {(void **)&w->blk_coloff, nb + 1, 0, "blk_coloff"},
        {(void **)&w->blk_valoff, nb + 1, 0, "blk_valoff"},
        {(void **)&w->blk_pairoff, nb + 1, 0, "blk_pairoff"},
        {(void **)&w->blk_ggoff, nb + 1, 0, "blk_ggoff"},
        {(void **)&w->blk_cols, w->ncols, 0, "blk_cols"},
        {(void **)&w->blk_pairs, w->npairs, 0, "blk_pairs"},
        {(void **)&w->gath_src, w->ngath, 0, "gath_src"},
        {(void **)&w->gath_dst, w->ngath, 0, "gath_dst"},
        {(void **)&w->eq_src, w->neq, 0, "eq_src"},
        {(void **)&w->eq_row, w->neq, 0, "eq_row"},
        {(void **)&w->eq_col, w->neq, 0, "eq_col"},
        {(void **)&w->eq_env, w->neq, 0, "eq_env"},
        {(void **)&w->pr_i, w->npr, 0, "pr_i"},
        {(void **)&w->pr_j, w->npr, 0, "pr_j"},
        {(void **)&w->pr_env, w->npr, 0, "pr_env"},
        {(void **)&w->kkt_pos, nk, 0, "kkt_pos"},
        {(void **)&w->env_first, nk, 0, "env_first"},
        {(void **)&w->env_rowptr, nk + 1, 0, "env_rowptr"},
        {(void **)&w->row_eq, pe, 0, "row_eq"},
        {(void **)&w->row_cone, mc, 0, "row_cone"},
        {(void **)&w->col_core, nr, 0, "col_core"},
        {(void **)&w->sub_cols, ps, 0, "sub_cols"},
        {(void **)&w->sub_rows, ps, 0, "sub_rows"},
        {(void **)&w->E_src, w->nE, 0, "E_src"},
        {(void **)&w->E_dst, w->nE, 0, "E_dst"},
        {(void **)&w->B_src, w->nB, 0, "B_src"},
        {(void **)&w->B_dst, w->nB, 0, "B_dst"},
        {(void **)&w->pr_const, w->npr, 1, "pr_const"},
        {(void **)&w->PRR, ps ? nr * nr : 0, 1, "PRR"},
        {(void **)&w->PRE, nr * ps, 1, "PRE"},
        {(void **)&w->PEE, ps * ps, 1, "PEE"},
    };
    idx nspec = (idx)(sizeof spec / sizeof spec[0]);
    if (PyTuple_GET_SIZE(arrays) != nspec) {
        PyErr_Format(PyExc_ValueError, "expected %lld arrays", (long long)nspec);
        return -1;
    }
    for (idx i = 0; i < nspec; i++)
        if (!take(PyTuple_GET_ITEM(arrays, i), spec[i].len, spec[i].is_float, spec[i].dst,
                  spec[i].name)) {
            ws_free(w);
            return -1;
        }

    /* Re-check every index that addresses memory, and the block partition's offsets. */
    int ok = 1;
    idx row = 0, cone = 0;
    for (idx b = 0; ok && b < nb; b++) {
        idx D = w->blk_dim[b], K = w->blk_k[b], soc = w->blk_kind[b] == CONE_SOC;
        idx C = w->blk_coloff[b + 1] - w->blk_coloff[b];
        idx np = C * (C + 1) / 2, sk = soc && w->blk_t0[b] == 0;
        int good = (w->blk_kind[b] == CONE_NONNEG || soc) && D >= 1 && K >= 1 &&
                   (soc || D == 1) && (w->blk_t0[b] == 0 || w->blk_t0[b] == 1) && C >= 0 &&
                   w->blk_row0[b] == row && row + K * D <= mc && K * D <= mc;
        good = good && (!soc || w->blk_cone0[b] == cone);
        good = good && w->blk_coloff[b] >= 0 && w->blk_coloff[b + 1] <= w->ncols;
        good = good && w->blk_valoff[b] >= 0 &&
               w->blk_valoff[b + 1] - w->blk_valoff[b] == K * D * C;
        good = good && w->blk_pairoff[b] >= 0 && w->blk_pairoff[b + 1] - w->blk_pairoff[b] == np;
        good = good && w->blk_ggoff[b] >= 0 &&
               w->blk_ggoff[b + 1] - w->blk_ggoff[b] == (sk ? K * np : 0);
        good = good && K * D * C <= w->maxblk && K * C <= w->maxblk;
        if (!good) ok = 0;
        row += K * D;
        if (soc) cone += K;
    }
    if (ok && (row != mc || cone != w->ncone)) ok = 0;
    if (ok && (w->blk_valoff[0] != 0 || w->blk_coloff[0] != 0 || w->blk_pairoff[0] != 0 ||
               w->blk_ggoff[0] != 0 || w->blk_valoff[nb] != w->nvals ||
               w->blk_pairoff[nb] != w->npairs || w->blk_coloff[nb] != w->ncols ||
               w->blk_ggoff[nb] != w->ngg))
        ok = 0;
    if (!ok) PyErr_SetString(PyExc_ValueError, "bad cone blocks");
    ok = ok && in_range(w->blk_cols, w->ncols, 0, nr, "blk_cols");
    ok = ok && in_range(w->blk_pairs, w->npairs, 0, w->nenv, "blk_pairs");
    ok = ok && in_range(w->gath_src, w->ngath, 0, w->nnz, "gath_src");
    ok = ok && in_range(w->gath_dst, w->ngath, 0, w->nvals, "gath_dst");
    ok = ok && in_range(w->eq_src, w->neq, 0, w->nnz, "eq_src");
    ok = ok && in_range(w->eq_row, w->neq, 0, pe, "eq_row");
    ok = ok && in_range(w->eq_col, w->neq, 0, nr, "eq_col");
    ok = ok && in_range(w->eq_env, w->neq, 0, w->nenv, "eq_env");
    ok = ok && in_range(w->pr_i, w->npr, 0, nr, "pr_i");
    ok = ok && in_range(w->pr_j, w->npr, 0, nr, "pr_j");
    ok = ok && in_range(w->pr_env, w->npr, 0, w->nenv, "pr_env");
    ok = ok && in_range(w->kkt_pos, nk, 0, nk, "kkt_pos");
    ok = ok && in_range(w->row_eq, pe, 0, m, "row_eq");
    ok = ok && in_range(w->row_cone, mc, 0, m, "row_cone");
    ok = ok && in_range(w->col_core, nr, 0, n, "col_core");
    ok = ok && in_range(w->sub_cols, ps, 0, n, "sub_cols");
    ok = ok && in_range(w->sub_rows, ps, 0, m, "sub_rows");
    ok = ok && in_range(w->E_src, w->nE, 0, w->nnz, "E_src");
    ok = ok && in_range(w->E_dst, w->nE, 0, ps * ps, "E_dst");
    ok = ok && in_range(w->B_src, w->nB, 0, w->nnz, "B_src");
    ok = ok && in_range(w->B_dst, w->nB, 0, ps * nr, "B_dst");
    /* the envelope: first[i] <= i, row i holds i - first[i] + 1 entries, rows in order */
    if (ok && w->env_rowptr[0] != 0) ok = 0;
    for (idx i = 0; ok && i < nk; i++) {
        idx f = w->env_first[i];
        if (f < 0 || f > i || w->env_rowptr[i + 1] - w->env_rowptr[i] != i - f + 1) ok = 0;
    }
    if (ok && w->env_rowptr[nk] != w->nenv) ok = 0;
    if (!ok) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "bad envelope");
        ws_free(w);
        return -1;
    }
    /* degree of the cone */
    w->nu = 0.0;
    for (idx b = 0; b < nb; b++) w->nu += (double)w->blk_k[b];

    /* work arrays */
    idx big = nr > nz ? nr : nz;
    if (ps > big) big = ps;
    if (nk > big) big = nk;
    double **dv[] = {&w->Adata, &w->borig, &w->qorig, &w->blkval, &w->eqval, &w->prval, &w->gh,
                     &w->qc, &w->bc, &w->Em, &w->Mm, &w->dv, &w->T1, &w->T2, &w->env_base,
                     &w->env_kkt, &w->env_fac, &w->dsign, &w->kr, &w->ks, &w->kt, &w->x,
                     &w->z, &w->s, &w->dx, &w->dz, &w->ds, &w->x1, &w->z1, &w->x2, &w->z2,
                     &w->rx, &w->rz, &w->Px, &w->tx, &w->tmp, &w->wv, &w->aux, &w->lam,
                     &w->linv, &w->u, &w->dst, &w->dzt, &w->bzc, &w->c_eta, &w->c_ieta,
                     &w->c_c1, &w->c_lg, &w->c_lc1, &w->c_il0, &w->c_idet, &w->ghat, &w->sc1,
                     &w->scr[0], &w->scr[1], &w->scr[2], &w->blk_gg, &w->Gx, &w->Gx1, &w->Gx2, &w->dinv, &w->px, &w->pz, &w->pS, &w->pGx, &w->rfa, &w->rfe, &w->rfg};
    idx lens[] = {w->nnz, m, n, w->nvals, w->neq, w->npr, nr, nr, nz, ps * ps, ps * nr, ps,
                  ps * nr, ps ? nr * nr : 0, w->nenv, w->nenv, w->nenv, nk, nk, nk, nk,
                  big, big, big, big, big, big, big, big, big, big, big, big, big, big, big,
                  mc, mc, mc, mc, mc, mc, mc, mc, nc, nc, nc, nc, nc, nc, nc, w->maxblk, mc,
                  mc, mc, mc, w->ngg, mc, mc, mc, nk, big, big, big, mc, big, big, big};
    if (sizeof dv / sizeof dv[0] != sizeof lens / sizeof lens[0]) {
        PyErr_SetString(PyExc_SystemError, "work array table mismatch");
        ws_free(w);
        return -1;
    }
    for (size_t i = 0; i < sizeof dv / sizeof dv[0]; i++) {
        *dv[i] = zalloc(lens[i], sizeof(double));
        if (*dv[i] == NULL) {
            ws_free(w);
            PyErr_NoMemory();
            return -1;
        }
    }
    w->piv = zalloc(ps, sizeof(idx));
    if (w->piv == NULL) {
        ws_free(w);
        PyErr_NoMemory();
        return -1;
    }
    w->dense = 1;
    for (idx i = 0; i < nk; i++)
        if (w->env_first[i] != 0) w->dense = 0;
    /* signs of the pivots: +1 for variables, -1 for equality duals (permuted order) */
    for (idx i = 0; i < nr; i++) w->dsign[w->kkt_pos[i]] = 1.0;
    for (idx j = 0; j < pe; j++) w->dsign[w->kkt_pos[nr + j]] = -1.0;
    w->dirty = 1;
    w->busy = 0;
    return 0;
}

/* update(A_data, b, q): new numbers (None keeps them). All are checked (size, finite) before
 * any is copied, so a failed update changes nothing. */
static PyObject *ws_update(Workspace *w, PyObject *args) {
    PyObject *objs[3];
    if (!PyArg_ParseTuple(args, "OOO", &objs[0], &objs[1], &objs[2])) return NULL;
    if (w->busy || w->blk_kind == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "workspace busy or not set up");
        return NULL;
    }
    idx lens[3] = {w->nnz, w->m, w->n};
    double *dst[3] = {w->Adata, w->borig, w->qorig};
    const char *names[3] = {"A", "b", "q"};
    Py_buffer views[3];
    int got[3] = {0, 0, 0}, ok = 1;
    for (int k = 0; ok && k < 3; k++) {
        if (objs[k] == Py_None) continue;
        if (!get_buffer(objs[k], &views[k], lens[k], 1, 0, names[k])) {
            ok = 0;
            break;
        }
        got[k] = 1;
        const double *src = (const double *)views[k].buf;
        for (idx i = 0; i < lens[k]; i++)
            if (!isfinite(src[i])) {
                PyErr_Format(PyExc_ValueError, "%s[%lld] is not finite", names[k],
                             (long long)i);
                ok = 0;
                break;
            }
    }
    for (int k = 0; k < 3; k++) {
        if (!got[k]) continue;
        if (ok && lens[k] > 0) {
            memcpy(dst[k], views[k].buf, (size_t)lens[k] * 8);
            w->dirty = 1;
        }
        PyBuffer_Release(&views[k]);
    }
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

/* solve(time_limit, defer_signals, x_out, z_out) -> (status, iterations, signal, wrote) */
static PyObject *ws_solve(Workspace *w, PyObject *args) {
    double limit;
    int defer;
    PyObject *xo_obj, *zo_obj;
    if (!PyArg_ParseTuple(args, "dpOO", &limit, &defer, &xo_obj, &zo_obj)) return NULL;
    if (w->busy || w->blk_kind == NULL) {
        PyErr_SetString(PyExc_RuntimeError, "workspace busy or not set up");
        return NULL;
    }
    Py_buffer xv, zv;
    if (!get_buffer(xo_obj, &xv, w->n, 1, 1, "x_out")) return NULL;
    if (!get_buffer(zo_obj, &zv, w->m, 1, 1, "z_out")) {
        PyBuffer_Release(&xv);
        return NULL;
    }
    double *xo = (double *)xv.buf, *zo = (double *)zv.buf;
    for (idx i = 0; i < w->n; i++) xo[i] = NAN;
    for (idx i = 0; i < w->m; i++) zo[i] = NAN;
    if (isnan(limit)) limit = INFINITY;
    w->busy = 1;
    Outcome oc;
    int installed = 0;
    double started = now_s();
    Py_BEGIN_ALLOW_THREADS
#if NATIVE_SIGNALS
    installed = defer ? signals_install() : 0;
#else
    (void)defer;
#endif
    oc = ipm_run(w, limit, started, xo, zo);
#if NATIVE_SIGNALS
    if (installed) {
        signals_restore();
        if (g_caught) oc.signal = (int)g_caught;
        g_caught = 0;
    }
#endif
    Py_END_ALLOW_THREADS
    (void)installed;
    w->busy = 0;
    PyBuffer_Release(&xv);
    PyBuffer_Release(&zv);
    return Py_BuildValue("iLii", oc.status, (long long)oc.iterations, oc.signal, oc.out);
}

static PyObject *ws_info(Workspace *w, PyObject *unused) {
    (void)unused;
    return Py_BuildValue("{sdsdsdsdsdsdsdsL}", "pcost", w->info_pcost, "dcost", w->info_dcost,
                         "gap", w->info_gap, "res_primal", w->info_resp, "res_dual",
                         w->info_resd, "tau", w->tau, "kappa", w->kappa, "refined",
                         (long long)w->refined);
}

/* rcm(indptr, indices, order): reverse Cuthill-McKee of a symmetric graph (CSR, n nodes,
 * int64) into order (int64, n): breadth-first from a node of least degree in each
 * component, neighbours by increasing degree, then reversed. Pure bookkeeping on the set-up's
 * pattern (scipy's csgraph costs 0.4 s to import). */
static PyObject *mod_rcm(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *po, *io, *oo;
    if (!PyArg_ParseTuple(args, "OOO", &po, &io, &oo)) return NULL;
    Py_buffer pv, iv, ov;
    if (PyObject_GetBuffer(po, &pv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) return NULL;
    idx n = (idx)(pv.len / 8) - 1;
    if (n < 0 || pv.itemsize != 8) {
        PyBuffer_Release(&pv);
        PyErr_SetString(PyExc_ValueError, "rcm: bad indptr");
        return NULL;
    }
    const idx *ip = (const idx *)pv.buf;
    idx nnz = ip[n];
    if (!get_buffer(io, &iv, nnz, 0, 0, "indices")) {
        PyBuffer_Release(&pv);
        return NULL;
    }
    if (!get_buffer(oo, &ov, n, 0, 1, "order")) {
        PyBuffer_Release(&pv);
        PyBuffer_Release(&iv);
        return NULL;
    }
    const idx *ix = (const idx *)iv.buf;
    idx *order = (idx *)ov.buf;
    int ok = ip[0] == 0;
    for (idx i = 0; ok && i < n; i++)
        if (ip[i + 1] < ip[i] || ip[i + 1] > nnz) ok = 0;
    for (idx e = 0; ok && e < nnz; e++)
        if (ix[e] < 0 || ix[e] >= n) ok = 0;
    idx *deg = ok ? zalloc(n, sizeof(idx)) : NULL, *seen = ok ? zalloc(n, sizeof(idx)) : NULL;
    if (!ok || deg == NULL || seen == NULL) {
        PyMem_Free(deg);
        PyMem_Free(seen);
        PyBuffer_Release(&pv);
        PyBuffer_Release(&iv);
        PyBuffer_Release(&ov);
        if (ok) return PyErr_NoMemory();
        PyErr_SetString(PyExc_ValueError, "rcm: bad graph");
        return NULL;
    }
    for (idx i = 0; i < n; i++) deg[i] = ip[i + 1] - ip[i];
    /* the nodes by increasing degree (a counting sort into seen[], reused below as marks),
     * so that each component starts at its unvisited node of least degree */
    idx *bydeg = zalloc(n, sizeof(idx)), *cnt = zalloc(n + 1, sizeof(idx));
    if (bydeg == NULL || cnt == NULL) {
        PyMem_Free(bydeg);
        PyMem_Free(cnt);
        PyMem_Free(deg);
        PyMem_Free(seen);
        PyBuffer_Release(&pv);
        PyBuffer_Release(&iv);
        PyBuffer_Release(&ov);
        return PyErr_NoMemory();
    }
    for (idx i = 0; i < n; i++) cnt[deg[i] < n ? deg[i] : n]++;
    for (idx d = 0, acc = 0; d <= n; d++) {
        idx t = cnt[d];
        cnt[d] = acc;
        acc += t;
    }
    for (idx i = 0; i < n; i++) bydeg[cnt[deg[i] < n ? deg[i] : n]++] = i;
    PyMem_Free(cnt);
    idx head = 0, tail = 0, scan = 0;
    while (tail < n) {
        while (seen[bydeg[scan]]) scan++;
        idx start = bydeg[scan];
        seen[start] = 1;
        order[tail++] = start;
        while (head < tail) {
            idx v = order[head++], first = tail;
            for (idx e = ip[v]; e < ip[v + 1]; e++) {
                idx u = ix[e];
                if (!seen[u]) {
                    seen[u] = 1;
                    order[tail++] = u;
                }
            }
            for (idx a = first + 1; a < tail; a++) { /* the new ones by degree (few) */
                idx t = order[a], b = a;
                while (b > first && deg[order[b - 1]] > deg[t]) {
                    order[b] = order[b - 1];
                    b--;
                }
                order[b] = t;
            }
        }
    }
    for (idx i = 0; i < n / 2; i++) {
        idx t = order[i];
        order[i] = order[n - 1 - i];
        order[n - 1 - i] = t;
    }
    PyMem_Free(bydeg);
    PyMem_Free(deg);
    PyMem_Free(seen);
    PyBuffer_Release(&pv);
    PyBuffer_Release(&iv);
    PyBuffer_Release(&ov);
    Py_RETURN_NONE;
}

static PyMethodDef mod_methods[] = {
    {"rcm", mod_rcm, METH_VARARGS,
     "rcm(indptr, indices, order): reverse Cuthill-McKee order of a symmetric CSR graph."},
    {NULL, NULL, 0, NULL},
};

static PyMethodDef ws_methods[] = {
    {"update", (PyCFunction)ws_update, METH_VARARGS,
     "update(A_data, b, q): copy new numbers in (None keeps them); all checked finite first."},
    {"solve", (PyCFunction)ws_solve, METH_VARARGS,
     "solve(time_limit, defer_signals, x_out, z_out) -> (status, iterations, signal, wrote)."},
    {"info", (PyCFunction)ws_info, METH_NOARGS, "The last solve's costs and residuals."},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject WorkspaceType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "swmr_cli.backends._native.Workspace",
    .tp_basicsize = sizeof(Workspace),
    .tp_itemsize = 0,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "An interior-point workspace for one program pattern (see native.py).",
    .tp_new = PyType_GenericNew,
    .tp_init = (initproc)ws_init,
    .tp_dealloc = (destructor)ws_dealloc,
    .tp_methods = ws_methods,
};

static struct PyModuleDef native_module = {
    PyModuleDef_HEAD_INIT,
    .m_name = "_native",
    .m_doc = "Compiled interior-point solver of swmr's conic subproblems (see native.py).",
    .m_size = -1,
    .m_methods = mod_methods,
};

PyMODINIT_FUNC PyInit__native(void) {
    if (PyType_Ready(&WorkspaceType) < 0) return NULL;
    PyObject *mod = PyModule_Create(&native_module);
    if (mod == NULL) return NULL;
    Py_INCREF(&WorkspaceType);
    if (PyModule_AddObject(mod, "Workspace", (PyObject *)&WorkspaceType) < 0) {
        Py_DECREF(&WorkspaceType);
        Py_DECREF(mod);
        return NULL;
    }
    return mod;
}
