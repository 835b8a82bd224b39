"""The BT writer and scene JSON on every scene of GPAC's BIFS suite that fbacodec decodes
(../shared/vectors/gpac-suite; skipped without it).

decode (NHNT) -> BT / JSON -> read gives the decoded scene again (every node, PROTO, IS, Script,
ROUTE, command buffer, USE and cycle), and encoding what was read gives MP4Box's AUs byte for
byte wherever encoding the decoded scene itself does (Scripts are not encoded yet: for those the
scene comparison is the check).  The CLI's ``decode x.nhnt -o x.bt|x.json`` runs on all of them.
"""

from __future__ import annotations

import functools
import json
import re
import warnings

import pytest
from click.testing import CliRunner

from paths import GPAC_SUITE
from fbacodec.bifs.codec import decode_stream
from fbacodec.cli import cli
from fbacodec.containers.nhnt import read_nhnt
from fbacodec.errors import FbaCodecError
from fbacodec.scene.bt import read_bt
from fbacodec.scene.btdump import write_bt
from fbacodec.scene.compare import diff
from fbacodec.scene.files import encode_scene
from fbacodec.scene.scenejson import load_scene_json, scene_to_json

MANIFEST = GPAC_SUITE / "manifest.json"
SCENES = json.loads(MANIFEST.read_text())["scenes"] if MANIFEST.is_file() else []
NAMES = [e["name"] for e in SCENES]
PROTO_SCENES = [e["name"] for e in SCENES
                if e["features"]["proto"] or e["features"]["externproto"]]
pytestmark = [pytest.mark.skipif(not SCENES, reason=f"GPAC suite not found in {GPAC_SUITE}"),
              pytest.mark.filterwarnings("ignore::fbacodec.errors.FormatWarning")]


@functools.lru_cache(maxsize=None)
def decoded(name: str):
    """The decoded scene (as the suite report decodes it), or None where fbacodec does not
    decode it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return decode_stream(read_nhnt(GPAC_SUITE / name), gpac_compat=True)
        except FbaCodecError:
            return None


def decoded_or_skip(name: str):
    st = decoded(name)
    if st is None:
        pytest.skip("fbacodec does not decode this scene")
    return st


def aus_of(stream, config):
    enc = encode_scene(stream, config, gpac_compat=True)
    return enc.dsi, [(s.time, s.data) for s in enc.samples]


@functools.lru_cache(maxsize=None)
def mp4box_aus(name: str):
    ref = read_nhnt(GPAC_SUITE / name)
    return ref.dsi, [(s.time, s.data) for s in ref.samples]


@functools.lru_cache(maxsize=None)
def reencodes_exactly(name: str) -> bool:
    """Does encoding the decoded scene itself give MP4Box's AUs?  (Not for Scripts, whose
    encoding is not done, nor for the few scenes where the encoder differs.)"""
    try:
        return aus_of(decoded(name), decoded(name).config) == mp4box_aus(name)
    except (FbaCodecError, RecursionError):
        return False


def test_the_suite_is_covered():
    """The round trips below run on every scene the decoder decodes (not on a lucky few)."""
    ok = [n for n in NAMES if decoded(n) is not None]
    assert len(ok) >= 185, len(ok)
    assert sum(map(reencodes_exactly, ok)) >= 160
    assert len([n for n in PROTO_SCENES if decoded(n) is not None]) >= 20


@pytest.mark.parametrize("name", NAMES)
def test_decode_bt_read_encode(name):
    st = decoded_or_skip(name)
    text = write_bt(st, config=st.config)
    doc = read_bt(text, source=f"{name} (written)")
    assert diff(st, doc.stream, config=False) is None
    if reencodes_exactly(name):
        assert aus_of(doc.stream, doc.config) == mp4box_aus(name)


@pytest.mark.parametrize("name", NAMES)
def test_decode_json_read_encode(name):
    st = decoded_or_skip(name)
    obj = scene_to_json(st)
    back, cfg = load_scene_json(json.dumps(obj))
    assert diff(st, back) is None
    assert scene_to_json(back, cfg) == obj                   # JSON -> scene -> JSON identity
    if reencodes_exactly(name):
        assert aus_of(back, cfg) == mp4box_aus(name)


@pytest.mark.parametrize("name", [n for n in NAMES if (GPAC_SUITE / f"{n}_dec.bt").is_file()])
def test_bt_json_bt(name):
    """MP4Box's dump -> scene -> JSON -> scene -> BT is the BT of the scene read directly."""
    try:
        doc = read_bt((GPAC_SUITE / f"{name}_dec.bt").read_bytes().decode("utf-8", "replace"),
                      source=f"{name}_dec.bt")
    except FbaCodecError:
        pytest.skip("fbacodec does not read this dump")
    back, cfg = load_scene_json(json.dumps(scene_to_json(doc.stream, doc.config)))
    assert diff(doc.stream, back) is None
    if doc.config is None:             # no BIFSConfig block: JSON has the stream's config
        cfg = None
    else:
        assert cfg == doc.config
    assert write_bt(back, config=cfg, iod=doc.iod) == write_bt(doc)


