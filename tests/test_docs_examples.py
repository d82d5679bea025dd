"""The code blocks of README.md and docs/*.md run as written, so examples cannot rot.

* ``python`` blocks are executed, each page's blocks in order in one namespace (a page reads
  as one session), in a temporary folder that holds a link to the repository's ``configs/``.
* ``bash`` blocks: every ``ltlsafe …`` command is parsed by the real argument parser (a
  renamed option or sub-command fails here). A block right after ``<!-- test: run -->`` is
  run as well, its ``ltlsafe`` commands in-process (``make setup &&`` dropped: the test
  environment is the set-up one); those runs are slow and carry the ``slow`` marker.
* ``<!-- test: skip (reason) -->`` before a block leaves it out, ``<!-- test: slow -->`` marks
  a python block slow.
"""

from __future__ import annotations

import os
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from ltlsafe.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(
    r"(?:<!-- test: (?P<mark>[^>]*?) -->\s*\n)?```(?P<lang>\w*)\n(?P<body>.*?)```", re.S
)


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    page: Path
    line: int
    lang: str
    body: str
    mark: str

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def _blocks(page: Path) -> list[Block]:
    text = page.read_text(encoding="utf-8")
    return [
        Block(page, text[: m.start("body")].count("\n"), m["lang"], m["body"], m["mark"] or "")
        for m in BLOCK.finditer(text)
    ]


BLOCKS = [b for page in PAGES for b in _blocks(page)]
PYTHON_PAGES = sorted({b.page for b in BLOCKS if b.lang == "python"})


def _commands(body: str) -> list[list[str]]:
    """The ``ltlsafe`` command lines of a shell block (continuations joined, comments cut)."""
    joined = re.sub(r"\\\n\s*", " ", body)
    out = []
    for raw in joined.splitlines():
        for part in raw.split("&&"):
            line = part.split(" #")[0].strip()
            if line.startswith("#") or not line:
                continue
            words = shlex.split(line)
            if words and Path(words[0]).name == "ltlsafe":
                out.append(words[1:])
    return out


def test_the_pages_have_code_to_check() -> None:
    assert sum(b.lang == "python" for b in BLOCKS) >= 8
    assert sum(len(_commands(b.body)) for b in BLOCKS if b.lang == "bash") >= 10


@pytest.mark.parametrize("block", [b for b in BLOCKS if b.lang == "bash"], ids=lambda b: b.where)
def test_every_documented_command_parses(block: Block) -> None:
    parser = build_parser()
    for argv in _commands(block.body):
        try:
            parser.parse_args(argv)
        except SystemExit as exc:  # argparse's exit on a bad command line
            pytest.fail(f"{block.where}: `ltlsafe {' '.join(argv)}` does not parse ({exc})")


def _workdir(tmp_path: Path) -> Path:
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    return tmp_path


@pytest.mark.parametrize(
    "page", [pytest.param(p, id=str(p.relative_to(ROOT))) for p in PYTHON_PAGES]
)
def test_python_blocks_run(page: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(_workdir(tmp_path))
    namespace: dict[str, object] = {"__name__": "docs_example"}
    for block in _blocks(page):
        if block.lang != "python" or block.mark.startswith(("skip", "slow")):
            continue
        try:
            exec(compile(block.body, block.where, "exec"), namespace)  # noqa: S102 - the docs
        except Exception as exc:  # noqa: BLE001 - any failure of an example is a finding
            pytest.fail(f"{block.where}: {type(exc).__name__}: {exc}")


SLOW = [b for b in BLOCKS if b.mark == "slow" or b.mark == "run"]


@pytest.mark.slow
@pytest.mark.parametrize("block", SLOW, ids=lambda b: b.where)
def test_slow_blocks_run(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(_workdir(tmp_path))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    if block.lang == "python":
        exec(compile(block.body, block.where, "exec"), {"__name__": "docs_example"})  # noqa: S102
        return
    for argv in _commands(block.body):
        assert main(argv) == 0, f"{block.where}: ltlsafe {' '.join(argv)}"
    assert os.listdir(tmp_path)
