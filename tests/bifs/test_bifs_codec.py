"""BIFS codec: round trips of every FBA node type and every command, encoder choices (mask/list,
MF list/vector, escapes, USE), QP scoping, errors on bad input, statistics, GPAC padding."""

from __future__ import annotations

import random

import pytest
from bitarray import bitarray

from fbacodec.containers.stream import EncodedStream
from fbacodec.bifs import nodetables as nt
from fbacodec.bifs import quant as Q
from fbacodec.bifs.codec import (BifsDecoder, BifsEncoder, decode_stream, encode_stream)
from fbacodec.scene.compare import diff, diff_nodes
from fbacodec.bifs.config import config_for_stream, decode_bifs_config, encode_bifs_config
from fbacodec.scene.model import (AccessUnit, BifsConfig, BifsStream, FieldReplace,
                                 GlobalQuantizer, IndexedValueDelete, IndexedValueInsert,
                                 IndexedValueReplace, MultipleIndexedReplace, MultipleReplace,
                                 Node, NodeDelete, NodeDeleteEx, NodeInsert, NodeReplace, ODUrl,
                                 Route, RouteDelete, RouteInsert, RouteReplace, SceneReplace)
from fbacodec.errors import BitstreamError, EncodeError, FbaCodecError

FBA_NODES = ("Face", "FAP", "FDP", "FIT", "FaceDefMesh", "FaceDefTables", "FaceDefTransform",
             "Viseme", "Expression", "Body", "BDP", "BAP", "BodyDefTable",
             "BodySegmentConnectionHint")


def bits(data: bytes) -> str:
    b = bitarray()
    b.frombytes(data)
    return b.to01()


def stream(*aus, **cfg) -> BifsStream:
    return BifsStream(BifsConfig(**cfg), [AccessUnit(i * 1000, list(c), i == 0)
                                          for i, c in enumerate(aus)])


def roundtrip(st: BifsStream, **opts):
    _es = encode_stream(st, **opts)
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    dec = decode_stream(EncodedStream.of(oti, dsi, [(au.time, d, au.is_rap) for au, d in
                                   zip(st.access_units, out)]))
    return dec, out


def child_for(ndt: str) -> Node:
    """A small valid node for an SFNode/MFNode field of NDT ``ndt``."""
    for name in ("Viseme", "Expression", "FAP", "FDP", "FIT", "FaceDefTables", "FaceDefMesh",
                 "FaceDefTransform", "BDP", "BAP", "BodyDefTable", "Coordinate",
                 "TextureCoordinate", "Appearance", "Material", "IndexedFaceSet", "Shape",
                 "Transform", "WorldInfo", "Color", "Normal", "ImageTexture"):
        if any(m["ndt"] == ndt for m in nt.node_def(name).ndt_membership):
            n = Node(name)
            if name == "Transform":
                n.fields["translation"] = (1.0, 2.0, 3.0)
            return n
    raise LookupError(ndt)


def value_for(f: nt.FieldDef, k: int):
    """A non-default value of field ``f`` (deterministic, varied by ``k``)."""
    t = f.type
    if t == "SFNode":
        return child_for(f.ndt)
    if t == "MFNode":
        return [child_for(f.ndt), child_for(f.ndt)]
    if t.startswith("MF"):
        return [sf_for(f.sftype, k + i) for i in range(1 + k % 8)]
    return sf_for(t, k, f.default)


def sf_for(t: str, k: int, default=None):
    if t == "SFBool":
        return not default if default is not None else bool(k % 2)
    if t == "SFInt32":
        return k * 7 - 3 if (k * 7 - 3) != default else k + 11
    if t == "SFFloat":
        return Q.f32(0.25 * k - 1.5)
    if t == "SFTime":
        return 1.0 / 3 + k
    if t in ("SFVec2f", "SFVec3f", "SFColor", "SFRotation"):
        n = nt.NCOMP[t]
        return tuple(Q.f32(0.1 * (k + i) + 0.05) for i in range(n))
    if t == "SFString":
        return f"s{k}é"
    if t == "SFURL":
        return ODUrl(k) if k % 2 else f"http://x/{k}"
    raise AssertionError(t)


def full_node(name: str) -> Node:
    n = Node(name)
    for k, f in enumerate(nt.node_def(name).def_fields):
        try:
            n.fields[f.name] = value_for(f, k)
        except LookupError:          # no node table for that NDT (e.g. SFAudioNode)
            pass
    return n


