"""The steady-state GA and the tuner's bookkeeping, on analytic functions (no ROS)."""
import math

import numpy as np
import pytest

from quad_ga_tuner.fitness import FitnessSpec, score
from quad_ga_tuner.ga import GaConfig, SteadyStateGA, minimise
from quad_ga_tuner.tuner_node import DEFAULTS, Tuner, options, validate
from quad_bringup.metrics import COLUMNS, IDX

TARGET = np.array([3.0, 7.5, 1.2, 5.0])


def sphere(g):
    return float(np.sum((np.asarray(g) - TARGET) ** 2))


def test_converges_on_a_shifted_sphere():
    ga = minimise(sphere, [0.1] * 4, [10.0] * 4, evaluations=1500,
                  config=GaConfig(population=16, seed=3))
    assert ga.best().fitness < 1e-2
    assert np.allclose(ga.best().genes, TARGET, atol=0.1)


def test_same_seed_same_result_bit_for_bit():
    a = minimise(sphere, [0.1] * 4, [10.0] * 4, 300, GaConfig(seed=11))
    b = minimise(sphere, [0.1] * 4, [10.0] * 4, 300, GaConfig(seed=11))
    c = minimise(sphere, [0.1] * 4, [10.0] * 4, 300, GaConfig(seed=12))
    assert a.best().genes.tobytes() == b.best().genes.tobytes()
    assert a.best().genes.tobytes() != c.best().genes.tobytes()


def test_operators_keep_every_gene_within_positive_bounds():
    low, high = np.array([0.5, 0.5, 2.0]), np.array([30.0, 1.0, 2.5])
    ga = SteadyStateGA(low, high, GaConfig(mutation_rate=1.0, mutation_scale=5.0,
                                           crossover_alpha=2.0, seed=5))
    for g in ga.initial():
        assert np.all(g >= low) and np.all(g <= high)
        ga.insert(g, float(np.sum(g)))
    for _ in range(200):
        for g in ga.offspring(4):
            assert np.all(g >= low) and np.all(g <= high) and np.all(g > 0)
            ga.insert(g, float(np.sum(g)))


def test_offspring_compete_with_survivors():
    ga = SteadyStateGA([0.0], [1.0], GaConfig(population=4, seed=0))
    for f in (4.0, 3.0, 2.0, 1.0):
        ga.insert([f / 10], f)
    assert not ga.insert([0.9], 5.0)          # worse than everyone: rejected
    assert ga.insert([0.05], 0.5)             # better: replaces the worst (4.0)
    assert sorted(i.fitness for i in ga.population) == [0.5, 1.0, 2.0, 3.0]
    assert ga.insert([0.3], math.nan) is False  # NaN is infinitely bad


def test_bad_configs_are_refused():
    with pytest.raises(ValueError):
        SteadyStateGA([1.0], [1.0])
    with pytest.raises(ValueError):
        GaConfig(population=2).validate()
    with pytest.raises(ValueError):
        GaConfig(mutation_rate=1.5).validate()


def per_axis_result(g):
    """An analytic 'episode': each axis' fitness depends on its own two gains."""
    opt = {"z": (6.0, 4.0), "x": (3.0, 9.0), "y": (12.0, 2.0)}
    idx = {"z": (0, 1), "x": (2, 3), "y": (4, 5)}
    r = {ax: (g[i] - opt[ax][0]) ** 2 + (g[j] - opt[ax][1]) ** 2 for ax, (i, j) in idx.items()}
    r["total"] = sum(r.values())
    return r


@pytest.mark.parametrize("mode, budget", [("per_axis", 900), ("joint", 3000)])
def test_tuner_finds_the_optimum_of_an_analytic_episode(mode, budget):
    # Per axis, as the study does, needs far fewer episodes than one GA over all six.
    o = dict(DEFAULTS)
    o.update(mode=mode, population=12, seed=4)
    t = Tuner(o)
    n = 0
    while n < budget:
        for g in t.next_batch(2):
            t.tell(g, per_axis_result(g))
            n += 1
    gains, fitness = t.best()
    assert fitness < 0.05, (mode, gains, fitness)
    assert np.allclose(gains, [6, 4, 3, 9, 12, 2], atol=0.25)


def test_tuner_options_are_the_parameters_on_the_ros_command_line():
    assert options(["--episodes", "7", "--episode-duration", "1.5"]) == [
        "--ros-args", "-p", "episodes:=7", "-p", "episode_duration:=1.5"]
    assert options(["--ros-args", "-p", "workers:=3"]) == ["--ros-args", "-p", "workers:=3"]
    for bad in (["--ros-args", "-p", "nonsense:=1"], ["--episodes", "many"], ["--frob"]):
        with pytest.raises(SystemExit) as e:
            options(bad)
        assert e.value.code == 2


@pytest.mark.parametrize("change, why", [
    ({"mode": "both"}, "mode must be per_axis or joint"),
    ({"gain_low": 5.0, "gain_high": 1.0}, "0 < gain_low < gain_high"),
    ({"workers": 0}, "at least one worker"),
    ({"workers": 0, "attach": "7,x"}, "'x' is not a ROS_DOMAIN_ID"),
])
def test_tuner_settings_are_refused_with_the_reason(change, why):
    with pytest.raises(ValueError, match=why):
        validate({**DEFAULTS, **change})
    validate(DEFAULTS)


def table(t, err, tilt_rad=0.0):
    d = np.zeros((len(t), len(COLUMNS)))
    d[:, IDX["t"]] = t
    d[:, IDX["x_ref"]] = err
    d[:, IDX["pitch"]] = tilt_rad
    return d


def test_fitness_is_itae_plus_named_penalties():
    t = np.linspace(0.0, 10.0, 1001)
    s = score(table(t, 0.1), "finished", 10.0)
    # sum t * 0.1 * dt ~ 0.1 * t^2/2 = 5
    assert s["x"] == pytest.approx(5.0, rel=2e-3) and s["y"] == 0.0 and s["z"] == 0.0
    assert s["status"] == "finished" and s["total"] == pytest.approx(s["x"])
    tilted = score(table(t, 0.1, math.radians(37.0)), "finished", 10.0)
    assert tilted["penalty"] == pytest.approx(20.0)          # 10 per degree over 35
    half = score(table(t[:501], 0.1), "tumbled", 10.0)
    assert half["status"] == "tumbled"
    assert half["penalty"] == pytest.approx(1000.0 * 1.5, rel=1e-3)
    far = score(table(t, 6.0), "finished", 10.0, spec=FitnessSpec(error_bound=5.0))
    assert far["status"] == "error_bound" and far["total"] > 3000.0
    assert score(table(t[:1], 0.0), "finished", 10.0)["status"] == "no_data"
