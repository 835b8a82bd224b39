"""A short fixed-seed run of every fuzzing harness (atheris, coverage-guided), part of the normal
test run: each harness of tests/fuzz/harness.py runs ``RUNS`` inputs with libFuzzer's ``-seed=1``
from its repository seeds (testvectors/, tests/fuzz/corpus/) and those of ``../shared/``, two
harnesses at a time.  A harness fails when an input escapes as anything but a typed error.
The long run is ``scripts/fuzz_long.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from harness import ENTRY_POINTS  # noqa: E402

atheris = pytest.importorskip("atheris", reason="atheris not installed (pip install atheris)")

RUNS = {"fba": 40, "bifs_au_v1": 60, "bifs_au_v2": 60, "bifs_file": 40}     # slow decoders
DEFAULT_RUNS = 150


def _run(name: str) -> tuple[int, str]:
    cmd = [sys.executable, str(HERE / "harness.py"), name, f"-runs={RUNS.get(name, DEFAULT_RUNS)}",
           "-seed=1", "-timeout=30", "-rss_limit_mb=1024", f"-artifact_prefix={os.devnull}-"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240,
                          env=dict(os.environ, FBACODEC_FUZZ_SHARED="1"))
    return proc.returncode, proc.stderr


@lru_cache(maxsize=1)
def _all_runs() -> dict:
    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(ENTRY_POINTS, pool.map(_run, ENTRY_POINTS)))


@pytest.mark.parametrize("name", list(ENTRY_POINTS))
def test_short_fuzz_run(name):
    code, log = _all_runs()[name]
    done = re.search(r"Done (\d+) runs", log)
    cov = re.findall(r"cov: (\d+)", log)
    assert code == 0 and done, f"{name}: exit {code}\n{log[-3000:]}"
    assert int(done.group(1)) >= RUNS.get(name, DEFAULT_RUNS)     # the seeds count as runs too
    assert cov and int(cov[-1]) > 10, f"{name}: no coverage reached ({cov[-1:] or 'none'})"
