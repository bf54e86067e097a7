"""The ``tuner`` executable: the environment checked before rclpy is imported (rcl exits
at import on some environments, e.g. an RMW_IMPLEMENTATION that is not installed), then
the node (quad_ga_tuner.tuner_node)."""
from __future__ import annotations

import sys


def main(argv=None) -> int:
    from quad_ga_tuner import options as opt
    try:
        opt.environment()
    except opt.OptionError as e:
        print(f"tuner: {e}", file=sys.stderr)
        return 2
    from quad_ga_tuner.tuner_node import main as node_main
    return node_main(argv)


def entry() -> None:
    """tuner's process entry (its console script): the process ends on the tuning's
    verdict once its run folder is written (:func:`quad_core.process.exit_process`), not
    on what the teardown of the engine's local cluster or of rclpy does after it."""
    from quad_core.process import exit_process
    exit_process(main())


if __name__ == "__main__":
    entry()
