# Gains found by the GA (./quad tune --episodes 120 --workers 2 --seed 1: per-axis
# steady-state GA, ITAE fitness on 20 s of the helix over the DDS graph; fitness 1.93
# against 181.7 for the paper's gains on the same 100 Hz stack).
/**:
  ros__parameters:
    k1: 15.628
    k2: 3.652
    k3: 7.643
    k4: 4.166
    k5: 9.129
    k6: 3.999
    max_tilt_deg: 35.0
