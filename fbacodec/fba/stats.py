"""Where the bits of an FBA stream go: the computation behind ``fbacodec stats``.

:func:`fba_stats` decodes a stream and accounts for **every** bit of the file.  The decoder
(:func:`fbacodec.fba.decode_fba`) reports, per plane, the bits of each syntax part
(``header``, ``fap_header``, ``fap_group_1..10``, ``bap_header``, ``bap_group_1..24``,
``stuffing``) and the bits outside planes (``container_bits``: object start code, end code and
the stuffing before it).  From those the statistics are grouped several ways, and every grouping
sums to ``total_bits`` (= 8 x file size):

* ``by_kind``: ``container`` / ``header`` (plane headers and the FAP/BAP intra headers: quantiser,
  masks, range tables) / ``data`` (the coded parameter values of the groups) / ``stuffing``;
* ``by_plane_type``: ``intra`` / ``inter`` (all bits of planes of that type) / ``container``;
* ``by_stream``: ``container`` / ``plane_header`` / ``face`` / ``body`` / ``stuffing``;
* ``by_group``: every part by name, plus ``container``.

"Bits per frame" statistics are over coded planes (one plane codes one frame; a frame signalled
as skipped costs no bits).  The bit-rate is ``total_bits / duration`` with
``duration = frames / frame_rate`` and ``frames`` counting the skipped frames too.

Also here, for the benchmark: :func:`laplace_code_length` (the ideal adaptive code length of a
symbol sequence) and :func:`compressed_bits` (gzip -9 / xz -9e sizes).  Plain functions, no
printing, no CLI logic.
"""

from __future__ import annotations

import gzip
import lzma
import math
import re
from collections import defaultdict
from statistics import median

from ..tables import NUM_BAP_GROUPS, NUM_FAP_GROUPS

__all__ = ["FAP_GROUP_NAMES", "BAP_GROUP_NAMES", "fba_stats", "stats_from_decoded",
           "format_stats", "part_kind", "part_label", "laplace_code_length", "compressed_bits"]

STATS_FORMAT = "fbacodec-fba-stats"

#: fba-stream.md §4.3, FAP group g at index g-1.
FAP_GROUP_NAMES = (
    "visemes & expressions", "jaw, chin, inner lip, lip corners", "eyeballs, pupils, eyelids",
    "eyebrows", "cheeks", "tongue", "head rotation", "outer lip", "nose", "ears",
)
#: fba-stream.md §7.2, BAP group g at index g-1 (the names are descriptive, not normative).
BAP_GROUP_NAMES = (
    "pelvis", "left leg 1", "right leg 1", "left leg 2", "right leg 2", "left arm 1",
    "right arm 1", "left arm 2", "right arm 2", "spine 1", "spine 2", "spine 3", "spine 4",
    "spine 5", "left hand 1", "right hand 1", "left hand 2", "right hand 2",
    "global positioning", "extension 1", "extension 2", "extension 3", "extension 4",
    "extension 5",
)
assert len(FAP_GROUP_NAMES) == NUM_FAP_GROUPS and len(BAP_GROUP_NAMES) == NUM_BAP_GROUPS

_GROUP_PART = re.compile(r"(fap|bap)_group_([0-9]+)\Z")


def part_kind(part: str) -> str:
    """``header``, ``data``, ``stuffing`` or ``container`` for a part name of PlaneInfo.bits."""
    if part == "container":
        return "container"
    if part == "stuffing" or part.endswith("_stuffing"):
        return "stuffing"
    if _GROUP_PART.match(part):
        return "data"
    return "header"       # header, fap_header, bap_header, start codes inside a plane


def part_stream(part: str) -> str:
    """``face``, ``body``, ``plane_header``, ``stuffing`` or ``container``."""
    if part.startswith("fap_"):
        return "face"
    if part.startswith("bap_"):
        return "body"
    kind = part_kind(part)
    return "plane_header" if kind == "header" else kind


