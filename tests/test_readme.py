"""The README's commands, run as a reader types them: a README line that stops working fails
a test.

Every ```bash and ```python block of README.md carries a marker, an HTML comment on the
line just above its fence (GitHub and PyPI do not show it)::

    <!-- readme-test: quick -->        run in the default suite (seconds in all)
    <!-- readme-test: slow -->         run in the slow suite only (flights, video, sweeps)
    <!-- readme-test: skip (why) -->   never run; the reason is required

A block without a marker fails :func:`test_every_block_is_marked`: whoever adds one decides.
Other fences (```text output, ```toml) are not run.

The blocks run in order, in a temporary folder that looks like a fresh checkout (a link to
each of the repository's top-level files and folders but ``renders/``, and ``.venv`` to
the environment running the suite): the default suite runs the quick blocks; the slow test
runs the quick and the slow ones, so a slow block may use what an earlier one left (the
first run's ``renders/x/``). A bash block runs in ``bash -e -o pipefail``; a line
``bash scripts/setup.sh && CMD`` runs only CMD (the suite already runs in the set-up's
environment). A python block runs as a script in a fresh interpreter.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARKER = re.compile(r"<!--\s*readme-test:\s*(quick|slow|skip)\b\s*(.*?)\s*-->")
SETUP = "bash scripts/setup.sh && "


@dataclass(frozen=True)
class Block:
    line: int     # 1-based line of the opening fence
    lang: str     # "bash" or "python"
    mark: str     # quick, slow, skip, or "" when unmarked
    why: str      # the marker's text after its kind
    code: str


def readme_blocks(text: str) -> list[Block]:
    """The bash and python blocks of a Markdown text, with the marker just above each."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        fence = re.match(r"^```(\w*)\s*$", lines[i])
        if not fence:
            i += 1
            continue
        end = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        if fence.group(1) in ("bash", "sh", "python"):
            above = MARKER.search(lines[i - 1]) if i else None
            blocks.append(Block(i + 1, "python" if fence.group(1) == "python" else "bash",
                                above.group(1) if above else "",
                                above.group(2) if above else "", "\n".join(lines[i + 1:end])))
        i = end + 1
    return blocks


def checkout(tmp: Path) -> Path:
    """A folder that reads like a fresh checkout, its renders/ empty."""
    for entry in REPO.iterdir():
        if entry.name not in ("renders", ".venv", ".git") and not entry.name.startswith("."):
            (tmp / entry.name).symlink_to(entry)
    (tmp / ".venv").symlink_to(Path(sys.prefix))
    return tmp


def run_block(block: Block, cwd: Path, timeout: float) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p))
    if block.lang == "python":
        cmd = [sys.executable, "-c", block.code]
    else:
        code = "\n".join(line.split(SETUP, 1)[1] if line.startswith(SETUP) else line
                         for line in block.code.splitlines())
        cmd = ["bash", "-e", "-o", "pipefail", "-c", code]
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                         timeout=timeout)
    assert out.returncode == 0, (f"README.md line {block.line} ({block.lang} block) exited "
                                 f"{out.returncode}:\n{block.code}\n--- stdout\n"
                                 f"{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}")


def test_every_block_is_marked():
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) >= 5
    unmarked = [b.line for b in blocks if not b.mark]
    assert unmarked == [], f"README.md blocks without a readme-test marker at lines {unmarked}"
    assert all(b.why for b in blocks if b.mark == "skip"), "a skipped block says why"
    assert any(b.mark == "quick" for b in blocks)
    # the two set-up commands, exactly as the README has always given them
    codes = "\n".join(b.code for b in blocks)
    assert "bash scripts/setup.sh && .venv/bin/quadformation run scenarios/x.toml" in codes
    assert "bash scripts/setup.sh && .venv/bin/python -m pytest" in codes


def test_the_markers_parse_as_documented():
    text = ("<!-- readme-test: quick -->\n```bash\necho a\n```\n\n```python\nprint(1)\n```\n"
            "<!-- readme-test: skip (the suite) -->\n```bash\npytest\n```\n```text\nout\n```\n")
    blocks = readme_blocks(text)
    assert [(b.lang, b.mark, b.why, b.code) for b in blocks] == [
        ("bash", "quick", "", "echo a"), ("python", "", "", "print(1)"),
        ("bash", "skip", "(the suite)", "pytest")]


def test_the_quick_readme_blocks_run_in_order(tmp_path):
    cwd = checkout(tmp_path)
    for block in readme_blocks(README.read_text(encoding="utf-8")):
        if block.mark == "quick":
            run_block(block, cwd, timeout=120)


@pytest.mark.slow
def test_every_readme_block_runs_in_order(tmp_path):
    cwd = checkout(tmp_path)
    for block in readme_blocks(README.read_text(encoding="utf-8")):
        if block.mark in ("quick", "slow"):
            run_block(block, cwd, timeout=1800)
