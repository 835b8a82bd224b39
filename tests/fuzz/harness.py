"""The fuzzing harness: ONE table of the package's entry points for hostile input, and the check
every input must pass.

Each entry of :data:`ENTRY_POINTS` names a function taking the raw bytes of one input, and where
its seed inputs come from.  :func:`check` runs one input: only the package's typed errors
(:class:`~fbacodec.errors.FbaCodecError`) may escape, a BitstreamError must carry its bit
position, a text error its line.  It is used three ways:

* coverage-guided, with atheris (libFuzzer): ``python tests/fuzz/harness.py NAME [libFuzzer
  options] [CORPUS_DIR ...]`` (what ``tests/fuzz/test_fuzz_short.py`` runs briefly and
  ``scripts/fuzz_long.py`` runs long);
* by the mutation tests (``tests/fuzz/test_mutations.py``), in process;
* by the regression tests of the crashes found (``tests/fuzz/test_hostile_inputs.py``).

Seeds: every matching file of this repository's ``testvectors/``, then (at run time only, never
copied into the repository) the matching files of ``../shared/``.  ``tests/fuzz/corpus/NAME/``
holds the only corpus entries kept in the repository: small inputs derived from ``testvectors/``.
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TESTVECTORS = ROOT / "testvectors"
SHARED = ROOT.parent / "shared"
CORPUS = HERE / "corpus"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

# generous per-input bound in CPU seconds of this process: a decoder that loops or grows without
# bound burns CPU, while a machine shared by many only stretches the wall clock
CASE_SECONDS = 2.0
TIME_BOUND: float | None = CASE_SECONDS   # None under atheris: libFuzzer's -timeout catches hangs


@dataclass(frozen=True)
class EntryPoint:
    name: str
    run: Callable[[bytes], object]          # the entry point on one input's bytes
    seeds: Callable[[], list[Path]]         # repository seeds (testvectors/)
    shared: Callable[[], list[Path]]        # run-time seeds (../shared/), may be empty
    text: bool = False                      # a text reader (errors carry a line)
    max_len: int = 4096                     # libFuzzer -max_len for this entry point
    modules: tuple[str, ...] = ()           # what atheris instruments (coverage of these)


def _glob(base: Path, *patterns: str, limit: int | None = None) -> list[Path]:
    if not base.is_dir():
        return []
    out = sorted({p for pat in patterns for p in base.glob(pat) if p.is_file()})
    return out[:limit] if limit else out


def _text(data: bytes) -> str:
    return data.decode("utf-8", "replace")


# --- the entry points ----------------------------------------------------------------------

def _fba(data: bytes):
    from fbacodec.fba import decode_fba
    return decode_fba(data)


def _bifs_au(version: int):
    """The BIFS access-unit decoder under a config of ``version``: one input is a BIFSConfig
    (1 byte of length, then the decoderSpecificInfo) and an access unit (the rest)."""
    def run(data: bytes):
        from fbacodec.bifs import BifsDecoder, decode_bifs_config
        n = data[0] if data else 0
        cfg = decode_bifs_config(data[1:1 + n], version)
        return BifsDecoder(cfg).decode_au(data[1 + n:])
    return run


def _bifs_au_files(version: int, shared: bool):
    """(config, access unit) inputs from every .bifs / NHNT stream of that config version, as
    seed files (written once to a cache directory: libFuzzer seeds are files)."""
    def files() -> list[Path]:
        from fbacodec.bifs import decode_bifs_config
        from fbacodec.containers.bifsfile import read_bifs_file
        from fbacodec.containers.nhnt import parse_nhnt
        out_dir = Path(_cache_dir()) / f"bifs_au_v{version}{'_shared' if shared else ''}"
        if out_dir.is_dir():
            return sorted(out_dir.iterdir())
        out_dir.mkdir(parents=True)
        streams = []
        if not shared:
            for p in _glob(TESTVECTORS / "bifs", "*.bifs"):
                streams.append((p.stem, *read_bifs_file(p.read_bytes())))
        else:
            for p in _glob(SHARED / "vectors", "*/*.nhnt"):
                base = str(p)[:-5]
                try:
                    info = Path(base + ".info").read_bytes() if Path(base + ".info").is_file() \
                        else b""
                    streams.append((p.stem, *parse_nhnt(p.read_bytes(),
                                                        Path(base + ".media").read_bytes(), info)))
                except Exception:            # a vector this codec does not read is no seed
                    continue
        for stem, oti, dsi, _, aus in streams:
            try:
                if oti != version or decode_bifs_config(dsi, oti).version != version \
                        or len(dsi) > 255:
                    continue
            except Exception:
                continue
            for k, (_, au, *_rest) in enumerate(aus):
                if len(au) <= 65536:
                    (out_dir / f"{stem}.{k}.au").write_bytes(bytes([len(dsi)]) + dsi + au)
        return sorted(out_dir.iterdir())
    return files


@lru_cache(maxsize=1)
def _cache_dir() -> str:
    import tempfile
    return tempfile.mkdtemp(prefix="fbacodec-fuzz-seeds-")


def _bifs_file(data: bytes):
    from fbacodec.scene.files import read_bifs_stream
    return read_bifs_stream(data)


def _nhnt(data: bytes):
    # the index and its media in one input: 2 bytes of index length, the index, the media
    from fbacodec.containers.nhnt import parse_nhnt
    n = int.from_bytes(data[:2], "big")
    return parse_nhnt(data[2:2 + n], data[2 + n:])


def _nhnt_seeds(base: Path):
    def files() -> list[Path]:
        out_dir = Path(_cache_dir()) / f"nhnt_{base.name}"
        if out_dir.is_dir():
            return sorted(out_dir.iterdir())
        out_dir.mkdir(parents=True)
        for p in _glob(base, "*.nhnt", "*/*.nhnt", limit=40):
            media = Path(str(p)[:-5] + ".media")
            if media.is_file():
                idx = p.read_bytes()
                if len(idx) < 65536 and media.stat().st_size < 65536:
                    (out_dir / p.name).write_bytes(len(idx).to_bytes(2, "big") + idx +
                                                   media.read_bytes())
        return sorted(out_dir.iterdir())
    return files


def _nhnt_repo_seeds() -> list[Path]:
    """NHNT seeds made from this repository's .bifs vectors (the same streams as NHNT)."""
    out_dir = Path(_cache_dir()) / "nhnt_repo"
    if out_dir.is_dir():
        return sorted(out_dir.iterdir())
    out_dir.mkdir(parents=True)
    from fbacodec.containers.bifsfile import read_bifs_file
    from fbacodec.containers.nhnt import nhnt_bytes
    for p in _glob(TESTVECTORS / "bifs", "*.bifs"):
        idx, media, _ = nhnt_bytes(read_bifs_file(p.read_bytes()))
        (out_dir / f"{p.stem}.nhnt").write_bytes(len(idx).to_bytes(2, "big") + idx + media)
    return sorted(out_dir.iterdir())


