/* Drives the generated acrobot LQR firmware API with NaN/Inf inputs and bad settings.
 * Built by tests/test_c_guarantees.py with -ffast-math, -Ofast, -ffinite-math-only. */
#include <stdio.h>
#include <stdlib.h>

#include "acrobot_controller.h"

/* the comparison a float-based guard would make; fast-math may fold it to 1 */
static int naive_finite(acrobot_real v) { volatile acrobot_real d = v - v; return d == d; }

int main(int argc, char** argv) {
  acrobot_lqr_ctl_t s;
  acrobot_real x[4] = {(acrobot_real)3.1, 0, 0, 0};
  acrobot_real u[1] = {-7};
  acrobot_real nan_v = (acrobot_real)strtod(argc > 1 ? argv[1] : "nan", NULL);
  acrobot_real inf_v = (acrobot_real)strtod(argc > 2 ? argv[2] : "inf", NULL);
  int r_init = acrobot_lqr_ctl_init(&s), r_ok, r_nan, r_inf, r_dt, r_umax_nan, r_umax_neg, r_safe, r_gain;
  int r_umax_zero, r_no_limit, init_no_limit = s.no_limit;
  acrobot_real u_nan, u_umax;
  r_ok = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  x[1] = nan_v;
  r_nan = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  u_nan = u[0];
  x[1] = inf_v;
  r_inf = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  x[1] = 0;
  r_dt = acrobot_lqr_ctl_step(&s, x, nan_v, u);
  s.u_max = nan_v;
  r_umax_nan = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  u_umax = u[0];
  s.u_max = -1;
  r_umax_neg = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  s.u_max = 1;
  s.no_limit = 0;
  s.safe_u = 5;
  r_safe = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  acrobot_lqr_ctl_init(&s);
  s.k[0] = inf_v;
  r_gain = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  acrobot_lqr_ctl_init(&s);
  s.u_max = 0; /* "no limit" only when asked for by the flag */
  s.no_limit = 0;
  r_umax_zero = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  s.no_limit = 1;
  r_no_limit = acrobot_lqr_ctl_step(&s, x, (acrobot_real)1e-3, u);
  printf("init %d ok %d nan %d inf %d dt %d umax_nan %d umax_neg %d safe %d gain %d u_nan %g u_umax %g naive %d",
         r_init, r_ok, r_nan, r_inf, r_dt, r_umax_nan, r_umax_neg, r_safe, r_gain, (double)u_nan, (double)u_umax,
         naive_finite(nan_v));
  printf(" umax_zero %d no_limit %d init_no_limit %d\n", r_umax_zero, r_no_limit, init_no_limit);
  return 0;
}
