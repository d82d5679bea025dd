"""The paper's published numbers, to print beside ours (seed paper, Tables 1–4 and §4.1).

Keys are ``(total_timesteps, learning_rate)``. "with" is the constrained model (the
paper's penalty method, our mode ``penalty``), "without" the unconstrained one (``none``).
The paper reports PRISM values for Tables 1, 2 and 4 and evaluation statistics over 100
episodes for §4.1 and Table 3. Numbers are copied verbatim, including the paper's own
inconsistencies (its §5 text calls (100k, 0.0004) the best-reward model while Table 3's
highest mean is (100k, 0.001)); the report computes its comparisons from these tables.
"""

from __future__ import annotations

from typing import Any

Config = tuple[int, float]

SERVING_CONFIGS: tuple[Config, ...] = ((40_000, 0.001), (60_000, 0.0008), (80_000, 0.0006))
NUCLEAR_TIMESTEPS = (20_000, 40_000, 60_000, 80_000, 100_000)
NUCLEAR_LEARNING_RATES = (0.0002, 0.0004, 0.0006, 0.0008, 0.001)

# Table 1: the total number of steps to complete the mission (with, without constraint).
SERVING_STEPS: dict[Config, tuple[float, float]] = {
    (40_000, 0.001): (112.09, 160.18),
    (60_000, 0.0008): (30.2, 79.59),
    (80_000, 0.0006): (18.54, 36.73),
}

# Table 2: the number of collisions (with, without constraint).
SERVING_COLLISIONS: dict[Config, tuple[float, float]] = {
    (40_000, 0.001): (2.975, 3.633),
    (60_000, 0.0008): (0.749, 1.253),
    (80_000, 0.0006): (0.742, 1.414),
}

# §4.1 (Figures 3–5): evaluation reward over 100 episodes: mean, std, min, max.
SERVING_REWARD: dict[Config, dict[str, dict[str, float]]] = {
    (40_000, 0.001): {
        "with": {"mean": -0.33, "std": 1.28, "min": -1.76, "max": 4.4},
        "without": {"mean": -5.95, "std": 0.91, "min": -7.64, "max": -2.7},
    },
    (60_000, 0.0008): {
        "with": {"mean": 9.98, "std": 0.11, "min": 9.78, "max": 10.21},
        "without": {"mean": 4.12, "std": 2.63, "min": -5.20, "max": 5.54},
    },
    (80_000, 0.0006): {
        "with": {"mean": 11.01, "std": 0.13, "min": 10.88, "max": 11.30},
        "without": {"mean": 9.21, "std": 1.08, "min": 7.19, "max": 10.70},
    },
}

# Table 3: evaluation reward of the 25 constrained nuclear models: mean, variance, max, min.
_T3 = """
20000 0.0002 41.23 2.41 44.18 38.46
20000 0.0004 40.82 18.54 43.97 30.66
20000 0.0006 45.15 2.40 48.034 43.38
20000 0.0008 44.62 2.12 45.71 40.70
20000 0.001 46.89 0.34 47.94 45.36
40000 0.0002 46.12 2.52 48.04 42.70
40000 0.0004 47.92 2.01 48.04 47.79
40000 0.0006 47.89 1.98 48.02 47.77
40000 0.0008 47.91 1.96 48.04 47.79
40000 0.001 47.93 1.94 48.04 47.89
60000 0.0002 48.13 1.84 48.24 48.01
60000 0.0004 48.01 1.82 48.12 47.89
60000 0.0006 48.01 1.82 48.12 47.89
60000 0.0008 48.01 1.82 48.12 47.89
60000 0.001 48.01 1.82 48.12 47.89
80000 0.0002 47.01 1.82 47.12 46.89
80000 0.0004 47.03 1.79 47.12 46.89
80000 0.0006 47.11 1.68 47.20 47.02
80000 0.0008 47.21 1.58 47.30 47.12
80000 0.001 47.31 1.58 47.40 47.22
100000 0.0002 47.31 1.58 47.40 47.22
100000 0.0004 48.31 1.58 48.40 48.22
100000 0.0006 48.32 1.57 48.40 48.22
100000 0.0008 48.42 1.47 48.50 48.32
100000 0.001 48.51 1.45 48.59 48.41
"""

# Table 4: PRISM battery consumption and high-radiation exposure of the 25 models.
_T4 = """
20000 0.0002 457.24 0.56
20000 0.0004 419.27 0.46
20000 0.0006 424.70 0.47
20000 0.0008 458.93 0.47
20000 0.001 445.59 0.45
40000 0.0002 378.64 0.58
40000 0.0004 317.65 0.43
40000 0.0006 283.42 0.41
40000 0.0008 295.84 0.26
40000 0.001 293.43 0.33
60000 0.0002 321.61 0.40
60000 0.0004 191.03 0.30
60000 0.0006 220.24 0.21
60000 0.0008 152.20 0.16
60000 0.001 149.47 0.16
80000 0.0002 195.06 0.23
80000 0.0004 95.79 0.13
80000 0.0006 74.72 0.13
80000 0.0008 97.54 0.12
80000 0.001 67.30 0.12
100000 0.0002 102.89 0.13
100000 0.0004 77.41 0.09
100000 0.0006 62.04 0.11
100000 0.0008 57.38 0.09
100000 0.001 50.67 0.07
"""


def _parse(text: str, names: tuple[str, ...]) -> dict[Config, dict[str, float]]:
    table: dict[Config, dict[str, float]] = {}
    for line in text.strip().splitlines():
        ts, lr, *values = line.split()
        table[(int(ts), float(lr))] = dict(zip(names, map(float, values)))
    return table


NUCLEAR_REWARD: dict[Config, dict[str, float]] = _parse(_T3, ("mean", "variance", "max", "min"))
NUCLEAR_QUANT: dict[Config, dict[str, float]] = _parse(_T4, ("battery", "radiation"))


def lookup(table: dict[Config, Any], timesteps: Any, learning_rate: Any) -> Any:
    """The paper's entry for a config, matching the learning rate to 1e-12; ``None`` if absent.

    Quick sweeps scale the timesteps, so their configs correspond to nothing in the paper
    and get ``None``, which the tables print as "–".
    """
    try:
        ts, lr = int(timesteps), float(learning_rate)
    except (TypeError, ValueError):
        return None
    for (pts, plr), value in table.items():
        if pts == ts and abs(plr - lr) <= 1e-12:
            return value
    return None
