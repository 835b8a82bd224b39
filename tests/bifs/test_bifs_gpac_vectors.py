"""The GPAC interoperability vectors (../shared/vectors/gpac): decode GPAC's AUs, encode the BT
sources to GPAC's bytes, the BIFSConfig DSIs, the NHNT triples, and the worked examples of
bifs.md §3.7."""

from __future__ import annotations

from paths import SHARED
import math

import pytest
from bitarray import bitarray

from fbacodec.bits import BitReader
from fbacodec.containers.stream import EncodedStream
from fbacodec.bifs import quant as Q
from fbacodec.scene.bt import read_bt
from fbacodec.bifs.codec import BifsDecoder, decode_stream, encode_stream
from fbacodec.scene.compare import diff
from fbacodec.bifs.config import config_for_stream, decode_bifs_config, encode_bifs_config
from fbacodec.containers.nhnt import nhnt_bytes, read_nhnt
from fbacodec.scene.model import FieldReplace, NodeInsert, NodeReplace
from fbacodec.errors import EncodeError

V = SHARED / "vectors" / "gpac"
pytestmark = pytest.mark.skipif(not V.is_dir(), reason=f"GPAC vectors not found in {V}")

# vector -> (BT source, encode options)
VECTORS = {
    "fba_face_noqp": ("fba_face_noqp", {}),
    "fba_face_def": ("fba_face_noqp", {"use_names": True}),
    "fba_face_qp": ("fba_face_qp", {}),
    "fba_body": ("fba_body", {}),
    "qp_normals": ("qp_normals", {}),
}
# GPAC's bytes carry GPAC's encoder bugs for these: byte-exact only in gpac_compat mode
COMPAT_ONLY = {"fba_face_qp", "qp_normals"}


def source(name):
    src, _ = VECTORS[name]
    return read_bt((V / f"{src}.bt").read_text(), source=f"{src}.bt").stream


def gpac(name):
    """(oti, dsi, timescale, [(cts, au, is_rap)]) from GPAC's NHNT export."""
    return read_nhnt(V / name)


def gpac_decode(name):
    return read_bt((V / f"{name}_dec.bt").read_text(), source=f"{name}_dec.bt").stream


def bits(data: bytes) -> str:
    b = bitarray()
    b.frombytes(data)
    return b.to01()


# --- BIFSConfig -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(VECTORS))
def test_dsi_matches_gpac(name):
    oti, dsi, _, _ = gpac(name)
    assert (V / f"{name}.info").read_bytes() == dsi
    st = source(name)
    cfg = config_for_stream(st)
    assert cfg.version == oti == 1
    assert encode_bifs_config(cfg) == dsi
    back = decode_bifs_config(dsi, oti)
    assert back.node_id_bits == (1 if name == "qp_normals" else 3)
    assert back.route_id_bits == 0 and back.is_command_stream and not back.pixel_metric
    assert (back.pixel_width, back.pixel_height) == (0, 0)


def test_dsi_bits_of_section_1():
    assert bits(bytes.fromhex("1820")) == "00011" + "00000" + "1" + "0" + "0" + "000"
    cfg = decode_bifs_config(bytes.fromhex("0820"), 1)
    assert cfg.node_id_bits == 1


# --- decoding GPAC's AUs --------------------------------------------------------------------

def test_decode_face_noqp_equals_source():
    oti, dsi, ts, aus = gpac("fba_face_noqp")
    dec = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    assert diff(source("fba_face_noqp"), dec, defaults=True, names=False) is None
    # and it is what GPAC itself decodes
    assert diff(gpac_decode("fba_face_noqp"), dec, defaults=True, names=False,
                config=False) is None
    # a USE returns the very node object DEF'd earlier in the AU
    root = dec.access_units[0].commands[0].root
    fdp = root.fields["children"][1].fields["fdp"]
    head = fdp.fields["faceSceneGraph"][0]
    fdt = fdp.fields["faceDefTables"][0]
    assert fdt.fields["faceDefTransform"][0].fields["faceSceneGraphNode"] is head
    assert fdt.fields["faceDefMesh"][0].fields["faceSceneGraphNode"] is \
        head.fields["children"][0]
    # AU 1's commands resolve node ID 1 (FAPN) DEF'd in AU 0
    c0, c1 = dec.access_units[1].commands
    assert isinstance(c0, FieldReplace) and (c0.node, c0.field, c0.value) == (1, "open_jaw", 300)
    assert c1.field == "viseme" and c1.value.fields == {"viseme_select1": 5, "viseme_blend": 63}


