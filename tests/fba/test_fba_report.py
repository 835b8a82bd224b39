"""The encoder's report is a typed dataclass whose to_json() is plain JSON (no numpy scalars)."""

from __future__ import annotations

import json

import fbacodec
from fbacodec.demo import demo_animation
from fbacodec.fba.report import EncodeReport


def _all_plain(v) -> bool:
    if isinstance(v, dict):
        return all(isinstance(k, str) and _all_plain(x) for k, x in v.items())
    if isinstance(v, list):
        return all(_all_plain(x) for x in v)
    return v is None or type(v) in (bool, int, float, str)


def test_report_is_typed_and_plain_json():
    anim = demo_animation(1.0, 25)
    enc = fbacodec.encode_fba(anim, fap_quant=2, intra_period=10)
    r = enc.report
    assert isinstance(r, EncodeReport)
    assert r.bytes == len(enc.data) and r.bits == 8 * len(enc.data)
    assert r["intra_planes"] == r.intra_planes >= 3 and r.get("nope", 7) == 7
    assert "kbps_target" not in r and r.kbps_target is None
    j = r.to_json()
    assert _all_plain(j) and json.loads(json.dumps(j)) == j
    assert j["quantisers"][0] == [0, 2, 1]
    assert fbacodec.to_json(enc)["report"] == j


def test_kbps_keys_appear_with_a_target():
    enc = fbacodec.encode_fba(demo_animation(1.0, 25), kbps=3.0)
    j = enc.report.to_json()
    assert j["kbps_target"] == 3.0 and isinstance(j["kbps_met"], bool) and j["kbps_trials"] >= 1
