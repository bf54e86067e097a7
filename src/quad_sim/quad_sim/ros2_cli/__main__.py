from quad_sim.ros2_cli import main

raise SystemExit(main())
