"""Benchmark of the FBA stream codec on the shared real files (issue 2, "What it must show").

For every file in ../shared/realdata/fap and ../shared/realdata/bap (relative to the repository):

* bits per frame and kbit/s at fap_quant / bap_quant 1, 2, 4, 8, and the largest reconstruction
  error (|decoded - source|, FAPU or 1e-5 rad) with every decoded value checked against the
  quantiser reconstruction (fbacodec.fba.check);
* the source file under gzip -9 and xz -9e, in bits per frame (the general-purpose baselines);
* the naive encoding (``ranges="default"``: §6.3 default ranges, all four tables and the frame
  rate in every intra plane, no skip) and the ratio default / naive;
* the ideal adaptive code length of the symbols the encoder coded in inter planes (a Laplace
  estimator per model, fbacodec.fba.stats.laplace_code_length, over the sequence recorded
  with ``record_symbols``) against the bits the arithmetic coder actually spent on them (the data
  parts of the inter planes; the 4-bit inter plane headers are not symbols and are shown apart);
* encode and decode speed in frames per second (best of several runs) and peak memory
  (tracemalloc) of one encode and one decode.

Frames are output frames (the decoder's count, skipped frames included).  Targets (issue 2):
at quantiser 1 over the shared files, default/naive <= 66 % on FAP files and <= 40 % on BAP files;
inter data bits within 3 % of the ideal; on xface_anger.fap decode >= 5,000 frames/s and encode
>= 2,000 frames/s.  Each target prints PASS or FAIL.

    python scripts/bench_fba.py [--quick] [--json FILE] [--markdown] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from fbacodec.animation import Animation  # noqa: E402
from fbacodec.errors import FormatWarning  # noqa: E402
from fbacodec.fba import FbaEncoderOptions, decode_fba, encode_fba  # noqa: E402
from fbacodec.formats import read_bap, read_fap  # noqa: E402
from fbacodec.fba.check import check_reconstruction  # noqa: E402
from fbacodec.fba.stats import (compressed_bits, laplace_code_length,  # noqa: E402
                                      part_kind, stats_from_decoded)

REALDATA = REPO.parent / "shared" / "realdata"
QUANTS = (1, 2, 4, 8)
SPEED_FILE = "xface_anger.fap"
TARGETS = {"fap_naive_ratio": 0.66, "bap_naive_ratio": 0.40, "ideal_tolerance": 0.03,
           "decode_fps": 5000.0, "encode_fps": 2000.0}


def load(path: Path) -> Animation:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        if path.suffix == ".fap":
            return Animation(face=read_fap(path))
        return Animation(body=read_bap(path))


def options(is_face: bool, q: int, **kw) -> FbaEncoderOptions:
    return FbaEncoderOptions(fap_quant=q if is_face else 1, bap_quant=1 if is_face else q, **kw)


def best_time(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def peak_memory(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def inter_data_bits(decoded) -> tuple[int, int]:
    """(bits of the coded symbols' parts in inter planes, bits of inter plane headers)."""
    data = header = 0
    for p in decoded.planes:
        if p.is_intra:
            continue
        for part, b in p.bits.items():
            if part_kind(part) == "data":
                data += b
            else:
                header += b
    return data, header


def bench_file(path: Path, repeat: int, quants) -> dict:
    anim = load(path)
    is_face = anim.face is not None
    row = {"file": path.name, "kind": "fap" if is_face else "bap",
           "source_bytes": path.stat().st_size, "quant": {}}
    for q in quants:
        opt = options(is_face, q)
        enc = encode_fba(anim, opt)
        dec = decode_fba(enc.data)
        chk = check_reconstruction(anim, dec.animation, fap_quant=opt.fap_quant,
                                   bap_quant=opt.bap_quant)
        st = stats_from_decoded(dec, len(enc.data))
        row["quant"][q] = {"bits": 8 * len(enc.data), "frames": st["frames"],
                           "bits_per_frame": st["bits_per_frame_mean"], "kbps": st["kbit_per_s"],
                           "max_error": chk.max_error["face" if is_face else "body"],
                           "max_error_steps": chk.max_error_in_steps["face" if is_face else "body"],
                           "reconstruction_ok": chk.ok, "problem": chk.problem,
                           "clamps": enc.report.get("clamps", 0)}
    frames = row["quant"][quants[0]]["frames"]
    row["frames"] = frames
    raw = path.read_bytes()
    cb = compressed_bits(raw)
    row["gzip_bits_per_frame"] = cb["gzip"] / frames
    row["xz_bits_per_frame"] = cb["xz"] / frames
    # naive vs default at quantiser 1
    default = encode_fba(anim, options(is_face, 1, record_symbols=True))
    naive = encode_fba(anim, options(is_face, 1, ranges="default", skip=False))
    row["default_bits"] = 8 * len(default.data)
    row["naive_bits"] = 8 * len(naive.data)
    row["naive_ratio"] = row["default_bits"] / row["naive_bits"]
    # ideal adaptive code length of the inter-plane symbols vs the bits spent on them
    inter_syms = [s for s in default.symbols if not s[3]]
    ideal = laplace_code_length(inter_syms)
    spent, inter_headers = inter_data_bits(decode_fba(default.data))
    row["inter_symbols"] = ideal["symbols"]
    row["inter_ideal_bits"] = ideal["bits"]
    row["inter_data_bits"] = spent
    row["inter_header_bits"] = inter_headers
    row["inter_vs_ideal"] = spent / ideal["bits"] - 1 if ideal["bits"] else 0.0
    # speed and memory at quantiser 1
    opt = options(is_face, 1)
    data = default.data
    t_enc = best_time(lambda: encode_fba(anim, opt), repeat)
    t_dec = best_time(lambda: decode_fba(data), repeat)
    row["encode_fps"] = frames / t_enc
    row["decode_fps"] = frames / t_dec
    row["peak_memory_encode"] = peak_memory(lambda: encode_fba(anim, opt))
    row["peak_memory_decode"] = peak_memory(lambda: decode_fba(data))
    return row


def table(rows: list[list[str]], head: list[str]) -> str:
    w = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
    fmt = lambda r: "  ".join(str(c).rjust(w[i]) if i else str(c).ljust(w[i])  # noqa: E731
                              for i, c in enumerate(r))
    return "\n".join([fmt(head), "  ".join("-" * x for x in w)] + [fmt(r) for r in rows])


def report(results: list[dict], quants) -> tuple[str, list[tuple[str, bool, str]]]:
    out = []
    head = ["file", "frames"] + [f"q{q} bits/fr" for q in quants] + ["gzip -9", "xz -9e"]
    rows = [[r["file"], r["frames"]]
            + [f"{r['quant'][q]['bits_per_frame']:.1f}" for q in quants]
            + [f"{r['gzip_bits_per_frame']:.1f}", f"{r['xz_bits_per_frame']:.1f}"]
            for r in results]
    out.append("Bits per frame by quantiser (fap_quant for .fap, bap_quant for .bap), and the "
               "source file under gzip / xz:")
    out.append(table(rows, head))
    out.append("")
    head = ["file"] + [f"q{q} kbit/s" for q in quants] + [f"q{q} max err" for q in quants]
    rows = [[r["file"]] + [f"{r['quant'][q]['kbps']:.3f}" for q in quants]
            + [str(r["quant"][q]["max_error"]) for q in quants] for r in results]
    out.append("Bit-rate and largest reconstruction error |decoded - source| (FAPU, 1e-5 rad):")
    out.append(table(rows, head))
    out.append("")
    head = ["file", "default bits", "naive bits", "default/naive", "inter data", "ideal",
            "vs ideal", "inter hdr", "enc fr/s", "dec fr/s", "peak MiB enc/dec"]
    rows = []
    for r in results:
        rows.append([r["file"], r["default_bits"], r["naive_bits"], f"{100 * r['naive_ratio']:.1f} %",
                     r["inter_data_bits"], f"{r['inter_ideal_bits']:.0f}",
                     f"{100 * r['inter_vs_ideal']:+.2f} %", r["inter_header_bits"],
                     f"{r['encode_fps']:.0f}", f"{r['decode_fps']:.0f}",
                     f"{r['peak_memory_encode'] / 2**20:.2f} / {r['peak_memory_decode'] / 2**20:.2f}"])
    out.append("At quantiser 1: default vs naive encoder, inter-plane data bits vs the ideal "
               "adaptive (Laplace) code length, speed, memory:")
    out.append(table(rows, head))
    out.append("")

    checks = []
    bad = [(r["file"], q) for r in results for q in quants if not r["quant"][q]["reconstruction_ok"]]
    checks.append(("every decoded value = quantiser reconstruction, within half a step",
                   not bad, "all files, all quantisers" if not bad else f"fails: {bad[:3]}"))
    for kind, limit in (("fap", TARGETS["fap_naive_ratio"]), ("bap", TARGETS["bap_naive_ratio"])):
        rs = [r for r in results if r["kind"] == kind]
        if not rs:
            continue
        d = sum(r["default_bits"] for r in rs)
        n = sum(r["naive_bits"] for r in rs)
        worst = max(rs, key=lambda r: r["naive_ratio"])
        checks.append((f"{kind.upper()} files: default <= {100 * limit:.0f} % of naive bits",
                       d / n <= limit, f"{100 * d / n:.1f} % over {len(rs)} files "
                                       f"(worst {worst['file']} {100 * worst['naive_ratio']:.1f} %)"))
    ideal = sum(r["inter_ideal_bits"] for r in results)
    spent = sum(r["inter_data_bits"] for r in results)
    worst = max((r for r in results if r["inter_symbols"]), key=lambda r: abs(r["inter_vs_ideal"]),
                default=None)
    tol = TARGETS["ideal_tolerance"]
    dev = spent / ideal - 1 if ideal else 0.0
    checks.append((f"inter-plane data bits within {100 * tol:.0f} % of the ideal code length",
                   abs(dev) <= tol, f"{100 * dev:+.2f} % over all files"
                                    + (f" (worst {worst['file']} {100 * worst['inter_vs_ideal']:+.2f} %)"
                                       if worst else "")))
    sp = next((r for r in results if r["file"] == SPEED_FILE), None)
    if sp is not None:
        checks.append((f"decode >= {TARGETS['decode_fps']:.0f} frames/s on {SPEED_FILE}",
                       sp["decode_fps"] >= TARGETS["decode_fps"], f"{sp['decode_fps']:.0f} frames/s"))
        checks.append((f"encode >= {TARGETS['encode_fps']:.0f} frames/s on {SPEED_FILE}",
                       sp["encode_fps"] >= TARGETS["encode_fps"], f"{sp['encode_fps']:.0f} frames/s"))
    out.append("Targets:")
    for name, ok, detail in checks:
        out.append(f"  {'PASS' if ok else 'FAIL'}  {name}: {detail}")
    return "\n".join(out), checks


def markdown(results: list[dict], quants) -> str:
    """The README's benchmark table."""
    qs = " / ".join(str(q) for q in quants)
    lines = [f"| file | frames | bits/frame at q {qs} | kbit/s at q {quants[0]} | "
             f"gzip -9 / xz -9e bits/frame | default / naive | inter data vs ideal |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        bpf = " / ".join(f"{r['quant'][q]['bits_per_frame']:.1f}" for q in quants)
        ideal = f"{100 * r['inter_vs_ideal']:+.2f} %" if r["inter_symbols"] else "–"
        lines.append(f"| {r['file']} | {r['frames']} | {bpf} | {r['quant'][quants[0]]['kbps']:.3f} "
                     f"| {r['gzip_bits_per_frame']:.1f} / {r['xz_bits_per_frame']:.1f} "
                     f"| {100 * r['naive_ratio']:.1f} % | {ideal} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="fast run: one timing run per file (speed figures are then pessimistic)")
    ap.add_argument("--repeat", type=int, default=None, help="timing runs per file (best of N)")
    ap.add_argument("--json", metavar="FILE", help="also write the measurements as JSON")
    ap.add_argument("--markdown", action="store_true",
                    help="also print the README's table (markdown)")
    ap.add_argument("--data", metavar="DIR", default=str(REALDATA),
                    help="directory holding fap/ and bap/ (default: ../shared/realdata)")
    args = ap.parse_args(argv)
    data = Path(args.data)
    files = sorted((data / "fap").glob("*.fap")) + sorted((data / "bap").glob("*.bap"))
    if not files:
        print(f"no .fap/.bap files under {data}", file=sys.stderr)
        return 1
    repeat = args.repeat or (1 if args.quick else 7)
    # warm-up (imports, caches) so that the first file's speed is not penalised
    encode_fba(load(files[0]))
    results = [bench_file(p, repeat, QUANTS) for p in files]
    text, checks = report(results, QUANTS)
    print(text)
    if args.markdown:
        print()
        print(markdown(results, QUANTS))
    if args.json:
        Path(args.json).write_text(json.dumps({"results": results, "targets": [
            {"target": n, "pass": ok, "detail": d} for n, ok, d in checks]}, indent=1) + "\n")
    return 0 if all(ok for _, ok, _ in checks) else 2


if __name__ == "__main__":
    sys.exit(main())
