# Table 1: the GA gains of the study.
/**:
  ros__parameters:
    k1: 13.24
    k2: 12.54
    k3: 14.02
    k4: 13.30
    k5: 16.43
    k6: 15.98
    max_tilt_deg: 35.0
