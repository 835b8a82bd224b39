"""Extended updates beyond the FBA set (docs/bifs-nodes.md): XReplace (extended update 7) and the
PROTO commands ProtoListInsert / ProtoDelete / DeleteAllProtos (0, 1, 2): BT reading, encoding,
decoding and writing, MP4Box's bits where the GPAC suite has them."""

from __future__ import annotations

import pytest

from paths import SHARED
from fbacodec.bits import BitWriter
from fbacodec.bifs.codec import decode_stream, encode_stream
from fbacodec.bifs.config import decode_bifs_config
from fbacodec.containers.nhnt import read_nhnt
from fbacodec.containers.stream import EncodedStream
from fbacodec.errors import EncodeError, ParseError
from fbacodec.scene.bt import read_bt
from fbacodec.scene.btdump import write_bt
from fbacodec.scene.compare import diff, gpac_dump_view
from fbacodec.scene.model import (FieldReplace, IndexedValueInsert, ProtoDelete, ProtoDeleteAll,
                                  ProtoInsert, XReplace)
from fbacodec.scene.scenejson import scene_from_json, scene_to_json

SUITE = SHARED / "vectors" / "gpac-suite"
needs_suite = pytest.mark.skipif(not (SUITE / "bifs-all.nhnt").is_file(),
                                 reason="gpac-suite absent")

SCENE = """
PROTO P [ exposedField SFFloat _field0 1 ] { Shape { geometry Circle { radius IS _field0 } } }
OrderedGroup { children [
  DEF SW Switch { whichChoice 1 }
  DEF TR Transform2D { children [ DEF T1 TouchSensor {} DEF T2 TouchSensor {} ] }
  Shape { appearance Appearance { material DEF M1 Material2D { emissiveColor 1 0 0 } }
          geometry IndexedFaceSet2D { coord DEF C Coordinate2D { point [0 0 1 1 2 2] } } }
  Shape { appearance Appearance { material DEF M2 Material2D {} }
          geometry DEF TX Text { string ["a" "b"] } }
  P { _field0 3 }
] }
AT 100 {
  XREPLACE M2.emissiveColor BY M1.emissiveColor
  XREPLACE M2.transparency BY 0.5
  XREPLACE C.point[1] BY 5 5
  XREPLACE LAST C.point BY 7 7
  XREPLACE C.point[SW.whichChoice] BY 3 3
  XREPLACE TR.children[SW.whichChoice].enabled BY FALSE
  XREPLACE TR.children[0].enabled BY TRUE
  XREPLACE TR.children[0] BY TouchSensor {}
  XREPLACE TX.string BY ["x" "y" "z"]
  XREPLACE TX.string[0] BY "q"
  INSERTPROTO [ PROTO Q [ exposedField SFVec2f _field0 0 0 ] { Transform2D { translation IS _field0 } } ]
  DELETEPROTO [P]
}
AT 200 { DELETEPROTO ALL }
"""


def _doc():
    return read_bt(SCENE)


def test_bt_reading_of_every_form():
    st = _doc().stream
    ids = _doc().names
    cmds = st.access_units[1].commands
    xr = [c for c in cmds if isinstance(c, XReplace)]
    assert (xr[0].from_node, xr[0].from_field, xr[0].value) == (ids["M1"], "emissiveColor", None)
    assert (xr[1].field, xr[1].value, xr[1].index) == ("transparency", 0.5, None)
    assert (xr[2].index, xr[2].value) == (1, (5.0, 5.0))
    assert (xr[3].index, xr[3].value) == (-1, (7.0, 7.0))
    assert (xr[4].index_node, xr[4].index_field, xr[4].value) == (ids["SW"], "whichChoice",
                                                                   (3.0, 3.0))
    assert (xr[5].index_node, xr[5].child_field, xr[5].value) == (ids["SW"], "enabled", False)
    assert (xr[6].index, xr[6].child_field, xr[6].value) == (0, "enabled", True)
    assert xr[7].index == 0 and xr[7].value.type == "TouchSensor"
    assert xr[8].value == ["x", "y", "z"] and xr[9].value == "q"
    assert isinstance(cmds[-2], ProtoInsert) and [p.name for p in cmds[-2].protos] == ["Q"]
    assert isinstance(cmds[-1], ProtoDelete) and cmds[-1].proto_ids == [1]
    assert isinstance(st.access_units[2].commands[0], ProtoDeleteAll)


def test_encode_decode_round_trip():
    st = _doc().stream
    es = encode_stream(st)
    dec = decode_stream(EncodedStream.of(es.oti, es.dsi, [(au.time, d, au.is_rap) for au, d in
                                                           zip(st.access_units, es.payloads)]))
    assert diff(st, dec, names=False, config=False) is None


def test_xreplace_bits():
    """XReplace M2.emissiveColor BY M1.emissiveColor, bit by bit (com_dec.c BD_XReplace)."""
    doc = read_bt("OrderedGroup { children [ Shape { appearance Appearance { material "
                  "DEF M1 Material2D {} } } Shape { appearance Appearance { material "
                  "DEF M2 Material2D {} } } ] }\nAT 100 { XREPLACE M2.emissiveColor BY "
                  "M1.emissiveColor }")
    es = encode_stream(doc.stream)
    nb = 2                          # nodeIDbits: IDs 1 and 2
    w = BitWriter()
    w.write(0, 2)                   # Insert
    w.write(1, 2)                   # extended update
    w.write(7, 8)                   # XReplace
    w.write(2 - 1, nb)              # target M2 (ID 2)
    w.write(0, 2)                   # Material2D IN index of emissiveColor (4 IN fields)
    w.write(1, 1)                   # hasFromField
    w.write(1 - 1, nb)              # M1
    w.write(0, 2)                   # DEF index of emissiveColor
    w.write(0, 1)                   # moreCommands
    assert decode_bifs_config(es.dsi, es.oti).node_id_bits == nb
    assert es.payloads[1] == w.getvalue()


