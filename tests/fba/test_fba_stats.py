"""fbacodec.fba.stats: bit accounting, text table, Laplace estimator, gzip/xz sizes.

Synthetic decoder results (planes with known part sizes) test the accounting exactly; the real
decoder is exercised at the end and in tests/test_cli_fba.py.
"""

from __future__ import annotations

from paths import ROOT
import gzip
import lzma
import math
import random
from types import SimpleNamespace

import numpy as np
import pytest

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.fba.stats import (BAP_GROUP_NAMES, FAP_GROUP_NAMES, compressed_bits,
                                      format_stats, laplace_code_length, part_kind, part_label,
                                      stats_from_decoded)

GROUPINGS = ("by_kind", "by_plane_type", "by_stream", "by_group")


def plane(index, frame, is_intra, skip, bits, start=0):
    n = sum(bits.values())
    return SimpleNamespace(index=index, frame=frame, is_intra=is_intra, skip=skip,
                           start_bit=start, end_bit=start + n, bits=bits)


def synthetic(face=True, body=True):
    """Three planes (I, P skipping 2 frames, P) over 5 frames; known parts."""
    planes = [
        plane(0, 0, True, 0, {"header": 6, "fap_header": 120, "fap_group_2": 40, "fap_group_7": 9,
                              "bap_header": 300, "bap_group_6": 25}, 32),
        plane(1, 1, False, 2, {"header": 8, "fap_group_2": 11, "fap_group_7": 3,
                               "bap_group_6": 7}, 532),
        plane(2, 4, False, 0, {"header": 4, "fap_group_2": 13, "fap_group_7": 2,
                               "bap_group_6": 6, "stuffing": 6}, 561),
    ]
    plane_bits = sum(sum(p.bits.values()) for p in planes)
    container = 32 + 32
    total = plane_bits + container
    assert total % 8 == 0, total
    fap = FapTrack.empty(5, 25.0)
    fap.mask[:, [2, 47]] = True           # FAP 3 and 48
    bap = BapTrack.empty(5, 25.0)
    bap.mask[:, 31] = True                # BAP 32
    anim = Animation(face=fap if face else None, body=bap if body else None)
    return SimpleNamespace(planes=planes, container_bits=container, animation=anim), total // 8


def test_every_grouping_sums_to_total_bits():
    dec, nbytes = synthetic()
    st = stats_from_decoded(dec, nbytes)
    assert st["total_bits"] == 8 * nbytes == 624
    for g in GROUPINGS:
        assert sum(st[g].values()) == st["total_bits"], g
        assert "unaccounted" not in st[g]
    assert sum(g["bits"] for g in st["groups"]) == st["total_bits"]


def test_accounting_values():
    dec, nbytes = synthetic()
    st = stats_from_decoded(dec, nbytes)
    assert st["by_kind"] == {"container": 64, "header": 6 + 120 + 300 + 8 + 4,
                             "data": 40 + 9 + 25 + 11 + 3 + 7 + 13 + 2 + 6, "stuffing": 6}
    assert st["by_plane_type"] == {"intra": 500, "inter": 29 + 31, "container": 64}
    assert st["by_stream"] == {"container": 64, "plane_header": 18, "face": 120 + 49 + 14 + 15,
                               "body": 325 + 7 + 6, "stuffing": 6}
    assert st["by_group"]["fap_group_2"] == 64 and st["by_group"]["bap_group_6"] == 38
    assert st["frames"] == 5 and st["coded_planes"] == 3 and st["skipped_frames"] == 2
    assert st["intra_planes"] == 1 and st["inter_planes"] == 2
    assert st["duration_s"] == pytest.approx(5 / 25)
    assert st["kbit_per_s"] == pytest.approx(624 / 0.2 / 1000)
    assert st["bits_per_plane"] == {"min": 29, "median": 31, "max": 500, "mean": 560 / 3}
    assert st["bits_per_frame_mean"] == pytest.approx(624 / 5)
    assert st["face"] == {"faps": [3, 48], "count": 2}
    assert st["body"] == {"baps": [32], "count": 1}
    g2 = next(g for g in st["groups"] if g["part"] == "fap_group_2")
    assert (g2["intra_bits"], g2["inter_bits"]) == (40, 24)
    assert [p["skip"] for p in st["planes"]] == [0, 2, 0]
    assert st["planes"][0]["header_bits"] == 426 and st["planes"][2]["stuffing_bits"] == 6