def part_label(part: str) -> str:
    """A human label: ``FAP group 2 (jaw, chin, ...)``."""
    m = _GROUP_PART.match(part)
    if m:
        kind, g = m.group(1), int(m.group(2))
        names = FAP_GROUP_NAMES if kind == "fap" else BAP_GROUP_NAMES
        name = names[g - 1] if 1 <= g <= len(names) else "?"
        return f"{kind.upper()} group {g} ({name})"
    return {
        "container": "container (start/end codes)",
        "header": "plane headers",
        "fap_header": "FAP intra header (quant, masks, ranges)",
        "bap_header": "BAP intra header (quant, masks, ranges)",
        "stuffing": "stuffing",
    }.get(part, part)


def _part_order(part: str) -> tuple:
    m = _GROUP_PART.match(part)
    fixed = {"container": 0, "header": 1, "fap_header": 2, "bap_header": 4, "stuffing": 6}
    if m:
        return (3 if m.group(1) == "fap" else 5, int(m.group(2)), part)
    return (fixed.get(part, 7), 0, part)


def _summary(values: list[int]) -> dict:
    if not values:
        return {"min": 0, "median": 0, "max": 0, "mean": 0.0}
    return {"min": min(values), "median": median(values), "max": max(values),
            "mean": sum(values) / len(values)}


def fba_stats(data: bytes, *, strict: bool = False) -> dict:
    """Decode ``data`` (a whole .fba file) and return the statistics dict described above."""
    from . import decode_fba      # tools layer over the syntax layer
    return stats_from_decoded(decode_fba(data, strict=strict), len(data))


