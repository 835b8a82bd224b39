"""The escapes of issue 11 (each with its input) and one test per limit of fbacodec.limits.

Escapes: a BT or scene-JSON integer literal of more than 4,300 digits (ValueError from int()),
a quantised normal of 1e20 (ZeroDivisionError in the unit-sphere quantiser), a fractional frame
number in frames JSON (was rounded).  Limits: each is exceeded by one, in each reader that has
it, and must give a LimitError naming the limit and the number; where the check must come before
allocation, the peak memory of the refusal is measured.
"""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest
from click.testing import CliRunner

from fbacodec.bifs import decode_stream, encode_stream
from fbacodec.cli import cli
from fbacodec.errors import FbaCodecError, ParseError
from fbacodec.formats import parse_frames_json, write_frames_json
from fbacodec.animation import Animation, FapTrack
from fbacodec.limits import (DEFAULT_LIMITS, LimitError, Limits, current_limits, use_limits)
from fbacodec.scene.bt import read_bt
from fbacodec.scene.scenejson import load_scene_json, scene_from_json


def frames_doc(frames: list, **top) -> str:
    return json.dumps({"format": "fbacodec-frames", "version": 1, "frame_rate": 25,
                       "face": {"frames": frames}, **top})


def scene_doc(root: dict) -> dict:
    return {"format": "fbacodec-scene", "version": 1, "timescale": 1000,
            "access_units": [{"time": 0, "commands": [{"command": "SceneReplace",
                                                       "root": root}]}]}


def coord_scene(points: str, extra: str = "") -> str:
    return ("Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate { point [ "
            f"{points} ] }} {extra} }} }} ] }}")


# ============================================================================================
# the escapes of issue 11

DIGITS = "7" * 5000


@pytest.mark.parametrize("text", [
    f"Group {{ children [ Shape {{ geometry IndexedFaceSet {{ coordIndex [ {DIGITS} ] }} }} ] }}",
    f"Group {{ children [ Shape {{ geometry IndexedFaceSet {{ coordIndex [ 0x{DIGITS} ] }} }} ] }}",
    f"Group {{ children [ Shape {{ geometry IndexedFaceSet {{ creaseAngle 0x{DIGITS} }} }} ] }}",
    f"Group {{ children [] }}\nAT {DIGITS} {{ }}",
    f"InitialObjectDescriptor {{ objectDescriptorID {DIGITS} }}\nGroup {{ children [] }}",
    f"# fbacodec:ids A={DIGITS}\nDEF A Group {{ children [] }}",
    f"DEF N{DIGITS} Group {{ children [] }}",
    f'Group {{ children [ Inline {{ url [ "od:{DIGITS}" ] }} ] }}',
], ids=["MFInt32", "hex MFInt32", "hex SFFloat", "AT time", "IOD value", "ids pragma",
        "N<digits> name", "od: URL"])
def test_bt_integer_literals_beyond_4300_digits(text):
    try:
        read_bt(text, "big.bt")
    except ParseError as e:
        assert e.source == "big.bt" and e.line is not None
    except FbaCodecError:
        pass
    # a DEF name N<5000 digits> is an ordinary name (not an auto ID): it reads
    else:
        assert text.startswith("DEF N")


def test_bt_big_integer_message_names_the_digits():
    with pytest.raises(ParseError, match=r"5000 digits\) is out of range") as e:
        read_bt(coord_scene("0 0 0", f"coordIndex [ 0 {DIGITS} ]"), "x.bt")
    assert (e.value.line, e.value.column) == (1, coord_scene("0 0 0", "coordIndex [ 0 ").index(
        "coordIndex [ 0 ") + len("coordIndex [ 0 ") + 1)


@pytest.mark.parametrize("literal", [DIGITS, "1" + "0" * 400])
def test_scene_json_integer_literals(literal):
    doc = json.dumps(scene_doc({"node": "Group", "fields": {"children": [
        {"node": "Shape", "fields": {"geometry": {"node": "IndexedFaceSet", "fields": {
            "coord": {"node": "Coordinate", "fields": {"point": [[1, 2, 3]]}}}}}}]}}))
    doc = doc.replace("[[1, 2, 3]]", f"[[{literal}, 2, 3]]")
    with pytest.raises(ParseError) as e:
        load_scene_json(doc, "big.json")
    assert e.value.source == "big.json"
    assert "4,300 digits" in str(e.value) or "out of range" in str(e.value)