# --- every FBA node type, lossless --------------------------------------------------------

@pytest.mark.parametrize("name", FBA_NODES)
def test_every_fba_node_roundtrip(name):
    node = full_node(name)
    node.node_id = 2
    scene = Node("Group", {"children": [Node("WorldInfo", {"title": "x"}, node_id=1)]})
    st = stream([SceneReplace(scene)], [NodeReplace(1, node)],
                [FieldReplace(2, nt.node_def(name).in_fields[0].name,
                              value_for(nt.node_def(name).in_fields[0], 5))]
                if nt.node_def(name).in_fields else [NodeDelete(2)])
    dec, _ = roundtrip(st)
    assert diff(st, dec, names=False, config=False) is None
    # every DEF field was non-default, so every one is present in the decoded node
    got = dec.access_units[1].commands[0].new
    assert set(got.fields) == set(node.fields)


def test_fba_nodes_in_their_places_and_escape_codes():
    body = Node("Body", {"bdp": Node("BDP", {"bodyDefTables": [Node("BodyDefTable")]}),
                         "bap": Node("BAP")})
    st = stream([SceneReplace(Node("Group", {"children": [body]}))])
    dec, out = roundtrip(st)
    assert diff(st, dec, names=False, config=False) is None
    b = bits(out[0])
    # SceneReplace 11, reserved+useNames+protos 00000000, Group 0 001 0, mask 1 1,
    # children reserved 0 list 1, endFlag 0, then Body: 0 + 000000 (v1 escape) + 011 (v2 code 3)
    assert b[:20] == "11" "00000000" "0" "001" "0" "1" "1" "0" "1" "0"
    assert b[20:30] == "0" "000000" "011"
    # Body: no DEF, mask (3 fields, 2 present: 3 < 1 + 2*3), bdp present -> BDP: 0 + v1 width
    # 0 (nothing) + v2 '10'
    assert b[30:33] == "0" "1" "1"
    assert b[33:36] == "0" "10"


def test_use_is_same_object_and_null():
    shape = Node("Shape", node_id=1)
    st = stream([SceneReplace(Node("Group", {"children": [
        Node("Transform", {"children": [shape]}), Node("Transform", {"children": [shape]}),
        Node("Face", {"fap": None, "fit": Node("FIT", {"FAPs": [1]})})]}))])
    dec, out = roundtrip(st)
    ch = dec.access_units[0].commands[0].root.fields["children"]
    assert ch[0].fields["children"][0] is ch[1].fields["children"][0]
    # the NULL SFNode (fap) is the default: not written at all
    assert "fap" not in ch[2].fields
    # an explicit NULL through a FieldReplace: '1' + nodeIDbits one-bits
    st2 = stream([SceneReplace(Node("Group", {"children": [Node("Face", node_id=1)]}))],
                 [FieldReplace(1, "fap", None)])
    dec2, out2 = roundtrip(st2)
    assert dec2.access_units[1].commands[0].value is None
    # Replace 10, FieldReplace 01, node 0, IN index 000, SFNode: USE 1 + all-ones 1, more 0
    assert bits(out2[1])[:10] == "10" "01" "0" "000" "1" "1"


def test_mask_list_choice_and_fdp_order():
    # Transform: 6 DEF fields, w = 3; one field -> 6 < 1 + 1*4 false -> list; two -> mask
    one = Node("Transform", {"translation": (1.0, 0.0, 0.0)})
    two = Node("Transform", {"translation": (1.0, 0.0, 0.0), "scale": (2.0, 2.0, 2.0)})
    for node, is_mask in ((one, "0"), (two, "1")):
        _, out = roundtrip(stream([SceneReplace(Node("Group", {"children": [node]}))]))
        # Group header 15 bits, mask '11', children '01', endFlag '0', Transform code 0 101111 0
        b = bits(out[0])
        assert b[20:28] == "0" "101111" "0"
        assert b[28] == is_mask
    # FDP: always a list; faceSceneGraph (3) emitted before faceDefTables (2)
    fdp = Node("FDP", {"faceDefTables": [Node("FaceDefTables")],
                       "faceSceneGraph": [Node("Group")]})
    enc = BifsEncoder(BifsConfig())
    from fbacodec.bits import BitWriter
    w = BitWriter()
    enc._sfnode(w, fdp, "SFFDPNode", 0)
    b = w.to01()
    assert b[:4] == "0" "1" "0" "0"           # not USE, code 1, no DEF, list
    assert b[4:8] == "0" "011"                # endFlag 0, DEF index 3 first


