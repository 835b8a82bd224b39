"""Mutation tests: at least 10,000 mutated inputs per decoder and reader, in bounded time.

Every entry point of the fuzzing harness (tests/fuzz/harness.py) gets mutants of its smallest
seeds, from ``testvectors/`` and (when present) ``../shared/vectors`` and ``../shared/realdata``:
truncation at every byte of a short input, bit flips, inserted and deleted bytes and runs,
overwritten regions, start codes and huge counts (``harness.mutations``, fixed seeds).  Each input
must end in a result or a typed FbaCodecError (with its bit position for a bitstream) within
``harness.CASE_SECONDS``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from harness import ENTRY_POINTS, check, mutations  # noqa: E402

MUTANTS = 10_000
SEEDS_PER_ENTRY = 4                  # the smallest seeds: short inputs keep the run bounded
MAX_SEED_BYTES = 320                 # binary seeds are cut (a prefix is a valid truncated stream)
MAX_LINES_BYTES = 2500               # .fap / .bap seeds: their first lines


def _small_seeds(name: str) -> list[bytes]:
    ep = ENTRY_POINTS[name]
    repo = sorted((p.read_bytes() for p in ep.seeds()), key=len)
    shared = sorted((p.read_bytes() for p in ep.shared()), key=len)
    pick = repo[:SEEDS_PER_ENTRY] + shared[:SEEDS_PER_ENTRY]
    if not ep.text:                  # JSON and BT are kept whole: cut, they are syntax errors
        pick = [d[:MAX_SEED_BYTES] for d in pick]
    elif name in ("fap", "bap"):     # line-based: a prefix of whole lines is still a file
        pick = [d[:d.rfind(b"\n", 0, MAX_LINES_BYTES) + 1] or d[:MAX_LINES_BYTES] for d in pick]
    return [d for d in pick if d]


@pytest.mark.parametrize("name", list(ENTRY_POINTS))
def test_mutated_inputs_fail_cleanly(name):
    seeds = _small_seeds(name)
    assert seeds, f"no seed for {name}"
    per_seed = -(-MUTANTS // len(seeds))
    tried = errors = 0
    t0 = time.perf_counter()
    for k, seed in enumerate(seeds):
        for data in mutations(seed, per_seed, seed=k):
            if check(name, data) is not None:
                errors += 1
            tried += 1
    elapsed = time.perf_counter() - t0
    print(f"\n{name}: {tried} mutants of {len(seeds)} seeds, {errors} typed errors, "
          f"{tried - errors} decoded, {elapsed:.1f} s")
    assert tried >= MUTANTS
    assert errors > 0, "no mutant was refused"
