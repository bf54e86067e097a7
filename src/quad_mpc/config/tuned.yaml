# 100 Hz attitude loop: exact ZOH model, 0.1 s horizon, weights scaled to the short step
# (with R = 10 and Q = 5 at Ts = 0.01 s the MPC barely moves: see docs/paper.md).
/**:
  ros__parameters:
    ts: 0.01
    horizon: 10
    control_horizon: 5
    q: [100000.0, 100000.0, 100000.0]
    p: [100000.0, 100000.0, 100000.0]
    r: [1.0, 1.0, 1.0]
    q_rate: [300.0, 300.0, 300.0]
    discretization: zoh