def test_frames_json_integer_literal_beyond_4300_digits():
    with pytest.raises(ParseError, match="4,300 digits"):
        parse_frames_json(frames_doc([{"frame": 0, "faps": {"open_jaw": 1}}]).replace(
            '"open_jaw": 1', f'"open_jaw": {DIGITS}'))


def _normal_scene(vector: str) -> str:
    return ("Group { children [ QuantizationParameter { normalQuant TRUE normalNbBits 8 }\n"
            " Shape { geometry IndexedFaceSet { coord Coordinate { point [0 0 0, 1 0 0, 0 1 0] }\n"
            f" normal Normal {{ vector [{vector}] }} coordIndex [0 1 2 -1] }} }} ] }}\n")


@pytest.mark.parametrize("vector,expect", [("1e20 0 0", (1.0, 0.0, 0.0)),
                                           ("0 3e38 3e38", (0.0, 0.7071068, 0.7071068)),
                                           ("1e-30 0 0", (1.0, 0.0, 0.0))])
def test_quantised_normal_beyond_float32_length(vector, expect):
    # 1e20^2 overflows float32: the normaliser gave (0, 0, 0), then ZeroDivisionError
    stream = read_bt(_normal_scene(vector)).stream
    back = decode_stream(encode_stream(stream))
    shape = back.access_units[0].commands[0].root.fields["children"][1]
    got = shape.fields["geometry"].fields["normal"].fields["vector"][0]
    assert np.allclose(got, expect, atol=1e-6)


@pytest.mark.parametrize("vector", ["0 0 0", "1e39 0 0"])
def test_unquantisable_normals_are_typed_errors(vector):
    with pytest.raises(FbaCodecError):
        encode_stream(read_bt(_normal_scene(vector)).stream)


def test_fractional_frame_number_is_an_error():
    with pytest.raises(ParseError, match=r"\$\.face\.frames\[1\]\.frame: frame number 0\.5 is "
                                         r"not an integer"):
        parse_frames_json(frames_doc([{"frame": 0}, {"frame": 0.5}]))
    # an integral float is the integer (not a fraction)
    assert parse_frames_json(frames_doc([{"frame": 2.0}])).face.frame_numbers.tolist() == [2]


# ============================================================================================
# one test per limit

def test_limits_are_validated_and_replaceable():
    assert Limits() == DEFAULT_LIMITS and current_limits() == DEFAULT_LIMITS
    with pytest.raises(ValueError, match="max_frames"):
        Limits(max_frames=0)
    with pytest.raises(ValueError):
        Limits(max_nodes=True)
    small = DEFAULT_LIMITS.replace(max_frames=3)
    with use_limits(small):
        assert current_limits().max_frames == 3
    assert current_limits() == DEFAULT_LIMITS


def _limit_error(fn, *args, limit: str, value: int, **kw) -> LimitError:
    with pytest.raises(LimitError) as e:
        fn(*args, **kw)
    assert e.value.limit == limit and e.value.value == value, str(e.value)
    assert f"{value:,} exceeds the limit {limit} = {e.value.bound:,}" in str(e.value)
    return e.value


def test_max_frames_frames_json():
    doc = frames_doc([{"faps": {"open_jaw": k}} for k in range(11)])
    assert parse_frames_json(doc, limits=Limits(max_frames=11)).face.nframes == 11
    e = _limit_error(parse_frames_json, doc, "f.json", limits=Limits(max_frames=10),
                     limit="max_frames", value=11)
    assert e.path == "$.face.frames[10]" and e.source == "f.json"
    with use_limits(Limits(max_frames=10)):            # the current limits, as the CLI sets them
        with pytest.raises(LimitError):
            parse_frames_json(doc)


