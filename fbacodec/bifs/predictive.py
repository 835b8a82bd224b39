"""Predictive MF field coding (PMF, usePredictiveMFField; bifs.md §5), decoder and encoder.

Layering: the arithmetic coding step and the adaptive model are those of
:mod:`fbacodec.entropy.sac` (``Model``, ``SacDecoder.decode``, ``SacEncoder.encode``; bifs.md
5.3-5.5 is the same coder); this module adds what is specific to BIFS (bifs.md 5.4/5.5):

* the segment layout of intraModes 0, 1, 2 (and 3, decoded as GPAC does);
* GPAC's rewinds: "AA end" moves the read position back by 14 - skip bits, "AA leave" by
  16 - skip (``skip`` = look-ahead bits read past the end of the AU, accumulated over the field;
  no move when skip >= 14/16), and only if a bit was fetched since the last rewind;
* the intraMode 2 flag bit, "AA restart" and its late zero-counter clear;
* the look-ahead failure (5.6): :func:`lookahead_failures` / :func:`padding_fix`.

Public API
----------
``PmfContext(category, nbits, ncomp, bmin=(), bmax=(), int_offset=None, field_type=None,
max_fields=2**21)``: the coding context of one field; ``context_for(state, fielddef)`` builds
it from the codec state's active QP.
``decode_predictive_mf(reader, ctx, info=None) -> list``: reads a field that follows
``isPredictive = 1`` (ints with the offset applied, or float32 values / tuples).
``encode_predictive_mf(writer, codes, ctx, intra_mode=None, *, intra_interval, intra_at,
comp_nbits, comp_min, updates) -> PmfEncodeResult | None``: writes one from quantised codes
(without the isPredictive bit); None = not codable predictively, code it plainly.
``PmfSegment`` (a decoder rewind whose look-ahead may leave the field),
``lookahead_failures(bits, segments)``, ``padding_fix(bits, segments, used_bits)``: the AU-level
check of 5.6 (how many FF bytes to append, or None = re-code).
``decode_field`` / ``encode_field``: the glue :mod:`fbacodec.bifs.codec` calls.
"""

from __future__ import annotations

from dataclasses import dataclass, field as dc_field
from typing import Sequence

import numpy as np
from bitarray import bitarray

from .. import native
from ..bits import BitReader, BitWriter, bitsize
from ..entropy.sac import TOP, Model, SacDecoder, SacEncoder
from ..errors import BitstreamError, EncodeError, EndOfStreamError, UnsupportedError
from . import quant as Q
from .coding import MAX_ZERO_WIDTH_ELEMENTS

__all__ = ["PmfContext", "PmfSegment", "PmfEncodeResult", "decode_predictive_mf",
           "encode_predictive_mf", "lookahead_failures", "padding_fix", "MAX_COMP_NBITS",
           "context_for", "decode_field", "encode_field"]

#: largest compNbBits the 16-bit coder supports (bifs.md 5.3)
MAX_COMP_NBITS = 13
ZMAX = 22
#: zero run a segment may end with before its look-ahead can trip (bifs.md 5.6)
W_END = 14      # "AA end": the decoder has fetched 14 bits past the segment
W_LEAVE = 16    # "AA leave" after the last predicted value of intraMode 2


@dataclass
class PmfContext:
    """The coding context of a predictive field, as for its plain coding (bifs.md 5.1).

    ``category`` (Q), ``nbits`` (QNbBits), ``ncomp`` (components per element: 1 MFFloat/MFInt32,
    2 MFVec2f, 3 MFVec3f/MFColor); float fields: ``bmin``/``bmax`` per component (after the QP
    intersection, :func:`fbacodec.bifs.quant.type_on`); integer fields (categories 13, 14):
    ``int_offset`` (node-table minimum, e.g. -1 for coordIndex) and no bounds.
    ``max_fields``: the largest numFields the decoder accepts (elements may cost 0 bits, so
    this bounds memory and time on hostile input); the decoder also limits numFields to
    ``MAX_ZERO_WIDTH_ELEMENTS`` (65536) plus the bits remaining after numFields.
    """

    category: int
    nbits: int
    ncomp: int
    bmin: tuple = ()
    bmax: tuple = ()
    int_offset: int | None = None
    field_type: str | None = None
    max_fields: int = 1 << 21

    @property
    def is_int(self) -> bool:
        return self.int_offset is not None

    @property
    def nbounds(self) -> int:
        """Number of compMin values / models: 3 for category 1, 2 for category 2, else 1."""
        return 3 if self.category == 1 else 2 if self.category == 2 else 1

    def bound_of(self, c: int) -> int:
        return c if self.nbounds > 1 else 0

    def check(self, exc=EncodeError, pos=None, what=None):
        """Raise ``exc`` (EncodeError, or a BitstreamError class given the bit ``pos`` and
        stream name ``what``) if this context cannot be coded predictively."""
        def fail(msg, **kw):
            if issubclass(exc, BitstreamError):
                return exc(msg, pos, what=what, **kw)
            return exc(msg)
        if self.category in (9, 10):
            raise UnsupportedError(
                "predictive normals/rotations (categories 9, 10) are not supported: GPAC's "
                "decoder of them is untested and wrong for intra values (bifs.md 5.2)", pos,
                what=what)
        if not 1 <= self.ncomp <= 3:
            raise fail(f"predictive MF field with {self.ncomp} components (1..3 expected)")
        if self.nbounds > 1 and self.ncomp != self.nbounds:
            raise fail(f"category {self.category} needs {self.nbounds} components, "
                       f"got {self.ncomp}")
        if not 0 <= self.nbits <= 31:
            raise fail(f"predictive MF field QNbBits {self.nbits} outside 0..31",
                       expected="0..31", found=self.nbits)
        if not self.is_int and (len(self.bmin) < self.ncomp or len(self.bmax) < self.ncomp):
            raise fail("float predictive field needs bmin/bmax per component")

    def reconstruct(self, codes) -> list:
        """Field values from codes (n x ncomp ints), as the decoder rebuilds them (5.2)."""
        arr = np.asarray(codes, dtype=np.int64).reshape(-1, self.ncomp)
        if self.is_int:
            return (arr[:, 0] + int(self.int_offset)).tolist()
        vals = Q.pmf_dequantize_array(arr, self.bmin[:self.ncomp], self.bmax[:self.ncomp],
                                      self.nbits)
        if self.ncomp == 1:
            return vals[:, 0].tolist()
        return [tuple(row) for row in vals.tolist()]


