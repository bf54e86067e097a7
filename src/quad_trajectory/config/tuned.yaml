# paper_helix (reconstruction, docs/model.md §10): x = 2 cos(2 pi t/20), y = 2 sin(2 pi t/20),
# z = 2 + 0.05 t, yaw 0; starts at (2, 0, 2).
/**:
  ros__parameters:
    trajectory: paper_helix
    radius: 2.0
    period: 20.0
    climb_rate: 0.05
    z0: 2.0
    yaw: 0.0
