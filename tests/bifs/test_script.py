"""SFScript decoding (fbacodec.bifs.script) and Script field declarations in BT and the scene
model: exact bits of hand-built scripts, the suite's Script scenes against MP4Box's decode, BT
round trips of decoded Scripts."""

from __future__ import annotations

import pytest
from hypothesis import given, settings, strategies as st

from fbacodec.bifs.script import ScriptTextReader
from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import BitstreamError, ParseError
from fbacodec.scene.bt import read_bt
from fbacodec.scene.btdump import write_bt
from fbacodec.scene.compare import diff

from paths import SHARED

SUITE = SHARED / "vectors" / "gpac-suite"
needs_suite = pytest.mark.skipif(not (SUITE / "manifest.json").is_file(),
                                 reason=f"GPAC suite not found in {SUITE}")


def _name(w: BitWriter, s: str):
    for b in s.encode() + b"\0":
        w.write(b, 8)


def _read_name(r: BitReader) -> str:
    out = bytearray()
    while (b := r.read(8, "name")) != 0:
        out.append(b)
    return out.decode()


def _text(w: BitWriter, names=()) -> str:
    r = BitReader(w.getvalue(), 0, w.pos)
    text = ScriptTextReader(r, _read_name, list(names)).functions()
    assert r.pos == w.pos                       # every bit consumed, no more
    return text


def test_function_with_a_postfix_increment_exact_bits():
    # function act(value) { count++; } with "count" declared before (identifier 0)
    w = BitWriter()
    w.write(1, 1)                                # hasFunction
    w.write(0, 1); _name(w, "act")               # new identifier
    w.write(1, 1); w.write(0, 1); _name(w, "value"); w.write(0, 1)   # (value)
    w.write(1, 1)                                # compound block
    w.write(1, 1); w.write(4, 3)                 # a statement: expression
    w.write(6, 6)                                # postfix ++
    w.write(11, 6); w.write(1, 1); w.write(0, 2)  # identifier #0 of 3 names: 2 bits
    w.write(0, 1)                                # no second expression
    w.write(0, 1)                                # no more statements
    w.write(0, 1)                                # no more functions
    assert _text(w, ["count"]) == "javascript:\nfunction act(value) {\n count++;\n}\n\n"


def test_if_else_numbers_strings_and_operators():
    # function f() { if (a>=2.5E-1) return 'x'+7; else b=true; }
    w = BitWriter()
    w.write(1, 1); w.write(0, 1); _name(w, "f"); w.write(0, 1)       # f()
    w.write(1, 1); w.write(1, 1)
    w.write(0, 3)                                                    # if
    w.write(34, 6)                                                   # >=
    w.write(11, 6); w.write(0, 1); _name(w, "a")
    w.write(10, 6); w.write(0, 1)                                    # a real number
    for sym in (2, 10, 5, 11, 12, 1, 15):                            # 2.5E-1
        w.write(sym, 4)
    w.write(0, 1)                                                    # end of condition
    w.write(0, 1); w.write(3, 3); w.write(1, 1)                      # return <expr>
    w.write(35, 6); w.write(9, 6); _name(w, "x")                     # 'x' +
    w.write(10, 6); w.write(1, 1); w.write(3, 5); w.write(7, 3)      # 7 in 3 bits
    w.write(0, 1)
    w.write(1, 1)                                                    # else
    w.write(0, 1); w.write(4, 3)
    w.write(17, 6); w.write(11, 6); w.write(0, 1); _name(w, "b")     # b =
    w.write(48, 6); w.write(1, 1)                                    # true
    w.write(0, 1)
    w.write(0, 1)                                                    # end of block
    w.write(0, 1)
    assert _text(w) == ("javascript:\nfunction f() {\n if (a>=2.5E-1) return 'x'+7;\n\n"
                        " else b=true;\n}\n\n")


def test_identifier_index_beyond_the_list_is_a_bitstream_error():
    w = BitWriter()
    w.write(1, 1); w.write(1, 1); w.write(3, 2)     # function name: identifier #3 of 2
    with pytest.raises(BitstreamError, match="identifier index 3"):
        _text(w, ["a", "b", "c"][:2] + ["d"])


def test_invalid_expression_type_is_refused_with_its_position():
    w = BitWriter()
    w.write(1, 1); w.write(0, 1); _name(w, "f"); w.write(0, 1)
    w.write(0, 1); w.write(4, 3)                    # single statement body
    w.write(63, 6)
    with pytest.raises(BitstreamError, match="invalid expression type 63") as ei:
        _text(w)
    assert ei.value.pos == 1 + 1 + 16 + 1 + 1 + 3


@settings(max_examples=60, deadline=None)
@given(st.integers(0, (1 << 31) - 1))
def test_integer_literals_use_the_width_they_are_given(v):
    w = BitWriter()
    w.write(1, 1); w.write(0, 1); _name(w, "f"); w.write(0, 1)
    w.write(0, 1); w.write(3, 3); w.write(1, 1)     # {return <number>;}
    w.write(10, 6); w.write(1, 1)
    nb = max(1, v.bit_length())
    w.write(nb, 5); w.write(v, nb)
    w.write(0, 1)
    w.write(0, 1)
    assert _text(w) == f"javascript:\nfunction f() {{return {v};\n}}\n\n"


