"""The one manifest schema of ``testvectors/fba`` and ``testvectors/bifs`` (testvectors/README.md).

``manifest.json`` = ``{"about": ..., "vectors": [entry, ...]}``; each entry has ``name``,
``description``, ``source`` (what was encoded), ``encoded`` (the stream), ``decoded`` (its
expected decode), ``options`` (the encoder options used), ``bytes`` and ``sha256`` of the
encoded file; a folder may add keys of its own (FBA: ``frames``, ``kbps``, ``planes``).
"""

from __future__ import annotations

import json

from paths import TESTVECTORS

REQUIRED = ("name", "description", "source", "encoded", "decoded", "options", "bytes", "sha256")


def load_manifest(folder: str) -> list[dict]:
    """The entries of ``testvectors/<folder>/manifest.json`` ([] when it is absent)."""
    path = TESTVECTORS / folder / "manifest.json"
    if not path.exists():
        return []
    return json.loads(path.read_text())["vectors"]


def by_name(folder: str) -> dict[str, dict]:
    return {e["name"]: e for e in load_manifest(folder)}
