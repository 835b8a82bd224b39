"""Scene files: which tracks of an MP4 hold the scene and its animation, and the files fbacodec writes.

Reading (:func:`scene_tracks`): the **scene track** is the first BIFS track (streamType 3, OTI 1
or 2, a command-stream BIFSConfig) in the order of the iods' ES_ID_Inc list, then in file order
(what MP4Box's ``-bt`` starts from; bifs-remoteiod's track is in no iods).  **Animation tracks**
are BIFS tracks whose BIFSConfig has ``isCommandStream = 0`` (BIFS-Anim, bifs-anim.md).  **OD
tracks** (streamType 1) are read into their ObjectDescriptorUpdates, so that an ``od:N`` URL
resolves to a track: OD N -> ES_ID_Ref k -> the OD track's ``tref/mpod[k-1]``.

Writing (:func:`scene_mp4`), mp4.md §1-3: a scene-only file is MP4Box's (track 1, iods with one
ES_ID_Inc, OD profile 0xFE).  With an animation the file holds the scene track (1), an OD track
(2; ``tref/mpod = [3]``, one sync sample at 0: ``ObjectDescriptorUpdate { MP4_OD anim_od_id {
ES_ID_Ref 1 } }``) and the animation track (3, timescale = the frame rate, sync samples = the
intra frames); the iods lists tracks 1 and 2 (OD profile 0x01), the animation is reached only
through the OD (mp4.md §3.3 recommendation), as the scene's ``AnimationStream { url "od:N" }``
names it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ...errors import BitstreamError
from ..stream import EncodedStream, Sample
from .boxes import mp4_error
from .descriptors import (InitialObjectDescriptor, ObjectDescriptor, ODCommand,
                          OD_UPDATE, parse_od_commands)
from .file import (GPAC_SIGNATURE, OD_HANDLER_NAME, Mp4File, Mp4Track,
                   TrackSpec, read_mp4, write_mp4)

__all__ = ["SceneTracks", "scene_tracks", "is_command_config", "scene_mp4", "iod_from_bt",
           "ANIM_HANDLER_NAME", "GPAC_SIGNATURE"]

ANIM_HANDLER_NAME = "fbacodec BIFS-Anim Handler"


def is_command_config(dsi: bytes, oti: int) -> bool:
    """The isCommandStream bit of a BIFSConfig (bit 10 of v1, bit 17 of v2; bifs.md §1)."""
    bit = 17 if oti == 2 else 10
    if len(dsi) * 8 <= bit:
        raise BitstreamError(f"BIFSConfig of {len(dsi)} bytes is too short to hold "
                             f"isCommandStream", 8 * len(dsi), what="BIFSConfig")
    return bool(dsi[bit // 8] >> (7 - bit % 8) & 1)


@dataclass
class SceneTracks:
    file: Mp4File
    scene: Mp4Track
    animations: list[Mp4Track] = field(default_factory=list)
    od_tracks: list[Mp4Track] = field(default_factory=list)
    #: OD ID -> track IDs its ES_ID_Refs resolve to (from every OD track's updates)
    od_map: dict[int, list[int]] = field(default_factory=dict)

    def track_for_od(self, od_id: int) -> Mp4Track | None:
        for tid in self.od_map.get(od_id, []):
            t = self.file.track(tid)
            if t is not None:
                return t
        return None


def _check_bifs(t: Mp4Track) -> None:
    if t.dsi is None:
        where = t.box.offset if t.box is not None else 0
        raise mp4_error(f"track {t.track_id}: the esds of this scene description track has no "
                        f"DecoderSpecificInfo (a BIFS stream needs its BIFSConfig)", where)


def scene_tracks(f: Mp4File | bytes) -> SceneTracks:
    """Find the scene, OD and animation tracks (see the module docstring)."""
    if not isinstance(f, Mp4File):
        f = read_mp4(f)
    order = [f.track(i) for i in f.iod_track_ids if f.track(i) is not None]
    order += [t for t in f.tracks if t not in order]
    scene = None
    anims, ods = [], []
    for t in order:
        if t.stream_type == 3 and t.handler == "sdsm" and t.oti in (1, 2):
            _check_bifs(t)
            if is_command_config(t.dsi, t.oti):
                if scene is None:
                    scene = t
            else:
                anims.append(t)
        elif t.stream_type == 1:
            ods.append(t)
    if scene is None:
        raise mp4_error("no BIFS scene track: no track is a scene description stream "
                        "(streamType 3, objectTypeIndication 1 or 2, a command-stream "
                        "BIFSConfig)", 0)
    out = SceneTracks(f, scene, anims, ods)
    for t in ods:
        mpod = t.tref.get("mpod", [])
        for k, s in enumerate(t.samples):
            base = t.sample_offsets[k] if k < len(t.sample_offsets) else 0
            for cmd in parse_od_commands(s.data, base):
                for od in cmd.ods:
                    ids = [mpod[r - 1] for r in od.es_id_refs if 1 <= r <= len(mpod)]
                    ids += [es.es_id for es in od.es_descriptors]
                    out.od_map[od.od_id] = ids
    return out


def iod_from_bt(iod: dict | None) -> dict:
    """MP4Box's iods profile values from a BT InitialObjectDescriptor block (mp4.md §1.2):
    scene and graphics from the BT (0xFE without one), OD/audio/visual never from the BT."""
    iod = iod or {}

    def level(key):
        v = iod.get(key, 0xFE)
        return v if isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 else 0xFE

    od_id = iod.get("objectDescriptorID", 1)
    if not (isinstance(od_id, int) and 0 < od_id < 1024):
        od_id = 1
    return {"od_id": od_id, "scene_profile": level("sceneProfileLevelIndication"),
            "graphics_profile": level("graphicsProfileLevelIndication")}


def _od_track_update(anim_od_id: int) -> bytes:
    od = ObjectDescriptor(anim_od_id, es_id_refs=[1])
    return ODCommand(OD_UPDATE, [od]).to_bytes()


def scene_mp4(scene: EncodedStream, *, animation: EncodedStream | None = None,
              anim_od_id: int = 10, od_id: int = 1, scene_profile: int = 0xFE,
              graphics_profile: int = 0xFE, creation_time: int | None = None,
              signature: str | None = GPAC_SIGNATURE) -> bytes:
    """The MP4 file of a scene stream (and an animation stream): see the module docstring.
    ``signature`` is the text of the trailing ``free`` box (MP4Box's by default, so that a
    scene-only file is byte-identical to MP4Box's; None writes no ``free`` box)."""
    tracks = [TrackSpec(1, scene)]
    incs = [1]
    od_pl = 0xFE
    if animation is not None:
        od_sample = EncodedStream(1, b"", 1000, (Sample(0, _od_track_update(anim_od_id), True),))
        tracks.append(TrackSpec(2, od_sample, "odsm", OD_HANDLER_NAME, stream_type=1,
                                width=0, height=0, mpod=[3]))
        tracks.append(TrackSpec(3, animation, "sdsm", ANIM_HANDLER_NAME, stream_type=3,
                                width=0, height=0))
        incs.append(2)
        od_pl = 0x01
    iod = InitialObjectDescriptor(od_id, od_profile=od_pl, scene_profile=scene_profile,
                                  graphics_profile=graphics_profile, es_id_incs=incs)
    return write_mp4(tracks, iod, creation_time=creation_time, signature=signature)
