"""Random and mutated .fap/.bap text: the readers either succeed or raise ParseError."""

from __future__ import annotations

from paths import SHARED
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fbacodec.errors import FormatWarning, ParseError
from fbacodec.formats import parse_bap, parse_fap, read_animation

REALDATA = SHARED / "realdata"
SAMPLES = [REALDATA / "fap" / "xface_test.fap", REALDATA / "fap" / "greta_1-Welcome_1.fap",
           REALDATA / "bap" / "vreng_sweep_bap101_v31.bap"]
needs_realdata = pytest.mark.skipif(not all(p.is_file() for p in SAMPLES),
                                    reason=f"shared real data not found at {REALDATA}")


def survive(fn, text):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FormatWarning)
        try:
            fn(text)
        except ParseError as e:
            assert e.line is None or e.line >= 1
            return e
    return None


tokens = st.sampled_from(["0", "1", "2.1", "3.2", "25", "-7", "1.5", "x", "#", "inf", "nan",
                          "9" * 60, "1e999", " ", "\t", "\n", "\r\n", "\n#c\n", "0 " * 68 + "\n",
                          "0 " * 186 + "\n", "1 " * 69 + "\n"])


@settings(max_examples=200, deadline=None)
@given(st.lists(tokens, max_size=60).map(" ".join))
def test_random_token_soup(text):
    survive(parse_fap, text)
    survive(parse_bap, text)
    survive(read_animation, text + "\n")


@needs_realdata
@settings(max_examples=80, deadline=None)
@given(st.integers(0, len(SAMPLES) - 1), st.integers(0, 2 ** 32 - 1),
       st.sampled_from(["drop_token", "drop_line", "dup_line", "swap_token", "truncate"]))
def test_mutated_real_files(which, seed, how):
    text = SAMPLES[which].read_text(encoding="latin-1")
    rng = np.random.default_rng(seed)
    lines = text.splitlines()
    i = int(rng.integers(0, len(lines)))
    toks = lines[i].split()
    if how == "drop_token" and toks:
        del toks[int(rng.integers(0, len(toks)))]
        lines[i] = " ".join(toks)
    elif how == "drop_line":
        del lines[i]
    elif how == "dup_line":
        lines.insert(i, lines[i])
    elif how == "swap_token" and toks:
        toks[int(rng.integers(0, len(toks)))] = str(rng.choice(["5", "-1", "q", "0.25", "1"]))
        lines[i] = " ".join(toks)
    mutated = "\n".join(lines)
    if how == "truncate":
        mutated = text[: int(rng.integers(0, len(text)))]
    fn = parse_bap if SAMPLES[which].suffix == ".bap" else parse_fap
    survive(fn, mutated)