def test_accounting_error_is_visible_not_hidden():
    dec, nbytes = synthetic()
    st = stats_from_decoded(dec, nbytes + 1)    # 8 bits the "decoder" did not account for
    for g in GROUPINGS:
        assert st[g]["unaccounted"] == 8
        assert sum(st[g].values()) == st["total_bits"]


def test_face_only_stream():
    dec, nbytes = synthetic(body=False)
    st = stats_from_decoded(dec, nbytes)
    assert st["body"] is None and st["face"]["count"] == 2


def test_format_stats_table():
    dec, nbytes = synthetic()
    text = format_stats(stats_from_decoded(dec, nbytes), "x.fba")
    assert "x.fba (78 bytes, 624 bits)" in text
    assert "face (2 FAPs) + body (1 BAPs)" in text
    assert "5 (3 coded planes, 2 skipped) at 25 fps, 0.20 s" in text
    assert "min 29, median 31, max 500" in text
    assert "3.120 kbit/s" in text
    row = next(ln for ln in text.splitlines() if ln.startswith("FAP group 2 "))
    assert row.split()[-5:] == ["64", "10.3", "%", "40", "24"]
    total = [ln for ln in text.splitlines() if ln.startswith("total")][0].split()
    assert total == ["total", "624", "100.0", "%", "500", "60"]
    # columns line up: every table row has its "bits" column ending at the same place
    table = [ln for ln in text.splitlines() if ln.startswith(("FAP group", "BAP group", "total"))]
    ends = {ln.index(" %") for ln in table}
    assert len(ends) == 1


def test_part_names():
    assert part_kind("fap_group_10") == "data" and part_kind("bap_group_24") == "data"
    assert part_kind("fap_header") == "header" and part_kind("header") == "header"
    assert part_kind("stuffing") == "stuffing" and part_kind("container") == "container"
    assert part_label("fap_group_7") == "FAP group 7 (head rotation)"
    assert part_label("bap_group_19") == "BAP group 19 (global positioning)"
    assert len(FAP_GROUP_NAMES) == 10 and len(BAP_GROUP_NAMES) == 24


# --- Laplace estimator -------------------------------------------------------------------------

def test_laplace_hand_computed():
    # alphabet 3, sequence a a b: 1/3, then (1+1)/(1+3) = 1/2, then (0+1)/(2+3) = 1/5
    res = laplace_code_length([("m", 3, 0, False), ("m", 3, 0, False), ("m", 3, 1, False)])
    assert res["bits"] == pytest.approx(math.log2(3) + 1 + math.log2(5))
    assert res["symbols"] == 3 and res["models"] == 1


def test_laplace_models_are_independent():
    seq = [("a", 5, 2, True), ("b", 5, 2, True)]
    assert laplace_code_length(seq)["bits"] == pytest.approx(2 * math.log2(5))
    assert laplace_code_length(seq)["models"] == 2


def test_laplace_equals_sequential_probability_formula():
    # The Laplace code length of a whole sequence has the closed form
    # log2( (n + K - 1)! / ((K - 1)! * prod c_s!) ).
    rng = random.Random(1)
    k = 7
    seq = [rng.choice([0, 0, 0, 1, 2, 6]) for _ in range(200)]
    counts = np.bincount(seq, minlength=k)
    closed = (math.lgamma(len(seq) + k) - math.lgamma(k)
              - sum(math.lgamma(c + 1) for c in counts)) / math.log(2)
    got = laplace_code_length([("m", k, s) for s in seq])["bits"]
    assert got == pytest.approx(closed, rel=1e-9)


def test_laplace_rejects_symbol_outside_alphabet():
    with pytest.raises(ValueError):
        laplace_code_length([("m", 3, 3)])


# --- gzip / xz ----------------------------------------------------------------------------------

