"""Where the bits of an MP4 file go: container boxes and every track's samples.

``total_bits`` = 8 x the file size, and each grouping sums to it exactly:

* ``by_box``: the bits of every box type outside the sample data (a container counts its own
  header, a leaf box all of it; ``mdat`` its header), plus ``samples (track N)`` for the sample
  data of each track and ``mdat (unreferenced)`` for mdat bytes no sample uses;
* ``by_track``: ``file`` (ftyp, moov/mvhd/iods, mdat header, free, unreferenced bytes) and
  ``track N`` (its ``trak`` box and its samples);
* ``by_kind``: ``container`` (every box bit that is not sample data) and the sample data of the
  ``scene``, ``animation``, ``object descriptors`` and ``other`` tracks.

``tracks`` holds per track what its own stats say: a BIFS scene track its
:func:`fbacodec.scene.stats.bifs_stats` (by part, node type, field), a BIFS-Anim track its
:func:`fbacodec.bifsanim.stats.anim_stats` (bits per frame, by FAP/BAP group).
"""

from __future__ import annotations

from collections import Counter

from .file import read_mp4
from .scene import scene_tracks

__all__ = ["mp4_stats", "format_mp4_stats"]


def _box_bits(boxes, out: Counter) -> None:
    for b in boxes:
        if b.children:
            out[b.type] += 8 * (b.size - len(b.payload)) + 8 * (4 if b.type == "meta" else 0)
            _box_bits(b.children, out)
            covered = sum(c.size for c in b.children) + (4 if b.type == "meta" else 0)
            if covered < len(b.payload):      # bytes of a container that are no box
                out[b.type] += 8 * (len(b.payload) - covered)
        elif b.type == "mdat":
            out["mdat"] += 8 * b.header
        else:
            out[b.type] += 8 * b.size


def mp4_stats(data: bytes, name: str = "<mp4>") -> dict:
    from ...bifs.codec import decode_stream
    from ...bifsanim import decode_bifs_anim
    from ...bifsanim.stats import anim_stats
    from ...scene.stats import bifs_stats
    from .movie import node_kinds
    f = read_mp4(data)
    st = scene_tracks(f)
    total = 8 * len(data)
    by_box: Counter = Counter()
    _box_bits(f.boxes, by_box)
    mdat_payload = sum(8 * (b.size - b.header) for b in f.boxes if b.type == "mdat")
    role = {}
    for t in f.tracks:
        role[t.track_id] = ("scene" if t is st.scene else "animation" if t in st.animations
                            else "object descriptors" if t.stream_type == 1 else "other")
    sample_bits = {t.track_id: 8 * sum(len(s.data) for s in t.samples) for t in f.tracks}
    # samples are counted once even if two tracks point at the same bytes (hostile files)
    spans = sorted((o, o + len(s.data)) for t in f.tracks
                   for o, s in zip(t.sample_offsets, t.samples))
    used = 0
    end = 0
    for a, b in spans:
        a = max(a, end)
        if b > a:
            used += b - a
            end = b
    if 8 * used != sum(sample_bits.values()):
        raise ValueError("overlapping samples")      # pragma: no cover - not written by MP4Box
    for tid, bits in sample_bits.items():
        by_box[f"samples (track {tid})"] += bits
    unref = mdat_payload - 8 * used
    if unref:
        by_box["mdat (unreferenced)"] += unref
    by_track: Counter = Counter()
    trak_bits = {t.track_id: 8 * t.box.size for t in f.tracks}
    for t in f.tracks:
        by_track[f"track {t.track_id}"] = trak_bits[t.track_id] + sample_bits[t.track_id]
    by_track["file"] = total - sum(by_track.values())
    by_kind: Counter = Counter()
    by_kind["container"] = total - sum(sample_bits.values())
    for t in f.tracks:
        by_kind[role[t.track_id]] += sample_bits[t.track_id]
    tracks = []
    scene_stream = None
    for t in f.tracks:
        d = {"track_id": t.track_id, "role": role[t.track_id], "handler": t.handler,
             "samples": len(t.samples), "sample_bits": sample_bits[t.track_id],
             "trak_bits": trak_bits[t.track_id], "timescale": t.timescale,
             "sync_samples": sum(1 for s in t.samples if s.is_rap)}
        if t is st.scene:
            sst = bifs_stats(t.stream, file_bits=sample_bits[t.track_id])
            d["stats"] = {k: sst[k] for k in ("total_bits", "by_part", "by_node_type",
                                              "by_field", "by_coding", "node_counts")
                          if k in sst}
            scene_stream = decode_stream(t.stream)
        tracks.append(d)
    if st.animations:
        kinds = node_kinds(scene_stream)
        for d, t in ((d, f.track(d["track_id"])) for d in tracks):
            if t in st.animations:
                d["stats"] = anim_stats(t.stream, decode_bifs_anim(t.stream, kinds))
    return {"format": "mp4", "source": name, "file_bytes": len(data), "total_bits": total,
            "by_kind": dict(by_kind), "by_track": dict(sorted(by_track.items())),
            "by_box": dict(by_box), "tracks": tracks}


def _table(title, d, total) -> list[str]:
    out = [title]
    for k, v in d.items():
        out.append(f"  {k:<36} {v:>10} bits {100 * v / total:6.2f} %" if total else f"  {k} {v}")
    return out


def format_mp4_stats(st: dict) -> str:
    total = st["total_bits"]
    lines = [f"{st['source']}: MP4, {st['file_bytes']} bytes = {total} bits, "
             f"{len(st['tracks'])} tracks"]
    lines += _table("by kind:", st["by_kind"], total)
    lines += _table("by track:", st["by_track"], total)
    lines += _table("by box:", st["by_box"], total)
    for t in st["tracks"]:
        lines.append(f"track {t['track_id']} ({t['role']}, {t['handler']}): {t['samples']} "
                     f"samples, {t['sample_bits']} sample bits, {t['sync_samples']} sync")
        s = t.get("stats")
        if s and s.get("format") == "bifs-anim":
            lines.append(f"  {s['frames']} frames at {s['frame_rate']:g} fps, "
                         f"{s['kbit_per_s']:.3f} kbit/s, {s['intra_frames']} intra frames")
            lines += ["  " + x for x in _table("by part:", s["by_part"], s["total_bits"])]
        elif s:
            lines += ["  " + x for x in _table("by node type:", s["by_node_type"],
                                               s["total_bits"])]
    return "\n".join(lines) + "\n"
