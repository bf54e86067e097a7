import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parent.parent))     # stack_config

if not os.environ.get("AMENT_PREFIX_PATH"):
    pytest.exit("integration tests need the built workspace: run them with ./quad test",
                returncode=2)

from harness import Graph  # noqa: E402


@pytest.fixture
def graph(tmp_path, request):
    g = Graph(tmp_path / "logs")
    yield g
    try:
        failed = request.node.rep_call.failed if hasattr(request.node, "rep_call") else False
        if failed:
            print(g.logs())
    finally:
        g.close()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)
