from quad_ros2cli import main

raise SystemExit(main())
