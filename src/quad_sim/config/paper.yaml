# The study as printed (Table 1): one control step every Ts = 0.1 s.
/**:
  ros__parameters:
    control_period: 0.1
    duration: 200.0
    vehicle: paper
    initial_position: [0.0, 0.0, -1.0]
