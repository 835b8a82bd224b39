"""``fbacodec stats --plot``: bits per frame over time, intra planes marked.

matplotlib is imported here, lazily, with the non-interactive Agg backend, so that the rest of the
package (and ``fbacodec stats`` without ``--plot``) never pays for it or needs a display.
"""

from __future__ import annotations

import io


def plot_bits_per_frame(stats: dict, title: str | None = None) -> bytes:
    """Render the per-plane bits of a :func:`fbacodec.fba.stats.fba_stats` result as PNG.

    x = time in seconds of the plane's first frame (frames counted with skips), y = bits of the
    plane, stacked as header / data / stuffing; intra planes get a marker and a vertical line.
    Returns the PNG bytes (the caller writes them atomically).
    """
    import matplotlib
    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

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

    fig = Figure(figsize=(9, 4), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.9 / rate
    ax.bar(t, data, width=width, align="edge", color="#4878a8", label="data")
    ax.bar(t, header, width=width, align="edge", bottom=data, color="#e0a040", label="headers")
    bottom2 = [a + b for a, b in zip(data, header)]
    if any(stuffing):
        ax.bar(t, stuffing, width=width, align="edge", bottom=bottom2, color="#999999",
               label="stuffing")
    for x in intra_t:
        ax.axvline(x, color="#c03030", linewidth=0.6, alpha=0.5)
    if intra_t:
        ax.plot([x + width / 2 for x in intra_t], intra_bits, "v", color="#c03030",
                label=f"intra plane ({len(intra_t)})")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bits per frame")
    ax.set_title(title or f"{stats['total_bits']} bits, {stats['kbit_per_s']:.2f} kbit/s, "
                          f"{stats['frames']} frames at {rate:g} fps")
    ax.set_xlim(0, max(frame / rate, width))
    ax.legend(loc="upper right", fontsize="small")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()