def test_compressed_bits():
    data = b"2.1 anger 25 108\n" + b"0 1 " * 500
    res = compressed_bits(data)
    gz = gzip.compress(data, compresslevel=9, mtime=0)
    xz = lzma.compress(data, preset=9 | lzma.PRESET_EXTREME)
    assert res == {"gzip": 8 * len(gz), "xz": 8 * len(xz)}
    assert gzip.decompress(gz) == data and lzma.decompress(xz) == data
    assert res["gzip"] < 8 * len(data)


# --- scripts/bench_fba.py on the smallest shared file ---------------------------------------------

def test_bench_script_smoke():
    import importlib.util
    repo = ROOT
    sweep = repo.parent / "shared" / "realdata" / "bap" / "vreng_sweep_bap101_v31.bap"
    if not sweep.exists():
        pytest.skip(f"{sweep} not found")
    spec = importlib.util.spec_from_file_location("bench_fba", repo / "scripts" / "bench_fba.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    row = bench.bench_file(sweep, 1, (1, 4))
    assert row["frames"] == 37 and row["kind"] == "bap"
    assert all(row["quant"][q]["reconstruction_ok"] for q in (1, 4))
    assert row["quant"][4]["bits"] < row["quant"][1]["bits"]
    assert row["naive_bits"] > row["default_bits"] > 0
    assert row["inter_ideal_bits"] > 0 and row["inter_data_bits"] > 0
    assert row["gzip_bits_per_frame"] == compressed_bits(sweep.read_bytes())["gzip"] / 37
    text, checks = bench.report([row], (1, 4))
    assert "vreng_sweep_bap101_v31.bap" in text
    assert any(name.startswith("BAP files") for name, _, _ in checks)
    assert all(ok in (True, False) for _, ok, _ in checks)


# --- property: the accounting holds for any stream the encoder writes ------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@st.composite
def animations(draw):
    n = draw(st.integers(1, 12))
    face = body = None
    which = draw(st.sampled_from(["face", "body", "both"]))
    if which in ("face", "both"):
        face = FapTrack.empty(n)
        cols = draw(st.lists(st.integers(2, 67), min_size=1, max_size=6, unique=True))
        face.mask[:, cols] = True
        face.values[:, cols] = np.array(draw(st.lists(
            st.lists(st.integers(-600, 600), min_size=len(cols), max_size=len(cols)),
            min_size=n, max_size=n)))
    if which in ("body", "both"):
        body = BapTrack.empty(n)
        cols = draw(st.lists(st.integers(0, 185), min_size=1, max_size=5, unique=True))
        body.mask[:, cols] = True
        body.values[:, cols] = np.array(draw(st.lists(
            st.lists(st.integers(-300000, 300000), min_size=len(cols), max_size=len(cols)),
            min_size=n, max_size=n)))
    return Animation(face=face, body=body)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(anim=animations(), q=st.sampled_from([1, 3, 8]), period=st.sampled_from([None, 2, 5]),
       ranges=st.sampled_from(["tight", "default"]), start_codes=st.booleans())
def test_every_grouping_sums_for_encoded_streams(anim, q, period, ranges, start_codes):
    from fbacodec.fba import FbaEncoderOptions, encode_fba
    from fbacodec.fba.stats import fba_stats
    enc = encode_fba(anim, FbaEncoderOptions(fap_quant=q, bap_quant=q, intra_period=period,
                                             ranges=ranges, plane_start_codes=start_codes))
    s = fba_stats(enc.data)
    assert s["total_bits"] == 8 * len(enc.data)
    for g in GROUPINGS:
        assert sum(s[g].values()) == s["total_bits"], g
        assert "unaccounted" not in s[g]
    assert s["frames"] == (anim.face or anim.body).nframes
    assert s["coded_planes"] + s["skipped_frames"] == s["frames"]
    assert s["intra_planes"] >= 1 and s["intra_planes"] == enc.report["intra_planes"]
    assert (s["face"] is None) == (anim.face is None) and (s["body"] is None) == (anim.body is None)
    assert sum(p["bits"] for p in s["planes"]) == s["by_plane_type"]["intra"] + \
        s["by_plane_type"]["inter"]
    format_stats(s)     # renders