@pytest.mark.parametrize("n", [0, 1, 6, 7, 40])
def test_mf_list_vector_choice(n):
    fit = Node("FIT", {"numeratorCoefs": [Q.f32(i / 7) for i in range(n)]}) if n else \
        Node("FIT")
    st = stream([SceneReplace(Node("Group", {"children": [Node("Face", {"fit": fit})]}))])
    dec, out = roundtrip(st)
    assert diff(st, dec, names=False, config=False) is None
    f = dec.access_units[0].commands[0].root.fields["children"][0].fields["fit"]
    assert f.fields.get("numeratorCoefs", []) == fit.fields.get("numeratorCoefs", [])
    # through a FieldReplace, where even an empty field is written: 0 1 1
    st2 = stream([SceneReplace(Node("Group", {"children": [
        Node("Face", {"fit": Node("FIT", node_id=1)})]}))],
                 [FieldReplace(1, "numeratorCoefs", [1.0] * n)])
    _, out2 = roundtrip(st2)
    b = bits(out2[1])[2 + 2 + 1 + 4:]     # Replace, FieldReplace, node ID (1 bit), IN index
    if n == 0:
        assert b[:3] == "011"
    elif n <= 6:
        assert b[:3] == "010" and len(out2[1]) * 8 >= 3 + 33 * n
    else:
        nb = n.bit_length()
        assert b[:2] == "00" and int(b[2:7], 2) == nb and int(b[7:7 + nb], 2) == n


def test_all_commands_roundtrip():
    fap = Node("FAP", {"open_jaw": 5}, node_id=2)
    grp = Node("Group", {"children": [Node("Face", {"fap": fap}, node_id=3)]}, node_id=1)
    tr = Node("Transform", node_id=4)
    fit = Node("FIT", {"FAPs": [1, 2, 3]}, node_id=5)
    grp.fields["children"] += [tr, Node("Face", {"fit": fit})]
    st = stream(
        [SceneReplace(grp, [Route(2, "open_jaw", 2, "head_yaw", 1)])],
        [NodeInsert(1, Node("WorldInfo", {"title": "a"}), -1),
         NodeInsert(4, Node("Group"), 0), NodeInsert(1, Node("Group"), 3),
         FieldReplace(2, "open_jaw", -7), FieldReplace(5, "Graph", [4, 5])],
        [IndexedValueInsert(5, "FAPs", 9, 1), IndexedValueInsert(5, "FAPs", 10, -1),
         IndexedValueReplace(5, "FAPs", 11, 0), IndexedValueDelete(5, "FAPs", 2),
         IndexedValueInsert(4, "children", Node("Shape"), 0)],
        [RouteInsert(Route(2, "head_yaw", 2, "open_jaw", 2)), RouteInsert(Route(2, "open_jaw",
                                                                                2, "shift_jaw")),
         RouteReplace(1, 2, "shift_jaw", 2, "open_jaw"), RouteDelete(2)],
        [MultipleReplace(2, {"open_jaw": 1, "head_roll": 2}),
         MultipleIndexedReplace(5, "FAPs", {0: 3, 2: 4, 300: 5}),
         GlobalQuantizer(Node("QuantizationParameter", {"position3DQuant": True})),
         GlobalQuantizer(None), NodeDeleteEx(4)],
        [NodeReplace(3, Node("Body", node_id=3)), NodeDelete(5)])
    dec, _ = roundtrip(st)
    assert diff(st, dec, names=False, config=False) is None
    assert dec.config.route_id_bits == 2


def test_scene_replace_folds_following_route_inserts():
    g = Node("Group", {"children": [Node("FAP", node_id=1)]}, node_id=2)
    g.fields["children"] = [Node("Face", {"fap": g.fields["children"][0]})]
    st = stream([SceneReplace(g), RouteInsert(Route(1, "open_jaw", 1, "head_yaw"))])
    dec, _ = roundtrip(st)
    cmds = dec.access_units[0].commands
    assert len(cmds) == 1 and len(cmds[0].routes) == 1
    assert (cmds[0].routes[0].out_field, cmds[0].routes[0].in_field) == ("open_jaw", "head_yaw")


