"""The 16-bit adaptive arithmetic coder ("SAC", ITU-T H.263 Annex E style).

Shared by the FBA stream (``fba-stream.md`` §5) and BIFS predictive MF fields (``bifs.md`` §5.3-5.5).
Both use the same frequency model, the same coding step and the same zero-run stuffing (a ``1`` is
inserted after 22 consecutive ``0`` bits of arithmetic-coded data); they differ only in how a
segment ends and what happens past the end of the data.

Model
    :class:`Model` ``(n, adaptive=True)``: symbols ``0..n-1``, all frequencies 1 at creation and at
    :meth:`Model.reset`.  ``freq`` and the descending ``cum`` (``cum[0]`` = total, ``cum[n]`` = 0,
    symbol s owns ``[cum[s+1], cum[s])``) are computed snapshots (lists); internally the model keeps a
    Fenwick tree so that search and update cost O(log n) instead of O(n) (real FBA alphabets are
    120 t + 1 wide and the symbols sit in the middle).  ``update(s)`` rescales (halving, rounding
    up) when the total equals ``MAX_FREQUENCY`` = 16383 exactly, then counts s.  A non-adaptive
    (intra) model never changes.

Encoder
    :class:`SacEncoder` ``(writer)``: ``start()`` opens a segment, ``encode(s, model)`` codes one
    symbol (and updates an adaptive model), ``put_bit(b)`` writes one bit through the stuffing (the
    BIFS intraMode 2 flag bits), ``flush()`` closes the segment (>= 2 bits) and returns the number of
    bits the segment produced (also in ``segment_bits``; ``tail_zeros`` is the zero run the segment
    ended with, the ``T`` of bifs.md 5.6).  ``zero_run`` is the live stuffing counter.
    BIFS hooks: ``start(reset_zero_run=False)`` / ``flush(reset_zero_run=False)`` keep the counter
    running across a segment boundary, ``clear_zero_run_after(k)`` clears it after k more delivered
    (non-stuffing) bits (the intraMode 2 quirk of bifs.md 5.5: ``clear_zero_run_after(16)`` right after
    the flush of a predicted value); the counter is also writable.

Decoder
    :class:`SacDecoder` ``(reader, past_end="error" | "zero")``: ``start()`` resets and fetches the 16
    look-ahead bits, ``decode(model) -> int``, ``end_segment(lookahead=14)`` moves ``reader.pos`` to
    just after the (N - lookahead)-th bit fetched since ``start()`` (N = bits fetched; stuffing bits
    are skipped in the count, so this is the robust rewind of fba-stream-notes item 1) and returns
    that position.  A stuffing violation (a ``0`` where a stuffing ``1`` is due) is recorded, not
    raised, when it happens: it raises :class:`BitstreamError` (with its bit position) only if it
    lies inside the segment, i.e. at or before the landing bit.  Past the end of the data
    (``reader.end``) a fetch delivers 0 and increments ``skip``; with ``past_end="error"`` (FBA) a
    segment that needs such a bit raises :class:`EndOfStreamError` (look-ahead bits past the end are
    fine, so a segment ending in the last 14 bits decodes); with ``past_end="zero"`` (BIFS 5.4) it is
    never an error and ``end_segment`` clamps the landing position to ``reader.end`` (GPAC's
    "rewind 14 - skip bits").  Errors are raised eagerly once a violation lies >= 16 fetches back
    (it is then inside any segment), so garbage input costs bounded time.
    BIFS hooks: ``fetch()`` takes one bit through stuffing/past-end handling (the AA flag bit and
    the "AA restart" of intraMode 2 are ``flag = code >> 15; code = ((code << 1) | fetch()) & 0xFFFF``
    and two such fetches followed by ``low, high, zero_run = 0, TOP, 0``); the state ``code``,
    ``low``, ``high``, ``zero_run``, ``fetched`` (bits since ``start()``) and ``skip`` (never reset by
    ``start()``: reset it per field, bifs.md 5.4) are plain attributes;
    ``end_segment(lookahead=16)`` is the "AA leave".  Subclasses may override ``fetch``.

Speed: ``encode``/``decode`` work on ``writer.bits`` / ``reader.bits`` directly; nothing in the
renormalisation loop calls a method except on the rare stuffing / past-end paths.
"""

from __future__ import annotations

from bitarray.util import ba2int

