# Cascaded PID loops, for the paper's vehicle at 100 Hz (gains: quad_pid.pid's defaults).
# Not in the study: --config paper flies them with this file too.
/**/pid_position:
  ros__parameters:
    max_tilt_deg: 35.0
/**/pid_attitude:
  ros__parameters:
    feedforward: true