def test_decode_face_def_names():
    oti, dsi, ts, aus = gpac("fba_face_def")
    dec = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    exp = source("fba_face_def")
    exp.access_units[0].commands[0].use_names = True
    assert diff(exp, dec, defaults=True, names=True) is None
    d = BifsDecoder(decode_bifs_config(dsi, oti))
    d.decode_au(aus[0][1])
    assert {k: n.name for k, n in d.nodes.items()} == \
        {1: "FAPN", 2: "HEAD", 3: "FACESHAPE", 4: "MESH", 5: "MESHCOORD"}


def _quantised_face_expectation(st):
    """The source scene of fba_face_qp with every quantised value replaced by the quantiser's
    reconstruction (QP: position3D 10 bits in [-2, 2], textureCoordinate 8 bits in [0, 1],
    colour 8 bits in [0, 1] by default)."""
    root = st.access_units[0].commands[0].root
    face = root.fields["children"][2]
    fdp = face.fields["fdp"]

    def p3(v):
        return tuple(Q.dequantize(Q.quantize(c, -2.0, 2.0, 10), -2.0, 2.0, 10) for c in v)

    def tc(v):
        return tuple(Q.dequantize(Q.quantize(c, 0.0, 1.0, 8), 0.0, 1.0, 8) for c in v)

    fpc = fdp.fields["featurePointsCoord"]
    fpc.fields["point"] = [p3(v) for v in fpc.fields["point"]]
    tcn = fdp.fields["textureCoord"]
    tcn.fields["point"] = [tc(v) for v in tcn.fields["point"]]
    head = fdp.fields["faceSceneGraph"][0]
    head.fields["translation"] = p3(head.fields["translation"])
    shape = head.fields["children"][0]
    mat = shape.fields["appearance"].fields["material"]
    mat.fields["diffuseColor"] = tc(mat.fields["diffuseColor"])
    ifs = shape.fields["geometry"]
    coord = ifs.fields["coord"]
    coord.fields["point"] = [p3(v) for v in coord.fields["point"]]
    # QP14 quirk (§4.5): coordIndex coded with bitsize(3) = 2 bits, silently truncated
    ifs.fields["coordIndex"] = [((i + 1) & 3) - 1 for i in ifs.fields["coordIndex"]]
    return st, (fpc, head, coord)


def test_decode_face_qp_quantised_values_and_qp14_truncation():
    oti, dsi, ts, aus = gpac("fba_face_qp")
    dec = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    exp, (fpc, head, coord) = _quantised_face_expectation(source("fba_face_qp"))
    assert diff(exp, dec, defaults=True, names=False) is None
    # the step: values are within half a step of the source, and not all exact
    step = 4.0 / 1023
    src = source("fba_face_qp").access_units[0].commands[0].root
    src_head = src.fields["children"][2].fields["fdp"].fields["faceSceneGraph"][0]
    got_head = dec.access_units[0].commands[0].root.fields["children"][2].fields["fdp"] \
        .fields["faceSceneGraph"][0]
    assert got_head.fields["translation"] != src_head.fields["translation"]
    for a, b in zip(got_head.fields["translation"], src_head.fields["translation"]):
        assert abs(a - b) <= step / 2
    ifs = got_head.fields["children"][0].fields["geometry"]
    assert ifs.fields["coordIndex"] == [0, 1, 0, -1, 1, 2, 0, -1, 2, -1, 0, -1, -1, 0, 0, -1]
    # GPAC decodes the same (incl. the truncation); its dump prints 6 digits
    for compat in (False, True):
        d = decode_stream(EncodedStream.of(oti, dsi, aus, ts), gpac_compat=compat)
        assert diff(gpac_decode("fba_face_qp"), d, defaults=True, names=False, config=False,
                    rel_tol=1e-5, abs_tol=1e-6) is None