def stats_from_decoded(decoded, file_bytes: int) -> dict:
    """The statistics of an already decoded stream (an ``FbaDecoded``) of ``file_bytes`` bytes."""
    total_bits = 8 * file_bytes
    planes = list(decoded.planes)
    cb = decoded.container_bits
    # the decoder reports the container as {part: bits} (object start code, plane start codes,
    # final stuffing, end code, padding); an int is accepted too
    container_parts = {k: int(v) for k, v in cb.items()} if isinstance(cb, dict) else {
        "container": int(cb)}
    container = sum(container_parts.values())

    by_group: dict[str, int] = defaultdict(int)
    by_group_intra: dict[str, int] = defaultdict(int)
    by_group_inter: dict[str, int] = defaultdict(int)
    by_kind = {"container": container, "header": 0, "data": 0, "stuffing": 0}
    by_plane_type = {"intra": 0, "inter": 0, "container": container}
    by_stream = {"container": container, "plane_header": 0, "face": 0, "body": 0, "stuffing": 0}
    by_group["container"] = container
    plane_rows = []
    frames = 0
    skipped = 0
    for p in planes:
        bits = {k: int(v) for k, v in p.bits.items()}
        n = sum(bits.values())
        kind_bits = {"header": 0, "data": 0, "stuffing": 0}
        for part, b in bits.items():
            by_group[part] += b
            (by_group_intra if p.is_intra else by_group_inter)[part] += b
            k = part_kind(part)
            if k == "container":      # a plane never holds container bits; count them anyway
                k = "header"
            by_kind[k] += b
            kind_bits[k] += b
            s = part_stream(part)
            by_stream["plane_header" if s == "container" else s] += b
        by_plane_type["intra" if p.is_intra else "inter"] += n
        skip = int(p.skip)
        frames += 1 + skip
        skipped += skip
        plane_rows.append({"index": int(p.index), "frame": int(p.frame), "intra": bool(p.is_intra),
                           "skip": skip, "start_bit": int(p.start_bit), "bits": n,
                           "header_bits": kind_bits["header"], "data_bits": kind_bits["data"],
                           "stuffing_bits": kind_bits["stuffing"],
                           "parts": {k: v for k, v in sorted(bits.items(), key=lambda kv: _part_order(kv[0]))
                                     if v}})

    accounted = sum(by_kind.values())
    if accounted != total_bits:
        # A decoder accounting error (a bug, not bad input): keep every grouping summing to
        # total_bits and make the discrepancy visible instead of hiding it in another part.
        diff = total_bits - accounted
        for g in (by_kind, by_plane_type, by_stream, by_group):
            g["unaccounted"] = g.get("unaccounted", 0) + diff

    anim = decoded.animation
    face, body = anim.face, anim.body
    frame_rate = float(anim.frame_rate)
    duration = frames / frame_rate if frame_rate > 0 else 0.0
    plane_bits = [r["bits"] for r in plane_rows]
    intra_bits = [r["bits"] for r in plane_rows if r["intra"]]
    inter_bits = [r["bits"] for r in plane_rows if not r["intra"]]

    def used(track):
        if track is None:
            return None
        cols = track.mask.any(axis=0)
        return [int(i) + 1 for i in cols.nonzero()[0]]

    # the quantisers in force: sent in intra planes (the decoder reports them per plane)
    quantisers = []
    for p in planes:
        if p.is_intra:
            q = (int(p.frame), getattr(p, "fap_quant", None), getattr(p, "bap_quant", None))
            if q[1:] == (None, None):
                continue
            if not quantisers or quantisers[-1][1:] != q[1:]:
                quantisers.append(q)

    groups = []
    for part in sorted(by_group, key=_part_order):
        b = by_group[part]
        groups.append({"part": part, "label": part_label(part), "kind": part_kind(part)
                       if part != "unaccounted" else "unaccounted",
                       "bits": b, "intra_bits": by_group_intra.get(part, 0),
                       "inter_bits": by_group_inter.get(part, 0),
                       "percent": 100.0 * b / total_bits if total_bits else 0.0})

    return {
        "format": STATS_FORMAT,
        "file_bytes": file_bytes,
        "total_bits": total_bits,
        "frames": frames,
        "decoded_frames": int((face or body).nframes) if (face or body) is not None else 0,
        "coded_planes": len(planes),
        "intra_planes": len(intra_bits),
        "inter_planes": len(inter_bits),
        "skipped_frames": skipped,
        "frame_rate": frame_rate,
        "duration_s": duration,
        "kbit_per_s": (total_bits / duration / 1000.0) if duration > 0 else 0.0,
        "bits_per_frame_mean": total_bits / frames if frames else 0.0,
        "bits_per_plane": _summary(plane_bits),
        "intra": {"planes": len(intra_bits), "bits": by_plane_type["intra"],
                  "bits_per_plane": _summary(intra_bits)},
        "inter": {"planes": len(inter_bits), "bits": by_plane_type["inter"],
                  "bits_per_plane": _summary(inter_bits)},
        "quantisers": [{"frame": f, "fap_quant": fq, "bap_quant": bq}
                       for f, fq, bq in quantisers],
        "face": None if face is None else {"faps": used(face), "count": len(used(face))},
        "body": None if body is None else {"baps": used(body), "count": len(used(body))},
        "by_kind": by_kind,
        "by_plane_type": by_plane_type,
        "by_stream": by_stream,
        "by_group": dict(sorted(by_group.items(), key=lambda kv: _part_order(kv[0]))),
        "container": container_parts,
        "groups": groups,
        "planes": plane_rows,
    }


def _pct(part: int, total: int) -> str:
    return f"{100.0 * part / total:5.1f} %" if total else "    - "


def _num(x: float) -> str:
    return f"{x:g}" if float(x).is_integer() else f"{x:.1f}"


