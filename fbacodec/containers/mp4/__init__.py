"""MP4 (ISO base media) files carrying MPEG-4 Systems streams (mp4.md).

* :mod:`.boxes`: box reader/writer; :mod:`.descriptors`: ES_Descriptor, DecoderConfig, SLConfig,
  InitialObjectDescriptor, ObjectDescriptor and OD commands;
* :mod:`.file`: :func:`read_mp4` (every track as an :class:`~fbacodec.containers.stream.EncodedStream`)
  and :func:`write_mp4` (MP4Box's layout);
* :mod:`.scene`: scene (+ OD + animation) files: what fbacodec writes and reads back.
"""

from .file import Mp4File, Mp4Track, TrackSpec, is_mp4, read_mp4, write_mp4

__all__ = ["Mp4File", "Mp4Track", "TrackSpec", "is_mp4", "read_mp4", "write_mp4"]
