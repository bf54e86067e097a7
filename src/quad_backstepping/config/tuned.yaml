# Gains found by the GA: ./quad tune --episodes 120 --workers 2 --seed 1 (per-axis
# steady-state GA, ITAE on 20 s of the helix over the DDS graph), fitness 1.93 against
# 181.7 for the paper's gains. That run predates two determinism fixes of the recorder
# and the episode clock; the same command now gives (19.25, 3.40, 6.68, 2.00, 4.54, 4.15),
# fitness 1.906 against 246.7, and 1.1 mm max error on the 200 s helix. These are kept:
# 0.13 mm on the 200 s helix, and the disturbance tests are measured with them.
/**:
  ros__parameters:
    k1: 15.628
    k2: 3.652
    k3: 7.643
    k4: 4.166
    k5: 9.129
    k6: 3.999
    max_tilt_deg: 35.0
