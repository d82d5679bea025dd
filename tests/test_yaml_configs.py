"""Every config is read by one bounded YAML loader: alias bombs, documents that contain
themselves and values JSON cannot hold (dates, sets, binary) are one-line ConfigErrors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ltlsafe import yamlfile
from ltlsafe.cli import main
from ltlsafe.config import TrainConfig, apply_overrides, read_config_file
from ltlsafe.errors import ConfigError
from ltlsafe.experiments.grid import load_sweep
from ltlsafe.yamlfile import MAX_NODES, load_yaml

# Ten lines, 10^9 strings once expanded (the classic "billion laughs").
BOMB = """\
a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
env: serving
"""


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"ltlsafe {command}: error: ")
    return lines[0]


def test_an_alias_bomb_is_refused_before_it_expands(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB)
    with pytest.raises(ConfigError, match=r"aliases \(\*name\) expand to more than"):
        read_config_file(path)
    assert main(["train", "--config", str(path)]) == 2
    line = _one_line_error(capsys, "train")
    assert str(path) in line and f"{MAX_NODES:,}" in line
    with pytest.raises(ConfigError, match="sweep config .*bomb.yaml.*aliases"):
        load_sweep(path)


def test_modest_aliases_still_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "sweep.yaml"
    path.write_text(
        "experiment: serving\n"
        "base: &base {env: serving, env_options: {max_steps: 30}}\n"
        "quick: {base: *base}\n"
        "grid: [{product: {mode: [none, penalty]}}]\n"
    )
    spec = load_sweep(path, quick=True)
    assert spec.cells[0].base["env_options"] == {"max_steps": 30}
    # A config larger than the limit but written out, without aliases, is not
    # "disproportionate" (a small limit keeps the pure-Python parser quick here).
    monkeypatch.setattr(yamlfile, "MAX_NODES", 1000)
    big = "values: [" + ", ".join(["1"] * 3000) + "]\n"
    assert len(load_yaml(big, "test")["values"]) == 3000
    with pytest.raises(ConfigError, match="expand to more than 1,000"):
        load_yaml("a: &a [" + ", ".join(["1"] * 200) + "]\nb: [" + "*a, " * 20 + "]", "t")


def test_a_document_that_contains_itself_is_refused() -> None:
    with pytest.raises(ConfigError, match="refers to a node that contains it"):
        load_yaml("a: &loop [1, *loop]\n", "config: x.yaml")


def test_nesting_too_deep_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_yaml("[" * 1500 + "]" * 1500, "config: x.yaml")


@pytest.mark.parametrize(
    ("text", "field", "what"),
    [
        ("env: serving\nstarted: 2024-01-01\n", "started", "YAML date (2024-01-01)"),
        ("env_options: {at: 2024-01-01 10:00:00}\n", "env_options.at", "YAML date"),
        ("policy_kwargs: {names: !!set {a, b}}\n", "policy_kwargs.names", "YAML set (!!set)"),
        ("wrappers: [x, !!binary aGVsbG8=]\n", "wrappers[1]", "binary data (!!binary)"),
    ],
)
def test_values_json_cannot_hold_are_refused_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str, what: str
) -> None:
    path = tmp_path / "config.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(f"field '{field}' is ")) as caught:
        TrainConfig.load(path)
    assert what in str(caught.value) and str(path) in str(caught.value)
    assert main(["train", "--config", str(path)]) == 2
    assert f"field '{field}'" in _one_line_error(capsys, "train")


def test_a_date_key_and_a_date_in_a_sweep_file_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="the key of field '2024-01-01' is a YAML date"):
        load_yaml("2024-01-01: x\n", "config: x.yaml")
    path = tmp_path / "sweep.yaml"
    path.write_text("experiment: serving\nbase: {env: serving, when: 2024-01-01}\n")
    with pytest.raises(ConfigError, match=r"sweep config .*field 'base.when' is a YAML date"):
        load_sweep(path)


def test_set_values_go_through_the_same_loader() -> None:
    with pytest.raises(ConfigError, match=r"--set env_options.start: field 'env_options.start'"):
        apply_overrides({}, ["env_options.start=2024-01-01"])
    assert apply_overrides({}, ["env_options.start='2024-01-01'"]) == {
        "env_options": {"start": "2024-01-01"}
    }