@dataclass(slots=True)
class PmfSegment:
    """A rewind of the decoder ("AA end"/"AA leave") after a segment or an intra flag, whose
    look-ahead may reach past the field (bifs.md 5.4, 5.6).

    ``end``: bit offset (in the writer) just after the segment / flag; ``tail_zeros``: the
    encoder's zero counter there (T; 0 after a flag); ``window``: the look-ahead bits the
    decoder has fetched beyond ``end`` (14 for AA end, 16 for AA leave); ``final``: the last
    rewind of the field."""

    end: int
    tail_zeros: int
    window: int
    final: bool = True

    def trips(self, bits, end: int | None = None) -> bool:
        """True if GPAC's decoder misreads this rewind given the bits that follow (``bits``:
        bitarray of the AU; past ``end``, default its length, the decoder reads 0):

        * a zero run of 22 in the look-ahead (T + min(L, window - 1) >= 22, L = zero bits
          after ``end``): a failed fetch or a stuffing bit swallowed (bifs.md 5.6);
        * a rewind that is not the field's last one with look-ahead bits past the end of the
          AU: GPAC's skip counter is never reset within a field, so every later rewind would
          move back too little (bifs.md 5.4).
        """
        stop = len(bits) if end is None else end
        if not self.final and self.end + self.window > stop:
            return True
        need = ZMAX - self.tail_zeros           # zero look-ahead bits that make it trip
        if need <= 0:
            return True
        if need > self.window - 1:
            return False
        lo = self.end
        hi = min(lo + need, stop)
        if hi > lo and bits.find(1, lo, hi) >= 0:
            return False
        return True                              # zeros up to `need` bits (or the end)


@dataclass
class PmfEncodeResult:
    """What :func:`encode_predictive_mf` wrote."""

    intra_mode: int
    comp_nbits: int
    comp_min: tuple
    intra_interval: int | None
    intra_at: list                 # indices coded intra after index 0 (modes 1, 2)
    start: int                     # writer offset of the field (after isPredictive)
    end: int                       # writer offset after the field
    segments: list                 # PmfSegment whose look-ahead leaves the field (check per AU)
    layout: list = dc_field(default_factory=list)
    # (kind, offset just after it) for every segment and intra flag: "seg" (intraModes 0/1),
    # "seg2" (a predicted value of intraMode 2), "flag1" (an intraMode 2 intra flag)


# --- look-ahead checks (bifs.md 5.6) ----------------------------------------------------------

def lookahead_failures(bits, segments: Sequence[PmfSegment], end: int | None = None) -> list:
    """The segments of ``segments`` whose decoder look-ahead trips on ``bits`` (the finished
    AU as a bitarray, padding and appended bytes included; past ``end``, default its length,
    bits read as 0).  An empty list: GPAC decodes the predictive fields exactly."""
    return [s for s in segments if s.trips(bits, end)]


def padding_fix(bits, segments: Sequence[PmfSegment], used_bits: int) -> int | None:
    """How many 0xFF bytes to append after the zero byte-alignment of an AU whose command
    frame ends at bit ``used_bits`` so that no rewind of ``segments`` trips: 0 if the AU as
    written (zero padding, nothing appended) is fine, 1..3 if that many FF bytes fix it, None
    if no padding can (the field must be re-coded: plainly or with other parameters)."""
    aligned = (used_bits + 7) // 8 * 8
    padded = bits[:used_bits] + bitarray(aligned - used_bits)
    padded[used_bits:] = 0
    for k in range(4):
        if not lookahead_failures(padded, segments):
            return k
        padded.extend([1] * 8)
    return None


# --- decoder -----------------------------------------------------------------------------------

