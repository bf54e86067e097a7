"""What ``fly`` records, one object whatever the options: the flight table (flight.csv)
always, every topic into flight.mcap with ``--record``, and in lockstep every step kept
one way (quad_bringup.steps.StepKeeper) and acknowledged to the plant (RecordAck).

The keeper is fed by whichever subscriptions deliver the lockstep topics to this process:
the MCAP recorder's (which hand each message to the table too), or the table's own without
``--record``; that one is also who asks for the missing steps again.
"""
from __future__ import annotations

import time

from quad_bringup.recorder import FlightRecorder, GraphRecorder, RecordAck
from quad_core.lockstep import last_allowed_ns

ACK_PERIOD = 0.02        # s (wall) between the recorder's acknowledgements
REPAIR_PERIOD = 0.1      # s (wall) between looks for missing steps


def acknowledge(node, source, period_ns: int) -> RecordAck:
    """The recorder's half of the record window, on ``node``'s timers: acknowledge to the
    plant the steps ``source.keeper`` (quad_bringup.steps.StepKeeper) holds, every
    ACK_PERIOD (the plant runs at most its record_window ahead of that), and ask ``source``
    again for the steps it misses, every REPAIR_PERIOD, while the publishers' replay caches
    still hold them. ``source``: a FlightRecorder or GraphRecorder that subscribes to the
    lockstep topics itself."""
    keeper = source.keeper
    ack = RecordAck(node, keeper.settled_ns, every_ns=period_ns)
    node.create_timer(ACK_PERIOD, ack.update)
    node.create_timer(REPAIR_PERIOD,
                      lambda: keeper.repair(time.monotonic(), source.ask, source.may_ask))
    return ack


class Recording:
    def __init__(self, node, mcap_path, namespace: str, period_ns: int, lockstep: bool,
                 publishers: dict, grids: dict | None = None):
        """``mcap_path``: flight.mcap, or None (``--no-record``: the table alone).
        ``grids``: the framed topics' grids (quad_core.contract.frame_grids)."""
        step_ns = period_ns if lockstep else 0       # real time: no step grid to keep
        self.period_ns = period_ns
        self.table = FlightRecorder(node, subscribe=mcap_path is None, period_ns=step_ns)
        self.mcap = GraphRecorder(node, mcap_path, namespace, taps=self.table.tap,
                                  period_ns=step_ns, publishers=publishers, grids=grids) \
            if mcap_path is not None else None
        source = self.mcap if self.mcap is not None else self.table
        self.keeper = source.keeper
        if self.keeper is not None:
            self.ack = acknowledge(node, source, period_ns)

    def connected(self) -> bool:
        """The table's subscriptions have their publishers."""
        return self.table.connected()

    def lagging(self) -> list:
        """Lockstep topics flight.mcap does not record from their own publisher alone yet
        (quad_bringup.recorder.GraphRecorder.missing)."""
        return self.mcap.missing() if self.mcap is not None else []

    def held_ns(self) -> int:
        """The rows up to here will not change any more: every step kept (lockstep), or
        every topic past it (real time: quad_bringup.flight_table.FlightTable.settled_ns)."""
        return self.keeper.settled_ns() if self.keeper is not None else \
            self.table.settled_ns()

    def hold_plant(self, window_ns: int) -> int | None:
        """Stop acknowledging (lockstep): the plant runs at most its record window
        (``window_ns``) on and then waits. Returns the stamp of the last step it can reach
        (quad_core.lockstep.last_allowed_ns), or None when nothing is acknowledged (real
        time, no record window) or no episode has started."""
        if self.keeper is None or not window_ns or self.keeper.start_ns is None:
            return None
        return last_allowed_ns(self.ack.hold(), self.keeper.start_ns, self.period_ns,
                               window_ns)

    def complete(self, final_ns: int) -> bool:
        """Every lockstep topic holds the last step (and, in lockstep, every one before)."""
        return self.table.complete(final_ns) and (self.keeper is None
                                                  or self.keeper.complete(final_ns))

    @property
    def error(self) -> OSError | None:
        """The disk error that ended flight.mcap, or None (quad_bringup.runfolder)."""
        return self.mcap.error if self.mcap is not None else None

    def flush(self) -> None:
        if self.mcap is not None:
            self.mcap.flush()

    def close(self) -> tuple:
        """(flight.mcap's figures, steps held per recorded lockstep topic); both empty
        without flight.mcap."""
        if self.mcap is None:
            return {}, {}
        return self.mcap.close(), self.mcap.stamp_counts()