from ..errors import BitstreamError, EncodeError, EndOfStreamError

__all__ = ["Model", "intra_model", "SacEncoder", "SacDecoder", "TOP", "Q1", "Q2", "Q3", "MAX_FREQUENCY",
           "ZERO_RUN_LIMIT", "DECODER_LOOKAHEAD", "SEGMENT_REWIND"]

TOP = 65535
Q1 = 16384
Q2 = 32768
Q3 = 49152
MAX_FREQUENCY = 16383
ZERO_RUN_LIMIT = 22
DECODER_LOOKAHEAD = 16
SEGMENT_REWIND = 14

_UNIFORM_TREES: dict[int, list[int]] = {}


def _uniform_tree(n: int, size: int) -> list[int]:
    """A Fenwick tree (1-based, ``size`` = power of two >= n, zero padding) for freq = [1] * n."""
    t = _UNIFORM_TREES.get(n)
    if t is None:
        # tree[i] covers indices (i - lowbit(i), i]; count the real ones among them
        t = [0] + [max(0, min(i, n) - i + (i & -i)) for i in range(1, size + 1)]
        if n <= 8192:
            _UNIFORM_TREES[n] = t
    return t[:]


class Model:
    """Frequency model of an n-symbol alphabet (fba-stream.md §5.1, bifs.md §5.3)."""

    __slots__ = ("n", "adaptive", "total", "_uniform", "_freq", "_tree", "_size", "_top")

    def __init__(self, n: int, adaptive: bool = True):
        n = int(n)
        if n < 1:
            raise ValueError(f"a model needs at least one symbol, got n = {n}")
        self.n = n
        self.adaptive = bool(adaptive)
        self._size = 1 << (n - 1).bit_length()     # power of two >= n
        self._top = self._size >> 1                 # first descent step (tree[size] = total)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: every frequency 1."""
        self.total = self.n
        self._uniform = True        # freq all 1: closed forms, no tree yet
        self._freq = None
        self._tree = None

    # -- snapshots ----------------------------------------------------------------------------
    @property
    def freq(self) -> list[int]:
        return [1] * self.n if self._uniform else list(self._freq)

    @property
    def cum(self) -> list[int]:
        """Descending cumulative frequencies, length n + 1."""
        f = self.freq
        out = [0] * (self.n + 1)
        acc = 0
        for k in range(self.n - 1, -1, -1):
            acc += f[k]
            out[k] = acc
        return out

    def interval(self, s: int) -> tuple[int, int]:
        """``(cum[s+1], cum[s])``: the sub-interval of symbol s (EncodeError outside 0..n-1)."""
        if not 0 <= s < self.n:
            raise EncodeError(f"symbol {s} outside the model's alphabet 0..{self.n - 1}")
        if self._uniform:
            hi = self.n - s
            return hi - 1, hi
        tree = self._tree
        a = 0
        i = s
        while i:
            a += tree[i]
            i &= i - 1
        hi = self.total - a
        return hi - self._freq[s], hi

    def __repr__(self) -> str:
        return f"Model(n={self.n}, adaptive={self.adaptive}, total={self.total})"

    # -- adaptation ---------------------------------------------------------------------------
    def _materialise(self) -> None:
        self._freq = [1] * self.n
        self._tree = _uniform_tree(self.n, self._size)
        self._uniform = False

    def _rescale(self) -> None:
        freq = [(f + 1) >> 1 for f in self._freq]
        self._freq = freq
        self.total = sum(freq)
        size = self._size
        tree = [0] * (size + 1)
        tree[1:self.n + 1] = freq
        for i in range(1, size + 1):
            j = i + (i & -i)
            if j <= size:
                tree[j] += tree[i]
        self._tree = tree

    def update(self, s: int) -> None:
        """Count symbol s (after coding it); no-op for a non-adaptive model."""
        if not self.adaptive:
            return
        if not 0 <= s < self.n:
            raise ValueError(f"symbol {s} outside 0..{self.n - 1}")
        if self._uniform:
            self._materialise()
        if self.total == MAX_FREQUENCY:    # exact test, as the standard's coders do
            self._rescale()
        self._freq[s] += 1
        self.total += 1
        tree = self._tree
        size = self._size
        i = s + 1
        while i <= size:
            tree[i] += 1
            i += i & -i


