"""Predictive MF fields through the codec: the gpac-pmf vectors (decoded by a PMF-enabled GPAC)
decode to the expected float32 values and re-encode to the same bytes with the same parameters;
automatic predictive coding round-trips and follows the QP14 rule of bifs.md 5.1."""

from __future__ import annotations

from paths import SHARED
import json

import pytest

from fbacodec.containers.stream import EncodedStream
from fbacodec.bifs import quant as Q
from fbacodec.bifs.codec import BifsDecoder, decode_stream, encode_stream
from fbacodec.scene.compare import diff
from fbacodec.bifs.config import decode_bifs_config, iter_scene_nodes
from fbacodec.containers.nhnt import read_nhnt
from fbacodec.scene.model import AccessUnit, BifsConfig, BifsStream, Node, SceneReplace

P = SHARED / "vectors" / "gpac-pmf"
NAMES = ["pmf_fdp_small", "pmf_face_mesh", "pmf_body_2000"]
need_vectors = pytest.mark.skipif(not P.is_dir(), reason=f"PMF vectors not found in {P}")


def _expect(v):
    return tuple(v) if isinstance(v, list) else v


def _field_node(nodes, pf):
    c = [n for n in nodes if n.type == pf["node"] and n.node_id == pf["defid"]]
    assert len(c) == 1
    return c[0]


@need_vectors
@pytest.mark.parametrize("name", NAMES)
def test_pmf_vector_decodes_to_expected_values(name):
    oti, dsi, ts, aus = read_nhnt(P / name)
    j = json.loads((P / f"{name}.json").read_text())
    assert dsi.hex() == j["bifs_config_hex"] and oti == 2
    cfg = decode_bifs_config(dsi, oti)
    assert cfg.version == 2 and cfg.use_predictive_mf_field and cfg.node_id_bits == j["nodeIDbits"]
    dec = BifsDecoder(cfg, collect_stats=True)
    au = dec.decode_au(aus[0][1])
    nodes = iter_scene_nodes(au.commands[0].root)
    for pf in j["pmf_fields"]:
        node = _field_node(nodes, pf)
        got = node.fields[pf["field"]]
        assert got == [_expect(v) for v in pf["expect"]], (pf["node"], pf["field"])
    assert dec.stats.parts_sum() == dec.stats.total_bits == 8 * len(aus[0][1])
    assert dec.stats.padding_bits == 8 * len(aus[0][1]) - j["au_bits_used"][0]


def _params(pf):
    p = {"intra_mode": pf["mode"], "comp_nbits": pf["compNbBits"], "comp_min": pf["compMin"]}
    if pf["mode"] == 1:
        p["intra_interval"] = pf["interval"]
    if pf["mode"] == 2:
        p["intra_at"] = pf["intra_at"]
    if pf["updates"]:
        p["updates"] = pf["updates"]
    return p


@need_vectors
@pytest.mark.parametrize("name", NAMES)
def test_pmf_vector_reencodes_to_the_same_bytes(name):
    oti, dsi, ts, aus = read_nhnt(P / name)
    j = json.loads((P / f"{name}.json").read_text())
    st = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    nodes = iter_scene_nodes(st.access_units[0].commands[0].root)
    pmf = {}
    for pf in j["pmf_fields"]:
        node = _field_node(nodes, pf)
        node.fields[pf["field"]] = [_expect(v) for v in pf["input"]]
        pmf[(node.node_id, pf["field"])] = _params(pf)
    st.config.node_id_bits = 0
    _es = encode_stream(st, pmf_fields=pmf)
    d2, oti2, out = _es.dsi, _es.oti, _es.payloads
    assert (d2, oti2) == (dsi, oti)
    pad = bytes.fromhex(j["trailing_pad_hex"])
    assert out[0] + pad == aus[0][1]


def _pmf_scene(n=40, with_index=True, carrier=False):
    pts = [(Q.f32(0.01 * i), Q.f32(-0.02 * i), Q.f32(0.5)) for i in range(n)]
    coord = Node("Coordinate", {"point": pts}, node_id=1 if carrier else None)
    qp = Node("QuantizationParameter", {"position3DQuant": True, "position3DNbBits": 10,
                                        "position3DMin": (-1.0,) * 3,
                                        "position3DMax": (1.0,) * 3, "normalQuant": False})
    ifs = Node("IndexedFaceSet", {"coord": coord})
    if with_index:
        ifs.fields["coordIndex"] = [i % n for i in range(3 * n)]
    root = Node("Group", {"children": [qp, Node("Shape", {"geometry": ifs})]})
    return BifsStream(BifsConfig(), [AccessUnit(0, [SceneReplace(root)])])


def _roundtrip(st, **opts):
    _es = encode_stream(st, **opts)
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    return decode_stream(EncodedStream.of(oti, dsi, [(0, out[0], True)])), out, decode_bifs_config(dsi, oti)


def test_automatic_pmf_roundtrip_and_qp14_rule():
    st = _pmf_scene(with_index=False)
    dec, out, cfg = _roundtrip(st, predictive=True)
    plain, pout, _ = _roundtrip(st)
    assert cfg.version == 2 and cfg.use_predictive_mf_field
    assert len(out[0]) < len(pout[0])            # the point field went predictive
    got = dec.access_units[0].commands[0].root.fields["children"][1].fields["geometry"] \
        .fields["coord"].fields["point"]
    src = st.access_units[0].commands[0].root.fields["children"][1].fields["geometry"] \
        .fields["coord"].fields["point"]
    codes = [[Q.quantize(c, -1.0, 1.0, 10) for c in p] for p in src]
    assert got == [tuple(Q.pmf_dequantize(q, -1.0, 1.0, 10) for q in p) for p in codes]
    # with coordIndex after it in the same IFS, the point field is coded plainly (§5.1) and
    # the index field (QP14 count 40 -> 6 bits) can be predictive
    st2 = _pmf_scene(with_index=True)
    dec2, out2, _ = _roundtrip(st2, predictive=True)
    ifs = dec2.access_units[0].commands[0].root.fields["children"][1].fields["geometry"]
    assert ifs.fields["coordIndex"] == [i % 40 for i in range(120)]
    assert ifs.fields["coord"].fields["point"] == [
        tuple(Q.dequantize(Q.quantize(c, -1.0, 1.0, 10), -1.0, 1.0, 10) for c in p)
        for p in st2.access_units[0].commands[0].root.fields["children"][1]
        .fields["geometry"].fields["coord"].fields["point"]]


def test_predictive_flag_off_writes_isPredictive_zero():
    st = _pmf_scene(with_index=True)
    _es = encode_stream(st, predictive=True, pmf_fields={})
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    dec = decode_stream(EncodedStream.of(oti, dsi, [(0, out[0], True)]))
    assert diff(st, dec, names=False, config=False, rel_tol=None, abs_tol=1.0 / 511) is None
