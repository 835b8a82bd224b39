"""BIFS-Anim encoder: FAP/BAP frames of one or more Face/Body nodes -> BIFS-Anim access units.

The face/body coding is the FBA encoder's, not a copy of it: each node's frames (one Face and
one Body node together, as one FBA stream with both parts; any other set node by node) are
encoded by :func:`fbacodec.fba.encode_fba` with the caller's options, and the bits of every
plane's face and body parts (intra header, arithmetic-coded segments) are carried unchanged in
the BIFS-Anim frame of that plane's frame (bifs-anim.md: "only the header and the byte alignment
differ").  Each part's segments start a fresh arithmetic coder and zero-run count and end with the
14-bit rewind, so a part decodes the same wherever it sits.

Frames: the union of the nodes' coded frames (a node without a plane at a frame is inactive
there: it holds its last value, as a skipped FBA frame).  ``is_intra`` is the planes' intra flag;
two nodes whose planes disagree on it at one frame are an EncodeError (give them a common
``intra_period``).  The temporal header's skip count is the number of frames to the next access
unit minus one (the last AU: the FBA stream's own last skip count); the decoder takes time from
the sample times.  A sample is a random access point (MP4 sync sample) when it is intra, every
node is active in it, and it decodes alone to the same frame and state (checked by decoding it
with fresh state): an FBA intra plane may leave out range tables an earlier one sent (the FBA
encoder's ``range_scope`` "stream"), and such a frame is no RAP.  ``randomAccess = 1`` then
holds: every RAP is intra for every node and needs nothing before it.

Timing: the track timescale is the frame rate when it is an integer (delta 1), ``30000/1001``
style rates get timescale ``round(rate * 1001)`` and delta 1001, anything else ``rate * 1000``
and delta 1000.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from bitarray import bitarray

from ..animation import Animation, BapTrack, FapTrack
from ..bits import BitReader, BitWriter
from ..containers.stream import EncodedStream, Sample
from ..errors import EncodeError
from ..fba import FbaEncoderOptions, decode_fba, encode_fba
from ..fba.syntax import read_plane_header
from .frame import AnimConfig, FrameHeader, anim_config_bytes, write_frame_header

__all__ = ["AnimNode", "BifsAnimEncoded", "encode_bifs_anim", "timing_for_rate"]


@dataclass
class AnimNode:
    """A Face (``kind="face"``, a FapTrack) or Body (``"body"``, a BapTrack) node to animate."""
    node_id: int
    kind: str
    track: FapTrack | BapTrack


@dataclass
class BifsAnimEncoded:
    stream: EncodedStream
    config: AnimConfig
    fba: list = field(default_factory=list)      # the FbaEncoded streams whose parts are carried
    #: per AU: frame, is_intra, active, and per node the (start, end) bit range of its data in
    #: the AU (None when inactive)
    frames: list = field(default_factory=list)
    report: dict = field(default_factory=dict)


def timing_for_rate(fps: float) -> tuple[int, int]:
    """``(timescale, delta)`` of one frame (module docstring)."""
    if fps <= 0:
        raise EncodeError(f"frame rate {fps} must be positive")
    for delta in (1, 1001, 1000):
        ts = fps * delta
        if abs(ts - round(ts)) < 1e-6 and 0 < round(ts) < 2 ** 32:
            return int(round(ts)), delta
    return int(round(fps * 1000)), 1000


def _groups(nodes: list[AnimNode]):
    kinds = sorted(n.kind for n in nodes)
    if len(nodes) == 2 and kinds == ["body", "face"]:
        face = next(n for n in nodes if n.kind == "face")
        body = next(n for n in nodes if n.kind == "body")
        return [([face, body], Animation(face=face.track, body=body.track))]
    out = []
    for n in nodes:
        anim = Animation(face=n.track) if n.kind == "face" else Animation(body=n.track)
        out.append(([n], anim))
    return out


def encode_bifs_anim(nodes: list[AnimNode], options: FbaEncoderOptions | None = None, *,
                     node_id_bits: int, random_access: bool = True, route_id_bits: int = 0
                     ) -> BifsAnimEncoded:
    """Encode the nodes' frames (see the module docstring)."""
    opts = options or FbaEncoderOptions()
    if not nodes:
        raise EncodeError("no Face or Body node to animate")
    ids = [n.node_id for n in nodes]
    if len(set(ids)) != len(ids):
        raise EncodeError(f"node IDs must be distinct: {ids}")
    for n in nodes:
        if n.kind not in ("face", "body"):
            raise EncodeError(f"node {n.node_id}: kind must be face or body, not {n.kind!r}")
        want = FapTrack if n.kind == "face" else BapTrack
        if not isinstance(n.track, want):
            raise EncodeError(f"node {n.node_id} is a {n.kind.title()} node: it takes "
                              f"{'FAPs' if n.kind == 'face' else 'BAPs'}")
    rates = {float(n.track.frame_rate) for n in nodes}
    if len(rates) != 1:
        raise EncodeError(f"the nodes' frame rates differ ({sorted(rates)}); one BIFS-Anim "
                          f"stream has one frame rate")
    fps = rates.pop()
    timescale, delta = timing_for_rate(fps)
    cfg = AnimConfig(ids, node_id_bits, random_access, route_id_bits)
    dsi = anim_config_bytes(cfg)
    index = {nid: k for k, nid in enumerate(ids)}
    first = min(int(n.track.frame_numbers[0]) for n in nodes if n.track.nframes)
    # frame -> list of (node index, is_intra, PlaneHeader, bits, start, end)
    at: dict[int, list] = {}
    last_end = 0
    encoded = []
    for members, anim in _groups(nodes):
        track0 = anim.face if anim.face is not None else anim.body
        if track0.nframes == 0:
            raise EncodeError(f"node {members[0].node_id}: no frames to encode")
        enc = encode_fba(anim, opts)
        encoded.append(enc)
        dec = decode_fba(enc.data, bap_step_table=opts.bap_step_table)
        bits = bitarray(endian="big")
        bits.frombytes(enc.data)
        r = BitReader(bits, what="FBA stream")
        offset = int(min(t.frame_numbers[0] for t in (anim.face, anim.body) if t is not None)) \
            - first
        for p in dec.planes:
            r.seek(p.start_bit)
            h = read_plane_header(r)
            pos = r.pos
            face_bits = sum(v for k, v in p.bits.items() if k.startswith("fap_"))
            body_bits = sum(v for k, v in p.bits.items() if k.startswith("bap_"))
            parts = {}
            for m in members:
                if m.kind == "face" and h.paramset & 1:
                    parts[index[m.node_id]] = (pos, pos + face_bits)
                if m.kind == "body" and h.paramset & 2:
                    start = pos + (face_bits if h.paramset & 1 else 0)
                    parts[index[m.node_id]] = (start, start + body_bits)
            f = p.frame + offset
            at.setdefault(f, []).append((h, bits, parts))
            last_end = max(last_end, f + p.skip)
    frames = sorted(at)
    samples = []
    info = []
    for k, f in enumerate(frames):
        entries = at[f]
        intra = {h.is_intra for h, _, _ in entries}
        if len(intra) > 1:
            raise EncodeError(f"frame {f + first}: one node needs an intra frame, another a "
                              f"predicted one; encode with a common --intra-period")
        is_intra = intra.pop()
        active = [False] * len(nodes)
        ranges: list = [None] * len(nodes)
        for _h, b, parts in entries:
            for j, rng in parts.items():
                active[j] = True
                ranges[j] = (b, rng)
        h0 = next((h for h, _, _ in entries if h.frame_rate is not None), entries[0][0])
        nxt = frames[k + 1] if k + 1 < len(frames) else last_end + 1
        hdr = FrameHeader.from_plane(h0, active, nxt - f - 1)
        w = BitWriter()
        write_frame_header(w, hdr)
        spans: list = [None] * len(nodes)
        for j in range(len(nodes)):
            if ranges[j] is not None:
                b, (s, e) = ranges[j]
                p0 = w.pos
                w.write_bits(b[s:e])
                spans[j] = (p0, w.pos)
        w.align()
        data = w.getvalue()
        samples.append(Sample(f * delta, data, is_intra and all(active)))
        info.append({"frame": f, "is_intra": is_intra, "active": active, "spans": spans})
    if not samples[0].is_rap:
        raise EncodeError("the first BIFS-Anim frame must be intra for every node (the nodes' "
                          "first frames differ)")
    # Sync samples: intra frames that decode alone.  An FBA intra plane may rely on ranges
    # sent by an earlier one (the encoder's range_scope "stream"): such a frame is not a
    # random access point, and randomAccess = 1 promises that every RAP is.
    from .decoder import decode_bifs_anim
    kinds = {n.node_id: n.kind for n in nodes}
    check = decode_bifs_anim(EncodedStream(1, dsi, timescale, tuple(samples)), kinds,
                             bap_step_table=opts.bap_step_table)
    samples = [Sample(s.time, s.data, f["independent"] or k == 0)
               for k, (s, f) in enumerate(zip(samples, check.frames))]
    stream = EncodedStream(1, dsi, timescale, tuple(samples))
    report = {"frames": last_end + 1, "access_units": len(samples),
              "intra_frames": sum(1 for x in info if x["is_intra"]),
              "sync_samples": sum(1 for s in samples if s.is_rap),
              "bytes": stream.total_bytes, "frame_rate": fps, "timescale": timescale,
              "config_hex": dsi.hex(), "node_ids": ids,
              "fba_bytes": [len(e.data) for e in encoded]}
    return BifsAnimEncoded(stream, cfg, encoded, info, report)
