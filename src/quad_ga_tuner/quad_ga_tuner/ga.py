"""Steady-state genetic algorithm (section 3.4 of the study), ROS-free.

A population of real-valued genomes within positive bounds. Each step two parents are
chosen by binary tournament, crossed (BLX-alpha blend) and mutated (Gaussian, scaled to
the bounds' width), giving two offspring; every offspring is scored and re-enters the
population by replacing the current worst member if it is better, so parents and children
live on together and compete ("fixed-state" GA of the paper). Offspring are produced in
batches so they can be scored in parallel; the order of scoring never changes the result.

Everything random comes from one numpy Generator seeded by ``seed``: same seed and same
fitness function give bit-identical results.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np


@dataclass
class GaConfig:
    population: int = 12
    crossover_alpha: float = 0.3       # BLX-alpha: children range alpha beyond the parents
    mutation_rate: float = 0.3         # probability per gene
    mutation_scale: float = 0.1        # std-dev as a fraction of the bounds' width
    seed: int = 1

    def validate(self) -> None:
        if not (isinstance(self.population, int) and self.population >= 4):
            raise ValueError(f"population must be an integer >= 4, got {self.population!r}")
        for n in ("crossover_alpha", "mutation_rate", "mutation_scale"):
            v = getattr(self, n)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{n} must be >= 0, got {v}")
        if self.mutation_rate > 1.0:
            raise ValueError("mutation_rate is a probability: at most 1")


@dataclass
class Individual:
    genes: np.ndarray
    fitness: float = math.inf
    info: dict = field(default_factory=dict)


class SteadyStateGA:
    """Minimise a fitness over genomes in [low, high] (low > 0 for gains)."""

    def __init__(self, low, high, config: GaConfig | None = None):
        self.low = np.asarray(low, dtype=float)
        self.high = np.asarray(high, dtype=float)
        if self.low.shape != self.high.shape or np.any(self.low >= self.high):
            raise ValueError("bounds must be arrays of one shape with low < high")
        self.cfg = config or GaConfig()
        self.cfg.validate()
        self.rng = np.random.default_rng(self.cfg.seed)
        self.population: list = []
        self.evaluations = 0

    # -- operators -----------------------------------------------------------------------
    def clip(self, g: np.ndarray) -> np.ndarray:
        return np.clip(g, self.low, self.high)

    def random_genome(self) -> np.ndarray:
        return self.low + self.rng.random(self.low.size) * (self.high - self.low)

    def select(self) -> Individual:
        """Binary tournament: the better of two members drawn at random."""
        i, j = self.rng.integers(len(self.population), size=2)
        a, b = self.population[i], self.population[j]
        return a if a.fitness <= b.fitness else b

    def crossover(self, a: np.ndarray, b: np.ndarray) -> tuple:
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        span = hi - lo
        alpha = self.cfg.crossover_alpha
        u1 = self.rng.random(a.size)
        u2 = self.rng.random(a.size)
        c1 = lo - alpha * span + u1 * (1 + 2 * alpha) * span
        c2 = lo - alpha * span + u2 * (1 + 2 * alpha) * span
        return self.clip(c1), self.clip(c2)

    def mutate(self, g: np.ndarray) -> np.ndarray:
        mask = self.rng.random(g.size) < self.cfg.mutation_rate
        noise = self.rng.normal(0.0, self.cfg.mutation_scale, g.size) * (self.high - self.low)
        return self.clip(g + mask * noise)

    # -- the loop --------------------------------------------------------------------------
    def initial(self, seeds=()) -> list:
        """Genomes of the initial population: ``seeds`` first, then random ones."""
        genomes = [self.clip(np.asarray(s, dtype=float)) for s in seeds]
        while len(genomes) < self.cfg.population:
            genomes.append(self.random_genome())
        return genomes[: self.cfg.population]

    def offspring(self, n: int) -> list:
        """n new genomes from the current population (pairs of children)."""
        out = []
        while len(out) < n:
            pa, pb = self.select(), self.select()
            c1, c2 = self.crossover(pa.genes, pb.genes)
            out += [self.mutate(c1), self.mutate(c2)]
        return out[:n]

    def insert(self, genes, fitness: float, info: dict | None = None) -> bool:
        """Add a scored genome: fills the population first, then replaces the worst member
        if it is better. NaN counts as infinitely bad. Returns whether it entered."""
        f = float(fitness) if math.isfinite(fitness) else math.inf
        ind = Individual(np.asarray(genes, dtype=float).copy(), f, info or {})
        self.evaluations += 1
        if len(self.population) < self.cfg.population:
            self.population.append(ind)
            return True
        worst = max(range(len(self.population)), key=lambda i: self.population[i].fitness)
        if f < self.population[worst].fitness:
            self.population[worst] = ind
            return True
        return False

    def best(self) -> Individual:
        return min(self.population, key=lambda i: i.fitness)

    def median_fitness(self) -> float:
        return float(np.median([i.fitness for i in self.population]))


def minimise(fitness, low, high, evaluations: int, config: GaConfig | None = None,
             batch: int = 2, seeds=()) -> SteadyStateGA:
    """Run the GA on a plain function ``fitness(genes) -> float`` (for tests and studies)."""
    ga = SteadyStateGA(low, high, config)
    for g in ga.initial(seeds):
        ga.insert(g, fitness(g))
    while ga.evaluations < evaluations:
        for g in ga.offspring(min(batch, evaluations - ga.evaluations)):
            ga.insert(g, fitness(g))
    return ga
