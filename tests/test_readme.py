"""The README's Python examples run as written (in an empty directory), and its first two
commands are the ones CI runs."""

from __future__ import annotations

import re

import pytest

from paths import ROOT

README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_python_example_runs(k, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(BLOCKS[k], f"README.md python block {k + 1}", "exec"), {"__name__": "readme"})


def test_readme_starts_with_the_two_setup_commands():
    cmds = re.findall(r"```sh\n(.*?)```", README, re.S)[:2]
    assert cmds[0].strip().endswith("fbacodec demo")
    assert cmds[1].strip().endswith("python -m pytest -q")
    assert "python -m pytest -q" in (ROOT / ".ci" / "run").read_text()