# --- BT ------------------------------------------------------------------------------------

BT = '''Group { children [
 DEF S Script {
  eventIn SFTime act
  field SFInt32 count 3
  eventOut MFString txt
  url ["javascript:
function act(value,timestamp) {
 count++;
}

"]
 }
 DEF TS TimeSensor {}
]}
ROUTE TS.cycleTime TO S.act
'''


def test_bt_declarations_give_script_fields_and_route_indices():
    doc = read_bt(BT)
    sr = doc.stream.access_units[0].commands[0]
    script = sr.root.fields["children"][0]
    assert [(f.event, f.type, f.name) for f in script.script_fields] == [
        ("eventIn", "SFTime", "act"), ("field", "SFInt32", "count"),
        ("eventOut", "MFString", "txt")]
    assert script.fields["count"] == 3
    from fbacodec.bifs.coding import node_def_of
    nd = node_def_of(script)
    # url is IN 0 / OUT 0, directOutput and mustEvaluate DEF 1, 2: declarations come next
    assert (nd.field("act").in_, nd.field("count").def_, nd.field("txt").out) == (1, 3, 1)
    assert [f.all for f in nd.fields[3:]] == [3, 4, 5]
    assert sr.routes[0].in_field == "act"


def test_bt_round_trip_keeps_declarations_and_text():
    doc = read_bt(BT)
    again = read_bt(write_bt(doc))
    assert diff(doc.stream, again.stream, defaults=True) is None
    script = again.stream.access_units[0].commands[0].root.fields["children"][0]
    assert script.fields["url"] == ["javascript:\nfunction act(value,timestamp) {\n count++;\n}"
                                    "\n\n"]


def test_bt_refuses_a_declaration_twice_and_unknown_types():
    with pytest.raises(ParseError, match="declared twice"):
        read_bt("Script { eventIn SFTime a eventOut SFTime a }")
    with pytest.raises(ParseError, match="unknown field type 'SFFoo'"):
        read_bt("Script { field SFFoo a 1 }")
    with pytest.raises(ParseError, match="declared twice"):
        read_bt("Script { field SFBool url TRUE }")


def test_bt_script_encodes_and_decodes_back():
    # the encoder (fbacodec.bifs.script_enc, tests in test_script_enc.py) and this decoder agree
    from fbacodec.bifs.codec import decode_stream, encode_stream
    doc = read_bt(BT)
    back = decode_stream(encode_stream(doc.stream))
    assert diff(doc.stream, back, defaults=True, names=False) is None


# --- the suite's Script scenes -------------------------------------------------------------

SCRIPT_SCENES = ["bifs-script-event-out", "bifs-script-date", "bifs-script-char-to-int",
                 "bifs-script-node-create", "bifs-game-minesweeper", "bifs-game-breakout",
                 "bifs-script-timestamp", "bifs-2D-interactivity-mousesensor"]


def _suite_text(name):
    return (SUITE / name).read_bytes().decode("utf-8", errors="replace")


@needs_suite
@pytest.mark.parametrize("name", SCRIPT_SCENES)
def test_suite_script_decodes_to_mp4box_text(name):
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.containers.nhnt import read_nhnt
    got = decode_stream(read_nhnt(SUITE / name), gpac_compat=True)
    ref = read_bt((SUITE / f"{name}_dec.bt").read_text(encoding="utf-8", errors="replace")).stream

    def scripts(stream):
        out = []

        def walk(n):
            if n is None or not hasattr(n, "fields"):
                return
            if n.type == "Script":
                out.append(n)
            for v in n.fields.values():
                for x in (v if isinstance(v, list) else [v]):
                    if hasattr(x, "fields"):
                        walk(x)
        for au in stream.access_units:
            for c in au.commands:
                walk(getattr(c, "root", None))
        return out
    a, b = scripts(got), scripts(ref)
    assert a and len(a) == len(b)
    for x, y in zip(a, b):
        assert x.fields["url"] == y.fields["url"]            # the JavaScript, character exact
        assert [(f.event, f.type, f.name) for f in x.script_fields] == \
            [(f.event, f.type, f.name) for f in y.script_fields]


@needs_suite
def test_decoded_script_scene_round_trips_through_bt():
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.containers.nhnt import read_nhnt
    got = decode_stream(read_nhnt(SUITE / "bifs-game-minesweeper"), gpac_compat=True)
    again = read_bt(write_bt(got)).stream
    assert diff(got, again, defaults=True, config=False, names=False) is None


def test_scene_json_round_trip_keeps_declarations():
    from fbacodec.scene.scenejson import scene_from_json, scene_to_json
    doc = read_bt(BT)
    j = scene_to_json(doc.stream)
    back, _ = scene_from_json(j)
    assert diff(doc.stream, back, defaults=True) is None
    script = back.access_units[0].commands[0].root.fields["children"][0]
    assert [f.name for f in script.script_fields] == ["act", "count", "txt"]


def test_scene_json_refuses_bad_declarations():
    from fbacodec.scene.scenejson import scene_from_json, scene_to_json
    j = scene_to_json(read_bt(BT).stream)
    node = j["access_units"][0]["commands"][0]["root"]["fields"]["children"][0]
    node["script_fields"][0]["event"] = "exposedField"
    with pytest.raises(ParseError, match="script_fields"):
        scene_from_json(j)
