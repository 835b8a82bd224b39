"""Where the bits of a BIFS-Anim stream go: per access unit and per node part.

Every bit of every access unit is counted once: ``header`` (is_intra, the active bits and the
temporal header), per node ``<id>:fap_header`` / ``<id>:bap_header`` (an intra frame's
quantiser, masks and range tables) and ``<id>:fap_group_<g>`` / ``<id>:bap_group_<g>`` (the
arithmetic-coded data by FAP/BAP group, as the FBA stream's stats count them), and ``padding``
(to the byte).  So each grouping sums to ``total_bits`` = 8 x the stream's bytes.
"""

from __future__ import annotations

from collections import Counter

__all__ = ["anim_stats"]


def anim_stats(stream, decoded) -> dict:
    """``stream``: the EncodedStream; ``decoded``: its :class:`BifsAnimDecoded`."""
    by_group: Counter = Counter()
    by_node: Counter = Counter()
    frames = []
    for s, f in zip(stream.samples, decoded.frames):
        bits = 8 * len(s.data)
        if sum(f["bits"].values()) != bits:          # pragma: no cover - decoder invariant
            raise AssertionError("BIFS-Anim bit count mismatch")
        by_group.update(f["bits"])
        for k, v in f["bits"].items():
            if ":" in k:
                nid = int(k.split(":")[0])
                by_node[f"node {nid} ({decoded.kinds[nid]})"] += v
            else:
                by_node[k] += v
        frames.append({"time": s.time, "frame": f["frame"], "bits": bits,
                       "intra": f["is_intra"], "rap": s.is_rap, "active": f["active"],
                       "parts": dict(f["bits"])})
    total = 8 * sum(len(s.data) for s in stream.samples)
    n = max((t.nframes for t in decoded.tracks.values()), default=0)
    fr = decoded.frame_rate
    return {"format": "bifs-anim", "total_bits": total, "access_units": len(frames),
            "frames": n, "frame_rate": fr, "duration_s": n / fr if fr else None,
            "kbit_per_s": total * fr / n / 1000 if n else 0.0,
            "intra_frames": sum(1 for f in frames if f["intra"]),
            "sync_samples": sum(1 for f in frames if f["rap"]),
            "nodes": {str(k): v for k, v in decoded.kinds.items()},
            "by_part": _sorted(by_group), "by_node": _sorted(by_node), "per_frame": frames}


def _sorted(c: Counter) -> dict:
    return dict(sorted(c.items(), key=lambda kv: (kv[0] not in ("header", "padding"), kv[0])))
