"""Shared fixtures and skip markers of the test suite.

The helper modules in ``tests/helpers/`` (paths, FBA round-trip checks, hypothesis strategies
for scenes) are importable by name from every test folder.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

from paths import GPAC, GPAC_PMF, GPAC_SUITE, REALDATA, ROOT, SHARED, SPEC, TESTVECTORS  # noqa: E402

needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"{SHARED} not present")
needs_realdata = pytest.mark.skipif(not REALDATA.is_dir(), reason=f"{REALDATA} not present")
needs_gpac = pytest.mark.skipif(not GPAC.is_dir(), reason=f"{GPAC} not present")
needs_gpac_pmf = pytest.mark.skipif(not GPAC_PMF.is_dir(), reason=f"{GPAC_PMF} not present")
needs_gpac_suite = pytest.mark.skipif(not GPAC_SUITE.is_dir(), reason=f"{GPAC_SUITE} not present")


@pytest.fixture(scope="session")
def realdata() -> Path:
    """``../shared/realdata`` (skips the test when it is absent)."""
    if not REALDATA.is_dir():
        pytest.skip(f"{REALDATA} not present")
    return REALDATA


@pytest.fixture(scope="session")
def testvectors() -> Path:
    return TESTVECTORS


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def spec_dir() -> Path:
    if not SPEC.is_dir():
        pytest.skip(f"{SPEC} not present")
    return SPEC
