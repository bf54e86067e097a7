"""ROS domain claims (quad_bringup.graph.pick_domain_id): an id is never handed to two of
our graphs at once, and a process started in a claimed domain holds the claim until it has
exited, after its launcher let go."""
from __future__ import annotations

import fcntl
import os
import subprocess
import sys

from quad_bringup.graph import domain_claim_fds, pick_domain_id, release_domain_id


def _free(domain: int) -> bool:
    """Could another process claim ``domain`` now (its lock file's flock)?"""
    fd = os.open(f"/tmp/quad_domain_{domain}.lock", os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def test_a_process_in_a_claimed_domain_keeps_it_claimed_until_it_exits():
    domain = pick_domain_id()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain)}
    assert domain_claim_fds(env) and domain_claim_fds({"ROS_DOMAIN_ID": "x"}) == ()
    child = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                             stdin=subprocess.PIPE, env=env, pass_fds=domain_claim_fds(env))
    try:
        release_domain_id(domain)              # the launcher lets go; its node lives on
        assert domain_claim_fds(env) == ()
        assert not _free(domain)
        child.stdin.close()                    # the node exits
        assert child.wait(30) == 0
        assert _free(domain)
    finally:
        if child.poll() is None:
            child.kill()


def test_two_claims_in_one_process_are_two_ids():
    a, b = pick_domain_id(), pick_domain_id()
    try:
        assert a != b and not _free(a) and not _free(b)
    finally:
        release_domain_id(a)
        release_domain_id(b)


def test_a_released_id_can_be_claimed_while_its_first_claimer_lives_on():
    """The lock file no longer names a process that let go of its id: one long-lived
    process (a test session, a campaign) picking and releasing ids never takes them all."""
    domain = pick_domain_id()
    release_domain_id(domain)
    assert _free(domain)
    with open(f"/tmp/quad_domain_{domain}.lock") as f:
        assert f.read() == ""