def test_use_names_roundtrip():
    fap = Node("FAP", {"open_jaw": 3}, node_id=1, name="MYFAP")
    st = stream([SceneReplace(Node("Group", {"children": [Node("Face", {"fap": fap})]}),
                              use_names=True)], [FieldReplace(1, "open_jaw", 4)])
    dec, out = roundtrip(st)
    assert diff(st, dec, config=False) is None
    assert bits(b"MYFAP\x00") in bits(out[0])


# --- quantisation --------------------------------------------------------------------------

def qp(**f):
    return Node("QuantizationParameter", f)


def test_qp_scope_siblings_local_and_reset_per_au():
    p = (0.3, -0.7, 0.9)
    q = qp(position3DQuant=True, position3DMin=(-1.0, -1.0, -1.0),
           position3DMax=(1.0, 1.0, 1.0), position3DNbBits=6)
    ql = qp(isLocal=True, position3DQuant=True, position3DMin=(-1.0, -1.0, -1.0),
            position3DMax=(1.0, 1.0, 1.0), position3DNbBits=4)

    def tr(nid=None):
        return Node("Transform", {"translation": p}, node_id=nid)

    rec6 = tuple(Q.dequantize(Q.quantize(c, -1, 1, 6), -1, 1, 6) for c in p)
    rec4 = tuple(Q.dequantize(Q.quantize(c, -1, 1, 4), -1, 1, 4) for c in p)
    scene = Node("Group", {"children": [
        tr(), q, tr(), Node("Group", {"children": [tr(), ql, tr(), tr()]}), tr(1)]})
    st = stream([SceneReplace(scene)], [FieldReplace(1, "translation", p)])
    dec, out = roundtrip(st)
    ch = dec.access_units[0].commands[0].root.fields["children"]
    assert ch[0].fields["translation"] == tuple(Q.f32(c) for c in p)   # before the QP: plain
    assert ch[2].fields["translation"] == rec6
    inner = ch[3].fields["children"]
    assert inner[0].fields["translation"] == rec6     # QP applies to nested nodes
    assert inner[2].fields["translation"] == rec4     # local QP: next sibling only
    assert inner[3].fields["translation"] == rec6     # back to the field's QP
    assert ch[4].fields["translation"] == rec6
    for a, b in zip(rec6, p):
        assert abs(a - b) <= 2 / 63 / 2 + 1e-7        # half a step
    # the next AU starts without a QP: the FieldReplace value is plain float32
    assert dec.access_units[1].commands[0].value == tuple(Q.f32(c) for c in p)


def test_qp_nbbits_fields_take_5_bits_under_a_qp():
    q1 = qp(colorQuant=False)
    q2 = qp(position3DNbBits=12)
    st = stream([SceneReplace(Node("Group", {"children": [q1, q2]}))])
    dec, _ = roundtrip(st)
    assert dec.access_units[0].commands[0].root.fields["children"][1] \
        .fields["position3DNbBits"] == 12
    enc = BifsEncoder(BifsConfig(), collect_stats=True)
    enc.encode_au(AccessUnit(0, [SceneReplace(Node("Group", {"children": [q1, q2]}))]))
    qbits = enc.stats.fields[("QuantizationParameter", "position3DNbBits")]
    assert qbits == 5
    enc2 = BifsEncoder(BifsConfig(), collect_stats=True)
    enc2.encode_au(AccessUnit(0, [SceneReplace(Node("Group", {"children": [q2]}))]))
    assert enc2.stats.fields[("QuantizationParameter", "position3DNbBits")] == 32


def test_qp_as_sfnode_has_no_effect_and_global_quantizer():
    p = (0.3, -0.7, 0.9)
    plain = tuple(Q.f32(c) for c in p)
    gq = qp(position3DQuant=True, position3DMin=(-1.0,) * 3, position3DMax=(1.0,) * 3,
            position3DNbBits=5)
    rec = tuple(Q.dequantize(Q.quantize(c, -1, 1, 5), -1, 1, 5) for c in p)
    st = stream([SceneReplace(Node("Group", {"children": [Node("Transform", node_id=1)]}))],
                [GlobalQuantizer(gq), FieldReplace(1, "translation", p)],
                [FieldReplace(1, "translation", p)],
                [GlobalQuantizer(None), FieldReplace(1, "translation", p)])
    dec, _ = roundtrip(st)
    assert dec.access_units[1].commands[1].value == rec
    assert dec.access_units[2].commands[0].value == rec     # the global QP persists
    assert dec.access_units[3].commands[1].value == plain


