"""Property tests of the BIFS codec: random FBA scenes round-trip losslessly without a QP, and
under a random QuantizationParameter every quantised value comes back as the quantiser's
reconstruction, within half a step."""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from bifs_scene_strategies import streams
from fbacodec.containers.stream import EncodedStream
from fbacodec.bifs import quant as Q
from fbacodec.bifs.codec import BifsStats, decode_stream, encode_stream
from fbacodec.scene.compare import diff
from fbacodec.bifs.config import iter_scene_nodes
from fbacodec.scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace
from fbacodec.errors import EncodeError

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def roundtrip(st_, **opts):
    _es = encode_stream(st_, **opts)
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    return decode_stream(EncodedStream.of(oti, dsi, [(au.time, d, au.is_rap) for au, d in
                                    zip(st_.access_units, out)], st_.timescale))


@SETTINGS
@given(streams(with_commands=False), st.booleans())
def test_random_scenes_roundtrip_losslessly(s, use_names):
    nodes = iter_scene_nodes(s.access_units[0].commands[0].root)
    assume(not any(n.type == "QuantizationParameter" for n in nodes))
    for cmd in s.access_units[0].commands:
        cmd.use_names = use_names
    dec = roundtrip(s)
    assert diff(s, dec, names=False, defaults=True, config=False) is None


floats_in = st.floats(-4.0, 4.0, allow_nan=False, width=32)


@st.composite
def quantised_scene(draw):
    nb = draw(st.integers(1, 20))
    lo = [draw(st.floats(-3.0, 0.0, width=32)) for _ in range(3)]
    hi = [draw(st.floats(0.5, 3.0, width=32)) for _ in range(3)]
    cnb = draw(st.integers(1, 16))
    qp = Node("QuantizationParameter", {
        "position3DQuant": True, "position3DMin": tuple(lo), "position3DMax": tuple(hi),
        "position3DNbBits": nb, "colorNbBits": cnb, "normalQuant": False,
        "isLocal": draw(st.booleans())})
    npts = draw(st.integers(1, 12))
    pts = [tuple(draw(floats_in) for _ in range(3)) for _ in range(npts)]
    idx = draw(st.lists(st.integers(-1, npts - 1), max_size=20))
    t = tuple(draw(floats_in) for _ in range(3))
    col = tuple(draw(st.floats(-0.5, 1.5, width=32)) for _ in range(3))
    faps = draw(st.lists(st.integers(-1, 126), min_size=1, max_size=8))
    ifs = Node("IndexedFaceSet", {"coord": Node("Coordinate", {"point": pts}),
                                  "coordIndex": idx})
    shape = Node("Shape", {"geometry": ifs, "appearance": Node("Appearance", {
        "material": Node("Material", {"diffuseColor": col})})})
    tr = Node("Transform", {"translation": t, "children": [shape]})
    face = Node("Face", {"fit": Node("FIT", {"FAPs": faps})})
    root = Node("Group", {"children": [qp, tr, face]})
    s = BifsStream(BifsConfig(), [AccessUnit(0, [SceneReplace(root)])])
    return s, (nb, lo, hi, cnb), (pts, idx, t, col, faps)


def rec(v, lo, hi, nb):
    return Q.dequantize(Q.quantize(v, lo, hi, nb), lo, hi, nb)


