"""The ``mp4`` entry of the format registry (:mod:`fbacodec.io`): an ISO base media file with a
BIFS scene (and optionally its animation).  Loading gives the scene (a
:class:`fbacodec.scene.files.Scene` whose ``meta["movie"]`` is the whole
:class:`~fbacodec.containers.mp4.movie.Movie`, animation tracks decoded); dumping writes a
scene-only file as MP4Box does."""

from __future__ import annotations

from ...io import SCENE, Format, register
from .file import is_mp4


def _score(data: bytes, name: str | None) -> int:
    return 100 if is_mp4(data) else 0


def _load(inp, gpac_compat: bool = False, bap_step_table: str = "active"):
    from .movie import load_mp4
    movie = load_mp4(inp.data, inp.name, gpac_compat=gpac_compat,
                     bap_step_table=bap_step_table)
    movie.scene.meta["movie"] = movie
    return movie.scene


def _dump(scene, path: str, use_names: bool = False, predictive: bool = False,
          gpac_compat: bool = False, gpac_pad: bool = False, **_ignored) -> list:
    from .movie import scene_only_mp4
    return [(path, scene_only_mp4(scene, use_names=use_names, predictive=predictive,
                                  gpac_compat=gpac_compat, gpac_pad=gpac_pad))]


MP4 = register(Format("mp4", "an MP4 file (scene, animation)", SCENE, (".mp4", ".m4s"), _score,
                      _load, _dump))
