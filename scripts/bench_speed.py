#!/usr/bin/env python3
"""Speed of the compiled core against the pure-Python path, side by side in one run (issue 10).

* the stream: ``../shared/realdata/fap/xface_anger.fap`` repeated to 10,800 frames (a temp dir);
* FBA decode and encode in frames/s, in-process (``decode_fba`` / ``encode_fba``, best of
  ``--repeat``) and through the CLI (``fbacodec decode big.fba -o big.fap`` and ``fbacodec encode
  big.fap -o big.fba``, best of ``--cli-repeat``), start-up excluded by construction: a child
  process runs the same command on the file cut to one frame first (interpreter, imports, option
  parsing, first use), then the big command, whose CPU seconds alone are the figure
  (``scripts/benchutil.py``, shared with ``bench_bifs.py --cli``); the fixed cost is reported
  apart (the whole one-frame command), and start-up split into ``python -c pass``,
  ``import fbacodec.cli`` and ``fbacodec --version``.  CLI runs keep the bytecode cache (as an
  installed package does), with one warm-up run each;
* .fap and frames JSON read and write seconds of that stream, compiled text core vs numpy/json
  (``read_fap`` / ``write_fap`` / ``read_frames_json`` / ``write_frames_json``);
* symbols/s of the arithmetic decoder alone: one segment of 200,000 symbols in 66 adaptive models
  of 121 symbols (the width of a real FAP inter model) decoded by ``SacDecoder`` (pure) and by
  the core's ``sac_decode``;
* BIFS decode seconds of ``synthetic_face(10000)`` (unquantised, quantised) with
  ``decode_stream`` (numpy block coding on both paths; the compiled part of BIFS, the
  predictive MF fields, and the CLI figures are in ``scripts/bench_bifs.py --cli``).

The pure column runs with ``FBACODEC_PURE=1`` (CLI) or :func:`fbacodec.native.pure`
(in-process).  Targets (issue 10, this 2-core machine): CLI decode >= 100,000 frames/s, CLI encode
>= 50,000 frames/s, in-process decode >= 250,000 frames/s, text read/write of the stream < 0.1 s
(compiled path).  Times are CPU seconds (``--clock wall`` for elapsed), the best of several runs:
the machine is shared, and the best run is the one least disturbed.

    python scripts/bench_speed.py [--repeat 15] [--cli-repeat 7] [--no-bifs] [--json]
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
from fbacodec.formats.framesjson import read_frames_json, write_frames_json  # noqa: E402
from benchutil import best_child  # noqa: E402  (scripts/ is on sys.path when run)

SOURCE = ROOT.parent / "shared" / "realdata" / "fap" / "xface_anger.fap"
FRAMES = 10800
TARGETS = {"cli_decode_fps": 100_000, "cli_encode_fps": 50_000, "decode_fps": 250_000}
#: seconds, at most (issue 10: "well under 0.1 s")
TARGETS_S = {"fap_read_s": 0.1, "fap_write_s": 0.1, "json_read_s": 0.1, "json_write_s": 0.1}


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


def _env(pure: bool) -> dict:
    env = dict(os.environ)
    env.pop("FBACODEC_PURE", None)
    # as an installed package runs: with its bytecode cache (pip writes it; an environment with
    # PYTHONDONTWRITEBYTECODE=1 would otherwise compile every module of the package at each
    # start, ~0.2 s of noise in every CLI figure).  The warm-up run below writes the cache.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if pure:
        env["FBACODEC_PURE"] = "1"
    return env


def _run_cpu(cmd, env) -> float:
    c, t = _children_cpu(), time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return (_children_cpu() - c) if CLOCK == "cpu" else (time.perf_counter() - t)


def cli(args, pure: bool, repeat: int) -> float:
    """Best of ``repeat`` runs of ``python -m fbacodec ARGS`` (after one warm-up run)."""
    env = _env(pure)
    cmd = [sys.executable, "-m", "fbacodec"] + args
    _run_cpu(cmd, env)
    return min(_run_cpu(cmd, env) for _ in range(repeat))


def cli_after_twin(args, fixed_args, pure: bool, repeat: int) -> tuple[float, float]:
    """CPU seconds of ``fbacodec ARGS`` run in a child right after its fixed-cost twin (the same
    command on a one-frame file) ran there, and of the whole twin command, best of ``repeat``."""
    env = _env(pure)
    cli(fixed_args, pure, 1)                      # writes the bytecode cache
    inner = best_child(fixed_args, args, repeat, env)["run_s"]
    whole = best_child([], fixed_args, repeat, env)["process_s"]
    return inner, whole


def python_cpu(code: str, pure: bool, repeat: int) -> float:
    """Best of ``repeat`` runs of ``python -c CODE`` (start-up split: interpreter, imports)."""
    env = _env(pure)
    cmd = [sys.executable, "-c", code]
    _run_cpu(cmd, env)
    return min(_run_cpu(cmd, env) for _ in range(repeat))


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
        js = tmp / "big.json"
        js.write_text(write_frames_json(anim))
        res["json_bytes"] = js.stat().st_size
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
                # text I/O of the stream's frames
                r["fap_read_s"] = best(lambda: read_fap(fap), k)
                r["fap_write_s"] = best(lambda: write_fap(big), k)
                r["json_read_s"] = best(lambda: read_frames_json(js), k)
                r["json_write_s"] = best(lambda: write_frames_json(anim), k)
            # start-up: the interpreter, the imports and everything else a command costs
            # whatever its input (the same command on a one-frame file), subtracted below
            r["startup_python_s"] = python_cpu("pass", pure, cli_repeat)
            r["startup_import_s"] = python_cpu("import fbacodec.cli", pure, cli_repeat)
            r["startup_s"] = cli(["--version"], pure, cli_repeat)
            k = cli_repeat if not pure else max(1, cli_repeat // 3)
            r["cli_decode_s"], r["startup_decode_s"] = cli_after_twin(
                ["decode", str(fba), "-o", str(tmp / "out.fap")],
                ["decode", str(tmp / "one.fba"), "-o", str(tmp / "one_out.fap")], pure, k)
            r["cli_encode_s"], r["startup_encode_s"] = cli_after_twin(
                ["encode", str(fap), "-o", str(tmp / "out.fba")],
                ["encode", str(tmp / "one.fap"), "-o", str(tmp / "one_out.fba")], pure, k)
            r["decode_fps"] = FRAMES / r["decode_s"]
            r["encode_fps"] = FRAMES / r["encode_s"]
            r["cli_decode_fps"] = FRAMES / r["cli_decode_s"]
            r["cli_encode_fps"] = FRAMES / r["cli_encode_s"]
            r["sac_symbols_per_s"] = sac_symbols_per_s(pure, repeat)
            res[path] = r
        assert (tmp / "out.fba").read_bytes() == data
        # (the CLI wrote what decode_fba gives: the quantiser's reconstruction of the source)
        assert read_fap(tmp / "out.fap").equals(decode_fba(data).animation.face)
        assert len(text) > 0
    if with_bifs:
        res["bifs_decode_s"] = bifs_decode_s(repeat)
    c = res.get("compiled") or {}
    res["targets"] = {k: {"target": v, "got": c.get(k), "pass": bool(c) and c[k] >= v}
                      for k, v in TARGETS.items()}
    res["targets_s"] = {k: {"target": v, "got": c.get(k), "pass": bool(c) and c[k] < v}
                        for k, v in TARGETS_S.items()}
    return res


def table(res: dict) -> str:
    c, p = res.get("compiled") or {}, res["pure"]
    rows = [("FBA decode in-process (frames/s)", "decode_fps", "{:,.0f}"),
            ("FBA encode in-process (frames/s)", "encode_fps", "{:,.0f}"),
            ("CLI decode .fba -> .fap (frames/s, fixed cost excluded)", "cli_decode_fps",
             "{:,.0f}"),
            ("CLI encode .fap -> .fba (frames/s, fixed cost excluded)", "cli_encode_fps",
             "{:,.0f}"),
            ("start-up: python -c pass (s)", "startup_python_s", "{:.3f}"),
            ("start-up: python -c 'import fbacodec.cli' (s)", "startup_import_s", "{:.3f}"),
            ("CLI start-up: fbacodec --version (s)", "startup_s", "{:.3f}"),
            ("CLI fixed cost: decode of a 1-frame .fba (s)", "startup_decode_s", "{:.3f}"),
            ("CLI fixed cost: encode of a 1-frame .fap (s)", "startup_encode_s", "{:.3f}"),
            ("arithmetic decoder (symbols/s)", "sac_symbols_per_s", "{:,.0f}"),
            (".fap read of the stream (s)", "fap_read_s", "{:.4f}"),
            (".fap write of the stream (s)", "fap_write_s", "{:.4f}"),
            ("frames JSON read of the stream (s)", "json_read_s", "{:.4f}"),
            ("frames JSON write of the stream (s)", "json_write_s", "{:.4f}")]
    out = [f"{res['frames']:,}-frame stream ({res['source']} repeated, {res['fba_bytes']:,} bytes); "
           f"{res['clock']} time, best of several runs",
           "", f"{'':56} {'compiled':>14} {'pure':>14} {'speed-up':>9}"]
    for label, key, fmt in rows:
        cv = c.get(key)
        lower = key.startswith("startup") or key.endswith("read_s") or \
            key.endswith("write_s")                                  # seconds: lower is better
        ratio = (p[key] / cv if lower else cv / p[key]) if cv else float("nan")
        out.append(f"{label:56} {fmt.format(cv) if cv else '-':>14} {fmt.format(p[key]):>14} "
                   f"{ratio:>8.1f}x")
    out.append(f"(frames JSON of the stream: {res['json_bytes']:,} bytes)")
    if "bifs_decode_s" in res:
        b = res["bifs_decode_s"]
        out.append(f"{'BIFS decode synthetic_face(10000) unquant. / quant. (s)':56} "
                   f"{b['unquantised']:.3f} / {b['quantised']:.3f} (numpy, both paths)")
    out.append("")
    for k, t in res["targets"].items():
        got = t["got"]
        out.append(f"target {k} >= {t['target']:,}: {got:,.0f} {'PASS' if t['pass'] else 'FAIL'}"
                   if got else f"target {k}: no compiled core")
    for k, t in res["targets_s"].items():
        got = t["got"]
        out.append(f"target {k} < {t['target']} s: {got:.4f} {'PASS' if t['pass'] else 'FAIL'}"
                   if got else f"target {k}: no compiled core")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=15, help="in-process runs (best is kept)")
    ap.add_argument("--cli-repeat", type=int, default=7, help="CLI runs (best is kept)")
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
