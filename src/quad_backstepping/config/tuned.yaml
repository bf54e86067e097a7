# Gains found by the GA (./quad tune: per-axis steady-state GA, ITAE on 20 s of the helix
# over the DDS graph). On the 200 s helix: 0.13 mm max error after 5 s; the disturbance
# figures of docs/disturbances.md are measured with them.
/**:
  ros__parameters:
    k1: 15.628
    k2: 3.652
    k3: 7.643
    k4: 4.166
    k5: 9.129
    k6: 3.999
    max_tilt_deg: 35.0
