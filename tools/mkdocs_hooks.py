"""mkdocs hooks: the site's home page is README.md and its benchmarks page BENCHMARKS.md.

Both files live at the repository's root, where GitHub shows them; the site is built from
``docs/``. The hook adds them as generated pages and rewrites their links (``docs/x.md`` →
``x.md``, ``BENCHMARKS.md`` → ``benchmarks.md``), so neither text is kept twice.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[1]
GENERATED = {"index.md": "README.md", "benchmarks.md": "BENCHMARKS.md"}


def site_text(text: str) -> str:
    """Links of a root file rewritten for a page at the root of ``docs/``."""
    text = re.sub(r"\]\(docs/", "](", text)
    return re.sub(r"\]\(BENCHMARKS\.md", "](benchmarks.md", text)


def on_files(files: Files, config: Any) -> Files:
    """Add the generated pages."""
    for page, source in GENERATED.items():
        content = site_text((ROOT / source).read_text(encoding="utf-8"))
        files.append(File.generated(config, page, content=content))
    return files
