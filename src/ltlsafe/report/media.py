"""The report's environment media: ``environment.png`` and ``episode.gif``.

The picture is the environment as its runs saw it (a Gymnasium one wrapped and flattened as
the generic core builds it), drawn by its own ``rgb_array`` renderer; the GIF is one episode
of the selected model, or of a seeded random policy when there is no model to show.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ltlsafe.report.figure_types import Figure

#: Steps per GIF frame (see ``environment_media``).
_GIF_STRIDE = 3


def environment_media(
    experiment: str, sweep_dir: Path, out: Path, best: dict[str, Any]
) -> list[Figure]:
    """``environment.png`` (the start state) and ``episode.gif`` (one episode of the picked
    model, or of a random policy when there is no model). Returns what could be drawn."""
    from ltlsafe.envs.profile import find_profile

    config = _run_config(best, sweep_dir)
    profile = find_profile(str(config.get("env") or experiment))
    if profile is None:
        return []
    figures: list[Figure] = []
    if not os.environ.get("DISPLAY"):
        # MuJoCo renders through GLFW (an X display) by default; headless, EGL draws the
        # same pixels off-screen. A user's own MUJOCO_GL is kept.
        os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        # The environment as its runs saw it (a Gymnasium one: wrapped and flattened).
        env = profile.make_env(profile.core_options(config), render_mode="rgb_array")
        obs, _ = env.reset(seed=0)
        first = np.asarray(env.render())
    except Exception:  # the environment cannot render here: leave the pictures out
        return figures
    _write_image(out / "environment.png", [first])
    figures.append(
        Figure(
            "environment",
            out / "environment.png",
            "The environment",
            f"The {experiment} environment at the start of an evaluation episode (seed 0). "
            "It is drawn by the environment's own renderer, the same one `render_mode='rgb_array'` uses.",
        )
    )
    policy, source = _policy(best, config, env)
    frames = [first]
    steps = 0
    done = finished = False
    while not done and steps < 200:
        action = _env_action(policy(obs), env.action_space)
        obs, _, terminated, truncated, _ = env.step(action)
        done = bool(terminated or truncated)
        finished = bool(terminated)
        steps += 1
        # Every third step (and the last): drawing and GIF-encoding each frame costs more
        # than the rest of the report, and 3 steps per frame still reads as motion.
        if steps % _GIF_STRIDE == 0 or done or steps == 200:
            frames.append(np.asarray(env.render()))
    env.close()
    _write_image(out / "episode.gif", frames)
    figures.append(
        Figure(
            "episode",
            out / "episode.gif",
            "An episode",
            f"One evaluation episode of {source}, {steps} steps, as an animated GIF. "
            f"It {'completed the task' if finished else 'was cut by the step limit before completing the task'}.",
        )
    )
    return figures


def _run_config(best: dict[str, Any], sweep_dir: Path) -> dict[str, Any]:
    import json

    from ltlsafe.errors import ConfigError
    from ltlsafe.rundir import check_run_id

    chosen = best.get("best") or {}
    try:
        path = sweep_dir / "runs" / check_run_id(chosen.get("run_id")) / "config.json"
        data = json.loads(path.read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError, ConfigError):
        return {}


def _policy(best: dict[str, Any], config: dict[str, Any], env: Any) -> tuple[Any, str]:
    chosen = best.get("best") or {}
    model_path = Path(str(chosen.get("model", "")))
    if chosen and model_path.is_file() and not config.get("product_obs"):
        try:
            from ltlsafe.rollout.actors import ModelActor
            from ltlsafe.rollout.model_io import load_model

            actor = ModelActor(load_model(model_path, env=env), deterministic=True)
            return actor, f"the selected model {chosen['run_id']}"
        except Exception:
            pass
    space = env.action_space
    space.seed(0)  # the same GIF every time
    return (lambda o: space.sample()), "a random policy (no trained model to show)"


def _write_image(path: Path, frames: Sequence[np.ndarray]) -> None:
    from ltlsafe.pictures import write_gif, write_png

    if path.suffix == ".gif" and len(frames) > 1:
        write_gif(path, frames, fps=1000 / 120)
    else:
        write_png(path, frames[0])


def _env_action(action: Any, space: Any) -> Any:
    """``action`` in the form ``space`` takes: an ``int`` for ``Discrete`` (a model predicts
    a numpy array, which toy-text environments cannot index with), else an array of the
    space's shape."""
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        return int(np.asarray(action).reshape(-1)[0])
    if isinstance(space, (spaces.MultiDiscrete, spaces.MultiBinary, spaces.Box)):
        return np.asarray(action, dtype=space.dtype).reshape(space.shape)
    return action
