"""The studies that ship with ltlsafe, and where their sweep files are found.

``ltlsafe reproduce NAME`` runs one: the paper's two (``serving``, ``nuclear``) and the
continuous-control case study ``halfcheetah_velocity``. Light on purpose (no pandas, no
torch): the CLI reads :data:`EXPERIMENTS` when it builds its parser.
"""

from __future__ import annotations

import os
from pathlib import Path

from ltlsafe.errors import ConfigError

#: The shipped studies: name → the environment its sweep file trains (``--config`` is refused
#: when it trains another one).
STUDY_ENVS: dict[str, str] = {
    "serving": "serving",
    "nuclear": "nuclear",
    "halfcheetah_velocity": "gym:HalfCheetah-v5",
}
#: The names ``ltlsafe reproduce`` accepts.
EXPERIMENTS: tuple[str, ...] = tuple(STUDY_ENVS)


def config_path(experiment: str) -> Path:
    """The shipped sweep file of an experiment: ``configs/<name>.yaml``.

    Looked up in ``LTLSAFE_CONFIGS`` first, then in the current directory, then in the
    copies shipped inside the package (``ltlsafe/configs``, which the repository's
    ``configs/`` links to), so a non-editable install finds them too.

    Raises:
        ConfigError: Unknown experiment or the file cannot be found.
    """
    if experiment not in EXPERIMENTS:
        raise ConfigError(
            f"experiment {experiment!r} is unknown; allowed: {', '.join(EXPERIMENTS)}"
        )
    candidates = []
    if os.environ.get("LTLSAFE_CONFIGS"):
        candidates.append(Path(os.environ["LTLSAFE_CONFIGS"]) / f"{experiment}.yaml")
    candidates.append(Path.cwd() / "configs" / f"{experiment}.yaml")
    candidates.append(Path(__file__).resolve().parents[1] / "configs" / f"{experiment}.yaml")
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(
        f"cannot find configs/{experiment}.yaml (looked in {', '.join(map(str, candidates))}); "
        f"pass --config FILE or set LTLSAFE_CONFIGS"
    )
