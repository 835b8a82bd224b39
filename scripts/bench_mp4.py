#!/usr/bin/env python3
"""Benchmark the MP4 container and the BIFS-Anim carriage (issue 8).

* BIFS-Anim vs the FBA elementary stream for the same frames and encoder options (xface_anger,
  vreng_epfl_u_sad_v31 from ../shared/realdata, or the built-in demo animation): bytes,
  kbit/s, the carriage's overhead, encode and decode time (best of --repeat);
* MP4 scene + animation file of ``synthetic_face(N)``: file bytes, container share, write and
  read (every track, animation decoded) time;
* reading every shared ``.mp4`` (GPAC vectors and suite): files, MB, time.

    python scripts/bench_mp4.py           # table
    python scripts/bench_mp4.py --json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.animation import Animation  # noqa: E402
from fbacodec.bifsanim import AnimNode, decode_bifs_anim, encode_bifs_anim  # noqa: E402
from fbacodec.containers.mp4 import read_mp4  # noqa: E402
from fbacodec.containers.mp4.movie import animated_scene_files, load_mp4  # noqa: E402
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba  # noqa: E402
from fbacodec.formats import decode_text  # noqa: E402
from fbacodec.formats.bapfile import parse_bap  # noqa: E402
from fbacodec.formats.fapfile import parse_fap  # noqa: E402
from fbacodec.models.synthetic import synthetic_face  # noqa: E402
from fbacodec.scene.files import Scene  # noqa: E402

SHARED = ROOT.parent / "shared"
warnings.simplefilter("ignore")     # the readers' repairs and the DEF-name notice: not timed here


def best(fn, repeat):
    t = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t.append(time.perf_counter() - t0)
    return min(t), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("-n", type=int, default=2000, help="face mesh vertices")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    real = SHARED / "realdata"
    sources = []
    if real.is_dir():
        sources.append(("xface_anger.fap", "face", parse_fap(decode_text(
            (real / "fap" / "xface_anger.fap").read_bytes()), "anger")))
        sources.append(("vreng_sad.bap", "body", parse_bap(decode_text(
            (real / "bap" / "vreng_epfl_u_sad_v31.bap").read_bytes()), "sad")))
    else:
        from fbacodec.demo import demo_animation
        d = demo_animation()
        sources.append(("demo face", "face", d.face))
    opts = FbaEncoderOptions(intra_period=25)
    for name, kind, track in sources:
        anim = Animation(face=track) if kind == "face" else Animation(body=track)
        t_fe, fba = best(lambda: encode_fba(anim, opts), a.repeat)
        t_fd, _ = best(lambda: decode_fba(fba.data), a.repeat)
        t_be, enc = best(lambda: encode_bifs_anim([AnimNode(1, kind, track)], opts,
                                                  node_id_bits=3), a.repeat)
        t_bd, _ = best(lambda: decode_bifs_anim(enc.stream, {1: kind}), a.repeat)
        n = track.nframes
        fr = float(track.frame_rate)
        rows.append({"what": name, "frames": n, "fba_bytes": len(fba.data),
                     "bifs_anim_bytes": enc.stream.total_bytes,
                     "fba_kbps": 8 * len(fba.data) * fr / n / 1000,
                     "bifs_anim_kbps": 8 * enc.stream.total_bytes * fr / n / 1000,
                     "fba_encode_s": t_fe, "fba_decode_s": t_fd,
                     "bifs_anim_encode_s": t_be, "bifs_anim_decode_s": t_bd})
    model = synthetic_face(a.n)
    name, kind, track = sources[0]
    anim = Animation(face=track) if kind == "face" else None
    scene = Scene(model, None, {"kind": "scene", "source": "synthetic", "names": {}})
    mp4 = None
    if anim is not None:
        t_w, (files, rep) = best(lambda: animated_scene_files(scene, anim, "x.mp4",
                                                              fba_options=opts), a.repeat)
        data = files[0][1]
        t_r, _ = best(lambda: load_mp4(data), a.repeat)
        f = read_mp4(data)
        samples = sum(len(s.data) for t in f.tracks for s in t.samples)
        mp4 = {"vertices": a.n, "file_bytes": len(data), "container_bytes": len(data) - samples,
               "scene_bytes": rep["scene_bytes"], "animation_bytes": rep["animation"]["bytes"],
               "write_s": t_w, "read_decode_s": t_r}
    shared = sorted((SHARED / "vectors").glob("gpac*/*.mp4")) if SHARED.is_dir() else []
    total = sum(p.stat().st_size for p in shared)
    datas = [p.read_bytes() for p in shared]
    t_all, _ = best(lambda: [read_mp4(d) for d in datas], a.repeat)
    res = {"carriage": rows, "mp4": mp4,
           "read_shared": {"files": len(shared), "mbytes": total / 1e6, "seconds": t_all}}
    if a.json:
        print(json.dumps(res, indent=1))
        return
    print(f"{'frames':<24}{'n':>5}{'FBA B':>8}{'BIFS-Anim B':>13}{'FBA kb/s':>10}"
          f"{'B-A kb/s':>10}{'enc FBA/BA ms':>16}{'dec FBA/BA ms':>16}")
    for r in rows:
        print(f"{r['what']:<24}{r['frames']:>5}{r['fba_bytes']:>8}{r['bifs_anim_bytes']:>13}"
              f"{r['fba_kbps']:>10.3f}{r['bifs_anim_kbps']:>10.3f}"
              f"{1000 * r['fba_encode_s']:>8.1f}/{1000 * r['bifs_anim_encode_s']:<7.1f}"
              f"{1000 * r['fba_decode_s']:>8.1f}/{1000 * r['bifs_anim_decode_s']:<7.1f}")
    if mp4:
        print(f"\nMP4 scene + animation, synthetic_face({a.n}): {mp4['file_bytes']} bytes "
              f"(scene {mp4['scene_bytes']}, animation {mp4['animation_bytes']}, container "
              f"{mp4['container_bytes']}); write {1000 * mp4['write_s']:.0f} ms, read + decode "
              f"{1000 * mp4['read_decode_s']:.0f} ms")
    r = res["read_shared"]
    print(f"read every shared .mp4: {r['files']} files, {r['mbytes']:.2f} MB in "
          f"{1000 * r['seconds']:.0f} ms")


if __name__ == "__main__":
    main()