def _bt(data: bytes):
    from fbacodec.scene.bt import read_bt
    return read_bt(_text(data), "fuzz.bt")


def _scene_json(data: bytes):
    from fbacodec.scene.scenejson import load_scene_json
    return load_scene_json(data, "fuzz.json")


def _fap(data: bytes):
    from fbacodec.formats import parse_fap
    return parse_fap(data.decode("latin-1"), "fuzz.fap")


def _bap(data: bytes):
    from fbacodec.formats import parse_bap
    return parse_bap(data.decode("latin-1"), "fuzz.bap")


def _frames_json(data: bytes):
    from fbacodec.formats import parse_frames_json
    return parse_frames_json(_text(data), "fuzz.json")


_BIFS_MODULES = ("fbacodec.bifs", "fbacodec.bits", "fbacodec.containers.bifsfile",
                 "fbacodec.scene.files")


def _realdata(kind: str):
    return lambda: _glob(SHARED / "realdata" / kind, f"*.{kind}", limit=20)


ENTRY_POINTS: dict[str, EntryPoint] = {e.name: e for e in (
    EntryPoint("fba", _fba, lambda: _glob(TESTVECTORS / "fba", "*.fba"), lambda: [],
               max_len=2048,
               modules=("fbacodec.fba", "fbacodec.entropy", "fbacodec.bits", "fbacodec.animation")),
    EntryPoint("bifs_au_v1", _bifs_au(1), _bifs_au_files(1, False), _bifs_au_files(1, True),
               max_len=16384, modules=_BIFS_MODULES),
    EntryPoint("bifs_au_v2", _bifs_au(2), _bifs_au_files(2, False), _bifs_au_files(2, True),
               max_len=16384, modules=_BIFS_MODULES),
    EntryPoint("bifs_file", _bifs_file, lambda: _glob(TESTVECTORS / "bifs", "*.bifs"),
               lambda: [], max_len=16384, modules=_BIFS_MODULES),
    EntryPoint("nhnt", _nhnt, _nhnt_repo_seeds, _nhnt_seeds(SHARED / "vectors"), max_len=16384,
               modules=("fbacodec.containers.nhnt",)),
    EntryPoint("bt", _bt, lambda: _glob(TESTVECTORS / "bifs", "*.bt"),
               lambda: _glob(SHARED / "vectors", "*/*.bt", limit=60), text=True, max_len=16384,
               modules=("fbacodec.scene.bt", "fbacodec.limits")),
    EntryPoint("scene_json", _scene_json,
               lambda: [p for p in _glob(TESTVECTORS / "bifs", "*.json")
                        if p.name != "manifest.json"], lambda: [], text=True, max_len=16384,
               modules=("fbacodec.scene.scenejson", "fbacodec.limits")),
    # the .fap/.bap seeds kept here: the first frames of testvectors/fba/face.fba and body.fba,
    # decoded and written as files (tests/fuzz/corpus/)
    EntryPoint("fap", _fap, lambda: _glob(CORPUS / "fap", "*.fap"), _realdata("fap"), text=True,
               max_len=8192,
               modules=("fbacodec.formats.fapfile", "fbacodec.formats._asciiframes")),
    EntryPoint("bap", _bap, lambda: _glob(CORPUS / "bap", "*.bap"), _realdata("bap"), text=True,
               max_len=16384,
               modules=("fbacodec.formats.bapfile", "fbacodec.formats._asciiframes")),
    EntryPoint("frames_json", _frames_json,
               lambda: _glob(TESTVECTORS / "fba", "*.source.json", "*.decoded.json"),
               lambda: [], text=True, max_len=16384,
               modules=("fbacodec.formats.framesjson", "fbacodec.limits")),
)}


