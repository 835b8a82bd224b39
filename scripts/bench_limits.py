#!/usr/bin/env python3
"""The large-input table of issue 11, measured again: time and peak memory of each reader on
inputs built to be large, with the default limits and with the limits raised to admit them.

Each case runs in a fresh process: it reads the input file into memory (as the CLI does), then
runs the reader once, timed, while a thread samples the resident set size every 2 ms: the peak
is how far it rose above its level before the reader started (the input text included in that
level).  The target (issue 11): at most 20 x the input size + 100 MB.

    python scripts/bench_limits.py                # the issue's sizes (about a minute)
    python scripts/bench_limits.py --scale 0.1    # a tenth of them
    python scripts/bench_limits.py --json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHILD = r"""
import json, resource, sys, time, warnings
sys.path.insert(0, {root!r})
warnings.simplefilter("ignore")
from fbacodec.errors import FbaCodecError
from fbacodec.limits import Limits
from fbacodec.formats.framesjson import parse_frames_json
from fbacodec.scene.bt import read_bt
kind, path, raised = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
text = open(path, encoding="utf-8").read()
big = 10 ** 9
limits = Limits(max_frames=big, max_mf_values=big, max_nodes=big, max_def_names=big,
                max_decoded_bytes=1 << 40) if raised else None
def run():
    try:
        if kind == "frames":
            parse_frames_json(text, path, limits=limits)
        else:
            read_bt(text, path, limits=limits)
        return "read"
    except FbaCodecError as e:
        return type(e).__name__ + ": " + str(e).split(": ", 1)[-1][:70]
import os, threading
page = os.sysconf("SC_PAGE_SIZE")
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * page
base = rss()
peak = [base]
stop = threading.Event()
def sample():                          # the resident set, every 2 ms, while the reader runs
    while not stop.is_set():
        peak[0] = max(peak[0], rss())
        stop.wait(0.002)
th = threading.Thread(target=sample)
th.start()
t0 = time.perf_counter()
outcome = run()
dt = time.perf_counter() - t0
stop.set()
th.join()
peak = max(peak[0], rss()) - base
print(json.dumps({{"seconds": dt, "peak_mb": peak / 2 ** 20, "outcome": outcome}}))
"""


def make_inputs(tmp: Path, scale: float) -> list[tuple[str, str, Path]]:
    """(label, reader kind, file) of each row of the issue's table, plus the everyday sizes."""
    import numpy as np
    out = []

    def write(name: str, text: str) -> Path:
        p = tmp / name
        p.write_text(text, encoding="utf-8")
        return p

    n = int(2_000_000 * scale)
    head = '{"format": "fbacodec-frames", "version": 1, "frame_rate": 25, "face": {"frames": ['
    out.append((f"frames JSON, {n:,} empty frames {{}}", "frames",
                write("empty.json", head + ", ".join(["{}"] * n) + "]}}\n")))
    n = int(1_000_000 * scale)
    rng = np.random.default_rng(0)
    v = rng.integers(-500, 500, (n, 2)).tolist()
    frames = ",\n".join(f'{{"frame": {k}, "faps": {{"open_jaw": {a}, "head_yaw": {b}}}}}'
                        for k, (a, b) in enumerate(v))
    out.append((f"frames JSON, {n:,} real frames", "frames", write("real.json", head + frames +
                                                                   "]}}\n")))
    n = int(10_000_000 * scale) // 3 * 3
    nums = " ".join(map(str, rng.integers(0, 10, n).tolist()))     # 2 bytes a number, as issue 11
    out.append((f"BT, one MFVec3f of {n:,} numbers", "bt", write("vec3f.bt", (
        "Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate { point [ "
        + nums + " ] } } } ] }\n"))))
    n = int(10_000_000 * scale)
    ints = " ".join(map(str, rng.integers(0, 10, n).tolist()))
    out.append((f"BT, one MFInt32 of {n:,} numbers", "bt", write("int32.bt", (
        "Group { children [ Shape { geometry IndexedFaceSet { coordIndex [ " + ints
        + " ] } } ] }\n"))))
    n = int(200_000 * scale)
    out.append((f"BT, {n:,} DEF names", "bt", write("defs.bt", "Group { children [\n" + "\n".join(
        f"DEF n{k} WorldInfo {{ }}" for k in range(n)) + "\n] }\n")))
    from fbacodec.models import synthetic_face
    from fbacodec.scene.btdump import write_bt
    out.append(("BT, synthetic_face(10000)", "bt", write("face.bt", write_bt(synthetic_face(10000)))))
    from fbacodec.animation import Animation, FapTrack
    from fbacodec.formats import read_fap, write_frames_json
    real = ROOT.parent / "shared" / "realdata" / "fap" / "xface_anger.fap"
    if real.is_file():
        t = read_fap(real)
        reps = -(-10800 // t.nframes)
        big = FapTrack(t.frame_rate, np.arange(10800), np.tile(t.mask, (reps, 1))[:10800],
                       np.tile(t.values, (reps, 1))[:10800], np.tile(t.viseme, (reps, 1))[:10800],
                       np.tile(t.expression, (reps, 1))[:10800])
        out.append(("frames JSON, 10,800 Xface frames", "frames",
                    write("xface.json", write_frames_json(Animation(face=big)))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="input sizes x this (default 1)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, kind, path in make_inputs(Path(tmp), args.scale):
            size_mb = path.stat().st_size / 2 ** 20
            for raised in (False, True):
                proc = subprocess.run([sys.executable, "-c", CHILD.format(root=str(ROOT)), kind,
                                       str(path), "1" if raised else "0"],
                                      capture_output=True, text=True)
                if proc.returncode:
                    res = {"seconds": float("nan"), "peak_mb": float("nan"),
                           "outcome": "crash: " + proc.stderr.strip().splitlines()[-1][:70]}
                else:
                    res = json.loads(proc.stdout)
                target = 20 * size_mb + 100
                rows.append({"input": label, "size_mb": round(size_mb, 2),
                             "limits": "raised" if raised else "default", **res,
                             "target_mb": round(target), "within": res["peak_mb"] <= target})
                if not args.json:
                    r = rows[-1]
                    print(f"{label:36s} {size_mb:7.1f} MB  {r['limits']:7s} {r['seconds']:7.2f} s "
                          f"{r['peak_mb']:8.1f} MB  (target {target:6.0f} MB "
                          f"{'ok' if r['within'] else 'OVER'})"
                          f"  {r['outcome']}", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
