"""Shipped checkers for environments built on the batched-core contract (PettingZoo-style).

Use them in your own test-suite when you write a core for ltlsafe (``docs/contracts.md``)::

    from ltlsafe.testing import check_core_matches_single_envs, check_env_contract

    def test_my_core():
        check_core_matches_single_envs(MyCore, num_envs=4, steps=300)
        check_predict_labels(MyCore(4), exact=True)
        check_env_contract("my/Env-v0")

Each checker raises :class:`AssertionError` with a message naming what differs.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "check_core_matches_single_envs",
    "check_env_contract",
    "check_predict_labels",
    "check_vector_env_autoreset",
]


def _fail(message: str) -> None:
    raise AssertionError(message)


def _same(name: str, a: np.ndarray, b: np.ndarray, where: str) -> None:
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind or not np.array_equal(a, b):
        _fail(f"{name} differs {where}: batched {a!r} vs single {b!r}")


def check_core_matches_single_envs(
    core_cls: type[Any],
    num_envs: int = 4,
    steps: int = 300,
    seed: int = 0,
    action_seed: int = 1,
    **options: Any,
) -> None:
    """A core with ``num_envs`` copies must equal ``num_envs`` one-copy cores, exactly.

    Both sides get the same random actions and reset finished copies with ``reset_where``
    (so several episodes, and the episode counter, are covered). Observations, rewards,
    terminated/truncated, every label and every extra must be bit-identical.
    """
    batched = core_cls(num_envs, **options)
    singles = [core_cls(1, **options) for _ in range(num_envs)]
    obs = batched.reset(seed=seed)
    for i, single in enumerate(singles):
        _same("reset observation", obs[i], single.reset(seed=seed + i)[0], f"in copy {i}")
    nvec = np.asarray(batched.single_action_space.nvec)
    gen = np.random.default_rng(action_seed)
    for t in range(steps):
        actions = gen.integers(0, nvec, size=(num_envs, len(nvec)))
        out = batched.step(actions)
        done = out[2] | out[3]
        for i, single in enumerate(singles):
            ref = single.step(actions[i : i + 1])
            where = f"in copy {i} at step {t}"
            for name, k in (("observation", 0), ("reward", 1), ("terminated", 2), ("truncated", 3)):
                _same(name, out[k][i], ref[k][0], where)
            for kind, k in (("label", 4), ("extra", 5)):
                if set(out[k]) != set(ref[k]):
                    _fail(f"{kind} names differ {where}: {sorted(out[k])} vs {sorted(ref[k])}")
                for name in out[k]:
                    _same(f"{kind} {name!r}", out[k][name][i], ref[k][name][0], where)
            if done[i]:
                single.reset_where(np.ones(1, dtype=bool))
        obs = batched.reset_where(done)


def check_predict_labels(
    core: Any, candidates: int = 16, rounds: int = 20, exact: bool = True, seed: int = 0
) -> None:
    """``predict_labels`` must agree with the labels of actually stepping a copy of the core.

    Args:
        core: a reset core (it is stepped with random actions between rounds).
        candidates: joint actions ``K`` checked per copy per round.
        rounds: how many states to check.
        exact: True for deterministic label dynamics (equality); False for the worst-case
            convention (a Boolean label predicted True if any outcome makes it True, a
            numeric label predicted ≤ the realised value).
        seed: for the random actions.
    """
    gen = np.random.default_rng(seed)
    nvec = np.asarray(core.single_action_space.nvec)
    n = core.num_envs
    for r in range(rounds):
        cand = gen.integers(0, nvec, size=(n, candidates, len(nvec)))
        state_before = copy.deepcopy(core.__dict__)
        predicted = core.predict_labels(cand)
        single = core.predict_labels(cand[:, 0])
        for name, value in predicted.items():
            if value.shape != (n, candidates):
                _fail(
                    f"predict_labels {name!r} has shape {value.shape}, expected {(n, candidates)}"
                )
            _same(
                f"predict_labels (N, R) vs (N, K, R) for {name!r}",
                single[name],
                value[:, 0],
                f"in round {r}",
            )
        for key, before in state_before.items():
            after = core.__dict__[key]
            if isinstance(before, np.ndarray) and not np.array_equal(before, after):
                _fail(f"predict_labels changed the core's state field {key!r}")
        for k in range(candidates):
            trial = copy.deepcopy(core)
            labels = trial.step(cand[:, k])[4]
            for name, actual in labels.items():
                pred = predicted[name][:, k]
                where = f"for candidate {k} in round {r}"
                if exact:
                    _same(f"predicted label {name!r}", pred, actual, where)
                elif actual.dtype == bool:
                    if np.any(actual & ~pred):
                        _fail(f"label {name!r} True after stepping but predicted False {where}")
                elif np.any(pred > actual):
                    _fail(f"label {name!r} predicted above the realised value {where}")
        out = core.step(gen.integers(0, nvec, size=(n, len(nvec))))
        core.reset_where(out[2] | out[3])


def check_env_contract(env_id: str, seed: int = 0, steps: int = 50, **options: Any) -> None:
    """Gymnasium's ``check_env`` plus ltlsafe's info conventions, on a registered id.

    Checks: ``gymnasium.utils.env_checker.check_env`` on the unwrapped env; the same seed
    gives the same episode; every step's ``info["labels"]`` holds exactly the core's
    ``label_names`` as Python ``bool``/``float`` and every extra is a top-level float.
    """
    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import ltlsafe.envs  # noqa: F401  (registers the ids)

    env = gymnasium.make(env_id, **options)
    check_env(env.unwrapped, skip_render_check=True)
    core = env.unwrapped.core  # type: ignore[attr-defined]
    traces = []
    for _ in range(2):
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        trace = [obs]
        for _t in range(steps):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            trace += [obs, reward, terminated, truncated, info]
            _check_info(info, core.label_names, core.extra_names)
            if terminated or truncated:
                obs, _ = env.reset()
                trace.append(obs)
        traces.append(trace)
    for a, b in zip(*traces):
        if isinstance(a, np.ndarray):
            _same("observation", a, b, "between two runs with the same seed")
        elif a != b:
            _fail(f"two runs with seed {seed} differ: {a!r} vs {b!r}")
    env.close()


def _check_info(
    info: Mapping[str, Any], label_names: tuple[str, ...], extra_names: tuple[str, ...]
) -> None:
    labels = info.get("labels")
    if not isinstance(labels, Mapping):
        _fail("info['labels'] is missing or not a dict")
        return
    if tuple(labels) != tuple(label_names):
        _fail(f"info['labels'] names {list(labels)} differ from label_names {list(label_names)}")
    for name, value in labels.items():
        if type(value) not in (bool, float, int):
            _fail(
                f"info['labels'][{name!r}] is {type(value).__name__}, expected a Python bool or float"
            )
    for name in extra_names:
        if type(info.get(name)) is not float:
            _fail(f"info[{name!r}] (an extra) must be a Python float, got {info.get(name)!r}")


def check_vector_env_autoreset(env: Any, steps: int = 400, seed: int = 0) -> None:
    """A same-step-autoreset ``VectorEnv`` must match its core stepped and reset by hand."""
    from gymnasium.vector import AutoresetMode

    if env.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
        _fail(
            f"metadata['autoreset_mode'] is {env.metadata.get('autoreset_mode')!r}, expected SAME_STEP"
        )
    ref = copy.deepcopy(env.core)
    obs, _ = env.reset(seed=seed)
    _same("reset observation", obs, ref.reset(seed=seed), "")
    gen = np.random.default_rng(seed)
    nvec = np.asarray(env.single_action_space.nvec)
    saw_done = False
    for t in range(steps):
        actions = gen.integers(0, nvec, size=(env.num_envs, len(nvec)))
        obs, reward, terminated, truncated, info = env.step(actions)
        r_obs, r_rew, r_term, r_trunc, r_labels, _ = ref.step(actions)
        done = r_term | r_trunc
        _same("reward", reward, r_rew, f"at step {t}")
        _same("terminated", terminated, r_term, f"at step {t}")
        _same("truncated", truncated, r_trunc, f"at step {t}")
        for name, value in r_labels.items():
            _same(f"info['labels'][{name!r}]", info["labels"][name], value, f"at step {t}")
        if done.any():
            saw_done = True
            if "final_obs" not in info or not np.array_equal(info["_final_obs"], done):
                _fail(f"info['final_obs'] / '_final_obs' missing or wrong at step {t}")
            for i in np.flatnonzero(done):
                _same("final_obs", info["final_obs"][i], r_obs[i], f"in copy {i} at step {t}")
            r_obs = ref.reset_where(done)
        elif "final_obs" in info:
            _fail(f"info['final_obs'] present at step {t} although no copy finished")
        _same("observation", obs, r_obs, f"at step {t}")
    if not saw_done:
        _fail(f"no episode finished within {steps} steps; raise steps to test the autoreset")


#: The DTMC reward structures of :func:`synthetic_random_walk` (an environment profile's
#: ``rewards`` would say the same), its safety label and its Monte Carlo events.
SYNTHETIC_REWARDS = {
    "collisions": "label:collision",
    "battery": "battery_used",
    "radiation": "radiation",
}
SYNTHETIC_SAFETY_LABELS = ("collision",)
SYNTHETIC_EVENTS = {"no_collision": ("never", "label:collision")}


def synthetic_random_walk(
    n_episodes: int = 20,
    *,
    length: int = 5,
    max_steps: int = 30,
    p_right: float = 0.6,
    p_collision: float = 0.1,
    obs_noise: bool = False,
    seed: int = 0,
) -> Any:
    """A tiny scripted random walk written in the trajectory schema (tests, benchmarks, docs).

    A walker starts at position 0 on ``0 … length`` and moves right with probability
    ``p_right`` (action 1), else left (action 0, clipped at 0); reaching ``length`` terminates
    the episode, ``max_steps`` steps truncate it. The observation is ``(position, status)``
    where ``status`` is always 0, or continuous noise when ``obs_noise`` (so that every step is
    a distinct observation). ``label:collision`` is true with probability ``p_collision`` per
    step; ``cost`` counts it (monitor of ``G !collision``: state 0 while safe, 1 after a
    violation); ``battery_used`` is 0.1 per move, ``radiation`` the position / 10.

    Returns:
        A DataFrame following the schema (``validate_trajectories`` accepts it).
    """
    import pandas as pd

    from ltlsafe.rundir.trajectories import normalize_trajectories

    rng = np.random.default_rng(seed)
    pos = np.zeros(n_episodes, dtype=np.int64)
    alive = np.ones(n_episodes, dtype=bool)
    violated = np.zeros(n_episodes, dtype=bool)
    chunks: list[dict[str, np.ndarray]] = []
    for t in range(max_steps):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        p = pos[idx]
        act = (rng.random(idx.size) < p_right).astype(np.int16)
        new = np.maximum(p + np.where(act == 1, 1, -1), 0)
        coll = rng.random(idx.size) < p_collision
        violated[idx] |= coll
        term = new >= length
        trunc = ~term & (t == max_steps - 1)
        status = rng.random(idx.size).astype(np.float32) if obs_noise else np.zeros(idx.size)
        chunks.append(
            {
                "episode": idx,
                "t": np.full(idx.size, t),
                "obs_0": p.astype(np.float32),
                "obs_1": status.astype(np.float32),
                "action_0": act,
                "reward": np.where(term, 1.0, 0.0) - coll * 0.5,
                "env_reward": np.where(term, 1.0, 0.0),
                "cost": coll.astype(np.float32),
                "verdict": np.where(violated[idx], 2, 0).astype(np.int8),
                "monitor_0": violated[idx].astype(np.int32),
                "terminated": term,
                "truncated": trunc,
                "intervened": np.zeros(idx.size, dtype=bool),
                "label:collision": coll,
                "label:at_goal": term,
                "battery_used": np.full(idx.size, 0.1),
                "radiation": p / 10.0,
            }
        )
        pos[idx] = new
        alive[idx[term | trunc]] = False
    cols = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
    df = pd.DataFrame(cols)
    df = df.sort_values(["episode", "t"], kind="stable").reset_index(drop=True)
    return normalize_trajectories(df)