def test_integer_categories_13_and_qp14():
    ifs = Node("IndexedFaceSet", {
        "coord": Node("Coordinate", {"point": [(0.0, 0.0, 0.0)] * 5}),
        "coordIndex": [0, 1, 4, -1, 3, 2, 4, -1]})
    fit = Node("FIT", {"FAPs": [-1, 3, 68], "numeratorImpulse": [1023]})
    scene = Node("Group", {"children": [qp(), Node("Shape", {"geometry": ifs}),
                                        Node("Face", {"fit": fit})]})
    enc = BifsEncoder(config_for_stream(stream([SceneReplace(scene)])), collect_stats=True)
    data = enc.encode_au(AccessUnit(0, [SceneReplace(scene)]))
    assert enc.stats.fields[("FIT", "FAPs")] == 2 + 3 * (1 + 7) + 1     # 7 bits each
    assert enc.stats.fields[("FIT", "numeratorImpulse")] == 2 + 1 + 10 + 1
    # coordIndex: 8 values of bitsize(5) = 3 bits in a vector (n = 8 >= 7)
    assert enc.stats.fields[("IndexedFaceSet", "coordIndex")] == 2 + 5 + 4 + 8 * 3
    dec = BifsDecoder(enc.config).decode_au(data)
    g = dec.commands[0].root.fields["children"]
    assert g[1].fields["geometry"].fields["coordIndex"] == ifs.fields["coordIndex"]
    assert g[2].fields["fit"].fields["FAPs"] == [-1, 3, 68]
    # out of range under a QP: refused by default, truncated with gpac_compat
    fit.fields["FAPs"] = [200]
    with pytest.raises(EncodeError, match="does not fit"):
        BifsEncoder(enc.config).encode_au(AccessUnit(0, [SceneReplace(scene)]))
    d2 = BifsEncoder(enc.config, gpac_compat=True).encode_au(AccessUnit(0, [SceneReplace(scene)]))
    got = BifsDecoder(enc.config).decode_au(d2).commands[0].root.fields["children"][2]
    assert got.fields["fit"].fields["FAPs"] == [((200 + 1) & 127) - 1]


def test_qp14_no_coordinate_is_refused():
    ifs = Node("IndexedFaceSet", {"coordIndex": [0, 1, 2]})
    scene = Node("Group", {"children": [qp(), Node("Shape", {"geometry": ifs})]})
    with pytest.raises(EncodeError, match="coordinate count"):
        encode_stream(stream([SceneReplace(scene)]))


def test_efficient_float_coding():
    q = qp(useEfficientCoding=True, colorQuant=False)
    m = Node("Material", {"diffuseColor": (0.1, 0.5, 0.0), "shininess": 0.75})
    st = stream([SceneReplace(Node("Group", {"children": [
        q, Node("Shape", {"appearance": Node("Appearance", {"material": m})})]}))])
    dec, _ = roundtrip(st)
    got = dec.access_units[0].commands[0].root.fields["children"][1] \
        .fields["appearance"].fields["material"]
    assert got.fields["diffuseColor"] == tuple(Q.efficient_float_value(c) for c in
                                               (0.1, 0.5, 0.0))
    assert got.fields["shininess"] == 0.75


# --- errors and robustness ----------------------------------------------------------------

def face_scene():
    face = full_node("Face")
    face.fields["fap"] = Node("FAP", {"open_jaw": 5, "viseme": full_node("Viseme")})
    return stream([SceneReplace(Node("Group", {"children": [face]}))])


def face_au():
    st = face_scene()
    _es = encode_stream(st)
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    return decode_bifs_config(dsi, oti), out[0]


def test_truncated_aus_raise_typed_errors():
    cfg, data = face_au()
    for n in range(len(data)):
        with pytest.raises(FbaCodecError):
            BifsDecoder(cfg).decode_au(data[:n])
    BifsDecoder(cfg).decode_au(data)


def test_random_bytes_never_crash():
    cfg, data = face_au()
    rng = random.Random(1)
    for i in range(300):
        if i % 2:
            d = bytearray(data)
            for _ in range(3):
                d[rng.randrange(len(d))] ^= 1 << rng.randrange(8)
            d = bytes(d)
        else:
            d = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        try:
            BifsDecoder(cfg).decode_au(d)
        except FbaCodecError:
            pass


