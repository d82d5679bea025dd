"""Training and evaluation: PPO (Stable-Baselines3) on the batched environments under an LTL constraint.

Public API (imported lazily, so ``import ltlsafe.train`` does not import torch)::

    from ltlsafe.train import TrainConfig, train, evaluate
    config = TrainConfig.load("configs/serving_single.yaml", ["mode=shield"])
    result = train(config, "runs/demo/shield")        # -> RunResult
    summary = evaluate("runs/demo/shield", episodes=100, deterministic=True, seed=None)
"""

from __future__ import annotations

import importlib
from typing import Any

# Bound eagerly (cheap: numpy + yaml): the submodule ``ltlsafe.train.evaluate`` would otherwise
# shadow the function of the same name once imported.
from ltlsafe.config import TrainConfig
from ltlsafe.config import load_run_config as load_config
from ltlsafe.train.evaluate import evaluate

# torch/SB3 only when used.
_LAZY = {
    "train": "ltlsafe.train.run",
    "RunResult": "ltlsafe.train.run",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ltlsafe.train' has no attribute {name!r}")


__all__ = ["TrainConfig", "evaluate", "load_config", "train", "RunResult"]