class _AADecoder(SacDecoder):
    """``SacDecoder`` with GPAC's raw rewinds and the BIFS bookkeeping.

    Tracks the raw read position itself (segment start + fetched + stuffing bits consumed), so
    that "AA end"/"AA leave" can move back by exactly 14/16 - skip raw bits as GPAC does, and
    records every failed stuffing check (a 0 where a stuffing 1 is due)."""

    def __init__(self, reader):
        super().__init__(reader, past_end="zero")
        self.open = False
        self.seg_start = reader.pos
        self.consumed = 0
        self.failures = []       # (fetch index, raw bit position, in_restart)
        self.in_restart = False
        self.swallowed = []      # raw positions of stuffing bits consumed

    def begin(self):
        """AA start."""
        self.seg_start = self.reader.pos
        self.consumed = 0
        self.failures = []
        self.swallowed = []
        self.start()
        self.open = True

    def fetch(self):
        if self.zero_run == ZMAX:
            raw = self.seg_start + self.fetched + self.consumed
            r = self.reader
            b = r.bits[raw] if raw < r.end else 0
            if b:
                self.consumed += 1
                self.swallowed.append((self.fetched + 1, raw))
            else:
                self.failures.append((self.fetched + 1, raw, self.in_restart))
        return super().fetch()

    def raw_pos(self) -> int:
        return self.seg_start + self.fetched + self.consumed

    def rewind(self, window: int, what: str):
        """AA end (window 14) / AA leave (16): GPAC's rewind of window - skip raw bits."""
        if not self.open:
            return
        self.open = False
        r = self.reader
        for idx, pos, restart in self.failures:
            if restart and idx > self.fetched - 2:
                continue       # a failed fetch in the final restart is harmless (GPAC, 5.6)
            raise BitstreamError(
                "missing stuffing bit in predictive MF field arithmetic data"
                + (" (in the decoder's look-ahead after the segment: GPAC fails here too)"
                   if idx > self.fetched - window else ""), pos,
                expected="1 after 22 zero bits", found=0, what=r.what)
        raw = self.raw_pos()
        real = min(raw, r.end)
        land = real if self.skip >= window else real - (window - self.skip)
        seg_end = raw - window   # where the segment ends if the look-ahead had no stuffing
        if seg_end > r.end:
            raise EndOfStreamError(f"truncated: predictive MF field {what} runs past the end "
                                   f"of the data", r.end, what=r.what)
        r.pos = max(land, 0)

    def flag(self) -> int:
        """The intraMode 2 isIntra flag: the oldest bit of the window, then one fetch."""
        b = self.code >> 15
        self.code = ((self.code << 1) | self.fetch()) & TOP
        self.open = True
        return b

    def restart(self):
        """AA restart (intraMode 2 after a predicted value): two fetches, then reset; the zero
        counter is cleared only after the fetches (bifs.md 5.5)."""
        self.in_restart = True
        try:
            for _ in range(2):
                self.code = ((self.code << 1) | self.fetch()) & TOP
        finally:
            self.in_restart = False
        self.low = 0
        self.high = TOP
        self.zero_run = 0


def _read_comp_min(r: BitReader, ctx: PmfContext) -> list:
    half = 1 << ctx.nbits
    return [r.read(ctx.nbits + 1, "compMin") - half for _ in range(ctx.nbounds)]


def _read_comp_nbits(r: BitReader) -> int:
    pos = r.pos
    nb = r.read(5, "compNbBits")
    if nb > MAX_COMP_NBITS:
        raise r.error("predictive MF field compNbBits too large for the 16-bit arithmetic coder",
                      pos=pos, expected=f"<= {MAX_COMP_NBITS}", found=nb)
    return nb


def _read_interval(r: BitReader) -> int:
    pos = r.pos
    k = r.read(5, "intraInterval bits")
    iv = r.read(k, "intraInterval")
    if iv == 0:
        raise r.error("predictive MF field intraInterval 0 (GPAC divides by zero)", pos=pos,
                      expected=">= 1", found=0)
    return iv


