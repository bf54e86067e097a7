# Table 1: Ts 0.1 s, Np 6, Nu 5, P = Q = diag(5, 5, 5), R = diag(10, 10, 10), forward Euler.
/**:
  ros__parameters:
    ts: 0.1
    horizon: 6
    control_horizon: 5
    q: [5.0, 5.0, 5.0]
    p: [5.0, 5.0, 5.0]
    r: [10.0, 10.0, 10.0]
    q_rate: [0.0, 0.0, 0.0]
    discretization: euler
