#!/usr/bin/env python3
"""Run fbacodec on GPAC's own BIFS test suite (``../shared/vectors/gpac-suite``, issue 9).

For every scene ``X`` of the suite's ``manifest.json``:

* **decode**: the NHNT triple ``X.nhnt``/``X.media``/``X.info`` is decoded and compared
  semantically with the main stream of ``X_dec.bt`` (MP4Box's own decode), as for the FBA
  vectors: same nodes, fields (defaults allowed to be omitted), node IDs, routes and commands at
  the same times; floats within GPAC's printed precision (6 significant digits); the decode is
  first cut to what GPAC's dumper can print (``compare.gpac_dump_view``).  Scenes without
  ``X_dec.bt`` are not checkable.
* **encode**: ``X.bt`` is encoded and compared byte for byte with ``X.media`` (every AU, its
  CTS) and ``X.info`` (the BIFSConfig); first plainly, then, where the plain encoding differs,
  read with MP4Box's node numbering (``read_bt(mp4box=True)``) and encoded with
  ``gpac_compat``.  ``bifs-all`` and ``bifs_subs`` are not checkable (their bytes need media
  files that are not included).

Every scene ends in one of: exact / identical, differs (the first difference), refused (an
``FbaCodecError``: fbacodec says what it does not support), or crash (any other exception: a
bug).  The table groups the refusals by reason.

    python scripts/gpac_suite_report.py                # the table
    python scripts/gpac_suite_report.py --json         # per scene, machine-readable
    python scripts/gpac_suite_report.py -k background  # only scenes whose name contains it
    python scripts/gpac_suite_report.py -v             # also list every failing scene
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import sys
import traceback
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fbacodec.errors import FbaCodecError  # noqa: E402

SUITE = Path(os.environ.get("FBACODEC_SHARED", ROOT.parent / "shared")) / "vectors" / "gpac-suite"
NOT_ENCODABLE = {"bifs-all": "needs logo.jpg (BitWrapper buffer file)",
                 "bifs_subs": "needs its muxInfo media"}
REL_TOL = 1e-5      # GPAC's dumper prints floats with %g (6 significant digits)


def manifest(suite: Path = SUITE) -> list[dict]:
    return json.loads((suite / "manifest.json").read_text("utf-8"))["scenes"]


def _text(path: Path) -> str:
    data = path.read_bytes()
    if data.startswith(b"\xff\xfe"):
        return data.decode("utf-16")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def reason_of(exc: BaseException) -> str:
    """A refusal's reason without its particulars (positions, values): the table's key."""
    msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    msg = re.sub(r"^[^:]*\.(bt|nhnt|media)(:\d+)*:\s*", "", msg)      # file:line:col
    msg = re.sub(r"\bat bit \d+\b|\bbit \d+\b|@\d+", "", msg)
    msg = re.sub(r"'[^']*'|\"[^\"]*\"", "'…'", msg)
    msg = re.sub(r"\b\d+(\.\d+)?\b", "N", msg)
    return f"{type(exc).__name__}: {msg.strip()[:90]}"


def _run(fn):
    """(status, detail) of one check: fn returns (ok, detail)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ok, detail = fn()
        return ("ok" if ok else "differs"), detail
    except FbaCodecError as e:
        return "refused", reason_of(e)
    except RecursionError as e:
        return "crash", f"RecursionError: {e}"
    except Exception as e:                               # a bug: keep the traceback's end
        tb = traceback.extract_tb(e.__traceback__)[-1]
        return "crash", f"{type(e).__name__}: {e} ({Path(tb.filename).name}:{tb.lineno})"


def check_decode(name: str, suite: Path = SUITE):
    from fbacodec.bifs.codec import decode_stream
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.bt import read_bt
    from fbacodec.scene.compare import diff, gpac_dump_view

    def go():
        enc = read_nhnt(suite / name)
        # what GPAC's dumper can print of it (an XReplace of an SF field ends its AU's dump)
        got = gpac_dump_view(decode_stream(enc, gpac_compat=True))
        ref = read_bt(_text(suite / f"{name}_dec.bt"), source=f"{name}_dec.bt",
                      gpac_strings=True).stream
        d = diff(got, ref, rel_tol=REL_TOL, abs_tol=1e-30, defaults=True, config=False,
                 names=False)
        return d is None, d
    return _run(go)


