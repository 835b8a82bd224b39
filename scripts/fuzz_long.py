#!/usr/bin/env python3
"""Long coverage-guided fuzzing of every entry point of ``tests/fuzz/harness.py`` (atheris).

Runs each harness in its own process for ``--seconds`` (libFuzzer ``-max_total_time``), seeded
with this repository's test vectors, ``tests/fuzz/corpus/NAME/`` and (unless ``--no-shared``) the
files of ``../shared/``, and prints per harness: executions, time, coverage reached (libFuzzer's
``cov`` = instrumented Python edges, ``ft`` = features), the slowest input and the peak memory
of the process (RSS, the interpreter included), and the crashes found (libFuzzer writes each to
``--artifacts``; a crash is a regression test to write, see tests/fuzz/test_hostile_inputs.py).

    python scripts/fuzz_long.py                       # every harness, 120 s each
    python scripts/fuzz_long.py bt scene_json --seconds 600
    python scripts/fuzz_long.py --json > fuzz.json
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HARNESS = ROOT / "tests" / "fuzz" / "harness.py"
sys.path.insert(0, str(HARNESS.parent))

from harness import ENTRY_POINTS  # noqa: E402

_STATUS = re.compile(r"#(\d+)\s+\w+\s+cov: (\d+) ft: (\d+).*?rss: (\d+)Mb")
_DONE = re.compile(r"Done (\d+) runs in (\d+) second")


def run_one(name: str, seconds: float, seed: int, artifacts: Path, shared: bool) -> dict:
    artifacts.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        stats_file = Path(tmp) / "stats.json"
        env = dict(os.environ, FBACODEC_FUZZ_STATS=str(stats_file),
                   FBACODEC_FUZZ_SHARED="1" if shared else "0")
        cmd = [sys.executable, str(HARNESS), name, f"-max_total_time={int(seconds)}",
               f"-seed={seed}", f"-artifact_prefix={artifacts}/{name}-", "-print_final_stats=1",
               "-rss_limit_mb=2048", "-timeout=10"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        log = proc.stderr
        stats = json.loads(stats_file.read_text()) if stats_file.is_file() else {}
    status = _STATUS.findall(log)
    done = _DONE.search(log)
    crashes = sorted(str(p) for p in artifacts.glob(f"{name}-*"))
    last = status[-1] if status else ("0", "0", "0", "0")
    return {
        "harness": name,
        "execs": int(done.group(1)) if done else int(last[0]),
        "seconds": int(done.group(2)) if done else round(wall),
        "cov": int(last[1]), "ft": int(last[2]),
        "slowest_s": round(stats.get("slowest_s", 0.0), 3),
        "slowest_len": stats.get("slowest_len", 0),
        "peak_rss_mb": max(int(last[3]), int(stats.get("peak_rss_mb", 0))),
        "exit": proc.returncode, "crashes": crashes,
        "error": "" if proc.returncode == 0 else _tail(log),
    }


def _tail(log: str) -> str:
    lines = [ln for ln in log.splitlines() if "Unclean" in ln or "Error" in ln
             or "Traceback" in ln]
    return (lines[-1] if lines else log.strip().splitlines()[-1] if log.strip() else "")[:300]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("harnesses", nargs="*", help=f"default: all ({', '.join(ENTRY_POINTS)})")
    ap.add_argument("--seconds", type=float, default=120, help="per harness (default 120)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--artifacts", type=Path, default=Path(tempfile.gettempdir()) /
                    "fbacodec-fuzz-artifacts", help="where crashing inputs are written")
    ap.add_argument("--no-shared", action="store_true", help="seed from testvectors/ only")
    ap.add_argument("--json", action="store_true", help="machine-readable output")
    args = ap.parse_args()
    names = args.harnesses or list(ENTRY_POINTS)
    rows = []
    for name in names:
        if name not in ENTRY_POINTS:
            ap.error(f"unknown harness {name!r}")
        rows.append(run_one(name, args.seconds, args.seed, args.artifacts, not args.no_shared))
        if not args.json:
            r = rows[-1]
            print(f"{r['harness']:12s} {r['execs']:9d} {r['seconds']:6d} {r['cov']:6d} {r['ft']:7d}"
                  f" {r['slowest_s']:9.3f} {r['slowest_len']:8d} {r['peak_rss_mb']:8d} "
                  f"{len(r['crashes']):7d}  {r['error']}", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    print("harness          execs   time    cov      ft  slowest/s  its len  RSS/MB  crashes",
          file=sys.stderr if "--json" in sys.argv else sys.stdout, flush=True)
    main()
