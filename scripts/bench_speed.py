#!/usr/bin/env python3
"""Speed of the compiled core against the pure-Python path, side by side in one run (issue 10).

* the stream: ``../shared/realdata/fap/xface_anger.fap`` repeated to 10,800 frames (a temp dir);
* FBA decode and encode in frames/s, in-process (``decode_fba`` / ``encode_fba``, best of
  ``--repeat``) and through the CLI (``fbacodec decode big.fba -o big.fap`` and ``fbacodec encode
  big.fap -o big.fba``, best of ``--cli-repeat``), the CLI figure with the start-up subtracted and
  reported apart: the same command on the file cut to one frame (interpreter, imports, option
  parsing, output writing), and ``fbacodec --version`` for reference;
* .fap text read and write seconds of that stream (``read_fap`` / ``write_fap``);
* symbols/s of the arithmetic decoder alone: one segment of 200,000 symbols in 66 adaptive models
  of 121 symbols (the width of a real FAP inter model) decoded by ``SacDecoder`` (pure) and by
  the core's ``sac_decode``;
* BIFS decode seconds of ``synthetic_face(10000)`` (unquantised, quantised) with
  ``decode_stream`` (numpy block coding on both paths; the compiled part of BIFS, the
  predictive MF fields, and the CLI figures are in ``scripts/bench_bifs.py --cli``).

The pure column runs with ``FBACODEC_PURE=1`` (CLI) or :func:`fbacodec.native.pure`
(in-process).  Targets (issue 10, this 2-core machine): CLI decode >= 100,000 frames/s, CLI encode
>= 50,000 frames/s, in-process decode >= 250,000 frames/s (compiled path).

    python scripts/bench_speed.py [--repeat 5] [--cli-repeat 5] [--no-bifs] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec import native  # noqa: E402
from fbacodec.animation import Animation, FapTrack  # noqa: E402
from fbacodec.errors import FormatWarning  # noqa: E402
from fbacodec.fba import decode_fba, encode_fba  # noqa: E402
from fbacodec.formats import read_fap  # noqa: E402
from fbacodec.formats.fapfile import write_fap  # noqa: E402

SOURCE = ROOT.parent / "shared" / "realdata" / "fap" / "xface_anger.fap"
FRAMES = 10800
TARGETS = {"cli_decode_fps": 100_000, "cli_encode_fps": 50_000, "decode_fps": 250_000}


#: "cpu": seconds of CPU (user + system) of this process or of the CLI child; "wall": elapsed.
#: The machine is shared, so CPU time is the default: it does not count the time other
#: processes hold the cores (on an idle machine the two agree for these one-thread runs).
CLOCK = "cpu"


def best(fn, repeat: int) -> float:
    clock = time.process_time if CLOCK == "cpu" else time.perf_counter
    out = None
    for _ in range(repeat):
        t = clock()
        fn()
        dt = clock() - t
        out = dt if out is None else min(out, dt)
    return out


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def make_stream(tmp: Path) -> tuple[Path, Path, FapTrack]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        t = read_fap(SOURCE)
    reps = -(-FRAMES // t.nframes)
    n = FRAMES

    def tile(a):
        return np.tile(a, (reps, 1))[:n]

    big = FapTrack(t.frame_rate, np.arange(n), tile(t.mask), tile(t.values), tile(t.viseme),
                   tile(t.expression), t.name)
    fap = tmp / "big.fap"
    fap.write_text(write_fap(big))
    fba = tmp / "big.fba"
    fba.write_bytes(encode_fba(Animation(face=big)).data)
    # the same file cut to its first frame: a CLI run on it is the command's fixed cost
    one = FapTrack(t.frame_rate, np.arange(1), t.mask[:1], t.values[:1], t.viseme[:1],
                   t.expression[:1], t.name)
    (tmp / "one.fap").write_text(write_fap(one))
    (tmp / "one.fba").write_bytes(encode_fba(Animation(face=one)).data)
    return fap, fba, big


def cli(args, pure: bool, repeat: int) -> float:
    env = dict(os.environ)
    env.pop("FBACODEC_PURE", None)
    if pure:
        env["FBACODEC_PURE"] = "1"
    cmd = [sys.executable, "-m", "fbacodec"] + args
    out = None
    for _ in range(repeat):
        c, t = _children_cpu(), time.perf_counter()
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
        dt = (_children_cpu() - c) if CLOCK == "cpu" else (time.perf_counter() - t)
        out = dt if out is None else min(out, dt)
    return out


def sac_symbols_per_s(pure: bool, repeat: int) -> float:
    from fbacodec.bits import BitReader
    from fbacodec.entropy.sac import Model, SacDecoder
    rng = np.random.default_rng(1)
    n, nm, width = 200_000, 66, 121
    model_of = (np.arange(n) % nm).astype(np.int32)
    syms = np.clip(np.rint(rng.laplace(60, 3, n)), 0, width - 1).astype(np.int32)
    with native.pure(False):
        core = native.fba_core()
    if core is not None:
        data, nbits = core.sac_encode(syms, model_of, [width] * nm, 1)
    else:
        from fbacodec.bits import BitWriter
        from fbacodec.entropy.sac import SacEncoder
        w = BitWriter()
        e = SacEncoder(w)
        e.start()
        ms = [Model(width) for _ in range(nm)]
        for s, m in zip(syms.tolist(), model_of.tolist()):
            e.encode(s, ms[m])
        e.flush()
        data, nbits = w.getvalue(), len(w)
    if pure:
        mo = model_of.tolist()

        def go():
            r = BitReader(data, end=nbits)
            d = SacDecoder(r)
            d.start()
            ms = [Model(width) for _ in range(nm)]
            dec = d.decode
            for m in mo:
                dec(ms[m])
        return n / best(go, max(1, repeat // 2))
    if core is None:
        return float("nan")
    return n / best(lambda: core.sac_decode(data, nbits, model_of, [width] * nm, 1), repeat)


def bifs_decode_s(repeat: int) -> dict:
    from fbacodec.bifs.codec import decode_stream, encode_stream
    from fbacodec.models import synthetic_face
    out = {}
    for name, kw in (("unquantised", {}), ("quantised", {"quantised": True})):
        encoded = encode_stream(synthetic_face(10000, **kw))
        out[name] = best(lambda: decode_stream(encoded), repeat)
    return out


def run(repeat: int, cli_repeat: int, with_bifs: bool) -> dict:
    res = {"frames": FRAMES, "source": SOURCE.name, "clock": CLOCK,
           "compiled_available": native.compiled_available()}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        fap, fba, big = make_stream(tmp)
        data = fba.read_bytes()
        anim = Animation(face=big)
        text = fap.read_text()
        res["fba_bytes"] = len(data)
        for path, pure in (("compiled", False), ("pure", True)):
            r = {}
            with native.pure(pure):
                if native.fba_core() is None and not pure:
                    res[path] = None
                    continue
                k = repeat if not pure else max(1, repeat // 3)
                r["decode_s"] = best(lambda: decode_fba(data), k)
                r["encode_s"] = best(lambda: encode_fba(anim), k)
            # start-up: the interpreter, the imports and everything else a command costs
            # whatever its input (the same command on a one-frame file), subtracted below
            r["startup_s"] = cli(["--version"], pure, cli_repeat)
            r["startup_decode_s"] = cli(["decode", str(tmp / "one.fba"), "-o",
                                         str(tmp / "one_out.fap")], pure, cli_repeat)
            r["startup_encode_s"] = cli(["encode", str(tmp / "one.fap"), "-o",
                                         str(tmp / "one_out.fba")], pure, cli_repeat)
            r["cli_decode_s"] = cli(["decode", str(fba), "-o", str(tmp / "out.fap")], pure,
                                    cli_repeat if not pure else 1) - r["startup_decode_s"]
            r["cli_encode_s"] = cli(["encode", str(fap), "-o", str(tmp / "out.fba")], pure,
                                    cli_repeat if not pure else 1) - r["startup_encode_s"]
            r["decode_fps"] = FRAMES / r["decode_s"]
            r["encode_fps"] = FRAMES / r["encode_s"]
            r["cli_decode_fps"] = FRAMES / r["cli_decode_s"]
            r["cli_encode_fps"] = FRAMES / r["cli_encode_s"]
            r["sac_symbols_per_s"] = sac_symbols_per_s(pure, repeat)
            res[path] = r
        res["fap_read_s"] = best(lambda: read_fap(fap), repeat)
        res["fap_write_s"] = best(lambda: write_fap(big), repeat)
        assert (tmp / "out.fba").read_bytes() == data
        # (the CLI wrote what decode_fba gives: the quantiser's reconstruction of the source)
        assert read_fap(tmp / "out.fap").equals(decode_fba(data).animation.face)
        assert len(text) > 0
    if with_bifs:
        res["bifs_decode_s"] = bifs_decode_s(repeat)
    c = res.get("compiled") or {}
    res["targets"] = {k: {"target": v, "got": c.get(k), "pass": bool(c) and c[k] >= v}
                      for k, v in TARGETS.items()}
    return res


def table(res: dict) -> str:
    c, p = res.get("compiled") or {}, res["pure"]
    rows = [("FBA decode in-process (frames/s)", "decode_fps", "{:,.0f}"),
            ("FBA encode in-process (frames/s)", "encode_fps", "{:,.0f}"),
            ("CLI decode .fba -> .fap (frames/s, fixed cost excluded)", "cli_decode_fps",
             "{:,.0f}"),
            ("CLI encode .fap -> .fba (frames/s, fixed cost excluded)", "cli_encode_fps",
             "{:,.0f}"),
            ("CLI start-up: fbacodec --version (s)", "startup_s", "{:.3f}"),
            ("CLI fixed cost: decode of a 1-frame .fba (s)", "startup_decode_s", "{:.3f}"),
            ("CLI fixed cost: encode of a 1-frame .fap (s)", "startup_encode_s", "{:.3f}"),
            ("arithmetic decoder (symbols/s)", "sac_symbols_per_s", "{:,.0f}")]
    out = [f"{res['frames']:,}-frame stream ({res['source']} repeated, {res['fba_bytes']:,} bytes); "
           f"{res['clock']} time, best of several runs",
           "", f"{'':56} {'compiled':>14} {'pure':>14} {'speed-up':>9}"]
    for label, key, fmt in rows:
        cv = c.get(key)
        ratio = (p[key] / cv if key.startswith("startup") else cv / p[key]) if cv else float("nan")
        out.append(f"{label:56} {fmt.format(cv) if cv else '-':>14} {fmt.format(p[key]):>14} "
                   f"{ratio:>8.1f}x")
    out.append(f"{'.fap read / write of the stream (s)':56} "
               f"{res['fap_read_s']:.3f} / {res['fap_write_s']:.3f}")
    if "bifs_decode_s" in res:
        b = res["bifs_decode_s"]
        out.append(f"{'BIFS decode synthetic_face(10000) unquant. / quant. (s)':56} "
                   f"{b['unquantised']:.3f} / {b['quantised']:.3f} (numpy, both paths)")
    out.append("")
    for k, t in res["targets"].items():
        got = t["got"]
        out.append(f"target {k} >= {t['target']:,}: {got:,.0f} {'PASS' if t['pass'] else 'FAIL'}"
                   if got else f"target {k}: no compiled core")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="in-process runs (best is kept)")
    ap.add_argument("--cli-repeat", type=int, default=5, help="CLI runs (best is kept)")
    ap.add_argument("--no-bifs", action="store_true", help="skip the BIFS decode figures")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="CPU seconds (default: robust on a shared machine) or elapsed seconds")
    a = ap.parse_args(argv)
    global CLOCK
    CLOCK = a.clock
    if not SOURCE.is_file():
        print(f"{SOURCE} not found", file=sys.stderr)
        return 1
    res = run(a.repeat, a.cli_repeat, not a.no_bifs)
    print(json.dumps(res, indent=2) if a.json else table(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