def test_max_frames_is_checked_as_the_reader_goes():
    # 300,000 empty frames against max_frames 1000: refused after ~1000 frames, not after all
    doc = '{"format": "fbacodec-frames", "version": 1, "frame_rate": 25, "face": {"frames": [' \
          + ", ".join(["{}"] * 300_000) + "]}}"
    tracemalloc.start()
    try:
        with pytest.raises(LimitError):
            parse_frames_json(doc, limits=Limits(max_frames=1000))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 8 * 2 ** 20, f"peak {peak / 2 ** 20:.1f} MB"


def test_max_frames_cli(tmp_path):
    src = tmp_path / "a.json"
    src.write_text(frames_doc([{"faps": {"open_jaw": k}} for k in range(11)]))
    out = tmp_path / "a.fba"
    r = CliRunner().invoke(cli, ["--max-frames", "10", "encode", str(src), "-o", str(out)])
    assert r.exit_code == 1 and "max_frames = 10" in r.output and not out.exists()
    assert r.output.count("\n") == 1 and r.output.startswith("fbacodec: error:")
    r = CliRunner().invoke(cli, ["--limit", "max_frames=11", "encode", str(src), "-o", str(out)])
    assert r.exit_code == 0 and out.exists()
    assert current_limits() == DEFAULT_LIMITS           # reset after the command
    r = CliRunner().invoke(cli, ["--limit", "frames=x", "encode", str(src), "-o", str(out)])
    assert r.exit_code == 2 and "not an integer" in r.output


def test_max_decoded_bytes_frames_json():
    doc = frames_doc([{"faps": {"open_jaw": k}} for k in range(10)])
    per_frame = 9 * 68 + 80                                    # mask + values + viseme/expr
    parse_frames_json(doc, limits=Limits(max_decoded_bytes=10 * per_frame))
    e = _limit_error(parse_frames_json, doc, limits=Limits(max_decoded_bytes=10 * per_frame - 1),
                     limit="max_decoded_bytes", value=10 * per_frame)
    assert e.path == "$.face"


def test_max_mf_values_bt_and_scene_json():
    pts = ", ".join(f"{k} 0 0" for k in range(7))
    read_bt(coord_scene(pts), limits=Limits(max_mf_values=7))
    e = _limit_error(read_bt, coord_scene(pts), "m.bt", limits=Limits(max_mf_values=6),
                     limit="max_mf_values", value=7)
    assert e.line == 1 and e.column == coord_scene(pts).index("point [") + 7     # its '['
    hexed = coord_scene("0 0 0", "coordIndex [ " + " ".join(["0x1"] * 7) + " ]")   # token path
    _limit_error(read_bt, hexed, limits=Limits(max_mf_values=6), limit="max_mf_values", value=7)
    doc = scene_doc({"node": "Group", "fields": {"children": [{"node": "Shape", "fields": {
        "geometry": {"node": "IndexedFaceSet", "fields": {"coordIndex": list(range(7))}}}}]}})
    scene_from_json(doc, limits=Limits(max_mf_values=7))
    _limit_error(scene_from_json, doc, limits=Limits(max_mf_values=6), limit="max_mf_values",
                 value=7)


