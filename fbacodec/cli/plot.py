"""``fbacodec stats --plot``: PNG charts of where the bits go, for every kind of file.

* FBA stream (:func:`plot_bits_per_frame`): bits per frame over time (data / headers /
  stuffing stacked, intra planes marked) and bits per FAP/BAP group;
* scene (:func:`plot_scene`): bits per node type and per field (the largest ones) as bars;
* MP4 (:func:`plot_mp4`): bits per track and box kind; for an animation track its bits per
  frame (intra and sync frames marked) and per FAP/BAP group; for the scene track its node
  types.

matplotlib is imported here, lazily, with the non-interactive Agg backend, so that the rest of the
package (and ``fbacodec stats`` without ``--plot``) never pays for it or needs a display.
Every function returns the PNG bytes (the caller writes them).
"""

from __future__ import annotations

import io
import re

__all__ = ["plot_bits_per_frame", "plot_scene", "plot_mp4", "plot_anim"]

INTRA = "#c03030"


def _figure(rows: int, height: float = 3.2):
    import matplotlib
    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure
    fig = Figure(figsize=(9, height * rows), dpi=100)
    return fig, [fig.add_subplot(rows, 1, k + 1) for k in range(rows)]


def _png(fig) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _group_label(key: str) -> str:
    m = re.fullmatch(r"(?:(\d+):)?(fap|bap)_group_(\d+)", key)
    if m:
        node = f"node {m.group(1)} " if m.group(1) else ""
        return f"{node}{m.group(2).upper()} group {m.group(3)}"
    m = re.fullmatch(r"(?:(\d+):)?(fap|bap)_header", key)
    if m:
        node = f"node {m.group(1)} " if m.group(1) else ""
        return f"{node}{m.group(2).upper()} intra header"
    return key.replace("_", " ")


def _bars(ax, values: dict, title: str, *, top: int = 16, color="#4878a8") -> None:
    items = sorted(((k, v) for k, v in values.items() if v), key=lambda kv: -kv[1])
    rest = items[top:]
    items = items[:top]
    if rest:
        items.append((f"{len(rest)} others", sum(v for _, v in rest)))
    labels = [k for k, _ in items][::-1]
    ax.barh(range(len(items)), [v for _, v in items][::-1], color=color)
    ax.set_yticks(range(len(items)))
    ax.set_yticklabels(labels, fontsize="small")
    ax.set_xlabel("bits")
    ax.set_title(title, fontsize="medium")
    ax.grid(axis="x", alpha=0.3)


def _frames(ax, t, stacks: list[tuple[str, list, str]], intra_t, intra_bits, rap_t, width,
            title, xmax) -> None:
    bottom = [0] * len(t)
    for label, vals, color in stacks:
        if any(vals):
            ax.bar(t, vals, width=width, align="edge", bottom=bottom, color=color, label=label)
            bottom = [a + b for a, b in zip(bottom, vals)]
    for x in intra_t:
        ax.axvline(x, color=INTRA, linewidth=0.6, alpha=0.5)
    if intra_t:
        ax.plot([x + width / 2 for x in intra_t], intra_bits, "v", color=INTRA,
                label=f"intra frame ({len(intra_t)})")
    if rap_t:
        ax.plot([x + width / 2 for x in rap_t], [0] * len(rap_t), "^", color="#208040",
                label=f"sync sample ({len(rap_t)})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bits per frame")
    ax.set_title(title, fontsize="medium")
    ax.set_xlim(0, max(xmax, width))
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(axis="y", alpha=0.3)