def test_decode_body_intended_and_gpac_list_bug():
    oti, dsi, ts, aus = gpac("fba_body")
    dec = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    st = source("fba_body")
    root = st.access_units[0].commands[0].root
    larm = root.fields["children"][1].fields["bdp"].fields["bodySceneGraph"][0]
    p3 = [lambda c: Q.dequantize(Q.quantize(c, -1.0, 1.0, 12), -1.0, 1.0, 12)][0]
    larm.fields["translation"] = tuple(p3(c) for c in larm.fields["translation"])
    coord = larm.fields["children"][0].fields["geometry"].fields["coord"]
    coord.fields["point"] = [tuple(p3(c) for c in v) for v in coord.fields["point"]]
    assert diff(st, dec, defaults=True, names=False) is None
    au2 = dec.access_units[2].commands
    assert len(au2) == 1 and isinstance(au2[0], NodeReplace) and au2[0].node == 4
    assert au2[0].new.type == "BodySegmentConnectionHint"
    assert au2[0].new.fields["secondVertexIdList"] == [2, 3]
    # the end-of-AU guard of §3.6: the list end flag at bit 250 of 256 is not read, and GPAC
    # invents "INSERT AT N0.children[0] NULL" (fba_body_dec.bt)
    g = decode_stream(EncodedStream.of(oti, dsi, aus, ts), gpac_compat=True)
    bogus = g.access_units[2].commands[1]
    assert isinstance(bogus, NodeInsert) and (bogus.target, bogus.node, bogus.position) == \
        (1, None, 0)
    assert diff(gpac_decode("fba_body"), g, defaults=True, names=False, config=False,
                rel_tol=1e-5, abs_tol=1e-6) is None


def test_decode_qp_normals_intended_and_gpac():
    oti, dsi, ts, aus = gpac("qp_normals")
    # GPAC's decoder (unsigned sign bug) gives GPAC's dump
    g = decode_stream(EncodedStream.of(oti, dsi, aus, ts), gpac_compat=True)
    assert diff(gpac_decode("qp_normals"), g, defaults=True, names=False, config=False,
                rel_tol=1e-5, abs_tol=1e-6) is None
    vec = g.access_units[0].commands[0].root.fields["children"][1].fields["children"][0] \
        .fields["geometry"].fields["normal"].fields["vector"]
    assert vec[2] == pytest.approx((0.346453, -0.871746, 0.346453), abs=2e-6)
    # the intended decoding of GPAC's (badly encoded) bits: every tangent is an extreme
    # code, so all components have the same magnitude; no garbage from negative tangents
    d = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    tr = d.access_units[0].commands[0].root.fields["children"][1]
    vec = tr.fields["children"][0].fields["geometry"].fields["normal"].fields["vector"]
    for v in vec:
        assert [abs(c) for c in v] == pytest.approx([1 / math.sqrt(3)] * 3, abs=1e-6)
    assert vec[2][1] < 0                        # (0, -1, 0): the dominant y stays negative
    assert tr.fields["rotation"] == pytest.approx((0.57735, 0.57735, 0.57735, 2.0944),
                                                  abs=1e-4)


# --- encoding the BT sources to GPAC's bytes --------------------------------------------------

@pytest.mark.parametrize("name", sorted(VECTORS))
def test_encode_matches_gpac_bytes(name):
    oti, dsi, ts, aus = gpac(name)
    _, opts = VECTORS[name]
    st = source(name)
    _es = encode_stream(st, gpac_compat=True, **opts)
    d2, oti2, out = _es.dsi, _es.oti, _es.payloads
    assert (d2, oti2) == (dsi, oti)
    assert out == [a for _, a, _ in aus]
    if name not in COMPAT_ONLY:
        assert encode_stream(st, **opts).payloads == out
    # NHNT triple byte-identical to MP4Box's export
    nhnt, media, info = nhnt_bytes(EncodedStream.of(oti2, d2, [(au.time, a, au.is_rap) for au, a in
                                    zip(st.access_units, out)], st.timescale))
    assert nhnt == (V / f"{name}.nhnt").read_bytes()
    assert media == (V / f"{name}.media").read_bytes()
    assert info == (V / f"{name}.info").read_bytes()