def test_specific_errors():
    cfg = BifsConfig(node_id_bits=3)
    # USE of an undefined node ID: SceneReplace, header, top node USE of ID 3
    from fbacodec.bits import BitWriter
    w = BitWriter()
    w.write(3, 2); w.write(0, 8); w.write(1, 1); w.write(2, 3); w.write(0, 2)  # noqa: E702
    with pytest.raises(BitstreamError, match="undefined node ID 3"):
        BifsDecoder(cfg).decode_au(w.getvalue())
    # unknown node code: SFTopNode code 5 of 3 bits
    w = BitWriter()
    w.write(3, 2); w.write(0, 8); w.write(0, 1); w.write(5, 3); w.write(0, 8)  # noqa: E702
    with pytest.raises(BitstreamError, match="unknown node code 5 in SFTopNode version 1") as e:
        BifsDecoder(cfg).decode_au(w.getvalue())
    assert e.value.pos == 10
    # a command on an undefined node
    with pytest.raises(BitstreamError, match="not defined"):
        BifsDecoder(cfg).decode_au(bytes([0b10010100, 0, 0, 0, 0]))
    # a PROTO in a stream whose config has no protoIDbits: malformed, at the PROTO's bit
    w = BitWriter()
    w.write(3, 2); w.write(0, 7); w.write(1, 1); w.write(0, 6)  # noqa: E702
    with pytest.raises(BitstreamError, match="protoIDbits = 0") as e:
        BifsDecoder(cfg).decode_au(w.getvalue())
    assert e.value.pos == 10
    # vector count larger than the bits left
    st = stream([SceneReplace(Node("Group", {"children": [
        Node("Face", {"fit": Node("FIT", node_id=1)})]}))])
    d = BifsDecoder(cfg)
    d.decode_au(encode_stream(st, node_id_bits=3).payloads[0])
    w = BitWriter()
    w.write(2, 2); w.write(1, 2); w.write(0, 3); w.write(0, 4)  # FieldReplace FIT.FAPs  # noqa
    w.write(0, 1); w.write(0, 1); w.write(31, 5); w.write((1 << 31) - 1, 31)  # noqa: E702
    with pytest.raises(BitstreamError, match="count"):
        d.decode_au(w.getvalue())
    # a node outside the expected NDT (USE of a FIT where SF3DNode is expected)
    g = Node("Group", {"children": [Node("Face", {"fit": Node("FIT", node_id=2)})]},
             node_id=1)
    d2 = BifsDecoder(cfg)
    d2.decode_au(encode_stream(stream([SceneReplace(g)]), node_id_bits=3).payloads[0])
    w = BitWriter()
    w.write(0, 2); w.write(0, 2); w.write(0, 3); w.write(3, 2)  # noqa: E702
    w.write(1, 1); w.write(1, 3); w.write(0, 1)                  # noqa: E702 USE 2 (FIT)
    with pytest.raises(BitstreamError, match="USE of FIT .* SF3DNode"):
        d2.decode_au(w.getvalue())


def test_depth_limit():
    n = Node("Group")
    top = n
    for _ in range(80):
        c = Node("Group")
        n.fields["children"] = [c]
        n = c
    st = stream([SceneReplace(top)])
    with pytest.raises(EncodeError, match="deeper"):
        encode_stream(st)
    enc = BifsEncoder(BifsConfig(), max_depth=500)
    data = enc.encode_au(st.access_units[0])
    with pytest.raises(BitstreamError, match="deeper than 64"):
        BifsDecoder(BifsConfig()).decode_au(data)
    BifsDecoder(BifsConfig(), max_depth=500).decode_au(data)


def test_encoder_errors():
    with pytest.raises(EncodeError, match="not allowed"):
        encode_stream(stream([SceneReplace(Node("Group", {"children": [Node("FIT")]}))]))
    with pytest.raises(EncodeError, match="no field"):
        encode_stream(stream([SceneReplace(Node("Group", {"nope": 1}))]))
    with pytest.raises(EncodeError, match="not defined"):
        encode_stream(stream([SceneReplace(Node("Group"))], [FieldReplace(3, "open_jaw", 1)]))


# --- statistics and GPAC padding -----------------------------------------------------------