def plot_bits_per_frame(stats: dict, title: str | None = None) -> bytes:
    """An FBA stream's :func:`fbacodec.fba.stats.fba_stats`: bits per plane over time (x = the
    time of the plane's first frame, skips counted) and bits per FAP/BAP group."""
    rate = stats["frame_rate"] or 25.0
    t, header, data, stuffing, intra_t, intra_bits = [], [], [], [], [], []
    frame = 0
    for p in stats["planes"]:
        x = frame / rate
        t.append(x)
        header.append(p["header_bits"])
        data.append(p["data_bits"])
        stuffing.append(p["stuffing_bits"])
        if p["intra"]:
            intra_t.append(x)
            intra_bits.append(p["bits"])
        frame += 1 + p["skip"]
    fig, (ax, ax2) = _figure(2)
    _frames(ax, t, [("data", data, "#4878a8"), ("headers", header, "#e0a040"),
                    ("stuffing", stuffing, "#999999")], intra_t, intra_bits, [], 0.9 / rate,
            title or f"{stats['total_bits']} bits, {stats['kbit_per_s']:.2f} kbit/s, "
                     f"{stats['frames']} frames at {rate:g} fps", frame / rate)
    groups = {_group_label(k): v for k, v in stats.get("by_group", {}).items()}
    _bars(ax2, groups, "bits per FAP/BAP group (whole stream)")
    return _png(fig)


def plot_scene(stats: dict, title: str | None = None) -> bytes:
    """A scene's :func:`fbacodec.scene.stats.bifs_stats`: bits per node type and per field."""
    fig, (ax, ax2) = _figure(2, 4.0)
    nodes = {k: v for k, v in stats.get("by_node_type", {}).items()}
    _bars(ax, nodes, title or f"{stats['total_bits']} bits: bits per node type", top=18)
    _bars(ax2, stats.get("by_field", {}), "bits per field (node.field)", top=18,
          color="#58a060")
    return _png(fig)


def plot_anim(ax, ax2, st: dict, title: str) -> None:
    """A BIFS-Anim track's :func:`fbacodec.bifsanim.stats.anim_stats` on two axes."""
    rate = st["frame_rate"] or 25.0
    t, head, data, pad, it, ib, rt = [], [], [], [], [], [], []
    for f in st["per_frame"]:
        x = f["frame"] / rate
        t.append(x)
        parts = f["parts"]
        h = parts.get("header", 0) + sum(v for k, v in parts.items() if k.endswith("_header"))
        head.append(h)
        pad.append(parts.get("padding", 0))
        data.append(f["bits"] - h - parts.get("padding", 0))
        if f["intra"]:
            it.append(x)
            ib.append(f["bits"])
        if f["rap"]:
            rt.append(x)
    _frames(ax, t, [("data", data, "#4878a8"), ("headers", head, "#e0a040"),
                    ("padding", pad, "#999999")], it, ib, rt, 0.9 / rate, title,
            st["frames"] / rate)
    groups = {_group_label(k): v for k, v in st["by_part"].items()}
    _bars(ax2, groups, "animation track: bits per FAP/BAP group and part")


def plot_mp4(stats: dict, title: str | None = None) -> bytes:
    """An MP4's :func:`fbacodec.containers.mp4.stats.mp4_stats`."""
    anims = [t for t in stats["tracks"] if t.get("stats", {}).get("format") == "bifs-anim"]
    scene = next((t for t in stats["tracks"] if t["role"] == "scene" and t.get("stats")), None)
    rows = 1 + 2 * len(anims[:1]) + (1 if scene else 0)
    fig, axes = _figure(rows, 3.4)
    by = dict(stats["by_track"])
    by.update({f"{k} (kind)": v for k, v in stats["by_kind"].items()})
    _bars(axes[0], {**{f"{k}": v for k, v in stats["by_track"].items()},
                    **{f"[{k}]": v for k, v in stats["by_kind"].items()}},
          title or f"{stats['source']}: {stats['total_bits']} bits; by track and [by kind]")
    k = 1
    for t in anims[:1]:
        s = t["stats"]
        plot_anim(axes[k], axes[k + 1], s, f"animation track {t['track_id']}: {s['frames']} "
                                           f"frames, {s['kbit_per_s']:.2f} kbit/s")
        k += 2
    if scene:
        _bars(axes[k], scene["stats"].get("by_node_type", {}),
              f"scene track {scene['track_id']}: bits per node type", color="#58a060")
    return _png(fig)
