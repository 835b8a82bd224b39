#!/usr/bin/env python3
"""Benchmark the SFScript coder (fbacodec.bifs.script_enc / script) on the JavaScript of GPAC's
BIFS suite (``../shared/vectors/gpac-suite``, the scenes with Scripts).

For each scene: its Scripts' texts (as the .bt gives them) are encoded with
:class:`~fbacodec.bifs.script_enc.ScriptTextWriter` and the bits decoded back with
:class:`~fbacodec.bifs.script.ScriptTextReader`; times are CPU time, the best of ``--repeat``
runs (the machine is shared: wall time is noise).  Sizes: the text's UTF-8 bytes and the
SFScript function list's bits (declarations not included).

    python scripts/bench_script.py            # table
    python scripts/bench_script.py --json     # machine-readable
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.bifs.script import ScriptTextReader  # noqa: E402
from fbacodec.bifs.script_enc import ScriptTextWriter, script_body  # noqa: E402
from fbacodec.bits import BitReader, BitWriter  # noqa: E402
from fbacodec.scene.bt import read_bt  # noqa: E402
from fbacodec.scene.model import Node  # noqa: E402

SUITE = Path(os.environ.get("FBACODEC_SHARED", ROOT.parent / "shared")) / "vectors" / "gpac-suite"
SCENES = ["bifs-game-minesweeper", "bifs-game-breakout", "bifs-timeline-mediacontrol-complete",
          "bifs-script-date", "bifs-timeline-mediasensor-segment-switch",
          "bifs-2D-interactivity-mousesensor"]


def _scripts(x, out):
    if isinstance(x, Node):
        if x.type == "Script" and all(x is not s for s in out):
            out.append(x)
        for v in x.fields.values():
            _scripts(v, out)
    elif isinstance(x, (list, tuple)):
        for v in x:
            _scripts(v, out)
    elif hasattr(x, "__dict__") and not isinstance(x, (str, bytes)):
        for v in vars(x).values():
            _scripts(v, out)
    return out


def _name(w, s):
    w.write_bytes(s.encode("utf-8") + b"\0")


def _read_name(r):
    out = bytearray()
    while (b := r.read(8, "name")) != 0:
        out.append(b)
    return out.decode("utf-8")


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def bench(repeat: int) -> list[dict]:
    rows = []
    for name in SCENES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            doc = read_bt((SUITE / f"{name}.bt").read_text("utf-8"), source=name)
        items = [([pf.name for pf in s.script_fields or ()], t)
                 for s in _scripts(doc.stream, []) for t in s.fields.get("url", [])]
        coded = []

        def enc():
            coded.clear()
            for names, text in items:
                w = BitWriter()
                ScriptTextWriter(w, _name, names).functions(script_body(text))
                coded.append((names, w))

        def dec():
            for names, w in coded:
                ScriptTextReader(BitReader(w.getvalue(), 0, w.pos), _read_name,
                                 names).functions()

        t_enc = _best(enc, repeat)
        t_dec = _best(dec, repeat)
        rows.append({"scene": name, "text_bytes": sum(len(t.encode()) for _, t in items),
                     "bits": sum(w.pos for _, w in coded), "encode_ms": 1000 * t_enc,
                     "decode_ms": 1000 * t_dec})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if not (SUITE / "manifest.json").is_file():
        print(f"GPAC suite not found in {SUITE}", file=sys.stderr)
        return 1
    rows = bench(a.repeat)
    if a.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'scene':42s} {'text B':>7s} {'SFScript B':>10s} {'ratio':>6s} {'enc ms':>7s} "
          f"{'dec ms':>7s} {'enc kB/s':>8s}")
    for r in rows:
        print(f"{r['scene']:42s} {r['text_bytes']:7d} {r['bits'] / 8:10.0f} "
              f"{r['bits'] / 8 / r['text_bytes']:6.2f} {r['encode_ms']:7.2f} "
              f"{r['decode_ms']:7.2f} {r['text_bytes'] / r['encode_ms']:8.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
