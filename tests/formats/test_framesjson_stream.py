"""The streamed frames JSON reader: blocks of whole frames read by one json.loads give the same
animation as frames read one at a time, whatever the layout (a block boundary inside a frame is
detected and read frame by frame)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fbacodec.animation import Animation, BapTrack, FapTrack
from fbacodec.formats import framesjson, parse_frames_json, write_frames_json


def _animation(n: int) -> Animation:
    rng = np.random.default_rng(n)
    mask = rng.random((n, 68)) < 0.3
    vals = rng.integers(-5000, 5000, (n, 68)) * mask
    vals[:, :2] = 0
    face = FapTrack(25.0, np.cumsum(rng.integers(1, 3, n)), mask, vals,
                    rng.integers(0, 64, (n, 4)) * mask[:, :1], rng.integers(0, 64, (n, 6)) *
                    mask[:, 1:2], "f")
    bmask = rng.random((n, 296)) < 0.05
    body = BapTrack(25.0, face.frame_numbers, bmask, rng.integers(-9000, 9000, (n, 296)) * bmask)
    return Animation(face=face, body=body)


@pytest.mark.parametrize("layout", ["written", "compact", "indented"])
@pytest.mark.parametrize("block", [64, 1000, 1 << 18])
def test_blocks_equal_frame_by_frame(monkeypatch, layout, block):
    a = _animation(300)
    text = write_frames_json(a)
    if layout != "written":
        text = json.dumps(json.loads(text), indent=None if layout == "compact" else 2)
    monkeypatch.setattr(framesjson, "_BLOCK_CHARS", block)
    monkeypatch.setattr(framesjson, "_CHUNK", 37)
    back = parse_frames_json(text)
    assert back.face.equals(a.face) and back.body.equals(a.body)


def test_errors_keep_their_path_inside_blocks(monkeypatch):
    a = _animation(200)
    doc = json.loads(write_frames_json(a))
    doc["face"]["frames"][150]["faps"]["open_jow"] = 3
    monkeypatch.setattr(framesjson, "_BLOCK_CHARS", 500)
    with pytest.raises(Exception, match=r"\$\.face\.frames\[150\]\.faps\.open_jow: unknown FAP"):
        parse_frames_json(json.dumps(doc))
    text = write_frames_json(a)
    cut = text.index('"frame": 120')
    with pytest.raises(Exception, match="not valid JSON") as e:
        parse_frames_json(text[:cut] + "{" + text[cut:])
    assert e.value.line == text[:cut].count("\n") + 1
