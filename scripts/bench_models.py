"""Benchmark the model layer: building the default models, loading the shipped ones, and
importing a glTF face with the 52 ARKit morph targets.

    python scripts/bench_models.py [--vertices 10000]

Prints one table (seconds, best of 3; sizes in bytes).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "models"))

from fbacodec.models.defaults import _shipped, build_model, model_bytes  # noqa: E402
from fbacodec.scene.files import parse_scene  # noqa: E402


def best(f, n=3):
    t = []
    for _ in range(n):
        t0 = time.perf_counter()
        out = f()
        t.append(time.perf_counter() - t0)
    return min(t), out


def arkit_glb(path: Path, n_side: int):
    import json
    from importlib import resources
    from test_import import write_gltf
    names = list(json.loads(resources.files("fbacodec.models").joinpath(
        "data/arkit52.json").read_text())["targets"])
    xs = np.linspace(-0.08, 0.08, n_side)
    X, Y = np.meshgrid(xs, xs * 1.3)
    pos = np.stack([X.ravel(), Y.ravel(), 0.1 - 5 * (X.ravel() ** 2 + Y.ravel() ** 2)], 1)
    tris = []
    for i in range(n_side - 1):
        for j in range(n_side - 1):
            a = i * n_side + j
            tris += [(a, a + 1, a + n_side + 1), (a, a + n_side + 1, a + n_side)]
    rng = np.random.default_rng(0)
    targets = {}
    for name in names:
        c = rng.uniform(-0.06, 0.06, 2)
        w = np.exp(-((pos[:, :2] - c) ** 2).sum(1) / 0.0004)
        targets[name] = np.outer(w, rng.normal(0, 0.003, 3)) * (w > 1e-3)[:, None]
    write_gltf(path, pos, np.array(tris), targets)
    fps = {"2.2": [0, -0.05, 0.09], "3.1": [0.03, 0.036, 0.09], "3.3": [0.03, 0.025, 0.09],
           "3.5": [0.031, 0.03, 0.095], "3.6": [-0.031, 0.03, 0.095], "8.3": [0.025, -0.05, 0.09],
           "8.4": [-0.025, -0.05, 0.09], "9.15": [0, -0.03, 0.1]}
    fp = path.with_suffix(".fp.json")
    fp.write_text(json.dumps({"points": fps}))
    return fp, len(pos)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", type=int, default=10000)
    args = ap.parse_args(argv)
    rows = []
    for name in ("default-face", "default-body", "default"):
        tb, stream = best(lambda n=name: build_model(n))
        te, data = best(lambda s=stream: model_bytes(s), 1)
        td, _ = best(lambda n=name: parse_scene(_shipped(n), "bifs"), 1)
        rows.append((name, tb, te, td, len(data)))
    print(f"{'model':<22}{'build s':>9}{'encode s':>10}{'decode s':>10}{'bytes':>10}")
    for r in rows:
        print(f"{r[0]:<22}{r[1]:>9.2f}{r[2]:>10.2f}{r[3]:>10.2f}{r[4]:>10}")
    from fbacodec.models.exchange import build_mesh_model
    import warnings
    with tempfile.TemporaryDirectory() as d:
        glb = Path(d) / "arkit.glb"
        fp, n = arkit_glb(glb, int(round(args.vertices ** 0.5)))
        data = glb.read_bytes()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ti, (stream, cfg, report) = best(lambda: build_mesh_model(
                data, "gltf", str(glb), str(glb), feature_points=str(fp), mapping="arkit"), 1)
            te, out = best(lambda: model_bytes(stream), 1)
        print(f"{'import glb ' + str(n) + ' v':<22}{ti:>9.2f}{te:>10.2f}{'':>10}{len(out):>10}"
              f"   ({len(report['targets'])} of 52 targets kept, "
              f"{report['position_bits']} position bits)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