_INTRA_MODELS: dict[int, Model] = {}
_INTRA_CACHE_LIMIT = 4096          # distinct sizes kept (hostile streams can ask for many)


def intra_model(n: int) -> Model:
    """The non-adaptive (intra, fba-stream.md §5.1) model of n symbols.  It never changes, so
    one object per size is shared by every encoder and decoder."""
    m = _INTRA_MODELS.get(n)
    if m is None:
        m = Model(n, False)
        if len(_INTRA_MODELS) < _INTRA_CACHE_LIMIT:
            _INTRA_MODELS[n] = m
    return m


class SacEncoder:
    """Arithmetic encoder writing into a :class:`~fbacodec.bits.BitWriter`."""

    __slots__ = ("writer", "low", "high", "pending", "zero_run", "segment_start",
                 "segment_bits", "tail_zeros", "_clear_in")

    def __init__(self, writer):
        self.writer = writer
        self.low = 0
        self.high = TOP
        self.pending = 0
        self.zero_run = 0
        self.segment_start = writer.pos
        self.segment_bits = 0
        self.tail_zeros = 0
        self._clear_in = -1     # > 0: clear zero_run after that many more delivered bits

    def start(self, reset_zero_run: bool = True) -> None:
        """Open a segment: low = 0, high = TOP, pending = 0 (and zero_run = 0)."""
        self.low = 0
        self.high = TOP
        self.pending = 0
        if reset_zero_run:
            self.zero_run = 0
            self._clear_in = -1
        self.segment_start = self.writer.pos

    def clear_zero_run_after(self, k: int | None) -> None:
        """Clear the stuffing counter after ``k`` more delivered bits (None: cancel)."""
        if k is None:
            self._clear_in = -1
        elif k <= 0:
            self.zero_run = 0
            self._clear_in = -1
        else:
            self._clear_in = int(k)

    def put_bit(self, b: int) -> None:
        """One bit through the zero-run stuffing."""
        append = self.writer.bits.append
        if self.zero_run == ZERO_RUN_LIMIT:
            append(1)
            self.zero_run = 0
        if b:
            append(1)
            self.zero_run = 0
        else:
            append(0)
            self.zero_run += 1
        if self._clear_in > 0:
            self._clear_in -= 1
            if self._clear_in == 0:
                self.zero_run = 0
                self._clear_in = -1

    def _emit_slow(self, b: int, pending: int) -> None:
        self.put_bit(b)
        nb = 1 - b
        for _ in range(pending):
            self.put_bit(nb)

    def encode(self, s: int, model: Model) -> None:
        """Code symbol s with ``model`` (then update it if adaptive)."""
        total = model.total
        if model._uniform:
            if not 0 <= s < total:
                raise EncodeError(f"symbol {s} outside the model's alphabet 0..{model.n - 1}")
            chi = total - s
            clo = chi - 1
        else:
            if not 0 <= s < model.n:
                raise EncodeError(f"symbol {s} outside the model's alphabet 0..{model.n - 1}")
            tree = model._tree
            a = 0
            i = s
            while i:
                a += tree[i]
                i &= i - 1
            chi = total - a
            clo = chi - model._freq[s]
        low = self.low
        width = self.high - low + 1
        high = low - 1 + (width * chi) // total
        low = low + (width * clo) // total
        if high < low:
            raise EncodeError(f"symbol {s} has an empty sub-interval (model total {total} "
                              f"exceeds the coding range {width})")
        pending = self.pending
        if self._clear_in > 0:
            while True:
                if high < Q2:
                    self._emit_slow(0, pending)
                    pending = 0
                elif low >= Q2:
                    self._emit_slow(1, pending)
                    pending = 0
                    low -= Q2
                    high -= Q2
                elif low >= Q1 and high < Q3:
                    pending += 1
                    low -= Q1
                    high -= Q1
                else:
                    break
                low <<= 1
                high = (high << 1) | 1
        else:
            append = self.writer.bits.append
            zr = self.zero_run
            while True:
                if high < Q2:
                    if zr == 22:
                        append(1)
                        zr = 0
                    append(0)
                    zr += 1
                    if pending:
                        if zr == 22:
                            append(1)
                        while pending:
                            append(1)
                            pending -= 1
                        zr = 0
                elif low >= Q2:
                    if zr == 22:
                        append(1)
                    append(1)
                    zr = 0
                    while pending:
                        if zr == 22:
                            append(1)
                            zr = 0
                        append(0)
                        zr += 1
                        pending -= 1
                    low -= Q2
                    high -= Q2
                elif low >= Q1 and high < Q3:
                    pending += 1
                    low -= Q1
                    high -= Q1
                else:
                    break
                low <<= 1
                high = (high << 1) | 1
            self.zero_run = zr
        self.low = low
        self.high = high
        self.pending = pending
        if model.adaptive:
            model.update(s)

    def flush(self, reset_zero_run: bool = True) -> int:
        """Close the segment; returns the number of bits it produced (stuffing included)."""
        self.pending += 1
        b = 0 if self.low < Q1 else 1
        self._emit_slow(b, self.pending)
        self.tail_zeros = self.zero_run
        self.pending = 0
        self.low = 0
        self.high = TOP
        if reset_zero_run:
            self.zero_run = 0
            self._clear_in = -1
        self.segment_bits = self.writer.pos - self.segment_start
        return self.segment_bits


