# Gains for the 100 Hz stack (replaced by the GA's result, see README "Tuning").
/**:
  ros__parameters:
    k1: 5.0
    k2: 5.0
    k3: 5.0
    k4: 5.0
    k5: 5.0
    k6: 5.0
    # The vehicle may tilt 35 deg; commanding at most 33 leaves room for the attitude
    # loop's overshoot in the aggressive start (measured 0.9 deg).
    max_tilt_deg: 33.0