def test_stats_parts_sum_to_au_size():
    cfg, data = face_au()
    d = BifsDecoder(cfg, collect_stats=True)
    d.decode_au(data)
    s = d.stats
    assert s.total_bits == 8 * len(data)
    assert s.parts_sum() == s.total_bits
    assert 0 <= s.padding_bits < 8
    assert s.fields[("FAP", "open_jaw")] == 32     # list flag + 7-bit index are the node's
    assert s.nodes["FAP"] > 0 and s.commands["(command frame)"] > 0
    enc = BifsEncoder(cfg, collect_stats=True)
    out = enc.encode_au(face_scene().access_units[0])
    assert out == data
    assert enc.stats.parts_sum() == enc.stats.total_bits == 8 * len(data)
    assert enc.stats.fields == s.fields and enc.stats.nodes == s.nodes
    assert s.raw_bits > 0 and s.quantised_bits == 0


def test_gpac_pad_appends_a_byte_when_the_last_list_flag_is_in_the_last_byte():
    # fba_body AU 2 situation: a list end flag at offset 1..7 of the last byte
    hits = 0
    for n in range(1, 40):
        st = stream([SceneReplace(Node("Group", {"children": [
            Node("WorldInfo", {"info": ["x" * n]})]}))])
        plain = encode_stream(st).payloads[0]
        padded = encode_stream(st, gpac_pad=True).payloads[0]
        assert padded in (plain, plain + b"\x00")
        if padded != plain:
            hits += 1
        es = encode_stream(st)
        cfg = decode_bifs_config(es.dsi, es.oti)
        # with GPAC's guard, the padded AU decodes to the intended scene
        g = BifsDecoder(cfg, gpac_list_guard=True).decode_au(padded)
        assert diff_nodes(g.commands[0].root, st.access_units[0].commands[0].root,
                          names=False) is None
    assert hits > 0


def test_unset_bounds_quirk():
    fdt = Node("FaceDefTransform", {"scaleDef": (2.0, 0.5, 1.5),
                                    "faceSceneGraphNode": Node("Transform")})
    q = qp(scaleQuant=True, scaleMin=-4.0, scaleMax=4.0)
    root = Node("Group", {"children": [q, Node("Face", {"fdp": Node("FDP", {"faceDefTables": [
        Node("FaceDefTables", {"faceDefTransform": [fdt]})]})})]})
    st = stream([SceneReplace(root)])
    with pytest.raises(EncodeError, match="4.7"):
        encode_stream(st)
    dec, _ = roundtrip(st, gpac_compat=True)
    got = dec.access_units[0].commands[0].root.fields["children"][1].fields["fdp"] \
        .fields["faceDefTables"][0].fields["faceDefTransform"][0]
    assert got.fields["scaleDef"] == (0.0, 0.0, 0.0)      # range [max(0,-4), min(0,4)]


def test_vector_mode_local_qp_quirk():
    p = (0.3, -0.7, 0.9)
    ql = qp(isLocal=True, position3DQuant=True, position3DMin=(-1.0,) * 3,
            position3DMax=(1.0,) * 3, position3DNbBits=4)
    kids = [ql] + [Node("Transform", {"translation": p}) for _ in range(7)]
    st = stream([SceneReplace(Node("Group", {"children": kids}))])
    _es = encode_stream(st)
    dsi, oti, out = _es.dsi, _es.oti, _es.payloads
    dec = decode_stream(EncodedStream.of(oti, dsi, [(0, out[0], True)]))
    ch = dec.access_units[0].commands[0].root.fields["children"]
    rec4 = tuple(Q.dequantize(Q.quantize(c, -1, 1, 4), -1, 1, 4) for c in p)
    assert ch[1].fields["translation"] == rec4
    assert all(c.fields["translation"] == tuple(Q.f32(v) for v in p) for c in ch[2:])
    # GPAC's decoder keeps the local QP for every following sibling of a vector-coded field:
    # it reads the plain 32-bit floats of ch[2:] as 4-bit codes and goes astray
    try:
        g = decode_stream(EncodedStream.of(oti, dsi, [(0, out[0], True)]), gpac_compat=True)
    except FbaCodecError:
        return
    assert diff(st, g, names=False, config=False) is not None


