"""The package's data tables are the spec's, unchanged (one source of truth)."""

from __future__ import annotations

import json

import pytest

from paths import ROOT, SPEC


@pytest.mark.skipif(not (SPEC / "fap-bap-tables.json").is_file(), reason="../shared/spec absent")
def test_fap_bap_tables_equal_the_spec():
    ours = json.loads((ROOT / "fbacodec" / "data" / "fap-bap-tables.json").read_text())
    spec = json.loads((SPEC / "fap-bap-tables.json").read_text())
    assert ours == spec