# --- the check -----------------------------------------------------------------------------

class Unclean(AssertionError):
    """An input made an entry point fail in a way other than a clean typed error."""


def check(name: str, data: bytes):
    """Run entry point ``name`` on ``data``: the FbaCodecError raised (or None).  Anything else
    (another exception, a BitstreamError without position, a text error without line, more than
    CASE_SECONDS) raises :class:`Unclean`."""
    from fbacodec.errors import BitstreamError, FbaCodecError, ParseError, UnsupportedError
    ep = ENTRY_POINTS[name]
    t0 = time.process_time()
    err = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ep.run(data)
        except FbaCodecError as e:
            err = e
        except Exception as e:
            raise Unclean(f"{name}: {type(e).__name__}: {e}") from e
    dt = time.process_time() - t0
    if TIME_BOUND is not None and dt > TIME_BOUND:
        raise Unclean(f"{name}: {dt:.2f} s for {len(data)} bytes")
    # without a position: only a refusal of the config itself (UnsupportedError, e.g.
    # isCommandStream = 0, raised before any bit of the access unit is read)
    if isinstance(err, BitstreamError) and err.pos is None and \
            not isinstance(err, UnsupportedError):
        raise Unclean(f"{name}: BitstreamError without position: {err}")
    if ep.text and isinstance(err, ParseError) and not err.source:
        raise Unclean(f"{name}: ParseError without source: {err}")
    return err


# --- helpers of the in-process tests (hostile inputs, mutations) ---------------------------

PEAK_BYTES = 64 * 2 ** 20          # tracemalloc peak allowed for a crafted input of a few KB
STATS = {"cases": 0, "slowest": 0.0, "slowest_case": "", "peak": 0}


def survive(fn, data, label: str = "", seconds: float = CASE_SECONDS):
    """Run ``fn(data)`` (any callable, e.g. an entry point's ``run``): return the FbaCodecError it
    raised (or None); anything else fails, as does taking longer than CASE_SECONDS or a
    BitstreamError without its bit position."""
    from fbacodec.errors import BitstreamError, FbaCodecError
    t0 = time.process_time()
    err = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn(data)
        except FbaCodecError as e:
            err = e
    dt = time.process_time() - t0
    STATS["cases"] += 1
    if dt > STATS["slowest"]:
        STATS["slowest"], STATS["slowest_case"] = dt, label
    assert dt < seconds, f"{label}: {dt:.2f} s"
    if isinstance(err, BitstreamError):
        assert err.pos is not None, f"{label}: {err} has no bit position"
    return err


def bounded(fn, data, label: str = "", peak_bytes: int = PEAK_BYTES):
    """``survive`` under tracemalloc: also assert the peak allocation (tracemalloc slows an
    allocating decoder two to three times: the time bound is three times CASE_SECONDS)."""
    import tracemalloc
    tracemalloc.start()
    try:
        err = survive(fn, data, label, 3 * CASE_SECONDS)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    STATS["peak"] = max(STATS["peak"], peak)
    assert peak < peak_bytes, f"{label}: peak {peak / 2 ** 20:.1f} MB"
    return err


