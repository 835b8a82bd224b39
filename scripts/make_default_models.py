"""Generate the default models shipped with fbacodec (deterministic) and a preview picture.

    python scripts/make_default_models.py            # writes fbacodec/models/data/*.bifs
    python scripts/make_default_models.py --png docs/default-face.png [--model M --view body]
    python scripts/make_default_models.py --check    # the shipped files are what the builders make

The preview is a small numpy z-buffer rasteriser (Lambert shading, per-vertex colours) of the
neutral scene: enough to see that the model looks like a face.  It is not the renderer of
``fbacodec animate``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import json  # noqa: E402

from fbacodec.models.defaults import MODEL_NAMES, build_model, default_face_points, model_bytes  # noqa: E402
from fbacodec.scene.model import Node  # noqa: E402

DATA = ROOT / "fbacodec" / "models" / "data"


def _rotation_matrix(r) -> np.ndarray:
    x, y, z, a = r
    n = math.sqrt(x * x + y * y + z * z) or 1.0
    x, y, z = x / n, y / n, z / n
    c, s, t = math.cos(a), math.sin(a), 1 - math.cos(a)
    return np.array([[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, t * z * z + c]])


def flatten(node: Node, m=None, out=None):
    """(triangles (n,3,3) world, colours (n,3,3)) of every Shape under ``node`` (neutral)."""
    out = [] if out is None else out
    m = np.eye(4) if m is None else m
    if node is None:
        return out
    f = node.fields
    if node.type == "Transform":
        t = np.eye(4)
        c = np.array(f.get("center", (0, 0, 0)))
        tr = np.array(f.get("translation", (0, 0, 0)))
        r = np.eye(4)
        r[:3, :3] = _rotation_matrix(f.get("rotation", (0, 0, 1, 0)))
        a = np.eye(4)
        a[:3, 3] = tr + c
        b = np.eye(4)
        b[:3, 3] = -c
        t = a @ r @ b
        m = m @ t
    if node.type == "Shape":
        geo = f.get("geometry")
        mat = (f.get("appearance") or Node("Appearance")).fields.get("material")
        base = np.array(mat.fields.get("diffuseColor", (0.8, 0.8, 0.8))) if mat else np.full(3, 0.8)
        if geo is not None and geo.type == "IndexedFaceSet":
            pts = np.array(geo.fields["coord"].fields["point"], dtype=float)
            pts = pts @ m[:3, :3].T + m[:3, 3]
            idx = np.array(geo.fields["coordIndex"]).reshape(-1, 4)[:, :3]
            col_node = geo.fields.get("color")
            if col_node is None:
                cols = np.tile(base, (len(idx), 3, 1))
            else:
                cc = np.array(col_node.fields["color"])
                if geo.fields.get("colorPerVertex", True):
                    cols = cc[idx]
                else:
                    ci = geo.fields.get("colorIndex") or list(range(len(idx)))
                    cols = np.repeat(cc[np.array(ci)][:, None, :], 3, axis=1)
            out.append((pts[idx], cols, pts, idx))
        return out
    for v in f.values():
        for x in (v if isinstance(v, list) else [v]):
            if isinstance(x, Node) and x.type not in ("FaceDefTables", "BodyDefTable",
                                                      "Coordinate", "FAP", "BAP"):
                flatten(x, m, out)
    return out


def render(parts, size=(640, 640), yaw=0.0, pitch=0.0, fit=None) -> np.ndarray:
    """A z-buffer raster (float RGB image) of the flattened parts seen from +z after turning the
    model by ``yaw`` (about y) and ``pitch`` (about x)."""
    W, H = size
    rot = _rotation_matrix((1, 0, 0, pitch)) @ _rotation_matrix((0, 1, 0, yaw))
    allp = np.concatenate([p[2] for p in parts]) @ rot.T
    lo, hi = allp.min(0), allp.max(0)
    if fit is not None:
        lo, hi = np.array(fit[0]), np.array(fit[1])
    scale = 0.92 * min(W / (hi[0] - lo[0]), H / (hi[1] - lo[1]))
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    img = np.ones((H, W, 3)) * np.array([0.93, 0.94, 0.96])
    zbuf = np.full((H, W), -np.inf)
    light = np.array([0.35, 0.45, 1.0])
    light /= np.linalg.norm(light)
    for _, cols, pts, idx in parts:
        p = pts @ rot.T
        # smooth vertex normals
        fn = np.cross(p[idx[:, 1]] - p[idx[:, 0]], p[idx[:, 2]] - p[idx[:, 0]])
        vn = np.zeros_like(p)
        for k in range(3):
            np.add.at(vn, idx[:, k], fn)
        vn /= np.linalg.norm(vn, axis=1, keepdims=True).clip(1e-12)
        sx = (p[:, 0] - cx) * scale + W / 2
        sy = H / 2 - (p[:, 1] - cy) * scale
        for t, tri in enumerate(idx):
            xs, ys = sx[tri], sy[tri]
            x0, x1 = max(int(xs.min()), 0), min(int(xs.max()) + 1, W - 1)
            y0, y1 = max(int(ys.min()), 0), min(int(ys.max()) + 1, H - 1)
            if x0 > x1 or y0 > y1:
                continue
            gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
            d = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
            if abs(d) < 1e-12:
                continue
            l0 = ((ys[1] - ys[2]) * (gx - xs[2]) + (xs[2] - xs[1]) * (gy - ys[2])) / d
            l1 = ((ys[2] - ys[0]) * (gx - xs[2]) + (xs[0] - xs[2]) * (gy - ys[2])) / d
            l2 = 1 - l0 - l1
            inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
            if not inside.any():
                continue
            z = l0 * p[tri[0], 2] + l1 * p[tri[1], 2] + l2 * p[tri[2], 2]
            sub = zbuf[y0:y1 + 1, x0:x1 + 1]
            win = inside & (z > sub)
            if not win.any():
                continue
            n = (l0[..., None] * vn[tri[0]] + l1[..., None] * vn[tri[1]]
                 + l2[..., None] * vn[tri[2]])
            n /= np.linalg.norm(n, axis=-1, keepdims=True).clip(1e-12)
            c = l0[..., None] * cols[t, 0] + l1[..., None] * cols[t, 1] + l2[..., None] * cols[t, 2]
            shade = 0.28 + 0.72 * np.abs(n @ light)
            spec = np.clip(n @ (light + [0, 0, 1]) / np.linalg.norm(light + [0, 0, 1]), 0, 1) ** 30
            val = np.clip(c * shade[..., None] + 0.12 * spec[..., None], 0, 1)
            sub[win] = z[win]
            img[y0:y1 + 1, x0:x1 + 1][win] = val[win]
    return img


def preview(name: str, path: Path, view: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    stream = build_model(name)
    root = stream.access_units[0].commands[0].root
    parts = flatten(root)
    if view == "body":
        img = render(parts, (480, 800), 0.35, 0.05)
        plt.imsave(path, img)
        return
    a = render(parts, (520, 600), 0.0, 0.0)
    b = render(parts, (520, 600), 0.6, 0.1)
    plt.imsave(path, np.concatenate([a, b], axis=1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=Path, help="write a preview picture instead")
    ap.add_argument("--model", default="default-face", choices=MODEL_NAMES)
    ap.add_argument("--view", default="front", choices=["front", "body"])
    ap.add_argument("--check", action="store_true", help="compare with the shipped files")
    args = ap.parse_args(argv)
    if args.png:
        preview(args.model, args.png, args.view)
        print(f"wrote {args.png}")
        return 0
    bad = 0
    files = [(f"{n}.bifs", lambda n=n: model_bytes(build_model(n))) for n in MODEL_NAMES]
    files.append(("default-face-points.json",
                  lambda: (json.dumps(default_face_points(), indent=1) + "\n").encode()))
    for fname, make in files:
        data = make()
        target = DATA / fname
        if args.check:
            same = target.is_file() and target.read_bytes() == data
            print(f"{target.relative_to(ROOT)}: {'up to date' if same else 'DIFFERS'}")
            bad += not same
        else:
            target.write_bytes(data)
            print(f"wrote {target.relative_to(ROOT)} ({len(data)} bytes)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
