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
* the list guard (``gpac_list_guard``, default = ``gpac_compat``): the end flags of MF lists of
  values (not MFNode) are not read (taken as "end") once the last byte of the AU has been
  fetched (next bit at offset 1..7 of the last byte), and reads past the end give 0 bits, as in
  GPAC.  Node-list and MFNode end flags are read as any other bit; a new node whose v1 node
  type would be read inside the last byte is NULL (GPAC's node decoder reads nothing then).
  **Empirical refinement of §3.6** (docs/bifs-nodes.md): the list guard only acts while no
  QuantizationParameter is active, and only on lists of values.  That is the one rule
  consistent with all of GPAC's vectors:
  ``fba_body`` AU 2 (an MFInt32 list, no QP; GPAC invents ``INSERT AT N0.children[0] NULL``)
  versus ``fba_face_qp`` and ``qp_normals`` (MF list end flags at offsets 2-3 of the last byte
  under a QP, which GPAC reads normally), the suite scenes ``bifs-media-imagetexture-no-od``,
  ``-sound-spatialize`` and ``bifs-command-global-qp`` (node-list and MFNode end flags in the
  last byte, no QP, read normally by GPAC) and the suite's command buffers whose MFURL list
  ends in their last byte (GPAC cannot decode them).
* encoder ``gpac_compat=True``: GPAC's swapped-atan2 coding of quantised normals/rotations
  (§4.6), its silent truncation of integers that do not fit their bit count (the QP14 quirk,
  §4.5) and its collapse of the unset node-table bounds (§4.7).  By default the encoder refuses
  (EncodeError, with the reason and the remedy) a normal/rotation GPAC's decoder would misread
  (``normal_policy="intended"`` writes the spec-consistent bits anyway), an integer that does
  not fit, and an empty quantisation range.
* encoder ``gpac_pad=True`` appends one zero byte to an AU whose last list-related flag/index
  lies at bit offset 1..7 of its last byte (QP or not, node list or not: more often than the
  guard needs, harmless), so that GPAC's decoder reads it right (§3.6).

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
  states and unsupported features (PROTO interface quantisation, 3D mesh coding:
  :class:`~fbacodec.errors.UnsupportedError`) are reported with the bit position.

Predictive MF fields (§5): the decoder reads the isPredictive bit whenever the config has
usePredictiveMFField and hands the field to :mod:`fbacodec.bifs.predictive`; the encoder's
``predictive`` / ``pmf_fields`` options are described in :class:`BifsEncoder`.

Statistics (``collect_stats=True``, or ``encode_stream(..., stats=BifsStats())``):
:class:`BifsStats` attributes every bit of every AU to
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
from ..containers.stream import EncodedStream, Sample
from ..scene.model import AccessUnit, BifsStream, SceneReplace

__all__ = ["BifsDecoder", "BifsEncoder", "BifsStats", "encode_stream", "decode_stream",
           "DEFAULT_MAX_DEPTH", "MAX_ZERO_WIDTH_ELEMENTS"]

# ============================================================================================
# whole streams

def encode_stream(stream: BifsStream, *, use_names: bool | None = None, predictive: bool = False,
                  node_id_bits: int | None = None, gpac_compat: bool = False,
                  gpac_pad: bool = False, normal_policy: str = "refuse",
                  pmf_fields: dict | None = None, pmf_intra_mode: int | None = None,
                  stats: BifsStats | None = None) -> EncodedStream:
    """Encode ``stream`` with MP4Box's config choices (:func:`config_for_stream`).

    Returns the :class:`~fbacodec.containers.stream.EncodedStream`: objectTypeIndication (1 or
    2), the BIFSConfig bytes, the stream's timescale and one Sample per access unit (its time
    and random-access flag from the AU).  ``use_names`` overrides every SceneReplace's useNames
    (MP4Box ``-def``).  ``stats``: a :class:`BifsStats` that the encoder fills in (every bit
    attributed, see the module notes)."""
    predictive = predictive or pmf_fields is not None
    cfg = config_for_stream(stream, use_names=bool(use_names), predictive=predictive,
                            node_id_bits=node_id_bits)
    enc = BifsEncoder(cfg, gpac_compat=gpac_compat, gpac_pad=gpac_pad, predictive=predictive,
                      pmf_fields=pmf_fields, pmf_intra_mode=pmf_intra_mode,
                      normal_policy=normal_policy, collect_stats=stats is not None)
    samples = []
    for au in stream.access_units:
        if use_names is not None:
            cmds = [SceneReplace(c.root, c.routes, use_names, c.protos)
                    if isinstance(c, SceneReplace)
                    else c for c in au.commands]
            au = AccessUnit(au.time, cmds, au.is_rap)
        samples.append(Sample(int(au.time), enc.encode_au(au), bool(au.is_rap)))
    if stats is not None:                # the caller's object, filled with the encoder's counts
        vars(stats).update(vars(enc.stats))
    return EncodedStream(cfg.version, encode_bifs_config(cfg), stream.timescale, samples)


def decode_stream(encoded: EncodedStream, *, gpac_compat: bool = False,
                  gpac_list_guard: bool | None = None,
                  max_depth: int = DEFAULT_MAX_DEPTH) -> BifsStream:
    """Decode a whole stream (its access units in decoding order) into a scene."""
    cfg = decode_bifs_config(encoded.dsi, encoded.oti)
    dec = BifsDecoder(cfg, gpac_compat=gpac_compat, gpac_list_guard=gpac_list_guard,
                      max_depth=max_depth)
    out = BifsStream(cfg, timescale=encoded.timescale)
    for sample in encoded.samples:
        au = dec.decode_au(sample.data, sample.time)
        au.is_rap = bool(sample.is_rap)
        out.access_units.append(au)
    return out
