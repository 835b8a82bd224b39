"""Headless rendering of deformed models: a small numpy z-buffer triangle rasterizer.

Why this renderer: it installs with numpy alone (no display, no GPU, no OpenGL context, nothing
beyond pip), it is exact and deterministic (the same frames give the same pixels on every
machine), and vectorised over triangles it draws a few-thousand-triangle face in tens of
milliseconds.  matplotlib's 3D axes sort whole polygons instead of testing depth per pixel, which
draws the inside of the mouth over the lips; a real z-buffer does not.

* orthographic camera looking along -Z (the model's front, models.md §0), turned by ``yaw`` and
  ``pitch`` degrees, framing the union of every frame's vertices;
* Gouraud-shaded Lambert lighting (a key light from the upper left front, a fill light, ambient)
  on smooth vertex normals turned towards the viewer (so inconsistent windings still light);
* 2x supersampling, box-filtered (smooth edges);
* :func:`render_frames` -> RGB uint8 images; :func:`contact_sheet` tiles some of them with frame
  labels; :func:`png_bytes` encodes one (Pillow, which matplotlib already requires).
"""

from __future__ import annotations

import io
import math
from typing import Callable, Iterable

import numpy as np

__all__ = ["Camera", "render_frames", "render_mesh", "contact_sheet", "png_bytes",
           "pick_frames"]

_BACKGROUND_TOP = np.array([0.93, 0.94, 0.96])
_BACKGROUND_BOTTOM = np.array([0.78, 0.80, 0.84])
_KEY = np.array([-0.45, 0.55, 0.70])
_FILL = np.array([0.6, 0.1, 0.8])


