#!/usr/bin/env python3
"""Write the FBA stream test vectors of ``testvectors/fba/`` (deterministic, from synthetic sources).

For every vector NAME:
  NAME.source.json    the source frames (fbacodec frames JSON)
  NAME.fba            the stream ``encode_fba(source, options)`` produces
  NAME.decoded.json   the expected decode of NAME.fba (frames JSON: one frame per output frame)
  manifest.json       options, sizes and the plane summary (frame, is_intra, skip, bits) per vector

``tests/test_fba_vectors.py`` decodes each stream to its expected decode and re-encodes each
source to byte-identical output, so any bitstream change shows up.  Run from the repository root:
``python scripts/make_fba_vectors.py`` (add ``--check`` to compare instead of writing).
"""

from __future__ import annotations

import argparse
import hashlib
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.animation import Animation, BapTrack, FapTrack  # noqa: E402
from fbacodec.demo import demo_animation  # noqa: E402
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba  # noqa: E402
from fbacodec.formats.framesjson import write_frames_json  # noqa: E402

OUT = ROOT / "testvectors" / "fba"


def _as_first_written(demo: Animation) -> Animation:
    """The demo animation as it was when these vectors were written: its right arm then had the
    opposite signs of shoulder flexion, abduction and elbow flexion (corrected in fbacodec.demo
    to models.md §3.3).  Vectors are never rewritten, so their sources keep the old signs."""
    from fbacodec.tables import bap_by_name
    body = demo.body
    values = body.values.copy()
    for name in ("r_shoulder_flexion", "r_shoulder_abduct", "r_elbow_flexion"):
        col = bap_by_name()[name].bap - 1
        values[:, col] = -values[:, col]
    return Animation(face=demo.face, body=dataclasses.replace(body, values=values),
                     info=demo.info)


def _skip_source() -> Animation:
    """Demo face, 2 s, with held stretches (identical frames) and gaps in the frame numbers."""
    face = demo_animation(2.0, 25).face
    keep = np.ones(face.nframes, bool)
    keep[[5, 6, 7, 20, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47]] = False
    values = face.values.copy()
    values[10:16] = values[10]                          # held frames -> skipped
    t = FapTrack(face.frame_rate, face.frame_numbers[keep], face.mask[keep], values[keep],
                 face.viseme[keep], face.expression[keep], "skip")
    return Animation(face=t)


