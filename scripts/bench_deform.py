"""Deformation speed: frames per second, all frames of a stream batched in one evaluation.

    python scripts/bench_deform.py [--frames 2000] [--repeat 3]

Models: the default face, the default body (fbacodec.models.default_model; the synthetic ones
when the build has no default models) and a 10,000-vertex synthetic face with tables for every
low-level FAP.  Streams: the built-in demo animation stretched to --frames frames (face and
body tracks), and for the 10,000-vertex face every FAP 3-68 driven at once (random values).
Two figures per model, best of --repeat wall-clock runs (the machine is shared: CPU time is
printed too):

* ``deform``: the deformation proper, what a glTF viewer gets from the .glb: every deformed
  mesh in its own frame (FaceDefMesh, BodyDefTable) and every Transform's matrix per frame
  (FaceDefTransform, BAP joints): Deformer.evaluate + Frames.local_points;
* ``+world``: also every vertex in world coordinates (Frames.world_points for every mesh), which
  a renderer (or the GPU) does; it writes T x N x 3 doubles.

Model loading is not timed.
"""

from __future__ import annotations

import os

# the target products are many small blocks (one per group of vertices moved by the same
# tables): one BLAS thread is faster than two fighting over them (about 3x on 2 cores)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from fbacodec.animation import Animation, FapTrack
from fbacodec.demo import demo_animation
from fbacodec.models import synthetic_body, synthetic_face
from fbacodec.models.deform import Deformer


def _models():
    from fbacodec import models
    if getattr(models, "default_model", None) is not None:
        yield "default face", models.default_model("default-face")[0], "face"
        yield "default body", models.default_model("default-body")[0], "body"
    else:
        yield "synthetic face (no default)", synthetic_face(3000), "face"
        yield "synthetic body (no default)", synthetic_body(), "body"
    yield "synthetic face 10,000 vertices, all FAPs", synthetic_face(10000), "all-faps"


def _stream(kind: str, frames: int) -> Animation:
    demo = demo_animation(seconds=frames / 25.0, fps=25)
    if kind == "face":
        return Animation(face=demo.face)
    if kind == "body":
        return Animation(body=demo.body)
    rng = np.random.default_rng(0)
    tr = FapTrack.empty(frames)
    tr.mask[:, 2:] = True
    tr.values[:, 2:] = rng.integers(-300, 300, (frames, 66))
    return Animation(face=tr)


def _run(deformer: Deformer, anim: Animation, world: bool = True) -> None:
    f = deformer.evaluate(anim)
    for inst in deformer.instances:
        f.local_points(inst.coordinate)
    if world:
        for i in range(len(deformer.instances)):
            f.world_points(i)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rows = []
    for name, model, kind in _models():
        d = Deformer(model)
        anim = _stream(kind, args.frames)
        _run(d, _stream(kind, 10))                           # warm up (dense targets built)
        deform = min((_timed(d, anim, False) for _ in range(args.repeat)), key=lambda x: x[0])
        world = min((_timed(d, anim, True) for _ in range(args.repeat)), key=lambda x: x[0])
        verts = sum(len(d.coords[id(i.coordinate)].neutral) for i in d.instances)
        targets = sum(len(c.indices) for c in d.coords.values())
        rows.append((name, verts, targets, len(d.joints), args.frames, deform, world))
    print(f"{'model':42s} {'vertices':>8s} {'targets':>7s} {'joints':>6s} {'frames':>6s} "
          f"{'deform f/s':>10s} {'(cpu f/s)':>9s} {'+world f/s':>10s} {'(cpu f/s)':>9s}")
    for name, verts, targets, joints, frames, (dw, dc), (ww, wc) in rows:
        print(f"{name:42s} {verts:8d} {targets:7d} {joints:6d} {frames:6d} "
              f"{frames / dw:10.0f} {frames / dc:9.0f} {frames / ww:10.0f} {frames / wc:9.0f}")


def _timed(d: Deformer, anim: Animation, world: bool) -> tuple[float, float]:
    t, c = time.perf_counter(), time.process_time()
    _run(d, anim, world)
    return time.perf_counter() - t, time.process_time() - c


if __name__ == "__main__":
    main()
