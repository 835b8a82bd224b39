"""Benchmark of the SAC arithmetic coder: symbols/s for encode and decode (adaptive models).

Symbols follow a discretised Laplace distribution around the centre of the alphabet (what FAP/BAP
differences look like: alphabet 120 t + 1, values near 0), coded in segments of 48 symbols with
one model per position, like the FAPs of P planes.

    python scripts/bench_sac.py [--symbols N]
"""

from __future__ import annotations

import argparse
import random
import time

from fbacodec.bits import BitReader, BitWriter
from fbacodec.entropy.sac import Model, SacDecoder, SacEncoder


def make_symbols(n: int, count: int, spread: float, rng: random.Random) -> list[int]:
    c = (n - 1) // 2
    out = []
    for _ in range(count):
        v = c + int(round(rng.expovariate(1.0 / spread))) * rng.choice((-1, 1))
        out.append(min(max(v, 0), n - 1))
    return out


def bench(n: int, count: int, per_segment: int = 48, spread: float = 3.0) -> tuple[float, float, int]:
    rng = random.Random(n)
    syms = make_symbols(n, count, spread, rng)
    frames = [syms[i:i + per_segment] for i in range(0, len(syms), per_segment)]

    t0 = time.perf_counter()
    w = BitWriter()
    enc = SacEncoder(w)
    models = [Model(n) for _ in range(per_segment)]
    for fr in frames:
        enc.start()
        for m, s in zip(models, fr):
            enc.encode(s, m)
        enc.flush()
    t1 = time.perf_counter()

    r = BitReader(w.getvalue())
    dec = SacDecoder(r)
    models = [Model(n) for _ in range(per_segment)]
    out = []
    for fr in frames:
        dec.start()
        for m, _ in zip(models, fr):
            out.append(dec.decode(m))
        dec.end_segment()
    t2 = time.perf_counter()
    assert out == syms, "round trip failed"
    return count / (t1 - t0), count / (t2 - t1), len(w)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--symbols", type=int, default=240_000)
    args = ap.parse_args()
    print(f"{'alphabet':>8} {'encode sym/s':>14} {'decode sym/s':>14} {'bits/sym':>9}")
    for n in (61, 721, 3721):
        e, d, bits = bench(n, args.symbols)
        print(f"{n:>8} {e:>14,.0f} {d:>14,.0f} {bits / args.symbols:>9.2f}")


if __name__ == "__main__":
    main()