def test_max_mf_values_before_allocation():
    # one MFVec3f of 3 x 400,000 numbers (3.6 MB of text) against max_mf_values 1000: the
    # numbers are counted in the text, never converted
    text = coord_scene(" ".join(["1.5"] * 1_200_000))
    tracemalloc.start()
    try:
        _limit_error(read_bt, text, limits=Limits(max_mf_values=1000), limit="max_mf_values",
                     value=400_000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 4 * len(text), f"peak {peak / 2 ** 20:.1f} MB for {len(text) / 2 ** 20:.1f} MB"


def test_max_decoded_bytes_bt():
    pts = ", ".join(f"{k} 0 0" for k in range(10))                # 30 numbers: 240 bytes
    read_bt(coord_scene(pts), limits=Limits(max_decoded_bytes=240))
    _limit_error(read_bt, coord_scene(pts), limits=Limits(max_decoded_bytes=239),
                 limit="max_decoded_bytes", value=240)


def test_max_nodes():
    text = "Group { children [ " + " ".join(["Group { }"] * 4) + " ] }"     # 5 nodes
    read_bt(text, limits=Limits(max_nodes=5))
    e = _limit_error(read_bt, text, limits=Limits(max_nodes=4), limit="max_nodes", value=5)
    assert e.column == text.rindex("Group") + 1
    doc = scene_doc({"node": "Group", "fields": {"children": [{"node": "Group"}] * 4}})
    scene_from_json(doc, limits=Limits(max_nodes=5))
    e = _limit_error(scene_from_json, doc, limits=Limits(max_nodes=4), limit="max_nodes", value=5)
    assert e.path.endswith("children[3]")


def test_max_def_names():
    text = "DEF A Group { children [ DEF B Group { } DEF C Group { } ] }"
    doc = read_bt(text, limits=Limits(max_def_names=3))
    assert doc.names == {"A": 1, "B": 2, "C": 3}
    e = _limit_error(read_bt, text, limits=Limits(max_def_names=2), limit="max_def_names",
                     value=3)
    assert e.column == text.index("C Group") + 1
    js = scene_doc({"node": "Group", "id": 1, "DEF": "A", "fields": {"children": [
        {"node": "Group", "id": 2, "DEF": "B"}, {"node": "Group", "id": 3, "DEF": "C"}]}})
    scene_from_json(js, limits=Limits(max_def_names=3))
    _limit_error(scene_from_json, js, limits=Limits(max_def_names=2), limit="max_def_names",
                 value=3)


def test_max_def_names_200000_in_proportion():
    # issue 11: 200,000 DEF names (4 MB of BT) took 7.3 s and 208 MB
    text = "Group { children [\n" + "\n".join(f"DEF n{k} WorldInfo {{ }}" for k in
                                              range(200_000)) + "\n] }\n"
    _limit_error(read_bt, text, limits=Limits(max_def_names=100_000), limit="max_def_names",
                 value=100_001)
    doc = read_bt(text)
    assert len(doc.names) == 200_000 and doc.names["n199999"] == 200_000


def test_max_depth():
    text = "Group { children [ " * 3 + "] } " * 3
    read_bt(text, limits=Limits(max_depth=3))
    _limit_error(read_bt, text, limits=Limits(max_depth=2), limit="max_depth", value=3)
    node: dict = {"node": "Group", "fields": {}}
    root = node
    for _ in range(2):
        child = {"node": "Group", "fields": {}}
        node["fields"]["children"] = [child]
        node = child
    scene_from_json(scene_doc(root), limits=Limits(max_depth=3))
    _limit_error(scene_from_json, scene_doc(root), limits=Limits(max_depth=2), limit="max_depth",
                 value=3)


def test_max_string_length():
    text = 'Group { children [ WorldInfo { title "' + "x" * 100 + '" } ] }'
    read_bt(text, limits=Limits(max_string_length=100))
    _limit_error(read_bt, text, limits=Limits(max_string_length=99), limit="max_string_length",
                 value=100)
    long_name = "Group { children [ DEF " + "n" * 100 + " Group { } ] }"
    _limit_error(read_bt, long_name, limits=Limits(max_string_length=99),
                 limit="max_string_length", value=100)
    doc = scene_doc({"node": "Group", "fields": {"children": [
        {"node": "WorldInfo", "fields": {"title": "x" * 100}}]}})
    scene_from_json(doc, limits=Limits(max_string_length=100))
    _limit_error(scene_from_json, doc, limits=Limits(max_string_length=99),
                 limit="max_string_length", value=100)


def test_limit_errors_through_the_scene_cli(tmp_path):
    src = tmp_path / "s.bt"
    src.write_text("Group { children [ " * 3 + "] } " * 3)
    out = tmp_path / "s.bifs"
    r = CliRunner().invoke(cli, ["--limit", "max_depth=2", "encode", str(src), "-o", str(out)])
    assert r.exit_code == 1 and "max_depth = 2" in r.output and not out.exists()
    r = CliRunner().invoke(cli, ["encode", str(src), "-o", str(out)])
    assert r.exit_code == 0 and out.exists()


def test_written_frames_json_reads_back_at_the_limit():
    t = FapTrack.empty(5, 25.0)
    t.mask[:, 3] = True
    text = write_frames_json(Animation(face=t))
    assert parse_frames_json(text, limits=Limits(max_frames=5)).face.equals(t)
