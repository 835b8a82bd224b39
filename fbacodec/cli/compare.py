"""``fbacodec stats --compare A B [--source FRAMES]``: two encodings side by side.

Per file: its kind, size, frames, duration and bit-rate (an MP4's whole file and its
animation track apart), and, with ``--source``, the reconstruction error of its frames against
the original: per part the largest and the RMS difference over the source's transmitted values
(FAP units for faces, BAP units for bodies), on the source's frames.
"""

from __future__ import annotations

import math

import click
import numpy as np

from ..io import Input
from .common import CliError, echo_json, read_input

__all__ = ["compare"]


def _describe(inp: Input) -> tuple[dict, object]:
    """``(row, animation or None)``."""
    row = {"file": inp.name, "kind": inp.kind, "bytes": len(inp.data)}
    anim = None
    if inp.kind == "fba":
        from ..fba.stats import fba_stats
        from ..fba import decode_fba
        st = fba_stats(inp.data)
        row.update(frames=st["frames"], frame_rate=st["frame_rate"],
                   duration_s=st["duration_s"], kbit_per_s=st["kbit_per_s"])
        anim = decode_fba(inp.data).animation
    elif inp.kind == "mp4":
        from ..containers.mp4.movie import load_mp4
        movie = load_mp4(inp.data, inp.name)
        f = movie.tracks.file
        dur = f.duration / f.timescale if f.timescale else 0
        row["duration_s"] = dur
        if movie.animations:
            track, dec = movie.animations[0]
            n = max(t.nframes for t in dec.tracks.values())
            bits = 8 * sum(len(s.data) for s in track.samples)
            row.update(frames=n, frame_rate=dec.frame_rate, duration_s=n / dec.frame_rate,
                       animation_bytes=bits // 8,
                       kbit_per_s=bits * dec.frame_rate / n / 1000)
            anim = dec.animation()
        if row.get("duration_s"):
            row["file_kbit_per_s"] = 8 * len(inp.data) / row["duration_s"] / 1000
    elif inp.format.domain == "animation":
        anim = inp.format.load(inp)
        t = anim.face or anim.body
        row.update(frames=int(t.nframes), frame_rate=float(t.frame_rate),
                   duration_s=t.nframes / t.frame_rate)
    else:
        from ..scene.files import stats_of_bytes
        st = stats_of_bytes(inp.data, inp.kind, inp.name, inp.path)
        row.update(bits=st["total_bits"], access_units=st.get("access_units_count"))
    return row, anim


def _errors(src, dec) -> dict:
    out = {}
    for part in ("face", "body"):
        s, d = getattr(src, part), getattr(dec, part) if dec is not None else None
        if s is None:
            continue
        if d is None:
            out[part] = "missing"
            continue
        rel = s.frame_numbers - s.frame_numbers[0]
        if d.nframes <= int(rel[-1]):
            out[part] = f"only {d.nframes} of {int(rel[-1]) + 1} frames"
            continue
        diff = (d.values[rel] - s.values) * s.mask
        n = int(s.mask.sum())
        out[part] = {"max_abs": int(np.abs(diff).max()) if n else 0,
                     "rms": math.sqrt(float((diff.astype(float) ** 2).sum()) / n) if n else 0.0,
                     "values": n}
    return out


def compare(paths: tuple[str, str], source: str | None, as_json: bool) -> None:
    rows = []
    src = None
    if source is not None:
        sinp = read_input(source)
        if sinp.format.domain != "animation" or sinp.kind == "fba":
            raise CliError(f"{sinp.name}: --source takes the original frames (.fap, .bap or "
                           f"frames JSON), not {sinp.format.description}")
        src = sinp.format.load(sinp)
    for p in paths:
        row, anim = _describe(read_input(p))
        if src is not None:
            if anim is None:
                raise CliError(f"{row['file']}: holds no frames to compare with --source")
            row["error"] = _errors(src, anim)
        rows.append(row)
    if as_json:
        echo_json({"compare": rows})
        return
    keys = [k for k in ("kind", "bytes", "frames", "frame_rate", "duration_s", "kbit_per_s",
                        "animation_bytes", "file_kbit_per_s", "bits")
            if any(k in r for r in rows)]
    w = max(len(r["file"]) for r in rows)
    click.echo(f"{'':<18}" + "".join(f"{r['file']:>{max(w, 14) + 2}}" for r in rows))
    for k in keys:
        cells = []
        for r in rows:
            v = r.get(k, "")
            cells.append(f"{v:.3f}" if isinstance(v, float) else str(v))
        click.echo(f"{k:<18}" + "".join(f"{c:>{max(w, 14) + 2}}" for c in cells))
    if src is not None:
        for part in ("face", "body"):
            if all(part in r["error"] for r in rows):
                for m in ("max_abs", "rms"):
                    cells = [r["error"][part][m] if isinstance(r["error"][part], dict)
                             else r["error"][part] for r in rows]
                    click.echo(f"{part + ' ' + m:<18}" + "".join(
                        f"{(f'{c:.3f}' if isinstance(c, float) else str(c)):>{max(w, 14) + 2}}"
                        for c in cells))
