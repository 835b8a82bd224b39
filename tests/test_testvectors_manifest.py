"""Both test-vector folders follow the one manifest schema, and every file it names is there
with the size and hash it records."""

from __future__ import annotations

import hashlib

import pytest

from paths import TESTVECTORS
from vectors import REQUIRED, load_manifest


@pytest.mark.parametrize("folder, ext", [("fba", ".fba"), ("bifs", ".bifs")])
def test_manifest_schema_and_files(folder, ext):
    entries = load_manifest(folder)
    assert len(entries) >= 8
    assert len({e["name"] for e in entries}) == len(entries)
    for e in entries:
        missing = [k for k in REQUIRED if k not in e]
        assert not missing, (e.get("name"), missing)
        assert isinstance(e["options"], dict) and e["description"]
        for key in ("source", "encoded", "decoded"):
            assert (TESTVECTORS / folder / e[key]).is_file(), e[key]
        data = (TESTVECTORS / folder / e["encoded"]).read_bytes()
        assert e["encoded"].endswith(ext)
        assert len(data) == e["bytes"] and hashlib.sha256(data).hexdigest() == e["sha256"]
