"""The README's Python snippets run as written and print what the README says they print.

Each ```python block is run in a fresh namespace (one subprocess for all of them, in a scratch
working directory: a snippet writes ``results/...``); its output is compared with the
backquoted text after the block's "prints" (``...`` stands for any text, runs of whitespace
are one space).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
_BLOCK = re.compile(r"```python\n(.*?)```\n(.*?)(?=```|\n## |\Z)", re.S)

_RUNNER = r"""
import contextlib, io, json, sys
out = []
for code in json.load(sys.stdin):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(code, "README snippet", "exec"), {"__name__": "__readme__"})
    out.append(buf.getvalue())
print(json.dumps(out))
"""


def snippets(text):
    """(code, expected output or None) of each Python block of ``text``."""
    found = []
    for code, after in _BLOCK.findall(text):
        said = re.search(r"\bprints\s+((?:`[^`]*`(?:\s*(?:and|,)\s*)?)+)", after)
        expected = None
        if said:
            expected = " ".join(re.findall(r"`([^`]*)`", said.group(1)))
        found.append((code, expected))
    return found


def _pattern(expected):
    parts = [re.escape(p) for p in _squash(expected).split("...")]
    return re.compile(r".*?".join(parts), re.S)


def _squash(text):
    return " ".join(text.split())


def test_the_readme_has_snippets_with_outputs():
    """The parser finds the README's blocks and what each prints (a check of the check)."""
    found = snippets(README.read_text())
    assert len(found) >= 5
    assert sum(e is not None for _, e in found) >= 5
    assert _pattern("a ... b").fullmatch(_squash("a  x\n y b"))
    assert not _pattern("a ... b").fullmatch("a x c")


def test_readme_snippets_print_what_the_readme_says(tmp_path):
    found = snippets(README.read_text())
    proc = subprocess.run([sys.executable, "-c", _RUNNER], input=json.dumps([c for c, _ in found]),
                          capture_output=True, text=True, cwd=tmp_path, timeout=900,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(   # this checkout's code
                              [str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p])})
    assert proc.returncode == 0, proc.stderr[-3000:]
    outputs = json.loads(proc.stdout.strip().splitlines()[-1])
    for (code, expected), got in zip(found, outputs):
        if expected is None:
            continue
        assert _pattern(expected).fullmatch(_squash(got)), (
            f"README snippet\n{code}\nprinted\n{got}\nbut the README says\n{expected}")


@pytest.mark.parametrize("text, expected", [
    ("```python\nprint(1)\n```\nprints `1` and `2`.\n", ["1 2"]),
    ("```python\nprint(1)\n```\nno output named\n## Next\nprints `3`\n", [None]),
])
def test_snippet_parser(text, expected):
    assert [e for _, e in snippets(text)] == expected
