"""testvectors/bifs/: every .bifs decodes to its expected decode, and re-encoding its source with
the manifest's options gives the same bytes (scripts/make_bifs_vectors.py writes them)."""

from __future__ import annotations

from paths import TESTVECTORS
from vectors import by_name
import hashlib
import json

import pytest

from fbacodec.containers.stream import EncodedStream
from fbacodec.scene.compare import diff
from fbacodec.containers.bifsfile import read_bifs_file, write_bifs_file
from fbacodec.scene.files import read_bifs_stream
from fbacodec.scene.scenejson import scene_from_json, scene_to_json
from fbacodec.scene.stats import bifs_stats
from fbacodec.scene.files import encode_scene, parse_scene

VECTORS = TESTVECTORS / "bifs"
MANIFEST = by_name("bifs")
NAMES = sorted(MANIFEST)

pytestmark = pytest.mark.skipif(not NAMES, reason="testvectors/bifs/manifest.json is missing")


def test_manifest_covers_the_required_kinds():
    # face, body, quantised, predictive MF fields (issue 3, "What it must show")
    for name in ("face_small", "face_quantised", "body", "body_names", "pmf_auto", "pmf_intra0",
                 "pmf_intra1", "pmf_intra2"):
        assert name in MANIFEST, name
    for name in NAMES:
        e = MANIFEST[name]
        for key in ("source", "encoded", "decoded"):
            assert (VECTORS / e[key]).is_file(), e[key]


@pytest.mark.parametrize("name", NAMES)
def test_bifs_decodes_to_expected(name):
    e = MANIFEST[name]
    data = (VECTORS / e["encoded"]).read_bytes()
    assert len(data) == e["bytes"] and hashlib.sha256(data).hexdigest() == e["sha256"]
    decoded = read_bifs_stream(data)
    expected = json.loads((VECTORS / e["decoded"]).read_text())
    assert scene_to_json(decoded) == expected
    # and the expected decode, read back, is the same scene (node identity included)
    exp_stream, _ = scene_from_json(expected)
    assert diff(decoded, exp_stream) is None


@pytest.mark.parametrize("name", NAMES)
def test_source_reencodes_to_same_bytes(name):
    e = MANIFEST[name]
    src = VECTORS / e["source"]
    kind = "bt" if src.suffix == ".bt" else "scene"
    stream, cfg, _ = parse_scene(src.read_bytes(), kind, str(src))
    oti, dsi, timescale, aus = encode_scene(stream, cfg, **e["options"])
    expected = (VECTORS / e["encoded"]).read_bytes()
    assert write_bifs_file(EncodedStream.of(oti, dsi, aus, timescale)) == expected


@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith("pmf_")])
def test_predictive_vectors_are_predictive(name):
    e = MANIFEST[name]
    oti, dsi, _, aus = read_bifs_file((VECTORS / e["encoded"]).read_bytes())
    assert oti == 2
    st = bifs_stats(EncodedStream.of(oti, dsi, aus))
    p = st["predictive"]
    assert {"Coordinate.point", "TextureCoordinate.point", "IndexedFaceSet.coordIndex"} <= \
        set(p["fields"])
    opts = e["options"]
    want = opts.get("pmf_intra_mode")
    if opts.get("pmf_fields"):
        want = opts["pmf_fields"][0][2]["intra_mode"]
        assert all(p[2]["intra_mode"] == want for p in opts["pmf_fields"])
    modes = {m for v in p["fields"].values() for m in v["intra_modes"]}
    if want is not None:
        assert str(want) in modes
    if name in ("pmf_intra1", "pmf_intra2"):
        assert modes == {str(want)}
    # the re-encoding without predictive coding decodes to the same scene it measured
    assert p["plain_stream_bits"] > 0


def _mesh_points(stream):
    fdp = stream.access_units[0].commands[0].root.fields["children"][0].fields["fdp"]
    qp, head = fdp.fields["faceSceneGraph"]
    ifs = head.fields["children"][0].fields["geometry"]
    return qp, ifs.fields["coord"].fields["point"]


def test_quantised_vector_values_are_reconstructions():
    e = MANIFEST["face_quantised"]
    src = VECTORS / e["source"]
    source, _, _ = parse_scene(src.read_bytes(), "bt", str(src))
    decoded = read_bifs_stream((VECTORS / e["encoded"]).read_bytes())
    assert diff(source, decoded, names=False) is not None          # lossy ...
    assert diff(source, decoded, names=False, abs_tol=1 / 510 + 1e-7) is None   # ... by < a step
    qp, src_pts = _mesh_points(source)
    _, dec_pts = _mesh_points(decoded)
    lo, hi = qp.fields["position3DMin"], qp.fields["position3DMax"]
    nb = qp.fields["position3DNbBits"]
    assert nb == 12
    worst = 0.0
    for p, q in zip(src_pts, dec_pts):
        for c in range(3):
            step = (hi[c] - lo[c]) / (2 ** nb - 1)
            err = abs(p[c] - q[c])
            assert err <= step / 2 * (1 + 1e-5), (p, q, c)
            worst = max(worst, err / step)
    assert worst > 0.3                       # the mesh really went through the quantiser
