"""What the CLI benchmarks share: one command measured inside a child process after its
fixed-cost twin (the same command on a tiny input) has run there, so that interpreter start-up,
imports and first-use set-up are excluded by construction, not by subtracting two noisy runs.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

#: the child of one CLI measurement: runs the command on the tiny input first (the fixed cost:
#: interpreter, imports, first-use set-up), then the command on the real input, and prints the
#: CPU seconds and the peak RSS growth of the second run alone
CHILD = r"""
import json, sys, time
t0 = time.process_time()
from fbacodec.cli import main

def run(args):
    try:
        main(args)
    except SystemExit as e:
        if e.code:
            raise

def peak_mb():
    # VmHWM: this process's own peak RSS (ru_maxrss would start from the parent's at fork)
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024

tiny, args = json.loads(sys.argv[1])
if tiny:
    run(tiny)
t1 = time.process_time()
m1 = peak_mb()
if args:
    run(args)
t2 = time.process_time()
m2 = peak_mb()
print(json.dumps({"fixed_s": t1 - t0, "run_s": t2 - t1, "base_mb": m1,
                  "peak_mb": m2 - m1}), file=sys.stderr)
"""


def run_child(tiny: list[str], args: list[str], env: dict | None = None) -> dict:
    """One child: ``tiny`` (the fixed cost), then ``args``; their CPU seconds and the peak RSS
    growth of ``args`` over the baseline the fixed part reached, and the whole child's CPU
    seconds from ``os.wait4`` (what an ``fbacodec`` command costs from start to exit)."""
    cmd = [sys.executable, "-c", CHILD, json.dumps([tiny, args])]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read()
    _, status, ru = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status):
        raise RuntimeError(f"{' '.join(args)}: {err.decode()[-800:]}")
    out = json.loads(err.decode().strip().splitlines()[-1])
    out["process_s"] = ru.ru_utime + ru.ru_stime
    return out


def best_child(tiny: list[str], args: list[str], repeat: int, env: dict | None = None) -> dict:
    """Each figure of :func:`run_child`, best of ``repeat`` children."""
    runs = [run_child(tiny, args, env) for _ in range(repeat)]
    return {k: min(r[k] for r in runs) for k in runs[0]}
