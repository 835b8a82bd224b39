"""fbacodec.io, the format registry: one decision of every input's kind, for the CLI and the
API alike."""

from __future__ import annotations

import pytest

from fbacodec import io
from fbacodec.errors import FbaCodecError
from fbacodec.formats import read_animation
from paths import REALDATA

FAP_MASK = " ".join(["0", "0", "1"] + ["0"] * 65)


@pytest.mark.parametrize("data, kind", [
    (b"\x00\x00\x01\xba\x00", "fba"),
    (b"\x00\x00\x01\x01\x00", "fba"),
    (b"FBABIFS\n\x01\x01", "bifs"),
    (b"NHnt\x00\x03\x01", "nhnt"),
    (b'{"format": "fbacodec-frames", "frames": []}', "frames"),
    (b'{"format": "fbacodec-scene", "version": 1}', "scene"),
    (b'{"format": "fbacodec-scene", "version": 1,,}', "scene"),      # invalid, but says so
    (b"InitialObjectDescriptor { }\n", "bt"),
    (b"# a comment\nDEF G Group { children [] }\n", "bt"),
    (b"#VRML V2.0 utf8\nTransform {}\n", "bt"),
    (("2.1 x 25 1\n" + FAP_MASK + "\n0 5\n").encode(), "fap"),
    (("3.2 x 25 1\n" + " ".join(["0"] * 296) + "\n0\n").encode(), "bap"),
    (b"3.2 body 25 0\n", "bap"),                # a frame-less BAP 3.2 header
    (b"2.0 face 25 0\n", "fap"),
])
def test_content_decides_on_stdin(data, kind):
    assert io.detect("-", data).kind == kind
    assert io.sniff(data).kind == kind


def test_frameless_bap_header_is_bap_for_the_api_too():
    """The two sniffers of old disagreed here; now there is one rule."""
    anim = read_animation("3.2 body 25 0\n")
    assert anim.body is not None and anim.face is None


def test_extension_decides_when_one_format_claims_it():
    assert io.detect("x.fap", b"garbage").kind == "fap"
    assert io.detect("x.wrl", b"").kind == "bt"
    assert io.detect("x.fba", b"").kind == "fba"


def test_json_goes_by_content():
    assert io.detect("a.json", b'{"format": "fbacodec-scene"}').kind == "scene"
    assert io.detect("a.json", b'{"format": "fbacodec-frames"}').kind == "frames"
    with pytest.raises(io.UnknownFormatError, match='known "format" key.*found "other"'):
        io.detect("a.json", b'{"format": "other"}')
    with pytest.raises(io.UnknownFormatError, match="not valid JSON at line 1"):
        io.detect("a.json", b"{nope")


def test_unknown_content_names_the_kinds_or_takes_the_default():
    with pytest.raises(io.UnknownFormatError, match=r"cannot tell.*\.fap.*--input-format"):
        io.detect("-", b"\x01\x02\x03")
    assert io.detect("-", b"\x01\x02\x03", default="fba").kind == "fba"
    assert io.detect("-", b"anything", forced="bap").kind == "bap"
    with pytest.raises(FbaCodecError, match="unknown input format"):
        io.detect("-", b"", forced="nope")


def test_every_format_registered_once_with_its_domain():
    kinds = [f.kind for f in io.formats()]
    assert len(kinds) == len(set(kinds))
    assert {f.kind for f in io.formats(io.ANIMATION)} >= {"fap", "bap", "frames", "fba"}
    assert {f.kind for f in io.formats(io.SCENE)} >= {"bt", "scene", "bifs", "nhnt"}


@pytest.mark.skipif(not REALDATA.is_dir(), reason="shared real data absent")
def test_real_files_sniff_to_their_extension():
    files = sorted(REALDATA.glob("fap/*.fap")) + sorted(REALDATA.glob("bap/*.bap"))
    assert files
    for p in files:
        assert io.sniff(p.read_bytes(), None).kind == p.suffix[1:], p


def test_load_through_the_registry(tmp_path):
    p = tmp_path / "a.fap"
    p.write_text("2.1 x 25 1\n" + FAP_MASK + "\n0 5\n")
    inp = io.read_input(str(p))
    anim = inp.format.load(inp)
    assert anim.face.nframes == 1
    files = io.FORMATS["frames"].dump(anim, str(tmp_path / "a.json"))
    assert files[0][0].endswith("a.json") and '"fbacodec-frames"' in files[0][1]
