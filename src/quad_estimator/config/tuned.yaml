# The state estimator (quad_estimator, ./quad fly --estimator ekf): an error-state Kalman
# filter with the noise of the ICM-42688-P and the PrimeX 13 (docs/estimator.md). The
# launcher gives it the plant's control_period, pose_period and pose_latency.
/**/estimator:
  ros__parameters:
    health_period: 1.0
