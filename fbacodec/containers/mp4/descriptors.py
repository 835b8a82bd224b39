"""MPEG-4 Systems descriptors (ISO/IEC 14496-1 §7.2.6) as MP4 files carry them (mp4.md §1).

A descriptor is ``u8 tag``, a size in 1 to 4 bytes (7 bits each, high bit = "another byte
follows", most significant group first), then ``size`` bytes.  MP4Box writes the shortest size
form; GPAC reads up to 4 size bytes, and so does :func:`read_descriptor`.

Tags used here (mp4.md §1.3): 0x03 ES_Descriptor, 0x04 DecoderConfigDescriptor, 0x05
DecoderSpecificInfo, 0x06 SLConfigDescriptor, 0x0E ES_ID_Inc, 0x0F ES_ID_Ref, 0x10 MP4_IOD,
0x11 MP4_OD; in OD access units the commands 0x01 ObjectDescriptorUpdate (holding 0x11 or the
stream form 0x01 ObjectDescriptor), 0x02 ObjectDescriptorRemove, 0x03 ES_DescriptorUpdate,
0x04 ES_DescriptorRemove (other commands are kept as raw bytes).

Every read is bounded by its parent; errors are :class:`~fbacodec.errors.BitstreamError` at the
file offset given by ``base`` (bits = 8 x bytes).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ...errors import BitstreamError, EncodeError

__all__ = ["ES_DESCRIPTOR", "DECODER_CONFIG", "DECODER_SPECIFIC_INFO", "SL_CONFIG", "ES_ID_INC",
           "ES_ID_REF", "MP4_IOD", "MP4_OD", "OBJECT_DESCRIPTOR", "INITIAL_OBJECT_DESCRIPTOR",
           "OD_UPDATE", "DecoderConfig", "SLConfig", "ESDescriptor", "InitialObjectDescriptor",
           "ObjectDescriptor", "ODCommand", "read_descriptor", "descriptor", "size_bytes",
           "parse_es_descriptor", "parse_iod", "parse_od_commands", "STREAM_TYPES"]

ES_DESCRIPTOR = 0x03
DECODER_CONFIG = 0x04
DECODER_SPECIFIC_INFO = 0x05
SL_CONFIG = 0x06
ES_ID_INC = 0x0E
ES_ID_REF = 0x0F
MP4_IOD = 0x10
MP4_OD = 0x11
OBJECT_DESCRIPTOR = 0x01
INITIAL_OBJECT_DESCRIPTOR = 0x02
OD_UPDATE = 0x01

#: streamType values of 14496-1 Table 6 (the ones met in practice)
STREAM_TYPES = {1: "ObjectDescriptor", 2: "ClockReference", 3: "SceneDescription",
                4: "Visual", 5: "Audio", 6: "MPEG7", 7: "IPMP", 8: "OCI", 9: "MPEGJ",
                10: "Interaction", 11: "IPMPTool"}


def _err(msg: str, offset: int, **kw) -> BitstreamError:
    return BitstreamError(msg, 8 * offset, what="MPEG-4 descriptor", **kw)


def read_descriptor(data: bytes, pos: int, end: int, base: int = 0):
    """``(tag, payload_start, payload_end)`` of the descriptor at ``data[pos]`` (positions in
    ``data``; ``base`` is added to report file offsets)."""
    if pos >= end:
        raise _err("truncated: descriptor tag expected", base + pos)
    tag = data[pos]
    p = pos + 1
    size = 0
    for _ in range(4):
        if p >= end:
            raise _err(f"truncated size of descriptor 0x{tag:02X}", base + p)
        b = data[p]
        p += 1
        size = (size << 7) | (b & 0x7F)
        if not b & 0x80:
            break
    else:
        raise _err(f"size of descriptor 0x{tag:02X} longer than 4 bytes", base + pos)
    if p + size > end:
        raise _err(f"descriptor 0x{tag:02X} of {size} bytes runs past its container "
                   f"({end - p} bytes left)", base + pos, found=size)
    return tag, p, p + size


def size_bytes(n: int) -> bytes:
    """The shortest size field for ``n`` (MP4Box's form)."""
    if not 0 <= n < 2 ** 28:
        raise EncodeError(f"descriptor of {n} bytes does not fit a 4-byte size")
    groups = []
    while True:
        groups.append(n & 0x7F)
        n >>= 7
        if not n:
            break
    groups.reverse()
    return bytes([g | 0x80 for g in groups[:-1]] + [groups[-1]])


def descriptor(tag: int, payload: bytes) -> bytes:
    return bytes([tag]) + size_bytes(len(payload)) + bytes(payload)


@dataclass
class DecoderConfig:
    """DecoderConfigDescriptor; ``dsi`` is the DecoderSpecificInfo payload (None if absent)."""
    object_type_indication: int
    stream_type: int
    up_stream: bool = False
    buffer_size_db: int = 0
    max_bitrate: int = 0
    avg_bitrate: int = 0
    dsi: bytes | None = None
    extra: bytes = b""          # further descriptors (profileLevelIndicationIndex ...), raw

    def to_bytes(self) -> bytes:
        if not 0 <= self.stream_type < 64:
            raise EncodeError(f"streamType {self.stream_type} does not fit 6 bits")
        body = bytes([self.object_type_indication & 0xFF,
                      (self.stream_type << 2) | (int(self.up_stream) << 1) | 1])
        body += self.buffer_size_db.to_bytes(3, "big")
        body += self.max_bitrate.to_bytes(4, "big") + self.avg_bitrate.to_bytes(4, "big")
        if self.dsi is not None:
            body += descriptor(DECODER_SPECIFIC_INFO, self.dsi)
        return descriptor(DECODER_CONFIG, body + self.extra)


@dataclass
class SLConfig:
    """SLConfigDescriptor: ``predefined`` (2 = "MP4 file", the only value in MP4 files) and the
    rest of the payload, raw."""
    predefined: int = 2
    rest: bytes = b""

    def to_bytes(self) -> bytes:
        return descriptor(SL_CONFIG, bytes([self.predefined]) + self.rest)


@dataclass
class ESDescriptor:
    es_id: int = 0
    stream_priority: int = 0
    depends_on_es_id: int | None = None
    url: str | None = None
    ocr_es_id: int | None = None
    dec_config: DecoderConfig | None = None
    sl_config: SLConfig | None = None
    extra: bytes = b""

    def to_bytes(self) -> bytes:
        flags = ((self.depends_on_es_id is not None) << 7 | (self.url is not None) << 6
                 | (self.ocr_es_id is not None) << 5 | (self.stream_priority & 0x1F))
        body = self.es_id.to_bytes(2, "big") + bytes([flags])
        if self.depends_on_es_id is not None:
            body += self.depends_on_es_id.to_bytes(2, "big")
        if self.url is not None:
            u = self.url.encode("utf-8")
            body += bytes([len(u)]) + u
        if self.ocr_es_id is not None:
            body += self.ocr_es_id.to_bytes(2, "big")
        if self.dec_config is not None:
            body += self.dec_config.to_bytes()
        if self.sl_config is not None:
            body += self.sl_config.to_bytes()
        return descriptor(ES_DESCRIPTOR, body + self.extra)


@dataclass
class InitialObjectDescriptor:
    """The MP4 file form (tag 0x10): ES_ID_Inc track IDs instead of ES_Descriptors.  Profile
    levels in the order of the syntax: OD, scene, audio, visual, graphics."""
    od_id: int = 1
    url: str | None = None
    include_inline_profile_level: bool = False
    od_profile: int = 0xFE
    scene_profile: int = 0xFE
    audio_profile: int = 0x00
    visual_profile: int = 0x00
    graphics_profile: int = 0xFE
    es_id_incs: list[int] = field(default_factory=list)
    es_descriptors: list[ESDescriptor] = field(default_factory=list)
    extra: bytes = b""

    def to_bytes(self) -> bytes:
        head = (self.od_id << 6) | (self.url is not None) << 5 \
            | int(self.include_inline_profile_level) << 4 | 0x0F
        body = head.to_bytes(2, "big")
        if self.url is not None:
            u = self.url.encode("utf-8")
            body += bytes([len(u)]) + u
        else:
            body += bytes([self.od_profile, self.scene_profile, self.audio_profile,
                           self.visual_profile, self.graphics_profile])
            body += b"".join(descriptor(ES_ID_INC, t.to_bytes(4, "big"))
                             for t in self.es_id_incs)
            body += b"".join(es.to_bytes() for es in self.es_descriptors)
        return descriptor(MP4_IOD, body + self.extra)


@dataclass
class ObjectDescriptor:
    """An OD in an ObjectDescriptorUpdate: the file form (0x11, ``es_id_refs`` = 1-based
    indices into the OD track's ``mpod`` list) or the stream form (0x01, ES_Descriptors)."""
    od_id: int
    url: str | None = None
    es_id_refs: list[int] = field(default_factory=list)
    es_descriptors: list[ESDescriptor] = field(default_factory=list)
    file_form: bool = True
    extra: bytes = b""

    def to_bytes(self) -> bytes:
        head = (self.od_id << 6) | (self.url is not None) << 5 | 0x1F
        body = head.to_bytes(2, "big")
        if self.url is not None:
            u = self.url.encode("utf-8")
            body += bytes([len(u)]) + u
        body += b"".join(descriptor(ES_ID_REF, r.to_bytes(2, "big")) for r in self.es_id_refs)
        body += b"".join(es.to_bytes() for es in self.es_descriptors)
        return descriptor(MP4_OD if self.file_form else OBJECT_DESCRIPTOR, body + self.extra)


@dataclass
class ODCommand:
    """One OD command of an OD access unit: ``tag`` 1 (ObjectDescriptorUpdate: ``ods``), other
    tags kept as ``raw`` payload bytes."""
    tag: int
    ods: list[ObjectDescriptor] = field(default_factory=list)
    raw: bytes = b""

    def to_bytes(self) -> bytes:
        if self.tag == OD_UPDATE:
            return descriptor(OD_UPDATE, b"".join(od.to_bytes() for od in self.ods))
        return descriptor(self.tag, self.raw)


# --- parsing ------------------------------------------------------------------------------

def _url(data: bytes, p: int, end: int, base: int, what: str) -> tuple[str, int]:
    if p >= end:
        raise _err(f"{what}: truncated URL length", base + p)
    n = data[p]
    if p + 1 + n > end:
        raise _err(f"{what}: URL of {n} bytes runs past the descriptor", base + p)
    return data[p + 1:p + 1 + n].decode("utf-8", "replace"), p + 1 + n


def _decoder_config(data: bytes, p: int, end: int, base: int) -> DecoderConfig:
    if end - p < 13:
        raise _err(f"DecoderConfigDescriptor of {end - p} bytes, 13 needed", base + p)
    dc = DecoderConfig(data[p], data[p + 1] >> 2, bool(data[p + 1] & 2),
                       int.from_bytes(data[p + 2:p + 5], "big"),
                       int.from_bytes(data[p + 5:p + 9], "big"),
                       int.from_bytes(data[p + 9:p + 13], "big"))
    q = p + 13
    extra = bytearray()
    while q < end:
        tag, s, e = read_descriptor(data, q, end, base)
        if tag == DECODER_SPECIFIC_INFO and dc.dsi is None:
            dc.dsi = bytes(data[s:e])
        else:
            extra += data[q:e]
        q = e
    dc.extra = bytes(extra)
    return dc


def _es_descriptor(data: bytes, p: int, end: int, base: int) -> ESDescriptor:
    if end - p < 3:
        raise _err(f"ES_Descriptor of {end - p} bytes, 3 needed", base + p)
    es = ESDescriptor(int.from_bytes(data[p:p + 2], "big"), data[p + 2] & 0x1F)
    flags = data[p + 2]
    q = p + 3
    if flags & 0x80:
        if q + 2 > end:
            raise _err("ES_Descriptor: truncated dependsOn_ES_ID", base + q)
        es.depends_on_es_id = int.from_bytes(data[q:q + 2], "big")
        q += 2
    if flags & 0x40:
        es.url, q = _url(data, q, end, base, "ES_Descriptor")
    if flags & 0x20:
        if q + 2 > end:
            raise _err("ES_Descriptor: truncated OCR_ES_Id", base + q)
        es.ocr_es_id = int.from_bytes(data[q:q + 2], "big")
        q += 2
    extra = bytearray()
    while q < end:
        tag, s, e = read_descriptor(data, q, end, base)
        if tag == DECODER_CONFIG and es.dec_config is None:
            es.dec_config = _decoder_config(data, s, e, base)
        elif tag == SL_CONFIG and es.sl_config is None:
            if e == s:
                raise _err("empty SLConfigDescriptor", base + q)
            es.sl_config = SLConfig(data[s], bytes(data[s + 1:e]))
        else:
            extra += data[q:e]
        q = e
    es.extra = bytes(extra)
    return es


def parse_es_descriptor(data: bytes, base: int = 0) -> ESDescriptor:
    """The ES_Descriptor that ``data`` (e.g. an esds payload after version/flags) holds."""
    tag, s, e = read_descriptor(data, 0, len(data), base)
    if tag != ES_DESCRIPTOR:
        raise _err(f"expected an ES_Descriptor (tag 0x03), found tag 0x{tag:02X}", base,
                   expected=0x03, found=tag)
    return _es_descriptor(data, s, e, base)


def parse_iod(data: bytes, base: int = 0) -> InitialObjectDescriptor:
    """The iods payload (after version/flags): an MP4_IOD (tag 0x10; 0x02 is accepted too, as
    the stream form with ES_Descriptors, though GPAC refuses it in a file)."""
    tag, s, e = read_descriptor(data, 0, len(data), base)
    if tag not in (MP4_IOD, INITIAL_OBJECT_DESCRIPTOR):
        raise _err(f"iods holds descriptor tag 0x{tag:02X}, not an InitialObjectDescriptor "
                   f"(0x10)", base, expected=0x10, found=tag)
    if e - s < 2:
        raise _err("InitialObjectDescriptor shorter than 2 bytes", base + s)
    head = int.from_bytes(data[s:s + 2], "big")
    iod = InitialObjectDescriptor(head >> 6, None, bool(head & 0x10))
    q = s + 2
    if head & 0x20:
        iod.url, q = _url(data, q, e, base, "InitialObjectDescriptor")
    else:
        if e - q < 5:
            raise _err("InitialObjectDescriptor: truncated profile levels", base + q)
        (iod.od_profile, iod.scene_profile, iod.audio_profile, iod.visual_profile,
         iod.graphics_profile) = data[q:q + 5]
        q += 5
    iod.extra = _od_contents(data, q, e, base, (ES_ID_INC, 4, "ES_ID_Inc"), iod.es_id_incs,
                             iod.es_descriptors)
    return iod


def _object_descriptor(data: bytes, tag: int, s: int, e: int, base: int) -> ObjectDescriptor:
    if e - s < 2:
        raise _err("ObjectDescriptor shorter than 2 bytes", base + s)
    head = int.from_bytes(data[s:s + 2], "big")
    od = ObjectDescriptor(head >> 6, file_form=(tag == MP4_OD))
    q = s + 2
    if head & 0x20:
        od.url, q = _url(data, q, e, base, "ObjectDescriptor")
    od.extra = _od_contents(data, q, e, base, (ES_ID_REF, 2, "ES_ID_Ref"), od.es_id_refs,
                            od.es_descriptors)
    return od


def _od_contents(data: bytes, q: int, e: int, base: int, es_ref: tuple[int, int, str],
                 es_ids: list, es_descriptors: list) -> bytes:
    """The descriptors inside an (initial) object descriptor: the ES references of kind
    ``es_ref`` (tag, size, name: ES_ID_Inc in an IOD, ES_ID_Ref in an OD) into ``es_ids``,
    ES_Descriptors into ``es_descriptors``; every other descriptor is kept as bytes (returned)."""
    tag, size, name = es_ref
    extra = bytearray()
    while q < e:
        t, ds, de = read_descriptor(data, q, e, base)
        if t == tag:
            if de - ds != size:
                raise _err(f"{name} of {de - ds} bytes, {size} expected", base + q)
            es_ids.append(int.from_bytes(data[ds:de], "big"))
        elif t == ES_DESCRIPTOR:
            es_descriptors.append(_es_descriptor(data, ds, de, base))
        else:
            extra += data[q:de]
        q = de
    return bytes(extra)


def parse_od_commands(data: bytes, base: int = 0) -> list[ODCommand]:
    """The OD commands of one OD access unit."""
    out = []
    q = 0
    while q < len(data):
        tag, s, e = read_descriptor(data, q, len(data), base)
        if tag == OD_UPDATE:
            cmd = ODCommand(tag)
            r = s
            while r < e:
                t, ds, de = read_descriptor(data, r, e, base)
                if t not in (MP4_OD, OBJECT_DESCRIPTOR):
                    raise _err(f"ObjectDescriptorUpdate holds descriptor 0x{t:02X}, not an "
                               f"ObjectDescriptor", base + r)
                cmd.ods.append(_object_descriptor(data, t, ds, de, base))
                r = de
            out.append(cmd)
        else:
            out.append(ODCommand(tag, raw=bytes(data[s:e])))
        q = e
    return out
