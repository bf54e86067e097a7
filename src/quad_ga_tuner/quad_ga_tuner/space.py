"""What a GA gene vector means: the tunable gains (``tuning``) of the loops being tuned,
each a declared parameter of a loop node, and how a vector becomes parameter values.

A loop's registration (quad_core.contract.Loop) declares ``tuning``: quad_core.params.Gain
entries, each a double parameter, or elements of a double-array parameter set to one value
(the rest of the array keeps the value the graph's config gives it), with the range the GA
searches. The loops' configs are read as preflight reads them (quad_bringup.preflight).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quad_core.contract import ATTITUDE_LOOP, DEFAULT_LOOPS, POSITION_LOOP, loop, loop_of_node

TUNED = {"position": (POSITION_LOOP,), "attitude": (ATTITUDE_LOOP,),
         "both": (POSITION_LOOP, ATTITUDE_LOOP)}


@dataclass
class GeneSpace:
    genes: list                      # [(node name, Gain)], in vector order
    base: dict = field(default_factory=dict)    # node -> its values before tuning
    config: str | None = None        # the graph's config (base's)

    @classmethod
    def of(cls, position: str = DEFAULT_LOOPS[POSITION_LOOP],
           attitude: str = DEFAULT_LOOPS[ATTITUDE_LOOP],
           tune: str = "position", config: str | None = "tuned") -> "GeneSpace":
        """The gains of the loop(s) ``tune`` names (position, attitude or both) of the pair
        (position, attitude); ``base``: the values ``config`` gives their nodes."""
        if tune not in TUNED:
            raise ValueError(f"tune must be position, attitude or both, got {tune!r}")
        names = {POSITION_LOOP: position, ATTITUDE_LOOP: attitude}
        genes, base = [], {}
        for role in TUNED[tune]:
            lp = loop(role, names[role])
            for g in lp.tuning:
                genes.append((lp.node, g))
            if config is not None:
                from quad_bringup.preflight import merged_values
                base[lp.node] = merged_values(lp.node, config)
        return cls(genes, base, config)

    def __len__(self) -> int:
        return len(self.genes)

    def names(self) -> list:
        return [f"{node}.{g.name}" for node, g in self.genes]

    def bounds(self) -> tuple:
        return ([g.low for _, g in self.genes], [g.high for _, g in self.genes])

    def axes(self) -> dict | None:
        """axis -> gene indices, when every gene acts on one axis (the study's per-axis
        GAs), else None."""
        out: dict = {}
        for i, (_, g) in enumerate(self.genes):
            if not g.axis:
                return None
            out.setdefault(g.axis, []).append(i)
        return out

    def values(self, vector) -> dict:
        """node -> {parameter: value} that ``vector`` stands for."""
        out: dict = {}
        for (node, g), v in zip(self.genes, vector, strict=True):
            params = out.setdefault(node, {})
            if not g.index:
                params[g.param] = float(v)
                continue
            arr = list(params.get(g.param, self.base.get(node, {}).get(g.param, ())))
            if not arr or max(g.index) >= len(arr):
                raise ValueError(f"{node}.{g.param}: no base array for elements {g.index}")
            for i in g.index:
                arr[i] = float(v)
            params[g.param] = arr
        return out

    def baseline(self) -> np.ndarray:
        """The vector the GA scores first: each loop's gains in its ``baseline`` config
        (quad_core.contract.Loop.baseline: the study's Table 1 for the backstepping loop), else in
        the graph's config."""
        from quad_bringup.preflight import merged_values
        values = {node: merged_values(node, loop_of_node(node).baseline or self.config)
                  for node in {n for n, _ in self.genes}}
        out = []
        for node, g in self.genes:
            v = values[node][g.param]
            out.append(float(v[g.index[0]] if g.index else v))
        return np.array(out)

    def write(self, path: Path, vector, what: str = "gains") -> None:
        """A params file with one entry per node (``./quad fly --gains``)."""
        lines = [f"# {what} found by quad_ga_tuner; load with",
                 "#   --ros-args --params-file THIS_FILE   or   ./quad fly --gains THIS_FILE"]
        for node, params in self.values(vector).items():
            lines += [f"/**/{node}:", "  ros__parameters:"]
            for k, v in params.items():
                lines.append(f"    {k}: {v!r}")
        Path(path).write_text("\n".join(lines) + "\n")