class Camera:
    """Orthographic view: world -> pixel coordinates for images of ``width`` x ``height``."""

    def __init__(self, points: np.ndarray, width: int, height: int, *, yaw: float = 0.0,
                 pitch: float = 0.0, margin: float = 0.06):
        self.width, self.height = int(width), int(height)
        cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        cp, sp = math.cos(math.radians(pitch)), math.sin(math.radians(pitch))
        ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
        self.rotation = rx @ ry
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ self.rotation.T
        lo, hi = p.min(axis=0), p.max(axis=0)
        span = np.maximum(hi - lo, 1e-12)
        self.scale = (1.0 - 2 * margin) * min(self.width / span[0], self.height / span[1])
        self.centre = (lo + hi) / 2.0

    def project(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> (..., 3): pixel x, pixel y (down), depth (larger = nearer)."""
        p = (np.asarray(points) @ self.rotation.T) - self.centre
        out = np.empty(p.shape)
        out[..., 0] = self.width / 2.0 + p[..., 0] * self.scale
        out[..., 1] = self.height / 2.0 - p[..., 1] * self.scale
        out[..., 2] = p[..., 2]
        return out


def _vertex_normals(points: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    fn = np.cross(b - a, c - a)                   # area-weighted face normals
    n = np.zeros_like(points)
    for k in range(3):
        idx = tris[:, k]
        for j in range(3):
            n[:, j] += np.bincount(idx, fn[:, j], minlength=len(points))
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def _shade(normals_view: np.ndarray, albedo: np.ndarray) -> np.ndarray:
    n = normals_view * np.where(normals_view[:, 2:3] < 0, -1.0, 1.0)   # face the viewer
    key = _KEY / np.linalg.norm(_KEY)
    fill = _FILL / np.linalg.norm(_FILL)
    lam = 0.72 * np.clip(n @ key, 0, None) + 0.22 * np.clip(n @ fill, 0, None) + 0.18
    # a little rim light from behind-above keeps silhouettes readable
    spec = 0.10 * np.clip(n @ (key + np.array([0, 0, 1.0])) / np.linalg.norm(key + [0, 0, 1]),
                          0, None) ** 24
    return np.clip(albedo * lam[:, None] + spec[:, None], 0.0, 1.0)


def render_mesh(screen: np.ndarray, tris: np.ndarray, colours: np.ndarray, width: int,
                height: int, background: np.ndarray | None = None,
                max_candidates: int = 2_000_000) -> np.ndarray:
    """Rasterise triangles: ``screen`` (V, 3) pixel x, y, depth; ``colours`` (V, 3) per-vertex
    colours (interpolated).  Returns a (height, width, 3) float image."""
    if background is None:
        t = np.linspace(0.0, 1.0, height)[:, None, None]
        image = (_BACKGROUND_TOP * (1 - t) + _BACKGROUND_BOTTOM * t) * np.ones((1, width, 1))
    else:
        image = np.broadcast_to(background, (height, width, 3)).copy()
    if len(tris) == 0:
        return image
    v = screen[tris]                                          # (n, 3, 3)
    x0 = np.floor(v[:, :, 0].min(axis=1)).astype(np.int64)
    x1 = np.ceil(v[:, :, 0].max(axis=1)).astype(np.int64)
    y0 = np.floor(v[:, :, 1].min(axis=1)).astype(np.int64)
    y1 = np.ceil(v[:, :, 1].max(axis=1)).astype(np.int64)
    keep = (x1 >= 0) & (y1 >= 0) & (x0 < width) & (y0 < height)
    area = (v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1]) - \
        (v[:, 2, 0] - v[:, 0, 0]) * (v[:, 1, 1] - v[:, 0, 1])
    keep &= np.abs(area) > 1e-12
    idx = np.nonzero(keep)[0]
    bw, bh = (x1 - x0 + 1)[idx], (y1 - y0 + 1)[idx]
    # classes of triangles by box size (powers of two): one candidate grid per class
    def size_class(n):
        # 1, 2, 3, 4, then 25 % steps: a grid wastes less than a third of its candidates
        return np.where(n <= 4, n, np.ceil(4 * 1.25 ** np.ceil(np.log(np.maximum(n, 4) / 4)
                                                                / np.log(1.25))))
    cw = size_class(bw).astype(np.int64)
    chh = size_class(bh).astype(np.int64)
    chunks = []
    for key in np.unique(cw * 100000 + chh):
        members = idx[(cw * 100000 + chh) == key]
        w_max, h_max = int(key // 100000), int(key % 100000)
        step = max(1, max_candidates // (w_max * h_max))
        for s0 in range(0, len(members), step):
            chunks.append((members[s0:s0 + step], w_max, h_max))
    pix_all, depth_all, col_all = [], [], []
    for tri, w_max, h_max in chunks:
        ox, oy = np.meshgrid(np.arange(w_max), np.arange(h_max))
        px = x0[tri, None] + ox.ravel()[None]                 # (t, c)
        py = y0[tri, None] + oy.ravel()[None]
        cx, cy = (px + 0.5).astype(np.float32), (py + 0.5).astype(np.float32)   # centres
        vt = v[tri].astype(np.float32)
        a, b, c = vt[:, 0], vt[:, 1], vt[:, 2]
        ar = area[tri][:, None].astype(np.float32)
        w0 = ((b[:, 0, None] - cx) * (c[:, 1, None] - cy)
              - (c[:, 0, None] - cx) * (b[:, 1, None] - cy)) / ar
        w1 = ((c[:, 0, None] - cx) * (a[:, 1, None] - cy)
              - (a[:, 0, None] - cx) * (c[:, 1, None] - cy)) / ar
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0) & (px >= 0) & (py >= 0) & \
            (px < width) & (py < height)
        ti, ci = np.nonzero(inside)
        if len(ti) == 0:
            continue
        bw0, bw1, bw2 = w0[ti, ci], w1[ti, ci], w2[ti, ci]
        t_idx = tri[ti]
        depth = bw0 * a[ti, 2] + bw1 * b[ti, 2] + bw2 * c[ti, 2]
        vc = colours[tris[t_idx]]                             # (m, 3 vertices, 3)
        col = bw0[:, None] * vc[:, 0] + bw1[:, None] * vc[:, 1] + bw2[:, None] * vc[:, 2]
        pix_all.append(py[ti, ci] * width + px[ti, ci])
        depth_all.append(depth)
        col_all.append(col)
    if not pix_all:
        return image
    pix = np.concatenate(pix_all)
    depth = np.concatenate(depth_all)
    col = np.concatenate(col_all)
    o = np.lexsort((-depth, pix))                             # nearest first within a pixel
    ps = pix[o]
    first = np.ones(len(ps), bool)
    first[1:] = ps[1:] != ps[:-1]
    flat = image.reshape(-1, 3)
    flat[ps[first]] = col[o[first]]
    return image


def pick_frames(nframes: int, count: int) -> np.ndarray:
    """``count`` frame indices spread evenly over ``nframes`` (first and last included)."""
    if nframes <= count:
        return np.arange(nframes)
    return np.unique(np.round(np.linspace(0, nframes - 1, count)).astype(np.int64))


def render_frames(frames, indices: Iterable[int] | None = None, *, width: int = 320,
                  height: int = 400, yaw: float = 0.0, pitch: float = 0.0,
                  supersample: int = 2, progress: Callable[[int], None] | None = None
                  ) -> list[np.ndarray]:
    """RGB uint8 images (height, width, 3) of the chosen frames of a
    :class:`~fbacodec.models.deform.Frames` (all frames by default)."""
    d = frames.deformer
    idx = np.arange(frames.nframes) if indices is None else np.asarray(list(indices))
    meshes = [(i, inst) for i, inst in enumerate(d.instances) if len(inst.triangles)]
    world = {i: frames.world_points(i) for i, _ in meshes}
    allp = np.concatenate([world[i][idx].reshape(-1, 3) for i, _ in meshes]) if meshes else \
        np.zeros((1, 3))
    ss = max(1, int(supersample))
    cam = Camera(allp, width * ss, height * ss, yaw=yaw, pitch=pitch)
    # every triangle corner is its own vertex (per-face and per-corner colours need it);
    # normals are smooth over the shared vertices of each mesh
    corner_albedo = np.concatenate([
        inst.corner_colours.reshape(-1, 3) if inst.corner_colours is not None
        else np.broadcast_to(inst.colour, (len(inst.triangles) * 3, 3)) for _, inst in meshes]) \
        if meshes else np.zeros((0, 3))
    n_corners = len(corner_albedo)
    tris = np.arange(n_corners, dtype=np.int64).reshape(-1, 3)
    out = []
    for t in idx:
        pts, nrm = [], []
        for i, inst in meshes:
            p = world[i][t]
            pts.append(p[inst.triangles.ravel()])
            nrm.append(_vertex_normals(p, inst.triangles)[inst.triangles.ravel()])
        pts = np.concatenate(pts) if pts else np.zeros((0, 3))
        normals = (np.concatenate(nrm) if nrm else np.zeros((0, 3))) @ cam.rotation.T
        colours = _shade(normals, corner_albedo)
        img = render_mesh(cam.project(pts), tris, colours, cam.width, cam.height)
        if ss > 1:
            img = img.reshape(height, ss, width, ss, 3).mean(axis=(1, 3))
        out.append(np.round(np.clip(img, 0, 1) * 255).astype(np.uint8))
        if progress is not None:
            progress(1)
    return out


def png_bytes(image: np.ndarray) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def contact_sheet(images: list[np.ndarray], labels: list[str], *, columns: int = 4,
                  title: str | None = None) -> np.ndarray:
    """Tile images (same size) in a grid with a label under each (and a title on top)."""
    from PIL import Image, ImageDraw, ImageFont
    if not images:
        raise ValueError("no images for a contact sheet")
    h, w = images[0].shape[:2]
    cols = max(1, min(columns, len(images)))
    rows = (len(images) + cols - 1) // cols
    pad, label_h = 8, 18
    top = 26 if title else 0
    sheet = Image.new("RGB", (cols * (w + pad) + pad, top + rows * (h + label_h + pad) + pad),
                      (250, 250, 250))
    draw = ImageDraw.Draw(sheet)
    try:
        font = ImageFont.load_default(size=13)
    except TypeError:                            # Pillow < 10.1
        font = ImageFont.load_default()
    if title:
        draw.text((pad, 6), title, fill=(30, 30, 30), font=font)
    for k, (img, label) in enumerate(zip(images, labels)):
        r, c = divmod(k, cols)
        x = pad + c * (w + pad)
        y = top + pad + r * (h + label_h + pad)
        sheet.paste(Image.fromarray(img), (x, y))
        draw.text((x + 2, y + h + 2), label, fill=(60, 60, 60), font=font)
    return np.asarray(sheet)