def test_bt_and_json_writers_round_trip():
    st = _doc().stream
    text = write_bt(st)
    assert "XREPLACE TR.children[SW.whichChoice].enabled BY false" in text.replace("FALSE",
                                                                                   "false")
    assert "XREPLACE LAST C.point BY 7 7" in text and "DELETEPROTO ALL" in text
    assert "INSERTPROTO [" in text
    back = read_bt(text).stream
    assert diff(st, back, names=False, config=False) is None
    assert diff(st, scene_from_json(scene_to_json(st))[0], names=False, config=False) is None


def test_bad_xreplace_text():
    base = ("OrderedGroup { children [ DEF TR Transform2D {} Shape { appearance Appearance { "
            "material DEF M Material2D {} } } ] }\nAT 1 { %s }")
    with pytest.raises(ParseError, match="MF field"):
        read_bt(base % "XREPLACE M.transparency[0] BY 1")
    with pytest.raises(ParseError, match="no child node"):
        read_bt(base % "XREPLACE TR.children[0].enabled BY TRUE")
    with pytest.raises(ParseError, match="DELETEPROTO"):
        read_bt(base % "DELETEPROTO [NOPE]")


def test_encoder_refuses_an_index_on_an_sf_field():
    st = read_bt("OrderedGroup { children [ Shape { appearance Appearance { material "
                 "DEF M Material2D {} } } ] }\nAT 1 { XREPLACE M.transparency BY 1 }").stream
    st.access_units[1].commands[0].index = 0
    with pytest.raises(EncodeError, match="MF field"):
        encode_stream(st)


@needs_suite
def test_bifs_all_extended_updates_as_mp4box_coded_them():
    st = decode_stream(read_nhnt(SUITE / "bifs-all"), gpac_compat=True)
    by_time = {au.time: au.commands for au in st.access_units}
    xr = [c for c in by_time[1400] if isinstance(c, XReplace)]
    # XREPLACE TR_SW.children[SW.whichChoice].activate BY TRUE (the dump: N42, N43)
    assert (xr[0].node, xr[0].field, xr[0].index_node, xr[0].index_field, xr[0].child_field,
            xr[0].value) == (43, "children", 44, "whichChoice", "activate", True)
    # XREPLACE MYMAT2.emissiveColor BY MYMAT.emissiveColor, then INSERT AT COORDS.point[0]
    assert (xr[1].from_node, xr[1].from_field) == (7, "emissiveColor")
    assert isinstance(by_time[1400][-1], IndexedValueInsert)
    # GPAC's dumper stops that AU at the SF-field XReplace: the _dec.bt has neither
    assert [type(c) for c in gpac_dump_view(st).access_units[7].commands][-1] is XReplace
    assert len(gpac_dump_view(st).access_units[7].commands) == len(by_time[1400]) - 2
    assert isinstance(by_time[1800][0], ProtoInsert) and len(by_time[1800][0].protos) == 1
    assert [type(c) for c in by_time[2200]] == [ProtoDelete] and by_time[2200][0].proto_ids == [3]
    assert [type(c) for c in by_time[2400]] == [ProtoDeleteAll]


@needs_suite
def test_new_node_inside_the_last_byte_is_null_for_gpac():
    """bifs-all AU 1800 ends with REPLACE MYMAT.lineProps BY LineProperties {} whose node type
    would be read inside the AU's last byte: GPAC's node decoder returns NULL there (its dump:
    "REPLACE N6.lineProps BY NULL", then a bogus command from the bits left)."""
    enc = read_nhnt(SUITE / "bifs-all")
    intended = decode_stream(enc)
    gpac = decode_stream(enc, gpac_compat=True)
    last = [au for au in intended.access_units if au.time == 1800][0].commands[-1]
    assert isinstance(last, FieldReplace) and last.value.type == "LineProperties"
    g = [au for au in gpac.access_units if au.time == 1800][0].commands
    assert isinstance(g[-2], FieldReplace) and (g[-2].field, g[-2].value) == ("lineProps", None)
    assert len(g) == len([au for au in intended.access_units if au.time == 1800][0].commands) + 1


def test_damaged_extended_updates_never_crash():
    """Every truncation and every single-bit flip of the XReplace/PROTO command AU decodes or
    raises a typed error (FbaCodecError), never another exception."""
    from fbacodec.bifs.codec import BifsDecoder
    from fbacodec.errors import FbaCodecError
    st = _doc().stream
    es = encode_stream(st)
    cfg = decode_bifs_config(es.dsi, es.oti)
    au0, au1 = es.payloads[0], es.payloads[1]
    cases = [au1[:n] for n in range(len(au1))]
    cases += [bytes(b ^ (0x80 >> (i % 8)) if j == i // 8 else b for j, b in enumerate(au1))
              for i in range(8 * len(au1))]
    for data in cases:
        for compat in (False, True):
            dec = BifsDecoder(cfg, gpac_compat=compat)
            dec.decode_au(au0)
            try:
                dec.decode_au(data, 100)
            except FbaCodecError:
                pass
