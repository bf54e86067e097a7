# SE(3) loops, for the paper's vehicle at 100 Hz (gains: quad_se3.geometric's defaults).
# Not in the study: --config paper flies them with this file too.
/**/se3_position:
  ros__parameters:
    max_tilt_deg: 35.0
/**/se3_attitude:
  ros__parameters:
    feedforward: true