def _visemes_source() -> Animation:
    """FAP 1 and FAP 2 with the jaw: viseme/expression segments and their flag bits."""
    n = 30
    t = FapTrack.empty(n, 25.0, "visemes")
    t.mask[:, [0, 1, 2, 3]] = True
    k = np.arange(n)
    t.values[:, 2] = (np.sin(k / 3) * 300).astype(int)
    t.values[:, 3] = (np.cos(k / 4) * 100).astype(int)
    t.viseme[:, 0] = k % 15
    t.viseme[:, 1] = (k + 4) % 15
    t.viseme[:, 2] = (k * 7) % 64
    t.viseme[:, 3] = k % 5 == 0
    t.expression[:, 0] = k % 7
    t.expression[:, 1] = (k * 5) % 64
    t.expression[:, 2] = (k // 3) % 7
    t.expression[:, 3] = 63 - (k * 3) % 64
    t.expression[:, 4] = k % 2
    t.expression[:, 5] = k % 3 == 0
    return Animation(face=t)


def _mask_change_source() -> Animation:
    """Body whose mask changes twice (new intra planes) and a wrap from -pi to +pi (forced intra)."""
    demo = _as_first_written(demo_animation(2.0, 25)).body
    b = BapTrack(demo.frame_rate, demo.frame_numbers, demo.mask.copy(), demo.values.copy(),
                 "maskchange")
    b.mask[20:35, 0] = True
    b.values[20:35, 0] = np.arange(15) * 1000
    b.mask[40:, 183] = True
    b.values[40:, 183] = -314000
    b.values[45:, 183] = 314000
    return Animation(body=b)


DESCRIPTIONS = {
    "face": "the demo face (2 s at 25 fps), default options",
    "face_q8": "the demo face at fap_quant 8",
    "face_default_ranges": "the demo face with the standard's default ranges (the naive encoding)",
    "body": "the demo body (arm wave), default options",
    "body_q4_standard": "the demo body at bap_quant 4 with the 'standard' BAP step table",
    "both": "face and body in one stream at quantisers 2/2",
    "both_intra_period": "face and body, an intra plane every 10 frames, plane start codes",
    "skip_frames": "identical frames and frame-number gaps sent as skip counts",
    "visemes": "FAP 1 (visemes) and FAP 2 (expressions) at fap_quant 3",
    "mask_change": "a mask change mid-stream (forces an intra plane)",
}


def vectors():
    demo = _as_first_written(demo_animation(2.0, 25))
    face = Animation(face=demo.face)
    body = Animation(body=demo.body)
    return [
        ("face", face, FbaEncoderOptions()),
        ("face_q8", face, FbaEncoderOptions(fap_quant=8)),
        ("face_default_ranges", face, FbaEncoderOptions(ranges="default")),
        ("body", body, FbaEncoderOptions()),
        ("body_q4_standard", body, FbaEncoderOptions(bap_quant=4, bap_step_table="standard")),
        ("both", demo, FbaEncoderOptions(fap_quant=2, bap_quant=2)),
        ("both_intra_period", demo, FbaEncoderOptions(intra_period=10, plane_start_codes=True)),
        ("skip_frames", _skip_source(), FbaEncoderOptions()),
        ("visemes", _visemes_source(), FbaEncoderOptions(fap_quant=3)),
        ("mask_change", _mask_change_source(), FbaEncoderOptions()),
    ]


def _options_json(opt: FbaEncoderOptions) -> dict:
    return {k: v for k, v in dataclasses.asdict(opt).items() if k != "record_symbols"}


def build():
    files = {}
    manifest = {"about": ("fbacodec test vectors: every release must still decode them. Schema "
                          "(both folders): vectors = [{name, description, source, encoded, "
                          "decoded, options, bytes, sha256, ...}], files relative to this folder; "
                          "testvectors/README.md. Written by scripts/make_fba_vectors.py."),
                "vectors": []}
    for name, anim, opt in vectors():
        enc = encode_fba(anim, opt)
        dec = decode_fba(enc.data, bap_step_table=opt.bap_step_table)
        files[f"{name}.source.json"] = write_frames_json(anim).encode()
        files[f"{name}.fba"] = enc.data
        files[f"{name}.decoded.json"] = write_frames_json(dec.animation).encode()
        manifest["vectors"].append({
            "name": name, "description": DESCRIPTIONS[name], "source": f"{name}.source.json",
            "encoded": f"{name}.fba", "decoded": f"{name}.decoded.json",
            "options": _options_json(opt), "bytes": len(enc.data),
            "sha256": hashlib.sha256(enc.data).hexdigest(),
            "frames": enc.report["frames"], "kbps": round(enc.report["kbps"], 3),
            "planes": [[p.frame, int(p.is_intra), p.skip, p.end_bit - p.start_bit]
                       for p in dec.planes]})
    files["manifest.json"] = (json.dumps(manifest, indent=1) + "\n").encode()
    return files


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the files on disk")
    args = ap.parse_args(argv)
    files = build()
    if args.check:
        bad = [n for n, b in files.items() if not (OUT / n).exists() or (OUT / n).read_bytes() != b]
        for n in bad:
            print(f"differs: {n}")
        return 1 if bad else 0
    OUT.mkdir(parents=True, exist_ok=True)
    for n, b in files.items():
        (OUT / n).write_bytes(b)
    print(f"wrote {len(files)} files to {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