def _layout(text: str) -> list[str]:
    """The PROTO declarations and the scene after them, line by line as their first words
    (numbers and floats left out: their formatting is not this test's), PROTO names
    normalised (fbacodec's decoder numbers PROTOs by ID, MP4Box calls several "Proto0")."""
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if re.match(r"(EXTERN)?PROTO ", ln))
    kept, block = [], None
    for ln in lines[k:]:
        if block is None and re.match(r"(RAP )?AT ", ln):
            block = []
        if block is None:
            kept.append(ln)
            continue
        block.append(ln)
        if ln == "}":
            # an AU of object descriptor commands belongs to the OD stream, not to this one
            if not any(re.match(r"\s*(UPDATE|REMOVE) (OD|ESD)", x) for x in block):
                kept.extend(block)
            block = None
    out = []
    for ln in kept:
        ln = re.sub(r"(?<![\w.])[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?(?![\w.])", "", ln)
        words = ln.replace(",", " ").split()[:4]
        if words:
            out.append(re.sub(r"Proto\d+", "Proto", " ".join(words)))
    return out


# the scenes whose dump differs from MP4Box's beyond number formatting, and why
LAYOUT_DIFFERS = {
    "bifs-media-audiosource-mixing": "a Script's text ends on another line (Script writing)",
}


@pytest.mark.parametrize("name", PROTO_SCENES)
def test_proto_dump_layout_is_mp4box(name):
    """PROTO and EXTERNPROTO declarations, their bodies (IS bindings among the plain fields,
    node fields last), instances and routes come out in the order and spelling of MP4Box's
    ``-bt`` dump of the same stream."""
    st = decoded_or_skip(name)
    dump = (GPAC_SUITE / f"{name}_dec.bt").read_bytes().decode("utf-8", "replace")
    if not re.search(r"^(EXTERN)?PROTO ", dump, re.M):
        # bifs-all, bifs-all-utf16: the PROTO lists follow "REPLACE SCENE BY" in AT blocks
        pytest.skip("no top-level PROTO list to compare (_layout reads those)")
    ours = _layout(write_bt(st, config=st.config))
    theirs = _layout(dump)
    if name in LAYOUT_DIFFERS:
        assert ours != theirs, f"{name} now matches: drop it from LAYOUT_DIFFERS"
        return
    assert ours == theirs


@pytest.fixture(scope="module")
def decodable():
    return [n for n in NAMES if decoded(n) is not None]


@pytest.mark.parametrize("suffix", [".bt", ".json"])
def test_cli_decode_nhnt_every_suite_scene(tmp_path, decodable, suffix):
    """``fbacodec decode x.nhnt -o x.bt|x.json --gpac-compat`` on every decodable scene: exit 0,
    and the file it writes reads back to the decoded scene."""
    runner = CliRunner()
    for name in decodable:
        out = tmp_path / f"{name}{suffix}"
        res = runner.invoke(cli, ["decode", str(GPAC_SUITE / f"{name}.nhnt"), "-o", str(out),
                                  "--gpac-compat"], catch_exceptions=False)
        assert res.exit_code == 0, (name, res.stderr)
        if suffix == ".bt":
            back = read_bt(out.read_text(), source=str(out)).stream
            assert diff(decoded(name), back, config=False) is None, name
        else:
            back, _ = load_scene_json(out.read_bytes())
            assert diff(decoded(name), back) is None, name