def decode_predictive_mf(reader: BitReader, ctx: PmfContext, info: dict | None = None) -> list:
    """Decode a predictive MF field (bifs.md 5.2); ``reader`` is just after isPredictive = 1.

    Returns the field values: ints (offset applied) for integer fields, float32 values
    (ncomp 1) or tuples of float32 values, reconstructed with :func:`quant.pmf_dequantize`.
    On return ``reader.pos`` is just after the field, where GPAC resumes.  ``info`` (a dict),
    if given, receives the coding parameters: ``intra_mode``, ``n``, the initial ``comp_nbits``,
    ``comp_min`` and ``intra_interval`` (later values are in ``updates``), ``intra_at``,
    ``updates``, ``codes``, ``segments``
    (reader offsets after each rewind), ``skip``, ``start``, ``end``.
    Bad streams raise a positioned :class:`BitstreamError` (EndOfStreamError when truncated).
    """
    r = reader
    ctx.check(BitstreamError, r.pos, r.what)
    start = r.pos
    nb = r.read(5, "numFields bits")
    npos = r.pos
    n = r.read(nb, "numFields")
    if n == 0:
        raise r.error("predictive MF field with numFields 0 (GPAC crashes on it)", pos=npos,
                      expected=">= 1", found=0)
    # Elements may cost (almost) no bits (intraMode 3, compNbBits 0, a skewed adaptive model),
    # so the remaining bits alone do not bound numFields: the documented limit is
    # MAX_ZERO_WIDTH_ELEMENTS plus one element per remaining bit (and ctx.max_fields).
    limit = min(ctx.max_fields, MAX_ZERO_WIDTH_ELEMENTS + max(r.remaining(), 0))
    if n > limit:
        raise r.error(f"predictive MF field numFields {n} above the decoder's limit for "
                      f"{r.remaining()} bits left ({MAX_ZERO_WIDTH_ELEMENTS} + 1 per bit)",
                      pos=npos, expected=f"<= {limit}", found=n)
    mode = r.read(2, "intraMode")
    interval = None
    if mode == 1:
        interval = _read_interval(r)
    ncomp = ctx.ncomp
    qn = ctx.nbits
    comp_nbits = 0
    comp_min = [0] * ctx.nbounds
    if mode != 3:
        comp_nbits = _read_comp_nbits(r)
        comp_min = _read_comp_min(r, ctx)
    init = (comp_nbits, list(comp_min), interval)
    bof = [ctx.bound_of(c) for c in range(ncomp)]
    models = [Model(1 << comp_nbits) for _ in range(ctx.nbounds)]
    rows = [None] * n
    intra_at = []
    updates = []
    segments = []

    def intra(k):
        row = [r.read(qn, "intra value") for _ in range(ncomp)]
        rows[k] = row
        return row

    def update(k):
        nonlocal interval, comp_nbits, comp_min, models
        upd = {}
        if mode == 1:
            interval = _read_interval(r)
            upd["interval"] = interval
        if r.read(1, "compNbBits flag"):
            comp_nbits = _read_comp_nbits(r)
            upd["compNbBits"] = comp_nbits
        if r.read(1, "compMin flag"):
            comp_min = _read_comp_min(r, ctx)
            upd["compMin"] = list(comp_min)
        models = [Model(1 << comp_nbits) for _ in range(ctx.nbounds)]
        updates.append([k, upd])

    def truncated():
        return EndOfStreamError("truncated: predictive MF field arithmetic data runs past the "
                                "end of the access unit", r.end, what=r.what)

    prev = intra(0)
    if info is None and mode in (0, 2) and n > 1:
        core = native.pmf_core()
        if core is not None:
            # the compiled core decodes the plain path; None: the code below does it all
            out = core.pmf_decode(r.bits, r.end, r.pos, n, ncomp, bof, mode, qn, comp_nbits,
                                  comp_min, prev)
            if out is not None:
                data, r.pos, _ = out
                return ctx.reconstruct(np.frombuffer(data, dtype=np.int64).reshape(n, ncomp))
    aa = _AADecoder(r)
    if n > 1:
        aa.begin()
    last_intra = True
    dec = aa.decode
    k = 1
    if mode == 3:
        # nothing is read: GPAC leaves the elements at 0 (the AA start/end pair remains)
        last_intra = n == 1
        k = n
    while k < n:
        if mode == 2:
            if aa.flag():
                aa.rewind(W_LEAVE, "segment")
                if r.read(1, "updateFlag"):
                    update(k)
                prev = intra(k)
                intra_at.append(k)
                last_intra = True
                if k < n - 1:
                    aa.begin()
            else:
                prev = [prev[c] + dec(models[bof[c]]) + comp_min[bof[c]] for c in range(ncomp)]
                rows[k] = prev
                aa.restart()
                last_intra = False
                if aa.skip > W_LEAVE:
                    raise truncated()
            k += 1
            continue
        if mode == 1 and k % interval == 0:
            aa.rewind(W_END, "segment")
            segments.append(r.pos)
            if r.read(1, "updateFlag"):
                update(k)
            prev = intra(k)
            intra_at.append(k)
            last_intra = True
            if k < n - 1:
                aa.begin()
            k += 1
            continue
        # a stretch of predicted values (up to the next intra value of intraMode 1)
        stop = n if mode == 0 else min(n, (k // interval + 1) * interval)
        cm = [comp_min[bof[c]] for c in range(ncomp)]
        if comp_nbits == 0:
            # one-symbol models cost no bits and never change: cur = prev + compMin
            steps = np.arange(1, stop - k + 1, dtype=np.int64)[:, None] * np.asarray(cm)
            rows[k:stop] = (np.asarray(prev, dtype=np.int64) + steps).tolist()
            prev = rows[stop - 1]
        else:
            mb = [models[bof[c]] for c in range(ncomp)]
            for j in range(k, stop):
                prev = [prev[c] + dec(mb[c]) + cm[c] for c in range(ncomp)]
                rows[j] = prev
                if aa.skip > W_LEAVE:
                    raise truncated()
        last_intra = False
        k = stop
    if n > 1 and not last_intra:
        aa.rewind(W_LEAVE if mode == 2 else W_END, "segment")
        segments.append(r.pos)
    if mode == 3:
        codes = np.zeros((n, ncomp), dtype=np.int64)
        codes[0] = rows[0]
    else:
        codes = np.asarray(rows, dtype=np.int64).reshape(n, ncomp)
    if info is not None:
        info.update(intra_mode=mode, n=n, comp_nbits=init[0], comp_min=init[1],
                    intra_interval=init[2], intra_at=intra_at, updates=updates,
                    codes=codes.tolist(), segments=segments, skip=aa.skip, start=start,
                    end=r.pos)
    values = ctx.reconstruct(codes)
    if mode == 3 and n > 1:
        zero = 0 if ctx.is_int else (0.0 if ncomp == 1 else (0.0,) * ncomp)
        values[1:] = [zero] * (n - 1)
    return values


# --- encoder -------------------------------------------------------------------------------

def _check_codes(codes, ctx: PmfContext) -> np.ndarray:
    arr = np.asarray(codes, dtype=np.int64)
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[1] != ctx.ncomp:
        raise EncodeError(f"predictive MF field codes must be n x {ctx.ncomp}, got shape "
                          f"{arr.shape}")
    if len(arr) == 0:
        raise EncodeError("a predictive MF field needs at least one value (numFields >= 1)")
    if len(arr) >= 1 << 31:
        raise EncodeError("too many values for a predictive MF field")
    top = (1 << ctx.nbits) - 1
    if (arr < 0).any() or (arr > top).any():
        raise EncodeError(f"predictive MF field codes must lie in 0..{top} (QNbBits "
                          f"{ctx.nbits})")
    return arr


def _bound_cols(ctx: PmfContext) -> list:
    return [[c for c in range(ctx.ncomp) if ctx.bound_of(c) == b] for b in range(ctx.nbounds)]


def _params_for(deltas: np.ndarray, ctx: PmfContext):
    """(compNbBits, compMin per bound) covering every delta row of ``deltas``."""
    if len(deltas) == 0:
        return 0, [0] * ctx.nbounds
    cmin = []
    width = 0
    for cols in _bound_cols(ctx):
        d = deltas[:, cols]
        lo = int(d.min())
        cmin.append(lo)
        width = max(width, int(d.max()) - lo)
    return bitsize(width), cmin


class _Plan:
    """An explicit coding plan: the mode, intra positions and ArrayQPUpdates."""

    def __init__(self, mode, comp_nbits, comp_min, interval=None, intra_at=(), updates=None):
        self.mode = mode
        self.comp_nbits = comp_nbits
        self.comp_min = list(comp_min)
        self.interval = interval
        self.intra_at = set(intra_at)
        self.updates = dict(updates or {})   # index -> {"interval", "compNbBits", "compMin"}


def _write_interval(w: BitWriter, iv: int):
    if not 1 <= iv < (1 << 31):
        raise EncodeError(f"intraInterval {iv} outside 1..2^31-1")
    k = bitsize(iv)
    w.write(k, 5)
    w.write(iv, k)


def _write_comp_nbits(w: BitWriter, nb: int):
    if not 0 <= nb <= MAX_COMP_NBITS:
        raise EncodeError(f"compNbBits {nb} outside 0..{MAX_COMP_NBITS} (the 16-bit coder "
                          f"cannot carry larger models, bifs.md 5.3)")
    w.write(nb, 5)


def _write_comp_min(w: BitWriter, cmin, ctx: PmfContext):
    half = 1 << ctx.nbits
    if len(cmin) != ctx.nbounds:
        raise EncodeError(f"compMin needs {ctx.nbounds} values, got {len(cmin)}")
    for m in cmin:
        if not -half <= m < half:
            raise EncodeError(f"compMin {m} does not fit QNbBits + 1 = {ctx.nbits + 1} bits")
        w.write(m + half, ctx.nbits + 1)


_LAYOUT_KINDS = ("seg", "seg2", "flag1")       # the compiled core's layout codes


class _Layout(Sequence):
    """``PmfEncodeResult.layout`` from the compiled core: the (kind, offset) pairs made on
    demand from its arrays (a list of one tuple per value would be most of the encoder's
    memory for a large field, and the codec itself never reads it)."""

    __slots__ = ("_kinds", "_offsets")

    def __init__(self, kinds: bytes, offsets: np.ndarray):
        self._kinds = kinds
        self._offsets = offsets

    def __len__(self) -> int:
        return len(self._kinds)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return list(self)[i]
        return (_LAYOUT_KINDS[self._kinds[i]], int(self._offsets[i]))

    def __iter__(self):
        return zip(map(_LAYOUT_KINDS.__getitem__, self._kinds), self._offsets.tolist())

    def __eq__(self, other) -> bool:
        return isinstance(other, Sequence) and list(self) == list(other)

    def __repr__(self) -> str:
        return repr(list(self))


def _encode_plan(arr: np.ndarray, ctx: PmfContext, plan: _Plan) -> tuple:
    """Write the field into a fresh writer.  Returns (writer, segments, intra list, layout).
    Raises EncodeError when a delta does not fit the plan's models."""
    w = BitWriter()
    n, ncomp = arr.shape
    qn = ctx.nbits
    mode = plan.mode
    if mode not in (0, 1, 2):
        raise EncodeError(f"intraMode {mode} cannot be written (0, 1, 2)")
    nb = bitsize(n)
    w.write(nb, 5)
    w.write(n, nb)
    w.write(mode, 2)
    interval = plan.interval
    if mode == 1:
        if interval is None:
            raise EncodeError("intraMode 1 needs an intraInterval")
        _write_interval(w, interval)
    comp_nbits = plan.comp_nbits
    comp_min = list(plan.comp_min)
    _write_comp_nbits(w, comp_nbits)
    _write_comp_min(w, comp_min, ctx)
    bof = [ctx.bound_of(c) for c in range(ncomp)]
    if mode in (0, 2) and not plan.updates:
        core = native.pmf_core()
        if core is not None:
            flags = np.zeros(n, dtype=np.uint8)
            if mode == 2:
                flags[[k for k in plan.intra_at if 1 <= k < n]] = 1
            out = core.pmf_encode(np.ascontiguousarray(arr, dtype=np.int64), n, ncomp, bof, mode,
                                  qn, comp_nbits, comp_min, flags.tobytes())
            if out is not None:          # None: an error the code below reports
                data, nbits, segs, kinds, offsets = out
                base = w.pos
                chunk = bitarray(endian="big")
                chunk.frombytes(data)
                del chunk[nbits:]
                w.write_bits(chunk)
                sg = np.frombuffer(segs, dtype=np.int64).reshape(-1, 4)
                segments = list(map(PmfSegment, (sg[:, 0] + base).tolist(), sg[:, 1].tolist(),
                                    sg[:, 2].tolist(), sg[:, 3].astype(bool).tolist()))
                layout = _Layout(kinds, np.frombuffer(offsets, dtype=np.int64) + base)
                return w, segments, np.flatnonzero(flags).tolist(), layout
    models = [Model(1 << comp_nbits) for _ in range(ctx.nbounds)]
    rows = arr.tolist()
    deltas = np.diff(arr, axis=0).tolist() if n > 1 else []
    segments = []
    layout = []
    intra_list = []
    enc = SacEncoder(w)

    def intra(k):
        for v in rows[k]:
            w.write(v, qn)

    def update(k):
        nonlocal interval, comp_nbits, comp_min, models
        upd = plan.updates.get(k)
        if upd is None:
            w.write(0, 1)
            return
        w.write(1, 1)
        if mode == 1:
            interval = int(upd.get("interval", interval))
            _write_interval(w, interval)
        if "compNbBits" in upd:
            w.write(1, 1)
            comp_nbits = int(upd["compNbBits"])
            _write_comp_nbits(w, comp_nbits)
        else:
            w.write(0, 1)
        if "compMin" in upd:
            w.write(1, 1)
            comp_min = [int(x) for x in upd["compMin"]]
            _write_comp_min(w, comp_min, ctx)
        else:
            w.write(0, 1)
        models = [Model(1 << comp_nbits) for _ in range(ctx.nbounds)]

    def symbols(k):
        d = deltas[k - 1]
        size = 1 << comp_nbits
        out = []
        for c in range(ncomp):
            s = d[c] - comp_min[bof[c]]
            if not 0 <= s < size:
                raise EncodeError(f"value {k}: delta {d[c]} outside the model range "
                                  f"{comp_min[bof[c]]}..{comp_min[bof[c]] + size - 1}")
            out.append(s)
        return out

    intra(0)
    if n > 1:
        enc.start()
    last_intra = True
    for k in range(1, n):
        if mode == 0 or (mode == 1 and k % interval):
            for c, s in enumerate(symbols(k)):
                enc.encode(s, models[bof[c]])
            last_intra = False
        elif mode == 1:
            enc.flush()
            segments.append(PmfSegment(w.pos, enc.tail_zeros, W_END, k == n - 1))
            layout.append(("seg", w.pos))
            update(k)
            intra(k)
            intra_list.append(k)
            last_intra = True
            if k < n - 1:
                enc.start()
        else:   # mode 2
            if k in plan.intra_at:
                enc.put_bit(1)
                layout.append(("flag1", w.pos))
                segments.append(PmfSegment(w.pos, 0, W_LEAVE, k == n - 1))
                update(k)
                intra(k)
                intra_list.append(k)
                last_intra = True
                if k < n - 1:
                    enc.clear_zero_run_after(0)      # AA start: the decoder's counter restarts
            else:
                enc.put_bit(0)
                enc.start(reset_zero_run=False)
                for c, s in enumerate(symbols(k)):
                    enc.encode(s, models[bof[c]])
                enc.flush(reset_zero_run=False)
                layout.append(("seg2", w.pos))
                if k == n - 1:
                    segments.append(PmfSegment(w.pos, enc.tail_zeros, W_LEAVE, True))
                enc.clear_zero_run_after(16)        # cleared after the restart (5.5 quirk)
                last_intra = False
    if n > 1 and not last_intra and mode != 2:
        enc.flush()
        segments.append(PmfSegment(w.pos, enc.tail_zeros, W_END, True))
        layout.append(("seg", w.pos))
    return w, segments, intra_list, layout


def _auto_plans(arr: np.ndarray, ctx: PmfContext, intra_mode):
    """Candidate plans in order of preference (bifs.md 5.5 parameter choice)."""
    n = len(arr)
    deltas = np.diff(arr, axis=0) if n > 1 else np.zeros((0, ctx.ncomp), dtype=np.int64)
    cnb, cmin = _params_for(deltas, ctx)
    plans = []
    if intra_mode in (None, 0) and cnb <= MAX_COMP_NBITS:
        plans.append(_Plan(0, cnb, cmin))
    if intra_mode in (None, 2) or (intra_mode == 0 and not plans):
        # values whose delta leaves a window of at most 2^13 codes are coded intra
        if n > 1:
            cols = _bound_cols(ctx)
            lo_b, hi_b = [], []
            for cs in cols:
                d = deltas[:, cs].ravel()
                lo, hi = np.percentile(d, [1, 99]).tolist()
                lo, hi = int(np.floor(lo)), int(np.ceil(hi))
                if hi - lo > (1 << MAX_COMP_NBITS) - 1:
                    mid = int(np.median(d))
                    lo = mid - (1 << (MAX_COMP_NBITS - 1))
                    hi = lo + (1 << MAX_COMP_NBITS) - 1
                lo_b.append(lo)
                hi_b.append(hi)
            inside = np.ones(n - 1, dtype=bool)
            for b, cs in enumerate(cols):
                d = deltas[:, cs]
                inside &= ((d >= lo_b[b]) & (d <= hi_b[b])).all(axis=1)
            pred = deltas[inside]
            cnb2, cmin2 = _params_for(pred, ctx)
            intra_at = (np.nonzero(~inside)[0] + 1).tolist()
            if cnb2 <= MAX_COMP_NBITS:
                plans.append(_Plan(2, cnb2, cmin2, intra_at=intra_at))
        else:
            plans.append(_Plan(2, 0, [0] * ctx.nbounds))
    if intra_mode == 1:
        raise EncodeError("intraMode 1 needs an explicit intra_interval")
    return plans


def _intra_schedule(n, mode, interval, intra_at, updates) -> set:
    """The indices >= 1 coded intra (intraMode 1: every interval-th, the interval changing at
    ArrayQPUpdates that carry one)."""
    if mode == 2:
        return set(intra_at or ())
    if mode != 1:
        return set()
    out = set()
    iv = int(interval)
    for k in range(1, n):
        if k % iv == 0:
            out.add(k)
            u = updates.get(k)
            if u and "interval" in u:
                iv = int(u["interval"])
                if iv < 1:
                    raise EncodeError(f"intraInterval {iv} in the update at {k} must be >= 1")
    return out


def _zero_trip_inside(s: PmfSegment, bits, field_end: int) -> bool:
    need = ZMAX - s.tail_zeros
    if need <= 0:
        return True
    if need > s.window - 1 or s.end + need > field_end:
        return False
    return bits.find(1, s.end, s.end + need) < 0


def _fits_half(cmin, ctx):
    half = 1 << ctx.nbits
    return all(-half <= m < half for m in cmin)


def encode_predictive_mf(writer: BitWriter, codes, ctx: PmfContext, intra_mode: int | None = None,
                         *, intra_interval: int | None = None, intra_at=None, comp_nbits=None,
                         comp_min=None, updates=None) -> PmfEncodeResult | None:
    """Write a predictive MF field (everything after ``isPredictive = 1``) from quantised codes.

    ``codes``: n x ncomp ints in 0..2^QNbBits-1 (a flat list for ncomp = 1): the 4.4 codes of a
    float field, or value - offset of an integer field.

    Parameters: with only ``intra_mode`` (None = choose), the encoder picks compMin (smallest
    delta per bound) and compNbBits (bit size of the delta range) as in bifs.md 5.5: intraMode
    0 when every delta fits a model of at most 13 bits, else intraMode 2 with the outlying
    values coded intra.  Explicit parameters reproduce a given stream: ``comp_nbits``,
    ``comp_min`` (per bound), ``intra_interval`` (intraMode 1), ``intra_at`` (intraMode 2:
    indices coded intra), ``updates`` (``{index: {"interval", "compNbBits", "compMin"}}`` or
    a list of ``[index, {...}]``: ArrayQPUpdates at intra values, a key present = its flag 1).
    With explicit parameters a value that does not fit raises EncodeError.

    Returns a :class:`PmfEncodeResult` (the bits are appended to ``writer``), or None without
    writing anything when the field cannot be coded predictively (automatic choice only: no
    plan fits, or a decoder look-ahead inside the field would trip, bifs.md 5.6): the caller
    then codes it plainly.  The look-ahead of the field's last segment depends on what follows:
    check the finished AU with :func:`lookahead_failures` / :func:`padding_fix` using
    ``result.segments``.
    """
    ctx.check()
    arr = _check_codes(codes, ctx)
    explicit = comp_nbits is not None or comp_min is not None or intra_at is not None \
        or updates is not None or intra_interval is not None
    if isinstance(updates, list):
        updates = {int(k): v for k, v in updates}
    if explicit:
        mode = intra_mode if intra_mode is not None else (1 if intra_interval else
                                                          2 if intra_at is not None else 0)
        if mode == 1 and (intra_interval is None or int(intra_interval) < 1):
            raise EncodeError(f"intraMode 1 needs an intraInterval >= 1, got {intra_interval}")
        if comp_nbits is None or comp_min is None:
            # defaults over the values predicted before the first update of the models' range
            n = len(arr)
            ia = _intra_schedule(n, mode, intra_interval, intra_at, updates or {})
            stop = min([k for k, u in (updates or {}).items()
                        if "compNbBits" in u or "compMin" in u] + [n])
            pred = [k for k in range(1, stop) if k not in ia]
            d = (arr[pred] - arr[[k - 1 for k in pred]]) if pred else np.zeros((0, ctx.ncomp))
            cnb, cmn = _params_for(np.asarray(d, dtype=np.int64), ctx)
            comp_nbits = cnb if comp_nbits is None else comp_nbits
            comp_min = cmn if comp_min is None else comp_min
        if isinstance(comp_min, int):
            comp_min = [comp_min] * ctx.nbounds
        plans = [_Plan(mode, int(comp_nbits), [int(x) for x in comp_min], intra_interval,
                       intra_at or (), updates)]
    else:
        plans = [p for p in _auto_plans(arr, ctx, intra_mode) if _fits_half(p.comp_min, ctx)]
    for plan in plans:
        try:
            w, segs, intra_list, layout = _encode_plan(arr, ctx, plan)
        except EncodeError:
            if explicit:
                raise
            continue
        field_end = w.pos
        # a zero run that trips a look-ahead within the field's own bits: no padding helps
        inside_bad = [s for s in segs if _zero_trip_inside(s, w.bits, field_end)]
        if inside_bad and not explicit:
            continue
        base = writer.pos
        writer.write_bits(w.bits)
        if base:        # (offsets in a fresh writer are already the field's)
            segs = [PmfSegment(s.end + base, s.tail_zeros, s.window, s.final) for s in segs]
            layout = [(kind, e + base) for kind, e in layout]
        return PmfEncodeResult(plan.mode, plan.comp_nbits, tuple(plan.comp_min), plan.interval,
                               intra_list, base, writer.pos, segs, layout)
    return None


# --- glue for fbacodec.bifs.codec ----------------------------------------------------------------

_NCOMP = {"MFFloat": 1, "MFInt32": 1, "MFVec2f": 2, "MFVec3f": 3, "MFColor": 3}


def context_for(state, f, pos: int | None = None, what: str | None = None,
                decoding: bool = False) -> PmfContext:
    """The :class:`PmfContext` of node field ``f`` (a ``nodetables.FieldDef``) under the codec
    state's active QP (``state._quant_info``, bifs.md 4.1/4.3/5.1).  A field that cannot be
    predictive raises EncodeError, or with ``decoding`` a BitstreamError at ``pos``."""

    def fail(msg):
        if decoding:
            return BitstreamError(msg, pos, what=what)
        return EncodeError(msg)

    ncomp = _NCOMP.get(f.type)
    if ncomp is None:
        raise fail(f"{f.name} ({f.type}) cannot be coded predictively (bifs.md 5.1)")
    qi = state._quant_info(f, f.sftype)
    if qi is None:
        raise fail(f"{f.name}: predictive MF field without an active quantisation category "
                   f"(GPAC fails on it, bifs.md 5.1)")
    cat, nbits, bmin, bmax, offset = qi
    if cat in (13, 14):
        if f.type != "MFInt32":
            raise fail(f"{f.name}: integer quantisation category {cat} on {f.type}")
        if bmin is None and f.quant is not None:
            offset = int(f.quant.min)     # QP14 count 0: the offset still applies (all -1)
        return PmfContext(cat, nbits, 1, int_offset=offset, field_type=f.type)
    if f.type == "MFInt32":
        raise fail(f"{f.name}: float quantisation category {cat} on MFInt32")
    return PmfContext(cat, nbits, ncomp, bmin=tuple(bmin[:ncomp]), bmax=tuple(bmax[:ncomp]),
                      field_type=f.type)


def decode_field(decoder, r: BitReader, node, f, pos: int, info: dict | None = None) -> list:
    """Called by ``BifsDecoder`` after an isPredictive bit of 1 (at ``pos``).  A coordIndex
    whose QP14 count is 0 (after a predictive Coordinate.point, 5.1) is parsed with QNbBits 0,
    as GPAC does (every value -1).  ``info``: as for :func:`decode_predictive_mf`."""
    ctx = context_for(decoder.s, f, pos, r.what, decoding=True)
    return decode_predictive_mf(r, ctx, info)


_COORD_NODES = ("Coordinate", "Coordinate2D")


def _field_options(opts: dict, node, fname: str):
    per = opts.get("fields") or {}
    for key in ((node.node_id, fname), (node.name, fname), (node.type, fname)):
        if key[0] is not None and key in per:
            return per[key]
    return None


def encode_field(encoder, w: BitWriter, node, f, values) -> bool:
    """Called by ``BifsEncoder`` for an MF field when predictive coding is on: writes
    isPredictive = 1 and the field and returns True, or writes nothing and returns False
    (the field is then coded plainly).

    Eligible: MFFloat/MFInt32/MFVec2f/MFVec3f/MFColor node fields with a quantisation category
    that is on under the active QP (not normals/rotations, bifs.md 5.1).  Options, from
    ``encoder.pmf_options`` (a dict):

    * ``intra_mode``: None (choose, default), 0 or 2;
    * ``only_if_smaller``: code predictively only when that is shorter than the plain coding;
    * ``fields``: ``{(node_id | DEF name | node type, field name): spec}`` per field, spec =
      False (plain), True (predictive, automatic parameters) or a dict of
      :func:`encode_predictive_mf` keyword arguments.

    * ``coord_points``: ``"try"`` (default) or ``"protect"``, see below.

    QP14 quirk (5.1): a predictive ``Coordinate.point`` does not set the coordinate count of
    the index fields.  With ``coord_points="protect"`` a Coordinate/Coordinate2D ``point``
    whose count the QP14 state would store is coded plainly (unless its ``fields`` spec says
    otherwise); with ``"try"`` it is coded predictively and the caller must re-encode the AU
    with it plain if an index field then has no count (this function cannot see whether one
    follows; a Coordinate DEF'd here and reached by USE from the IndexedFaceSet that has the
    index fields is fine, as in vector pmf_body_2000).

    Every rewind whose look-ahead leaves the field is appended to ``encoder.pmf_segments`` (AU
    bit offsets): after finishing the AU call :func:`padding_fix` (or
    :func:`lookahead_failures`) on it, and reset the list per AU.
    """
    if not values or f.type not in _NCOMP:
        return False
    opts = getattr(encoder, "pmf_options", None) or {}
    spec = _field_options(opts, node, f.name)
    if spec is False:
        return False
    s = encoder.s
    if (spec is None and opts.get("coord_points", "try") == "protect"
            and node.type in _COORD_NODES and f.name == "point"
            and s.active_qp is not None and s.storing_coord and not s.coord_stored):
        return False          # 5.1: a predictive point here would store a coordinate count of 0
    try:
        ctx = context_for(s, f)
    except EncodeError:
        return False
    if ctx.category in (9, 10) or (ctx.category == 14 and ctx.nbits == 0):
        return False
    try:
        if ctx.is_int:
            codes = Q.int_code_array([int(v) for v in values], ctx.int_offset, ctx.nbits)
        else:
            vals = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
            if vals.shape[1] != ctx.ncomp:
                return False
            codes = Q.quantize_array(vals, ctx.bmin, ctx.bmax, ctx.nbits)
    except (EncodeError, ValueError, TypeError):
        return False
    tmp = BitWriter()
    if isinstance(spec, dict):
        res = encode_predictive_mf(tmp, codes, ctx, **spec)
    else:
        res = encode_predictive_mf(tmp, codes, ctx, opts.get("intra_mode"))
    if res is None:
        return False
    if opts.get("only_if_smaller") and spec is None:
        n = len(values)
        per = n * ctx.ncomp * ctx.nbits
        plain = 1 + (n + 1 + per if bitsize(n) + 5 > n + 1 else 1 + 5 + bitsize(n) + per)
        if tmp.pos >= plain:
            return False
    base = w.pos + 1
    w.write(1, 1)                                   # isPredictive
    w.write_bits(tmp.bits)
    segs = getattr(encoder, "pmf_segments", None)
    if segs is None:
        segs = []
        try:
            encoder.pmf_segments = segs
        except AttributeError:
            segs = None
    if segs is not None:
        segs.extend(PmfSegment(sg.end + base, sg.tail_zeros, sg.window, sg.final)
                    for sg in res.segments)
    return True
