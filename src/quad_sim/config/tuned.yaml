# Default flight: the paper's vehicle and experiment, control at 100 Hz.
/**:
  ros__parameters:
    control_period: 0.01
    duration: 200.0
    vehicle: paper
    initial_position: [0.0, 0.0, -1.0]