def check_encode(name: str, suite: Path = SUITE):
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.bt import read_bt
    from fbacodec.scene.files import encode_scene, mp4box_config

    def first_difference(enc, ref) -> str | None:
        if enc.dsi != ref.dsi:
            return f"BIFSConfig {enc.dsi.hex()} != {ref.dsi.hex()}"
        if len(enc.samples) != len(ref.samples):
            return f"{len(enc.samples)} AUs != {len(ref.samples)}"
        for i, (a, b) in enumerate(zip(enc.samples, ref.samples)):
            if a.time != b.time:
                return f"AU {i}: CTS {a.time} != {b.time}"
            if a.data != b.data:
                k = next((j for j, (x, y) in enumerate(zip(a.data, b.data)) if x != y),
                         min(len(a.data), len(b.data)))
                return f"AU {i}: byte {k} differs ({len(a.data)} bytes vs {len(b.data)})"
        return None

    def go():
        ref = read_nhnt(suite / name)
        try:
            doc = read_bt(_text(suite / f"{name}.bt"), source=f"{name}.bt")
            d = first_difference(encode_scene(doc.stream, doc.config), ref)
        except FbaCodecError as e:         # e.g. MP4Box's Latin-1 strings: only its reading works
            d = str(e)
        if d is None:
            return True, "plain"
        try:
            # GPAC compatibility: MP4Box's node numbering of the source and its encoder quirks
            doc2 = read_bt(_text(suite / f"{name}.bt"), source=f"{name}.bt", mp4box=True)
            d2 = first_difference(encode_scene(doc2.stream, mp4box_config(doc2.stream, doc2.config),
                                               gpac_compat=True), ref)
        except FbaCodecError:
            d2 = d
        return d2 is None, ("gpac_compat" if d2 is None else d)
    return _run(go)


def check_scene(entry: dict, suite: Path = SUITE) -> dict:
    name = entry["name"]
    out = {"name": name}
    if (suite / f"{name}_dec.bt").is_file():
        out["decode"], out["decode_detail"] = check_decode(name, suite)
    else:
        out["decode"], out["decode_detail"] = "unchecked", "MP4Box cannot decode its output"
    if name in NOT_ENCODABLE:
        out["encode"], out["encode_detail"] = "unchecked", NOT_ENCODABLE[name]
    else:
        out["encode"], out["encode_detail"] = check_encode(name, suite)
    return out


def run_suite(suite: Path = SUITE, only: str | None = None, jobs: int = 1) -> list[dict]:
    entries = [e for e in manifest(suite) if not only or only in e["name"]]
    if jobs > 1:
        import multiprocessing
        with multiprocessing.Pool(jobs) as pool:
            return pool.map(check_scene, entries)
    return [check_scene(e, suite) for e in entries]


def summary(results: list[dict]) -> dict:
    s = {"scenes": len(results)}
    for side in ("decode", "encode"):
        c = collections.Counter(r[side] for r in results)
        checkable = len(results) - c["unchecked"]
        s[side] = {"checkable": checkable, "ok": c["ok"], "differs": c["differs"],
                   "refused": c["refused"], "crash": c["crash"],
                   "percent": round(100.0 * c["ok"] / checkable, 1) if checkable else 0.0,
                   "refused_by_reason": dict(collections.Counter(
                       r[f"{side}_detail"] for r in results if r[side] == "refused")
                       .most_common()),
                   "crashes": [f"{r['name']}: {r[f'{side}_detail']}" for r in results
                               if r[side] == "crash"]}
    s["encode"]["gpac_compat"] = sum(1 for r in results if r["encode"] == "ok"
                                     and r["encode_detail"] == "gpac_compat")
    return s


def table(results: list[dict], verbose: bool = False) -> str:
    s = summary(results)
    lines = [f"GPAC BIFS suite: {s['scenes']} scenes", "",
             f"{'':10} {'checkable':>9} {'ok':>5} {'%':>6} {'differs':>8} {'refused':>8} "
             f"{'crash':>6}"]
    for side, label in (("decode", "decoded"), ("encode", "encoded")):
        d = s[side]
        lines.append(f"{label:10} {d['checkable']:>9} {d['ok']:>5} {d['percent']:>6} "
                     f"{d['differs']:>8} {d['refused']:>8} {d['crash']:>6}")
    lines.append(f"(encoded identically with gpac_compat only: {s['encode']['gpac_compat']})")
    for side in ("decode", "encode"):
        d = s[side]
        if d["refused_by_reason"]:
            lines += ["", f"{side} refused, by reason:"]
            lines += [f"  {n:4}  {why}" for why, n in d["refused_by_reason"].items()]
        if d["crashes"]:
            lines += ["", f"{side} CRASHES (bugs):"] + [f"  {c}" for c in d["crashes"]]
        if verbose:
            bad = [r for r in results if r[side] in ("differs", "refused", "crash")]
            if bad:
                lines += ["", f"{side} failures:"]
                lines += [f"  {r['name']}: {r[side]}: {r[f'{side}_detail']}" for r in bad]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", type=Path, default=SUITE, help="the gpac-suite folder")
    ap.add_argument("-k", dest="only", help="only scenes whose name contains this")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--json", action="store_true", help="per-scene results and summary as JSON")
    ap.add_argument("-v", "--verbose", action="store_true", help="list every failing scene")
    a = ap.parse_args(argv)
    if not (a.suite / "manifest.json").is_file():
        print(f"gpac_suite_report: no suite at {a.suite}", file=sys.stderr)
        return 1
    sys.setrecursionlimit(10000)
    results = run_suite(a.suite, a.only, a.jobs)
    if a.json:
        print(json.dumps({"summary": summary(results), "scenes": results}, indent=1))
    else:
        print(table(results, a.verbose))
    return 0


if __name__ == "__main__":
    sys.exit(main())