def flips(data: bytes, count: int, seed: int):
    """``count`` copies of ``data`` with 1, 2 or 8 random bits flipped (seeded)."""
    import random
    rng = random.Random(seed)
    for _ in range(count):
        b = bytearray(data)
        for _ in range(rng.choice((1, 1, 2, 8))):
            p = rng.randrange(8 * len(b))
            b[p // 8] ^= 0x80 >> (p % 8)
        yield bytes(b)


def mutations(data: bytes, count: int, seed: int):
    """``count`` mutants of ``data``: every truncation first (a short input: at every byte),
    then bit flips, inserted and deleted bytes and runs, overwritten regions, huge counts."""
    import random
    rng = random.Random(seed)
    made = 0
    for n in range(min(len(data), count // 4)):
        yield data[:n]
        made += 1
    specials = (b"\x00", b"\xff", b"\x7f\xff\xff\xff", b"\x00\x00\x01", b"\xff" * 8)
    while made < count:
        b = bytearray(data)
        for _ in range(rng.choice((1, 1, 2, 3))):
            if not b:
                b += rng.randbytes(4)
            op = rng.random()
            p = rng.randrange(len(b))
            if op < 0.45:                                    # bit flip
                b[p] ^= 0x80 >> rng.randrange(8)
            elif op < 0.6:                                   # insert bytes
                b[p:p] = rng.randbytes(rng.choice((1, 1, 4, 16)))
            elif op < 0.75:                                  # delete a run
                del b[p:p + rng.choice((1, 1, 4, 16))]
            elif op < 0.9:                                   # overwrite a region
                k = rng.choice((1, 2, 4, 8))
                b[p:p + k] = rng.randbytes(k)
            else:                                            # a start code, a huge count
                s = rng.choice(specials)
                b[p:p + len(s)] = s
        yield bytes(b)
        made += 1


def seed_inputs(name: str, shared: bool = True) -> list[bytes]:
    ep = ENTRY_POINTS[name]
    files = list(ep.seeds()) + list((CORPUS / name).glob("*") if (CORPUS / name).is_dir() else [])
    if shared:
        files += ep.shared()
    return [p.read_bytes() for p in files]


# --- atheris --------------------------------------------------------------------------------

def _fuzz_main(argv: list[str]) -> None:
    """``harness.py NAME [libFuzzer args]``: coverage-guided fuzzing of one entry point, seeded
    with its seeds (written to a temporary corpus directory, which libFuzzer also grows)."""
    import json
    import os
    import resource
    import atheris

    global TIME_BOUND
    TIME_BOUND = None                     # instrumented code is slow; libFuzzer -timeout bounds it
    name = argv[1]
    if name not in ENTRY_POINTS:
        raise SystemExit(f"unknown entry point {name!r}; one of {', '.join(ENTRY_POINTS)}")
    rest = argv[2:]
    stats_path = os.environ.get("FBACODEC_FUZZ_STATS")
    import importlib
    ep = ENTRY_POINTS[name]
    with atheris.instrument_imports(include=list(ep.modules)):
        for mod in ep.modules:
            importlib.import_module(mod)
    ep.seeds()                            # build the seed caches before fuzzing
    dirs = [a for a in rest if not a.startswith("-")]
    if not dirs:
        import tempfile
        corpus = tempfile.mkdtemp(prefix=f"fbacodec-fuzz-{name}-")
        use_shared = os.environ.get("FBACODEC_FUZZ_SHARED", "1") == "1"
        for k, d in enumerate(seed_inputs(name, use_shared)):
            Path(corpus, f"seed{k:04d}").write_bytes(d)
        rest = rest + [corpus]
    if not any(a.startswith("-max_len") for a in rest):
        rest = [f"-max_len={ENTRY_POINTS[name].max_len}"] + rest
    stats = {"slowest_s": 0.0, "slowest_len": 0, "execs": 0}

    def one(data: bytes) -> None:
        t0 = time.process_time()
        check(name, data)
        dt = time.process_time() - t0
        stats["execs"] += 1
        if dt > stats["slowest_s"]:
            stats.update(slowest_s=dt, slowest_len=len(data))
            if stats_path:
                stats["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                Path(stats_path).write_text(json.dumps(stats))
        elif stats_path and stats["execs"] % 500 == 0:
            stats["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            Path(stats_path).write_text(json.dumps(stats))

    atheris.Setup([argv[0]] + rest, one)
    atheris.Fuzz()


if __name__ == "__main__":
    _fuzz_main(sys.argv)
