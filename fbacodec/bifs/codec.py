"""The BIFS command-stream codec (bifs.md §2-§4), bit-exact with GPAC.

:class:`BifsDecoder` turns access units (one BIFSCommandFrame each) into
:class:`~fbacodec.scene.model.AccessUnit` objects; :class:`BifsEncoder` does the reverse, making
MP4Box's encoder decisions (USE vs DEF, mask vs list, MF list vs vector, the FDP field order,
node codes and version escapes, quantisation and QP scoping, the QP14 state), so that the same
scene gives the same bytes as MP4Box.  :func:`encode_stream` / :func:`decode_stream` work on a
whole :class:`~fbacodec.scene.model.BifsStream`.

Decoder state kept across access units: DEF'd nodes (by node ID, so that later commands and USEs
resolve; a USE returns the *same* Node object), useNames, the global QP.  Reset per AU: the
active QP (back to the global one) and the QP14 state (§4.5).  Decoded nodes carry in
``Node.fields`` exactly the fields present in the bitstream.

GPAC compatibility:

* decoder ``gpac_compat=True``: GPAC's broken decoding of quantised normals and rotations (§4.6,
  unsigned sign), isLocal QPs not honoured in vector-coded MFNode fields (§4.2), and the
  end-of-AU list guard of §3.6 (unless ``gpac_list_guard=False``).  Default: the intended
  decoding.  With it, fbacodec decodes every GPAC vector exactly as GPAC's own dump.
* the list guard (``gpac_list_guard``, default = ``gpac_compat``): MF list end flags and
  node-list end flags / field indices are not read (taken as "end") once the last byte of the
  AU has been fetched (next bit at offset 1..7 of the last byte), and reads past the end give
  0 bits, as in GPAC.  **Empirical refinement of §3.6:** the guard only acts while no
  QuantizationParameter is active.  That is the one rule consistent with all of GPAC's
  vectors: ``fba_body`` AU 2 (no QP; GPAC invents ``INSERT AT N0.children[0] NULL``) versus
  ``fba_face_qp`` and ``qp_normals`` (MF list end flags at offsets 2-3 of the last byte under a
  QP, which GPAC reads normally), and the gpac-pmf note that some PMF scenes needed an appended
  byte (``pmf_body_2000`` without its extra byte ends outside its QP's scope and would be
  misread).
* encoder ``gpac_compat=True``: GPAC's swapped-atan2 coding of quantised normals/rotations
  (§4.6), its silent truncation of integers that do not fit their bit count (the QP14 quirk,
  §4.5) and its collapse of the unset node-table bounds (§4.7).  By default the encoder refuses
  (EncodeError, with the reason and the remedy) a normal/rotation GPAC's decoder would misread
  (``normal_policy="intended"`` writes the spec-consistent bits anyway), an integer that does
  not fit, and an empty quantisation range.
* encoder ``gpac_pad=True`` appends one zero byte to an AU whose last list-related flag/index
  lies at bit offset 1..7 of its last byte (QP or not: harmless), so that GPAC's decoder reads
  it right (§3.6).

QuantizationParameter nodes decoded in an MFNode field stay in the field's list (GPAC's dumper
keeps them too); SFTime values are returned as coded (GPAC adds the AU time to
startTime/stopTime on playback).

Limits (robustness against hostile input; every violation raises a positioned
:class:`~fbacodec.errors.BitstreamError`):

* node nesting depth: ``max_depth`` (default 64) nested SFNodes;
* element counts (vector-coded MF fields, routes, MultipleIndexedReplace) are checked against the
  bits remaining before anything is allocated; elements that may take 0 bits are limited to
  ``MAX_ZERO_WIDTH_ELEMENTS`` (65536); a predictive MF field's numFields to
  ``MAX_ZERO_WIDTH_ELEMENTS`` plus the bits remaining (its elements may cost almost no bits);
* strings/names are checked against the bits remaining;
* unknown node codes, USE of undefined IDs, nodes outside the expected NDT, non-compliant QP14
  states and PROTO/XReplace/3D-mesh features (:class:`~fbacodec.errors.UnsupportedError`) are
  reported with the bit position.

Predictive MF fields (§5): the decoder reads the isPredictive bit whenever the config has
usePredictiveMFField and hands the field to :mod:`fbacodec.bifs.predictive`; the encoder's
``predictive`` / ``pmf_fields`` options are described in :class:`BifsEncoder`.

Statistics (``collect_stats=True``): :class:`BifsStats` attributes every bit of every AU to
command overhead (``commands[name]``), node headers (``nodes[type]``: USE/code/DEF/mask bits),
fields (``fields[(type, field)]``: structure and values, nested nodes excluded) and padding, so
that ``commands + nodes + fields + padding == total_bits``; ``quantised_bits`` / ``raw_bits``
split the SF value bits by coding.
"""