@SETTINGS
@given(quantised_scene())
def test_quantised_values_are_the_quantisers_reconstruction(case):
    s, (nb, lo, hi, cnb), (pts, idx, t, col, faps) = case
    dec = roundtrip(s)
    ch = dec.access_units[0].commands[0].root.fields["children"]
    is_local = s.access_units[0].commands[0].root.fields["children"][0].fields["isLocal"]
    tr, face = ch[1], ch[2]
    got_t = tr.fields.get("translation", (0.0, 0.0, 0.0))
    if repr(tuple(map(float, t))) == repr((0.0, 0.0, 0.0)):
        # the default (a -0.0 component is not the default): not written, hence not quantised
        assert "translation" not in tr.fields
        t = got_t
    else:
        assert got_t == tuple(rec(t[c], lo[c], hi[c], nb) for c in range(3))
    for c in range(3):
        step = (Q.f32(hi[c]) - Q.f32(lo[c])) / ((1 << nb) - 1)
        clamped = min(max(t[c], lo[c]), hi[c])
        assert abs(got_t[c] - clamped) <= step / 2 * (1 + 1e-5) + 1e-6
    shape = tr.fields["children"][0]
    coord = shape.fields["geometry"].fields["coord"]
    assert coord.fields["point"] == [tuple(rec(p[c], lo[c], hi[c], nb) for c in range(3))
                                     for p in pts]
    for p, g in zip(pts, coord.fields["point"]):     # ... which lies within half a step
        for c in range(3):
            step = (Q.f32(hi[c]) - Q.f32(lo[c])) / ((1 << nb) - 1)
            clamped = min(max(p[c], lo[c]), hi[c])
            assert abs(g[c] - clamped) <= step / 2 * (1 + 1e-5) + 1e-6, (p, g, step)
    assert shape.fields["geometry"].fields.get("coordIndex", []) == idx
    mat = shape.fields["appearance"].fields["material"]
    if tuple(Q.f32(c) for c in col) != (Q.f32(0.8),) * 3:
        assert mat.fields["diffuseColor"] == tuple(rec(c, 0.0, 1.0, cnb) for c in col)
        cstep = 1.0 / ((1 << cnb) - 1)
        for c, g in zip(col, mat.fields["diffuseColor"]):
            assert abs(g - min(max(c, 0.0), 1.0)) <= cstep / 2 * (1 + 1e-5) + 1e-6
    fit = face.fields["fit"]
    assert fit.fields["FAPs"] == faps            # category 13 under the QP: exact
    # a local QP covers the next sibling only: the Face's FIT.FAPs is then plain 32-bit
    st = BifsStats()
    encode_stream(s, stats=st)
    n = len(faps)
    head = 2 if n <= 6 else 2 + 5 + n.bit_length()
    flags = n + 1 if n <= 6 else 0
    per = 32 if is_local else 7
    assert st.fields[("FIT", "FAPs")] == head + flags + n * per


def _tame_qps(s):
    """Random QPs of the shared strategy, made codable: nbBits 1..24, finite moderate bounds,
    normals/rotations plain (GPAC's normal coding is not idempotent, bifs.md 4.6)."""
    for n in iter_scene_nodes(s.access_units[0].commands[0].root):
        if n.type != "QuantizationParameter":
            continue
        for k, v in list(n.fields.items()):
            if k.endswith("NbBits"):
                n.fields[k] = 1 + abs(int(v)) % 24
            elif k.endswith("Min") or k.endswith("Max"):
                if isinstance(v, tuple):
                    n.fields[k] = tuple(max(-1e6, min(1e6, c)) for c in v)
                else:
                    n.fields[k] = max(-1e6, min(1e6, v))
        n.fields["normalQuant"] = False


@SETTINGS
@given(streams(with_commands=False))
def test_random_scenes_with_qps_reencode_identically(s):
    """Quantisation is idempotent: the decoded scene re-encodes to the same bytes (GPAC mode,
    so that out-of-range integers are truncated like GPAC does rather than refused)."""
    _tame_qps(s)
    try:
        _es = encode_stream(s, gpac_compat=True)
        dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    except EncodeError as e:
        # a quantised index field with no coordinate count stored is not codable at all
        assert "coordinate count" in str(e) or "4.7" in str(e) or "bits" in str(e)
        assume(False)
    dec = decode_stream(EncodedStream.of(oti, dsi, [(0, out[0], True)]))
    dec.config.node_id_bits = 0
    assert encode_stream(dec, gpac_compat=True).payloads == out