def test_encode_face_qp_default_refuses_qp14_truncation():
    with pytest.raises(EncodeError, match="QP14"):
        encode_stream(source("fba_face_qp"))


def test_encode_qp_normals_default_writes_correct_bits():
    st = source("qp_normals")
    _es = encode_stream(st)
    _, _, out = _es.dsi, _es.oti, _es.payloads
    gp = gpac("qp_normals")[3][0][1]
    assert out[0] != gp and len(out[0]) == len(gp)
    oti, dsi, _, _ = gpac("qp_normals")
    d = BifsDecoder(decode_bifs_config(dsi, oti)).decode_au(out[0])
    tr = d.commands[0].root.fields["children"][1]
    # 8-bit normal quantisation: 7 bits per tangent over [0, 1] -> |err| of the angle <= pi/4/254
    angle_tol = math.pi / 4 / 254 * 2 + 1e-6
    assert abs(tr.fields["rotation"][3] - 0.5) <= angle_tol
    assert tr.fields["rotation"][:3] == pytest.approx((0.0, 1.0, 0.0), abs=1e-6)
    vec = tr.fields["children"][0].fields["geometry"].fields["normal"].fields["vector"]
    for got, want in zip(vec, [(0, 0, 1), (0.6, 0, 0.8), (0, -1, 0)]):
        cosang = sum(a * b for a, b in zip(got, want))
        assert math.acos(min(1.0, cosang)) <= angle_tol
    # and GPAC's (buggy-sign) decoder reads these bits identically: no negative tangent
    g = BifsDecoder(decode_bifs_config(dsi, oti), gpac_compat=True).decode_au(out[0])
    gv = g.commands[0].root.fields["children"][1].fields["children"][0].fields["geometry"] \
        .fields["normal"].fields["vector"]
    assert gv == vec


def test_encode_refuses_normal_gpac_would_misread():
    st = source("qp_normals")
    normal = st.access_units[0].commands[0].root.fields["children"][1].fields["children"][0] \
        .fields["geometry"].fields["normal"]
    normal.fields["vector"] = [(0.6, -0.3, 0.74)]
    with pytest.raises(EncodeError, match="normalQuant FALSE"):
        encode_stream(st)
    # intended bits on request; GPAC's encoder in compat mode
    encode_stream(st, normal_policy="intended")
    encode_stream(st, gpac_compat=True)


# --- worked examples, §3.7 -------------------------------------------------------------------

def test_worked_example_face_noqp_first_31_bits():
    _es = encode_stream(source("fba_face_noqp"))
    _, _, out = _es.dsi, _es.oti, _es.payloads
    expect = ("11" "000000" "0" "0" "0" "001" "0" "1" "1" "0" "1" "0" "0" "110100" "0" "1" "1")
    assert len(expect) == 30
    assert bits(out[0]).startswith(expect)
    # decoding: the MFString info starts at bit 30 (reserved 0, list 1, endFlag 0, ...)
    assert bits(out[0])[30:33] == "010"


def test_worked_example_body_au1():
    oti, dsi, ts, aus = gpac("fba_body")
    assert aus[1][1] == bytes.fromhex("94000000 00c800".replace(" ", ""))
    b = bits(aus[1][1])
    assert b[:2] == "10" and b[2:4] == "01" and b[4:7] == "010" and b[7:16] == "000000000"
    assert int(b[16:48], 2) == 200 and b[48] == "0"
    _es = encode_stream(source("fba_body"))
    _, _, out = _es.dsi, _es.oti, _es.payloads
    assert out[1] == aus[1][1]



@pytest.mark.parametrize("name", sorted(VECTORS))
def test_gpac_compat_decode_equals_gpac_dump(name):
    """gpac_compat (sign bug, vector-mode local QPs, the end-of-AU list guard while no QP is
    active) reproduces GPAC's own decode of every vector."""
    oti, dsi, ts, aus = gpac(name)
    g = decode_stream(EncodedStream.of(oti, dsi, aus, ts), gpac_compat=True)
    ref = gpac_decode(name)
    if name == "fba_face_def":        # the dump's DEF names number the nodes differently
        ref = source(name)
        ref.access_units[0].commands[0].use_names = True
    assert diff(ref, g, defaults=True, names=False, config=False, rel_tol=1e-5,
                abs_tol=1e-6) is None


