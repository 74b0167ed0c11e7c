/* Hand-written harness of the generated traction controller (rover_opt codegen).
 *   ./harness            reads lines "s u udot" from stdin (route order), prints
 *                        "tau_1 ... tau_n status" per line (%.17g)
 *   ./harness --bench [N] [PASSES]  times N calls along the built-in route at the drive
 *                        speed (udot 0), PASSES times; prints the median, p99, p99.9 and
 *                        worst time per call, and the slowest state's fastest pass, us
 * Build: cc -O2 -o harness harness.c traction.c -lm
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include <time.h>
#include "traction.h"

/* Static work arrays: no heap anywhere. */
static const casadi_real *arg[TRACTION_SZ_ARG];
static casadi_real *res[TRACTION_SZ_RES];
static casadi_int iw[TRACTION_SZ_IW > 0 ? TRACTION_SZ_IW : 1];
static casadi_real w[TRACTION_SZ_W > 0 ? TRACTION_SZ_W : 1];

/* The controller's state between calls: the pose and the QP multipliers (warm starts). */
static casadi_real c_state[TRACTION_NC];
static casadi_real lam_state[TRACTION_NLAM];

/* One control step: warm start; if qrqp fails, a cold start, then the slack active set;
 * if all fail, NaN torques and TRACTION_SOLVER, the pose kept. */
static int traction_step(double s, double u, double udot, double *tau) {
  static const casadi_real zeros[TRACTION_NLAM];
  const casadi_real *starts[3] = {lam_state, zeros, TRACTION_LAM_SLACK};
  casadi_real c_new[TRACTION_NC], lam_new[TRACTION_NLAM], status;
  int k, j;
  for (k = 0; k < 3; ++k) {
    arg[0] = &s; arg[1] = &u; arg[2] = &udot; arg[3] = c_state; arg[4] = starts[k];
    res[0] = tau; res[1] = &status; res[2] = c_new; res[3] = lam_new;
    if (traction(arg, res, iw, w, 0) == 0) {
      memcpy(c_state, c_new, sizeof c_state);
      memcpy(lam_state, lam_new, sizeof lam_state);
      return (int) status;
    }
  }
  for (j = 0; j < TRACTION_NW; ++j) tau[j] = NAN;
  memset(lam_state, 0, sizeof lam_state);
  return TRACTION_SOLVER;
}

static double now_us(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec * 1e6 + t.tv_nsec * 1e-3;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *) a, y = *(const double *) b;
  return (x > y) - (x < y);
}

#define MAX_TIMED 1000000
static double t[MAX_TIMED];  /* call times, us: static like everything else */

static int bench(long n, long passes) {
  double tau[TRACTION_NW];
  long i, p, m = 0;
  double worst_min = 0;
  long worst_i = 0;
  int st = 0;
  if (n * passes > MAX_TIMED) {
    fprintf(stderr, "harness: at most %d timed calls\n", MAX_TIMED);
    return 2;
  }
  for (p = 0; p < passes; ++p) {
    memcpy(c_state, TRACTION_C_START, sizeof c_state);
    memset(lam_state, 0, sizeof lam_state);
    for (i = 0; i < n; ++i) {
      double s = TRACTION_S_START + (TRACTION_S_END - TRACTION_S_START) * i / (n - 1);
      double t0 = now_us();
      st |= traction_step(s, TRACTION_SPEED, 0.0, tau);
      t[m++] = now_us() - t0;
    }
  }
  /* Each state's fastest pass, then the slowest state: the worst case of the code itself
   * (what the OS adds to a call hits one pass, not all of them). */
  for (i = 0; i < n; ++i) {
    double lo = t[i];
    for (p = 1; p < passes; ++p) lo = t[p * n + i] < lo ? t[p * n + i] : lo;
    if (lo > worst_min) { worst_min = lo; worst_i = i; }
  }
  qsort(t, m, sizeof(double), cmp);
  printf("calls %ld median_us %.3f p99_us %.3f p999_us %.3f worst_us %.3f "
         "worst_state_min_us %.3f worst_state %ld status_or %d\n", m, t[m / 2],
         t[(long) (0.99 * (m - 1))], t[(long) (0.999 * (m - 1))], t[m - 1], worst_min, worst_i,
         st);
  return 0;
}

int main(int argc, char **argv) {
  double s, u, udot, tau[TRACTION_NW];
  int j;
  if (argc > 1 && strcmp(argv[1], "--bench") == 0) {
    long n = argc > 2 ? atol(argv[2]) : 1000, passes = argc > 3 ? atol(argv[3]) : 20;
    if (n < 2 || passes < 1) { fprintf(stderr, "harness: --bench N PASSES, N >= 2\n"); return 2; }
    return bench(n, passes);
  }
  if (argc > 1) { fprintf(stderr, "usage: harness [--bench [N] [PASSES]] < states\n"); return 2; }
  memcpy(c_state, TRACTION_C_START, sizeof c_state);
  while (scanf("%lf %lf %lf", &s, &u, &udot) == 3) {
    int st = traction_step(s, u, udot, tau);
    for (j = 0; j < TRACTION_NW; ++j) printf("%.17g ", tau[j]);
    printf("%d\n", st);
  }
  return 0;
}
