# Excitation grid: the span harmonic of the support, eq. (1), frequency f1 (train speed / span
# length) x amplitude S1, each point run with every controller. The feedforward is the file
# optimized for the reference point (f1 = 1.515 Hz, S1 = 0.0111 m); `optimal_feedforward` with
# `knowledge: plant` would optimize one per operating point instead (slower).
# Run:  scripts/panto sweep <this file> --out excitation   (35 x 3 cases, about 1.5 min)
name: excitation_grid
base: default
model: default
run:
  dt: 0.001
  control_dt: 0.001
  duration: 10.0
controllers:
  - none
  - feedforward
  - pid
grid:
  f1: {linspace: [1.365, 1.665, 7]}       # [Hz], the reference 1.515 +- 10 %
  S1: {scale: [0.6, 0.8, 1.0, 1.2, 1.4]}  # x 0.0111 m
