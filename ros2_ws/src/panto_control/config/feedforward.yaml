# Optimal feedforward problem of the paper (eqs. 73, 89-92) and the adjoint optimizer settings.
# Read by `scripts/panto optimize` (panto_control.ocp.config.load_config). Missing keys keep
# the paper's defaults; unknown keys are errors. Weights act on SI deviations (rad, m, rad/s,
# m/s, N). Multirate default: u at the paper's 50 Hz, the state and the cost on every 5 ms
# integration step (dt chosen by the convergence study in docs/feedforward.md: halving it
# changes the continuous-record std of the optimum by < 1 %). The paper's grid (dt =
# control_dt = 0.02 s, J* = 3821.87) is the preset feedforward_paper.yaml.
# Discrete cost (trapezoid rule, the default; see panto_control/ocp/cost.py), M = N n steps:
#   J = dt sum_{j=0}^{M} w_j [g_z(z_j) + g_F(F_j)] + control_dt sum_{k=0}^{N-1} g_u(u_k)
#       + h(z_M),  w_0 = w_M = 1/2, else 1; u piecewise constant over control_dt.
problem:
  horizon: 10.0       # T [s]
  control_dt: 0.02    # control step: u held over it; the feedforward file's grid [s]
  dt: 0.005           # integration step = control_dt / n, n = 4 (the simulator's step) [s]
  u_initial: 0.0      # initial guess u^0 [N] (constant)
  projection: true    # coordinate-partitioning projection after each RK4 step (the simulator)
cost:
  # state order: theta1, theta2, theta3, x, theta1_dot, theta2_dot, theta3_dot, x_dot
  Q_T: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0]   # terminal weights, eq. (91)
  Q_z: [100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0, 100.0]   # running state weights
  Q_u: 0.01           # control weight
  Q_F: 100.0          # contact-force weight
  z_ref: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]                 # z~, eq. (92)
  u_ref: 0.0          # u~ [N]
  F_ref: -30.0        # F~ [N]
  quadrature: trapezoid  # running-cost quadrature: trapezoid (F_N penalized with weight 1/2),
                         # left (rectangle; leaves F_N unpenalized, the optimum exploits it),
                         # rk4 (RK4 stages)
optimizer:
  variant: PR+        # nonlinear CG: PR+ (Polak-Ribiere+), FR (Fletcher-Reeves), SD (steepest)
  max_iter: 1000
  ftol: 1.0e-9        # stop when (J_{k-1} - J_k) / J_k <= ftol on `patience` iterations
  patience: 3
  gtol: 1.0e-4        # or when |G| <= gtol |G^0| (J within 2e-9 of a tight solve here)
  restart_every: 0    # periodic restart interval (0 = N)
  powell: 0.2         # Powell restart threshold |G_k . G_{k-1}| / |G_k|^2
  line_rtol: 1.0e-3   # Brent tolerance on the step length (relative)
  line_max_eval: 40   # cost evaluations per line search
  precondition: true  # spectral (FFT) preconditioner from the linearized impulse response