def format_stats(stats: dict, name: str | None = None) -> str:
    """A small aligned plain-text table of :func:`fba_stats`' result."""
    t = stats["total_bits"]
    lines = []

    def kv(key, value):
        lines.append(f"{key:<16}{value}")

    kv("file", f"{name + ' ' if name else ''}({stats['file_bytes']} bytes, {t} bits)")
    content = []
    if stats["face"] is not None:
        content.append(f"face ({stats['face']['count']} FAPs)")
    if stats["body"] is not None:
        content.append(f"body ({stats['body']['count']} BAPs)")
    kv("content", " + ".join(content) or "empty")
    kv("frames", f"{stats['frames']} ({stats['coded_planes']} coded planes, "
                 f"{stats['skipped_frames']} skipped) at {stats['frame_rate']:g} fps, "
                 f"{stats['duration_s']:.2f} s")
    kv("bit-rate", f"{stats['kbit_per_s']:.3f} kbit/s, {stats['bits_per_frame_mean']:.1f} bits/frame")
    b = stats["bits_per_plane"]
    kv("bits per frame", f"min {_num(b['min'])}, median {_num(b['median'])}, max {_num(b['max'])} "
                         f"(over coded planes, mean {b['mean']:.1f})")
    for typ in ("intra", "inter"):
        s = stats[typ]
        kv(f"{typ} planes", f"{s['planes']} ({s['bits']} bits, {_pct(s['bits'], t).strip()}), "
                            f"mean {s['bits_per_plane']['mean']:.1f} bits/plane")
    qs = stats.get("quantisers") or []
    if qs:
        def q_text(q):
            return ", ".join(f"{n} {q[n]}" for n in ("fap_quant", "bap_quant")
                             if q.get(n) is not None)
        text = q_text(qs[0]) if len(qs) == 1 else "; ".join(
            f"from frame {q['frame']}: {q_text(q)}" for q in qs[:6]) + ("; ..." if len(qs) > 6
                                                                        else "")
        kv("quantisers", text)
    k = stats["by_kind"]
    kv("by kind", ", ".join(f"{n} {k[n]} ({_pct(k[n], t).strip()})" for n in k))
    lines.append("")
    width = max([len(g["label"]) for g in stats["groups"]] + [4])
    lines.append(f"{'part':<{width}}  {'bits':>8}  {'share':>7}  {'intra':>8}  {'inter':>8}")
    for g in stats["groups"]:
        if g["bits"] == 0:
            continue
        lines.append(f"{g['label']:<{width}}  {g['bits']:>8}  {_pct(g['bits'], t):>7}  "
                     f"{g['intra_bits']:>8}  {g['inter_bits']:>8}")
    lines.append(f"{'total':<{width}}  {t:>8}  {_pct(t, t):>7}  "
                 f"{stats['by_plane_type']['intra']:>8}  {stats['by_plane_type']['inter']:>8}")
    return "\n".join(lines) + "\n"


def laplace_code_length(symbols) -> dict:
    """Ideal adaptive code length of a symbol sequence under a Laplace estimator per model.

    ``symbols`` yields ``(model_key, alphabet_size, symbol, ...)`` (extra fields are ignored).
    Each model starts with every count at 0; a symbol ``s`` of a model with ``total`` symbols
    seen so far costs ``-log2((count[s] + 1) / (total + alphabet_size))`` bits, then its count is
    incremented.  Returns ``{"bits": float, "symbols": int, "models": int}``.
    """
    counts: dict = {}
    totals: dict = {}
    bits = 0.0
    n = 0
    for item in symbols:
        key, size, sym = item[0], int(item[1]), int(item[2])
        if size <= 0 or not 0 <= sym < size:
            raise ValueError(f"symbol {sym} outside the alphabet 0..{size - 1} of model {key!r}")
        c = counts.setdefault(key, {})
        total = totals.get(key, 0)
        bits -= math.log2((c.get(sym, 0) + 1) / (total + size))
        c[sym] = c.get(sym, 0) + 1
        totals[key] = total + 1
        n += 1
    return {"bits": bits, "symbols": n, "models": len(counts)}


def compressed_bits(data: bytes) -> dict:
    """Sizes in bits of ``data`` under gzip -9 and xz -9e (the general-purpose baselines)."""
    gz = gzip.compress(data, compresslevel=9, mtime=0)
    xz = lzma.compress(data, format=lzma.FORMAT_XZ, preset=9 | lzma.PRESET_EXTREME)
    return {"gzip": 8 * len(gz), "xz": 8 * len(xz)}
