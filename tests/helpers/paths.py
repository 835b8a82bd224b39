"""Where the tests find their data: this repository's test vectors and the shared folder.

``../shared/`` (beside the repository) holds the reference material, GPAC's vectors and the
real files of other tools; tests that need a part of it skip when it is absent (see the
markers in ``tests/conftest.py``).  Nothing of it is ever copied into the repository.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TESTVECTORS = ROOT / "testvectors"
SHARED = ROOT.parent / "shared"
REALDATA = SHARED / "realdata"
SPEC = SHARED / "spec"
GPAC = SHARED / "vectors" / "gpac"
GPAC_PMF = SHARED / "vectors" / "gpac-pmf"
GPAC_SUITE = SHARED / "vectors" / "gpac-suite"