def test_config_retry_other_version_and_v2_dsis():
    cfg2 = BifsConfig(version=2, node_id_bits=2, use_predictive_mf_field=True)
    d2 = encode_bifs_config(cfg2)
    assert d2 == bytes.fromhex("440040")
    assert decode_bifs_config(d2, 2) == cfg2
    # a BIFSConfig signalled with OTI 2 does not end at the DSI's end as v2: GPAC's retry
    cfg1 = BifsConfig(version=1, node_id_bits=3)
    assert decode_bifs_config(encode_bifs_config(cfg1), 2) == cfg1
    assert encode_bifs_config(BifsConfig(version=2, node_id_bits=3,
                                         use_predictive_mf_field=True)) == bytes.fromhex("460040")
    sized = BifsConfig(node_id_bits=4, pixel_metric=True, pixel_width=640, pixel_height=480)
    assert decode_bifs_config(encode_bifs_config(sized), 1) == sized
    st = stream([SceneReplace(Node("Group", {"children": [Node("Face", node_id=9)]}))])
    assert config_for_stream(st).node_id_bits == 4
    assert config_for_stream(st, node_id_bits=6).node_id_bits == 6
    c = config_for_stream(st, predictive=True)
    assert (c.version, c.use_predictive_mf_field) == (2, True)
    with pytest.raises(BitstreamError):
        decode_bifs_config(b"\x18", 1)
    with pytest.raises(EncodeError):
        encode_bifs_config(BifsConfig(version=1, use_predictive_mf_field=True))


def test_random_bytes_v2_predictive_config():
    cfg = BifsConfig(version=2, node_id_bits=3, use_predictive_mf_field=True)
    rng = random.Random(7)
    for _ in range(300):
        d = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80)))
        try:
            BifsDecoder(cfg).decode_au(d)
        except FbaCodecError:
            pass


def test_delete_then_redefine_same_id():
    st = stream([SceneReplace(Node("Group", {"children": [Node("Transform", node_id=1)]},
                                   node_id=2))],
                [NodeDelete(1), NodeInsert(2, Node("Shape", node_id=1))],
                [FieldReplace(1, "geometry", Node("IndexedFaceSet"))])
    dec, _ = roundtrip(st)
    assert diff(st, dec, names=False, config=False) is None


def test_qp14_count_per_ifs_and_use_of_a_coordinate():
    """§4.5: each IndexedFaceSet outside an FDP stores its own Coordinate's count (the state is
    reset when the node that stored it finishes); a USE of a Coordinate sets the count too."""
    c3 = Node("Coordinate", {"point": [(0.0, 0.0, 0.0)] * 3}, node_id=1)
    c20 = Node("Coordinate", {"point": [(0.0, 0.0, 0.0)] * 20})
    ifs1 = Node("IndexedFaceSet", {"coord": c3, "coordIndex": [0, 1, 2, -1]})
    ifs2 = Node("IndexedFaceSet", {"coord": c20, "coordIndex": [19, 0, 7, -1]})
    ifs3 = Node("IndexedFaceSet", {"coord": c3, "coordIndex": [2, 1, 0, -1]})     # USE
    root = Node("Group", {"children": [qp()] + [Node("Shape", {"geometry": g})
                                                for g in (ifs1, ifs2, ifs3)]})
    st = stream([SceneReplace(root)])
    enc = BifsEncoder(config_for_stream(st), collect_stats=True)
    data = enc.encode_au(st.access_units[0])
    # per coordIndex field: reserved + isList + 4 x (flag + value) + end flag
    # bits: bitsize(3) = 2, bitsize(20) = 5, bitsize(3) = 2 (USE)
    assert enc.stats.fields[("IndexedFaceSet", "coordIndex")] == 3 * (2 + 1) + 4 * (2 + 5 + 2) \
        + 3 * 4
    dec = BifsDecoder(enc.config).decode_au(data)
    got = [c.fields["geometry"].fields["coordIndex"] for c in dec.commands[0].root
           .fields["children"][1:]]
    assert got == [[0, 1, 2, -1], [19, 0, 7, -1], [2, 1, 0, -1]]


def test_negative_zero_is_sent_unless_gpac_compat():
    # -0.0 == 0.0 (the default), but it is another float32: sent by default so that JSON/BT ->
    # BIFS -> JSON is the identity; gpac_compat drops it, as GPAC's C comparison does
    def decoded_fields(compat):
        s = BifsStream(BifsConfig(), [AccessUnit(0, [SceneReplace(Node("Group", {"children": [
            Node("Transform", {"translation": (0.0, -0.0, 0.0)})]}))])])
        _es = encode_stream(s, gpac_compat=compat)
        dsi, oti, aus = _es.dsi, _es.oti, _es.payloads
        d = decode_stream(EncodedStream.of(oti, dsi, [(0, aus[0], True)]))
        return d.access_units[0].commands[0].root.fields["children"][0].fields
    got = decoded_fields(False)["translation"]
    assert repr(got) == "(0.0, -0.0, 0.0)"
    assert decoded_fields(True) == {}
