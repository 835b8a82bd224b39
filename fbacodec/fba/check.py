"""Check a decoded animation against its source: the quantiser reconstruction, exactly.

The FBA encoder (:mod:`fbacodec.fba.encoder`) quantises every value with §6.1 first and predicts
from the reconstruction, so each decoded value must equal ``dequant(quant(v, step), step)`` of
its source value (``step = QP[fap] * fap_quant`` for FAPs, ``BQP[bap] * bap_pred_scale[bap_quant]``
for BAPs, ``fap_quant`` for viseme_blend and the expression intensities; viseme/expression selects
and flags are lossless) and so lie within half a step of it.

Frames: the decoder numbers output frames from 0 (the first source frame), holds a plane's values
through skipped frames and fills gaps in the source frame numbers the same way; source frame
``n`` is decoded row ``n - first`` where ``first`` is the smallest source frame number of the
animation.

Used by ``fbacodec demo``, the CLI tests and ``scripts/bench_fba.py``; the quantiser here is an
independent vectorised implementation of §6.1 (not the encoder's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .quant import bap_steps, fap_steps


def reconstruct(values: np.ndarray, steps) -> np.ndarray:
    """§6.1 ``dequant(quant(v, step), step)`` elementwise with per-column ``steps`` (0 = exact):
    level 0 when ``|v| <= step // 2``, else ``(|v| + step // 2) // step`` with the sign of v."""
    v = np.asarray(values, dtype=np.int64)
    st = np.broadcast_to(np.asarray(steps, dtype=np.int64), v.shape)
    safe = np.where(st == 0, 1, st)
    a = np.abs(v)
    h = safe // 2
    level = np.where(a <= h, 0, (a + h) // safe)
    out = np.sign(v) * level * safe
    return np.where(st == 0, v, out)


@dataclass
class CheckResult:
    ok: bool = True
    problems: list = field(default_factory=list)
    #: largest |decoded - source| per track (None when the track is absent)
    max_error: dict = field(default_factory=dict)
    #: largest |decoded - source| / step over quantised values (<= 0.5 when correct)
    max_error_in_steps: dict = field(default_factory=dict)
    values_checked: int = 0

    def fail(self, text: str) -> None:
        self.ok = False
        if len(self.problems) < 10:
            self.problems.append(text)

    @property
    def problem(self) -> str | None:
        return self.problems[0] if self.problems else None


def _rows(track, first: int) -> np.ndarray:
    return np.asarray(track.frame_numbers, dtype=np.int64) - first


def check_reconstruction(source, decoded, *, fap_quant: int = 1, bap_quant: int = 1,
                         bap_step_table: str = "active") -> CheckResult:
    """Compare ``decoded`` (an Animation from decode_fba) with ``source`` (what was encoded with
    these quantisers); see the module docstring for what must hold."""
    res = CheckResult()
    tracks = [t for t in (source.face, source.body) if t is not None and t.nframes]
    if not tracks:
        res.fail("the source has no frames")
        return res
    first = min(int(t.frame_numbers[0]) for t in tracks)
    last = max(int(t.frame_numbers[-1]) for t in tracks)
    for attr in ("face", "body"):
        s, d = getattr(source, attr), getattr(decoded, attr)
        res.max_error[attr] = None
        if s is None or s.nframes == 0:
            if d is not None and s is None:
                res.fail(f"{attr}: a track appeared that the source does not have")
            continue
        if d is None:
            res.fail(f"{attr}: the decoded stream has no {attr} track")
            continue
        if d.nframes != last - first + 1:
            res.fail(f"{attr}: {d.nframes} decoded frames, expected {last - first + 1} "
                     f"(source frames {first}..{last})")
            continue
        rows = _rows(s, first)
        dm = d.mask[rows]
        if not np.array_equal(dm, s.mask):
            f = int(np.nonzero((dm != s.mask).any(axis=1))[0][0])
            res.fail(f"{attr}: the mask of source frame {int(s.frame_numbers[f])} differs")
            continue
        steps = np.array(fap_steps(fap_quant) if attr == "face"
                         else bap_steps(bap_quant, bap_step_table), dtype=np.int64)
        expect = np.where(s.mask, reconstruct(s.values, steps[None, :]), 0)
        got = np.where(s.mask, d.values[rows], 0)
        if attr == "face":
            expect[:, :2] = got[:, :2] = 0       # FAP 1/2 live in viseme / expression
        err = np.abs(got - s.values) * s.mask
        if attr == "face":
            err[:, :2] = 0
        res.max_error[attr] = int(err.max()) if err.size else 0
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where((steps[None, :] > 0) & s.mask, err / np.maximum(steps, 1)[None, :], 0)
        res.max_error_in_steps[attr] = float(ratio.max()) if ratio.size else 0.0
        res.values_checked += int(s.mask.sum())
        bad = expect != got
        if bad.any():
            f, k = (int(x) for x in np.argwhere(bad)[0])
            res.fail(f"{attr}: source frame {int(s.frame_numbers[f])}, parameter {k + 1}: "
                     f"decoded {int(got[f, k])}, expected {int(expect[f, k])} "
                     f"(source {int(s.values[f, k])}, step {int(steps[k])})")
        if (err * 2 > steps[None, :]).any():
            res.fail(f"{attr}: a decoded value is more than half a step from its source")
        if attr == "face":
            _check_ve(res, s, d, rows, fap_quant)
    return res


def _check_ve(res: CheckResult, s, d, rows, fq: int) -> None:
    """FAP 1 (viseme) / FAP 2 (expression): selects and flags exact, blend/intensities
    reconstructed with step fap_quant (§6.4)."""
    for col, arr, fields, quantised in ((0, "viseme", 4, (2,)), (1, "expression", 6, (1, 3))):
        m = s.mask[:, col]
        if not m.any():
            continue
        src = getattr(s, arr)[m]
        got = getattr(d, arr)[rows][m]
        steps = np.zeros(fields, dtype=np.int64)
        steps[list(quantised)] = fq
        expect = reconstruct(src, steps[None, :])
        if not np.array_equal(expect, got):
            f = int(np.nonzero((expect != got).any(axis=1))[0][0])
            res.fail(f"face: {arr} of masked frame {f} decoded {got[f].tolist()}, expected "
                     f"{expect[f].tolist()}")
        res.values_checked += int(m.sum()) * fields