class SacDecoder:
    """Arithmetic decoder reading from a :class:`~fbacodec.bits.BitReader`."""

    __slots__ = ("reader", "past_end", "low", "high", "code", "zero_run", "fetched", "skip",
                 "_p", "_start", "_stuffed", "_viol", "_viol_pos", "_past", "_check_at",
                 "_w", "_wend")

    def __init__(self, reader, past_end: str = "error"):
        if past_end not in ("error", "zero"):
            raise ValueError("past_end must be 'error' (FBA) or 'zero' (BIFS)")
        self.reader = reader
        self.past_end = past_end
        self.skip = 0
        self._reset_state(reader.pos)

    def _reset_state(self, pos: int) -> None:
        self.low = 0
        self.high = TOP
        self.code = 0
        self.zero_run = 0
        self.fetched = 0
        self._p = pos
        self._start = pos
        self._stuffed = []      # fetch indices (1-based) that consumed a stuffing bit
        self._viol = 0          # first fetch index with a stuffing violation (0: none)
        self._viol_pos = 0
        self._past = 0          # first fetch index past reader.end (0: none)
        self._check_at = 1 << 62
        self._w = 0             # cache of raw bits [_wend - 64, _wend) as an integer
        self._wend = -1

    # -- bits ---------------------------------------------------------------------------------
    def _raw_past(self, p: int) -> int:
        """A raw bit at position p >= end: 0, counted in skip."""
        self.skip += 1
        if not self._past:
            self._past = self.fetched
            self._check_at = min(self._check_at, self.fetched + 16)
        return 0

    def _stuffing(self, b: int, p: int) -> tuple[int, int]:
        """Zero run is 22 and raw bit b (at p - 1) was just read: it must be a stuffing 1.
        Returns (delivered bit, new raw position)."""
        if b:
            self._stuffed.append(self.fetched)
            reader = self.reader
            if p < reader.end:
                b = reader.bits[p]
            else:
                b = self._raw_past(p)
            return b, p + 1
        # a 0 where stuffing is due: an error only if inside the segment (decided later)
        if not self._viol:
            self._viol = self.fetched
            self._viol_pos = p - 1
            self._check_at = min(self._check_at, self.fetched + 16)
        return 0, p

    def _refill(self, p: int) -> None:
        reader = self.reader
        q = min(p + 64, reader.end)
        if q > p:
            self._w = ba2int(reader.bits[p:q])
            self._wend = q
        else:
            self._w = 0
            self._wend = -1

    def fetch(self) -> int:
        """One bit through stuffing and past-end handling (counted in ``fetched``)."""
        p = self._p
        reader = self.reader
        self.fetched += 1
        if p < reader.end:
            b = reader.bits[p]
        else:
            b = self._raw_past(p)
        p += 1
        if self.zero_run == 22:
            b, p = self._stuffing(b, p)
            self.zero_run = 0 if b else 1
        elif b:
            self.zero_run = 0
        else:
            self.zero_run += 1
        self._p = p
        if self.fetched >= self._check_at:
            self._raise_if_inside(self.fetched - 16)
        return b

    # -- segments -----------------------------------------------------------------------------
    def start(self) -> None:
        """Reset and fill the 16-bit window from ``reader.pos``."""
        reader = self.reader
        p = reader.pos
        self._reset_state(p)
        if p + 16 <= reader.end:
            # no stuffing can occur in the first 16 bits (the run starts at 0)
            code = ba2int(reader.bits[p:p + 16])
            self.code = code
            self.fetched = 16
            self._p = p + 16
            self.zero_run = 16 if code == 0 else ((code & -code).bit_length() - 1)
        else:
            code = 0
            for _ in range(16):
                code = (code << 1) | self.fetch()
            self.code = code

    def _position_after(self, j: int) -> int:
        """Raw position after the j-th fetch of this segment (may be virtual, past the end)."""
        extra = 0
        for k in self._stuffed:
            if k <= j:
                extra += 1
        return self._start + j + extra

    def _raise_if_inside(self, j: int) -> None:
        if self._viol and self._viol <= j:
            raise BitstreamError("missing stuffing bit in arithmetic-coded data", self._viol_pos,
                                 expected="1 after 22 zeros", found=0, what=self.reader.what)
        if self._past and self._past <= j and self.past_end == "error":
            raise EndOfStreamError("truncated: arithmetic-coded segment runs past the end of the data",
                                   self.reader.end, what=self.reader.what)

    def end_segment(self, lookahead: int = SEGMENT_REWIND) -> int:
        """Close the segment: set ``reader.pos`` just after the (N - lookahead)-th fetched bit."""
        j = self.fetched - lookahead
        if j < 0:
            j = 0
        self._raise_if_inside(j)
        pos = self._position_after(j)
        reader = self.reader
        if pos > reader.end:
            pos = reader.end       # only reachable with past_end = "zero"
        reader.pos = pos
        self._reset_state(pos)
        return pos

    # -- symbols ------------------------------------------------------------------------------
    def decode(self, model: Model) -> int:
        low = self.low
        high = self.high
        code = self.code
        width = high - low + 1
        total = model.total
        target = ((code - low + 1) * total - 1) // width
        if not 0 <= target < total:
            raise BitstreamError("arithmetic decoder out of range (corrupt data)", self._p,
                                 what=self.reader.what)
        if model._uniform:
            s = total - 1 - target
            chi = total - s
            clo = chi - 1
        else:
            u = total - 1 - target
            rem = u
            tree = model._tree
            pos = 0
            step = model._top
            while step:
                nxt = pos + step
                t = tree[nxt]
                if t <= rem:
                    pos = nxt
                    rem -= t
                step >>= 1
            s = pos
            chi = total - (u - rem)
            clo = chi - model._freq[s]
        high = low - 1 + (width * chi) // total
        low = low + (width * clo) // total
        # renormalise.  The bits shifted into code do not influence the decisions (they depend
        # on low/high only), so shift first and add the k fetched bits as one integer at the end.
        k = 0
        while True:
            if high < Q2:
                pass
            elif low >= Q2:
                code -= Q2
                low -= Q2
                high -= Q2
            elif low >= Q1 and high < Q3:
                code -= Q1
                low -= Q1
                high -= Q1
            else:
                break
            low <<= 1
            high = (high << 1) | 1
            code <<= 1
            k += 1
        nf = self.fetched
        if k:
            p = self._p
            zr = self.zero_run
            if zr + k <= 22:
                # no stuffing bit can be due within these k fetches
                wend = self._wend
                if p + k > wend:
                    self._refill(p)
                    wend = self._wend
                if p + k <= wend:
                    v = (self._w >> (wend - p - k)) & ((1 << k) - 1)
                    self._p = p + k
                    nf += k
                    self.fetched = nf
                    self.zero_run = zr + k if v == 0 else (v & -v).bit_length() - 1
                    code += v
                else:
                    v = 0
                    for _ in range(k):
                        v = (v << 1) | self.fetch()
                    code += v
                    nf = self.fetched
            else:
                v = 0
                for _ in range(k):
                    v = (v << 1) | self.fetch()
                code += v
                nf = self.fetched
        self.low = low
        self.high = high
        self.code = code
        if nf >= self._check_at:
            self._raise_if_inside(nf - 16)
        if model.adaptive:
            # inline Model.update for the common case
            if model._uniform or total == MAX_FREQUENCY:
                model.update(s)
            else:
                model._freq[s] += 1
                model.total = total + 1
                tree = model._tree
                size = model._size
                i = s + 1
                while i <= size:
                    tree[i] += 1
                    i += i & -i
        return s