def test_list_guard_only_outside_a_qp_scope():
    # fba_face_qp: the FIT's last MF list end flag is at bit 2146 of 2152 (offset 2 of the
    # last byte) under the QP: GPAC reads it, and so does the guard
    oti, dsi, ts, aus = gpac("fba_face_qp")
    assert 8 * len(aus[0][1]) == 2152
    g = decode_stream(EncodedStream.of(oti, dsi, aus), gpac_compat=True, gpac_list_guard=True)
    assert diff(decode_stream(EncodedStream.of(oti, dsi, aus)), g, config=False) is None
    # without a QP the same situation is misread (fba_body AU 2); an appended byte cures it
    oti, dsi, ts, aus = gpac("fba_body")
    fixed = [(t, d + (b"\x00" if k == 2 else b""), r) for k, (t, d, r) in enumerate(aus)]
    g = decode_stream(EncodedStream.of(oti, dsi, fixed), gpac_compat=True)
    assert len(g.access_units[2].commands) == 1
    # gpac_pad adds exactly that byte, and none to fba_face_qp (whose flag is under a QP)
    _es = encode_stream(source("fba_body"), gpac_pad=True)
    _, _, out = _es.dsi, _es.oti, _es.payloads
    assert out == [d for _, d, _ in fixed]
    _es = encode_stream(source("fba_face_qp"), gpac_pad=True, gpac_compat=True)
    _, _, out = _es.dsi, _es.oti, _es.payloads
    assert out == [gpac("fba_face_qp")[3][0][1]]


PMF = SHARED / "vectors" / "gpac-pmf"


@pytest.mark.skipif(not (PMF / "pmf_body_2000.nhnt").exists(), reason="PMF vectors absent")
def test_pmf_body_2000_without_its_appended_byte_is_read_alike_under_the_guard():
    # its command frame ends in a node-list end flag and an MFNode end flag at offsets 2 and 4
    # of the last byte; GPAC reads those (suite: bifs-media-imagetexture-no-od), so the guard,
    # which acts on lists of values only, reads it as intended with or without the extra byte
    oti, dsi, ts, aus = read_nhnt(PMF / "pmf_body_2000")
    ok = decode_stream(EncodedStream.of(oti, dsi, aus))
    assert diff(ok, decode_stream(EncodedStream.of(oti, dsi, aus), gpac_compat=True), config=False) is None
    cut = [(t, d[:-1], r) for t, d, r in aus]
    assert diff(ok, decode_stream(EncodedStream.of(oti, dsi, cut)), config=False) is None
    assert diff(ok, decode_stream(EncodedStream.of(oti, dsi, cut), gpac_compat=True),
                config=False) is None


SUITE = SHARED / "vectors" / "gpac-suite"


@pytest.mark.skipif(not (SUITE / "bifs-media-imagetexture-no-od.nhnt").exists(),
                    reason="gpac-suite absent")
@pytest.mark.parametrize("name", ["bifs-media-imagetexture-no-od", "bifs-media-sound-spatialize",
                                  "bifs-command-global-qp"])
def test_node_and_mfnode_end_flags_in_the_last_byte_are_read(name, monkeypatch):
    """MP4Box's decode of these scenes (no QP active at the end of the AU) shows that GPAC reads
    node-list and MFNode end flags inside the AU's last byte: the guard leaves them alone, and
    gpac_compat decodes them as intended (no invented route or command)."""
    oti, dsi, ts, aus = read_nhnt(SUITE / name)
    intended = decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    guarded = decode_stream(EncodedStream.of(oti, dsi, aus, ts), gpac_compat=True)
    assert diff(intended, guarded, config=False) is None
    # and the situation is there: an end flag read at offset 1..7 of some AU's last byte
    seen = []
    orig = BitReader.read_bit

    def spy(self, what=""):
        if what in ("node list endFlag", "MF list endFlag") and self.pos > self.end - 8 \
                and self.pos % 8:
            seen.append(what)
        return orig(self, what)
    monkeypatch.setattr(BitReader, "read_bit", spy)
    decode_stream(EncodedStream.of(oti, dsi, aus, ts))
    assert seen