from __future__ import annotations

from .coding import DEFAULT_MAX_DEPTH, MAX_ZERO_WIDTH_ELEMENTS, BifsStats
from .config import config_for_stream, decode_bifs_config, encode_bifs_config
from .decoder import BifsDecoder
from .encoder import BifsEncoder
from ..scene.model import AccessUnit, BifsStream, SceneReplace

__all__ = ["BifsDecoder", "BifsEncoder", "BifsStats", "encode_stream", "decode_stream",
           "DEFAULT_MAX_DEPTH", "MAX_ZERO_WIDTH_ELEMENTS"]

# ============================================================================================
# whole streams

def encode_stream(stream: BifsStream, *, use_names: bool | None = None, predictive: bool = False,
                  node_id_bits: int | None = None, gpac_compat: bool = False,
                  gpac_pad: bool = False, normal_policy: str = "refuse",
                  pmf_fields: dict | None = None, pmf_intra_mode: int | None = None,
                  collect_stats: bool = False, stats_out: list | None = None):
    """Encode ``stream`` with MP4Box's config choices (:func:`config_for_stream`).

    Returns ``(dsi, oti, aus)``: the BIFSConfig bytes, the objectTypeIndication (1 or 2) and
    one byte string per access unit.  ``use_names`` overrides every SceneReplace's useNames
    (MP4Box ``-def``).  With ``collect_stats`` the encoder's :class:`BifsStats` is appended to
    ``stats_out``."""
    predictive = predictive or pmf_fields is not None
    cfg = config_for_stream(stream, use_names=bool(use_names), predictive=predictive,
                            node_id_bits=node_id_bits)
    enc = BifsEncoder(cfg, gpac_compat=gpac_compat, gpac_pad=gpac_pad, predictive=predictive,
                      pmf_fields=pmf_fields, pmf_intra_mode=pmf_intra_mode,
                      normal_policy=normal_policy, collect_stats=collect_stats)
    aus = []
    for au in stream.access_units:
        if use_names is not None:
            cmds = [SceneReplace(c.root, c.routes, use_names) if isinstance(c, SceneReplace)
                    else c for c in au.commands]
            au = AccessUnit(au.time, cmds, au.is_rap)
        aus.append(enc.encode_au(au))
    if collect_stats and stats_out is not None:
        stats_out.append(enc.stats)
    return encode_bifs_config(cfg), cfg.version, aus


def decode_stream(dsi: bytes, oti: int, aus, *, timescale: int = 1000, gpac_compat: bool = False,
                  gpac_list_guard: bool | None = None,
                  max_depth: int = DEFAULT_MAX_DEPTH) -> BifsStream:
    """Decode a whole stream: ``aus`` is a list of ``(time, bytes)`` (or ``(time, bytes,
    is_rap)``) in decoding order."""
    cfg = decode_bifs_config(dsi, oti)
    dec = BifsDecoder(cfg, gpac_compat=gpac_compat, gpac_list_guard=gpac_list_guard,
                      max_depth=max_depth)
    out = BifsStream(cfg, timescale=timescale)
    for item in aus:
        t, data = item[0], item[1]
        au = dec.decode_au(data, t)
        if len(item) > 2:
            au.is_rap = bool(item[2])
        out.access_units.append(au)
    return out

