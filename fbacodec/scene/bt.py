"""BT, the MPEG-4 BIFS text format that GPAC's MP4Box reads and dumps (bifs.md §8), and VRML97.

:func:`read_bt` turns BT (or a ``#VRML V2.0 utf8`` file built from the same nodes) into the scene
model of :mod:`fbacodec.scene.model`; :func:`write_bt` prints a scene back in MP4Box's dump style.
Field values are untyped text in BT: the node tables (:mod:`fbacodec.bifs.nodetables`) give each
field its type, and the reader converts to the model's types (floats rounded to float32, as GPAC
stores every scene float; SFTime stays float64).

Node IDs (bifs.md §8): DEF'd nodes are numbered 1, 2, 3, ... in order of first DEF in the text, as
MP4Box's BT loader does.  A DEF name of GPAC's dump form ``N<k>`` takes ID k+1 (so a ``_dec.bt``
re-reads to the IDs of the bitstream it was dumped from); the other names take the free IDs in
order of appearance.  A comment ``# fbacodec:ids NAME=ID ...`` (written by :func:`write_bt` only
when text order cannot express the IDs) fixes IDs explicitly; MP4Box ignores it.  Route IDs work
the same way with ``R<k>`` names; with ``mp4box=True`` DEF'd routes take 1, 2, ... in text order
whatever their names, as MP4Box's loader does.

Commands (``AT <time> { ... }``; ``RAP AT`` marks a random access point):

==============================================  ==========================================
``REPLACE SCENE BY node`` [``ROUTE`` ...]       SceneReplace (following ROUTEs fold into it)
``REPLACE X BY node``                           NodeReplace
``REPLACE X.f BY value``                        FieldReplace
``REPLACE X.f[i] BY value``                     IndexedValueReplace
``REPLACE ROUTE R BY A.f TO B.g``               RouteReplace
``INSERT AT X.children[i] node``                NodeInsert (position i)
``APPEND TO X.children node``                   NodeInsert (position -1, the end)
``INSERT X.f[i] value`` / ``APPEND X.f v``      IndexedValueInsert (into ``children`` too)
``INSERT ROUTE [DEF R] A.f TO B.g``, ``ROUTE``  RouteInsert
``DELETE X`` / ``DELETE X.f[i]``                NodeDelete / IndexedValueDelete
``DELETE ROUTE R``                              RouteDelete
``XDELETE X``                                   NodeDeleteEx
``GLOBALQP node``                               GlobalQuantizer
``MULTIPLEREPLACE X { f value ... }``           MultipleReplace
``MULTIPLEINDREPLACE X.f [ [i] value ... ]``    MultipleIndexedReplace
==============================================  ==========================================

Only ``REPLACE X.f BY``, ``REPLACE X BY`` and ``INSERT AT X.children[i]`` occur in GPAC's
vectors; the spelling of the other commands is fbacodec's reading of GPAC's BT grammar (not
checked against MP4Box).  Index ``[-1]`` (or ``[LAST]``) means the last position.  SFURL values:
a bare integer or a string
``"od:N"`` (N decimal) is an object-descriptor reference (:class:`ODUrl`), any other string a
URL (so a URL string of the form ``od:N`` cannot be expressed).
PROTO / EXTERNPROTO declarations come before the scene node (or, in a later scene, between
``REPLACE SCENE BY`` and its root); a PROTO body numbers its DEF'd nodes and routes from 1 in text
order.  ``SceneReplace.use_names`` is not
carried by BT (it is MP4Box's ``-def`` option): it reads as False.  A .wrl whose root is not one
grouping node gets its root nodes wrapped in a Group (BT requires one SFTopNode root).

The InitialObjectDescriptor block is parsed generically into ``BtDocument.iod`` (nested dicts with
a ``"_type"`` key, lists for ``[...]``); its scene ES_Descriptor's ``BIFSConfig`` /
``BIFSv2Config`` becomes ``BtDocument.config``, with MP4Box's overrides applied (bifs.md §1:
``nodeIDbits = max(given, bitsize(max node ID), 1)``, ``routeIDbits = bitsize(max route ID)``;
``pixelMetric`` absent means FALSE, as MP4Box does on the GPAC suite; descriptor field names
are case-insensitive, as in GPAC: ``esdescr``, ``es_id``).  Without a BIFSConfig block
``BtDocument.config`` is None and the stream gets ``BifsConfig()`` with the same nodeIDbits and
routeIDbits rules.  The stream timescale is the SLConfigDescriptor's ``timeStampResolution`` if
given, else 1000.
"""

from __future__ import annotations

import base64
import binascii
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import FormatWarning, ParseError
from ..float32 import format_float32, to_float32
from ..limits import LimitError, Limits, resolve
from ..bifs import nodetables as nt
from ..bifs.coding import node_def_of, proto_node_def
from ..bifs.script import empty_default_text
from .model import (AccessUnit, BifsConfig, BifsStream, FieldReplace, GlobalQuantizer,
                    IndexedValueDelete, IndexedValueInsert, IndexedValueReplace,
                    MultipleIndexedReplace, MultipleReplace, Node, NodeDelete, NodeDeleteEx, XReplace,
                    NodeInsert, NodeReplace, ODUrl, Route, RouteDelete, RouteInsert, RouteReplace,
                    SceneReplace, SFImage, IS, Proto, ProtoDelete, ProtoDeleteAll, ProtoField,
                    ProtoInsert, SourceText)

__all__ = ["BtDocument", "read_bt", "format_float32", "to_float32", "auto_name"]

MAX_DEPTH = Limits.max_depth    # node nesting limit (default; ``limits.max_depth`` applies)
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1

# at most 10 digits: a longer N<k> is an ordinary name (its ID could not fit nodeIDbits anyway)
_AUTO_NODE = re.compile(r"N(\d{1,10})\Z")
_AUTO_ROUTE = re.compile(r"R(\d{1,10})\Z")
_NO_AUTO = re.compile(r"(?!)(\d)")
# atomic group: no backtracking (a long run of digits that fails to match stays linear)
_NUMBER = re.compile(r"[+-]?(?:0[xX][0-9a-fA-F]+|(?>\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\Z")
_INT = re.compile(r"[+-]?(?:0[xX][0-9a-fA-F]+|\d+)\Z")
_NAME = re.compile(r'[^\s\d+\-.,{}\[\]"#][^\s.,{}\[\]"#]*\Z')
_RESERVED = {"DEF", "USE", "NULL", "TRUE", "FALSE", "true", "false", "ROUTE", "TO", "AT", "RAP",
             "BY", "IN", "REPLACE", "INSERT", "APPEND", "DELETE", "XDELETE", "GLOBALQP", "SCENE",
             "LAST", "END", "PROTO", "EXTERNPROTO", "MULTIPLEREPLACE", "MULTIPLEINDREPLACE",
             "XREPLACE", "INSERTPROTO", "DELETEPROTO", "UPDATE", "InitialObjectDescriptor"}




def auto_name(node_id: int) -> str:
    """GPAC's dump name of a DEF'd node without a name: ``N<id-1>``."""
    return f"N{node_id - 1}"


# --- document --------------------------------------------------------------------------------

@dataclass
class BtDocument:
    stream: BifsStream
    config: BifsConfig | None = None          # from the IOD's BIFSConfig block, None without one
    names: dict[str, int] = field(default_factory=dict)        # DEF name -> node ID
    route_names: dict[str, int] = field(default_factory=dict)  # DEF name -> route ID
    iod: dict | None = None                   # the InitialObjectDescriptor block, raw
    vrml: bool = False                        # the text had a "#VRML V2.0" header


# --- tokenizer -------------------------------------------------------------------------------
#
# The scanner is lazy: the parser asks for the token at a text position, so the bulk of a scene,
# the numbers of its MF fields, is never cut into Python tokens: an MF field of numbers is
# validated by one regular expression and converted by numpy in one call (``mf_numbers``).
# Line and column are computed from a token's position only when a message needs them.

# SFStrings that carry bytes (bifs.md §11)
_BYTE_FIELDS = frozenset({("BitWrapper", "buffer"), ("CacheTexture", "image"),
                          ("CacheTexture", "decoderSpecificInfo")})
_SEPS = " \t\r\n\f\v,"                               # what separates tokens (commas included)
_SKIP = re.compile(r"(?:[ \t\r\n\f\v,]+|#[^\n]*)*")
_WORD_RE = re.compile(r'[^ \t\r\n\f\v,{}\[\]"#.]+')
_COMMON_TOKEN = re.compile(r'(?:[ \t\r\n\f\v,]+|#[^\n]*)*+(?:([{}\[\]])|'
                           r'([A-Za-z_][^ \t\r\n\f\v,{}\[\]"#.]*+))')
_NUMTOK_RE = re.compile(r'[^ \t\r\n\f\v,{}\[\]"#]+')  # a number runs to a delimiter ('.' too)
_STRING_RE = re.compile(r'"([^"\\]*(?:\\.[^"\\]*)*)"', re.S)
_UNESCAPE = re.compile(r"\\(.)", re.S)
# MP4Box's loader: a string ends at the first quote not right after a backslash, and only a
# backslash before the quote is an escape (``\\`` stays two backslashes; suite:
# bifs-text-unicode codes "& ' \\" > <" as  & ' \" > <)
_MP4BOX_STRING_RE = re.compile(r'"((?:[^"\\]|\\(?!")|\\")*)"', re.S)

# the pre-pass stops at strings and comments (skipped; the ids pragma is a comment) and at DEF
_TOKEN_BOUNDARY = frozenset(' \t\r\n\f\v,{}[]"#.')
# an MF field of numbers, fast path: only these characters, then numpy parses the numbers; the
# parse must use every character and give one number per token, else the token path decides
_FLOAT_CHARS = re.compile(r"[0-9eE+\-. \t\r\n\f\v,]*+\Z")
_INT_CHARS = re.compile(r"[0-9+\- \t\r\n\f\v,]*+\Z")
_LONG_TOKEN = re.compile(r"[^ \t\r\n\f\v,]{12}")
# a token that does not start as a number (numpy reads a lone "+" as 0): the token path decides
_BAD_FLOAT_START = re.compile(r"(?:\A|(?<=[ \t\r\n\f\v,]))(?![+-]?(?:[0-9]|\.[0-9]))"
                              r"[^ \t\r\n\f\v,]")
_BAD_INT_START = re.compile(r"(?:\A|(?<=[ \t\r\n\f\v,]))(?![+-]?[0-9])[^ \t\r\n\f\v,]")
_SEP_LUT = np.zeros(256, bool)
_SEP_LUT[np.frombuffer(_SEPS.encode(), np.uint8)] = True
# longer integer literals are out of every range (and of int())
_MAX_INT_DIGITS = 40
_FAST_MF = {"SFInt32", "SFFloat", "SFTime", *nt.NCOMP}


class _Tok:
    __slots__ = ("kind", "text", "pos", "end")

    def __init__(self, kind: str, text: str, pos: int, end: int):
        self.kind = kind      # "word", "num", "str", "punct", "eof"
        self.text = text      # word/number text, string value, punct char
        self.pos = pos        # offset of the token in the text
        self.end = end

    def describe(self) -> str:
        if self.kind == "eof":
            return "end of file"
        if self.kind == "str":
            return f"string {self.text[:60]!r}"
        if self.kind == "num":
            return f"number {self.text[:60]}"
        return f"'{self.text[:60]}'"


# --- ID assignment ---------------------------------------------------------------------------

def _next_available_id(taken) -> int:
    """GPAC's scene graph's next available node ID: 1 in an empty graph, else the first gap
    above the smallest ID in use (so IDs below it stay free: {3, 4, 6} gives 5)."""
    if not taken:
        return 1
    ids = sorted(taken)
    last = ids[0]
    for i in ids[1:]:
        if i > last + 1:
            break
        last = i
    return last + 1


def _assign_ids(node_names: list[_Tok], route_names: list[_Tok], pragmas,
                err, mp4box: bool = False,
                inserted: set[int] = frozenset()) -> tuple[dict[str, int], dict[str, int]]:
    """DEF name -> ID for nodes and for routes (see the module docstring).  ``mp4box``:
    MP4Box's BT loader rule instead (docs/bifs-nodes.md): one pass in text order, ``N<k>`` with
    k >= 1 takes ID k+1 if free, any other name (``N0`` included) the scene graph's next
    available ID (:func:`_next_available_id`)."""
    fixed = {}
    for name, num, tok in pragmas:
        if name in fixed and fixed[name] != num:
            raise err(f"fbacodec:ids gives {name} two IDs", tok)
        fixed[name] = num

    def assign(names: list[_Tok], auto: re.Pattern, what: str) -> dict[str, int]:
        out: dict[str, int] = {}
        taken: dict[int, str] = {}

        def take(name: str, num: int, tok: _Tok, pragma: bool = False) -> None:
            # the pragma may give one ID to several names (a node replaced by a new DEF)
            if num in taken and taken[num] != name and not pragma:
                raise err(f"{what} names {taken[num]!r} and {name!r} both want ID {num}", tok)
            out[name] = num
            taken[num] = name

        for t in names:
            if t.text in fixed:
                take(t.text, fixed[t.text], t, pragma=True)
        if mp4box and auto is _AUTO_NODE:
            for t in names:
                if t.text in out:
                    continue
                m = auto.match(t.text)
                if m and int(m.group(1)) >= 1 and int(m.group(1)) + 1 not in taken:
                    take(t.text, int(m.group(1)) + 1, t)
                    continue
                take(t.text, _next_available_id(taken), t)
            return out
        for t in names:
            m = auto.match(t.text)
            if t.text not in out and m:
                take(t.text, int(m.group(1)) + 1, t)
        nxt = 1
        for t in names:
            if t.text not in out:
                while nxt in taken:
                    nxt += 1
                take(t.text, nxt, t)
        return out

    def assign_routes_mp4box() -> dict[str, int]:
        # MP4Box's loader (docs/bifs-nodes.md): a name met again keeps its ID; the name of an
        # INSERT ROUTE DEF of the form R<k> (k >= 1) takes k+1 if no route has it; any other
        # takes the next route ID: max scene route ID + 1 until an inserted route set the
        # "max defined" ID, then that maximum + 1
        out: dict[str, int] = {}
        used: set[int] = set()
        scene_max = max_defined = 0
        for t in names_fixed(route_names, out, used):
            if t.text in out:
                continue
            num = 0
            m = re.match(r"R([0-9]{1,9})", t.text) if t.pos in inserted else None
            if m and int(m.group(1)) and int(m.group(1)) + 1 not in used:
                num = int(m.group(1)) + 1
            elif max_defined:
                max_defined += 1
                num = max_defined
            else:
                num = scene_max + 1
            out[t.text] = num
            used.add(num)
            if t.pos in inserted:
                max_defined = max(max_defined, num)
            else:
                scene_max = max(scene_max, num)
        return out

    def names_fixed(names: list[_Tok], out: dict[str, int], used: set[int]) -> list[_Tok]:
        for t in names:
            if t.text in fixed:
                out[t.text] = fixed[t.text]
                used.add(fixed[t.text])
        return names

    # routes: MP4Box numbers DEF'd routes in order of appearance whatever their names (suite
    # scene bifs-command-delete-route: its only route, "R1", gets ID 1); mp4box=True follows
    # MP4Box's loader (assign_routes_mp4box). GPAC's dumps name the route of ID k R<k-1>
    # whatever the order (suite: bifs-command-animated-osmo4logo_dec.bt, whose first route,
    # ID 2, is R1): the default reading takes R<k> = ID k+1, as for nodes
    routes = assign_routes_mp4box() if mp4box else assign(route_names, _AUTO_ROUTE, "route")
    return assign(node_names, _AUTO_NODE, "node"), routes


# --- parser ----------------------------------------------------------------------------------

def _node_def(node: Node) -> nt.NodeDef:
    """The field table of ``node`` (its PROTO's interface for an instance)."""
    return node_def_of(node)


def _node_in_ndt(node_type: str, ndt: str | None) -> bool:
    if ndt is None or ndt == "SFWorldNode":
        return True
    return any(m["ndt"] == ndt for m in nt.node_def(node_type).ndt_membership)


# object descriptor commands (UPDATE OD, REMOVE ESD, ...): they belong to the OD stream
_OD_COMMAND_TARGETS = frozenset(("OD", "ESD", "IPMPD", "IPMPDX"))
_EMPTY_DEFAULT = {"SFBool": "FALSE", "SFString": '""', "SFURL": '""', "SFNode": "NULL",
                  "SFImage": "0 0 0", "SFVec2f": "0 0", "SFVec3f": "0 0 0", "SFColor": "0 0 0",
                  "SFRotation": "0 0 1 0", "SFVec4f": "0 0 0 0"}
_SCRIPT_EVENTS = {"field": "field", "eventIn": "eventIn", "eventOut": "eventOut",
                  "inputOnly": "eventIn", "outputOnly": "eventOut", "initializeOnly": "field"}
_EVENT_ALIASES = {"field": "field", "exposedField": "exposedField", "eventIn": "eventIn",
                  "eventOut": "eventOut", "inputOnly": "eventIn", "outputOnly": "eventOut",
                  "initializeOnly": "field", "inputOutput": "exposedField"}


class _Parser:
    def __init__(self, text: str, source: str, limits: Limits | None = None,
                 mp4box: bool = False, gpac_strings: bool = False):
        self.mp4box = mp4box
        self.gpac_strings = mp4box or gpac_strings     # strings as GPAC reads and dumps them
        self.source = source
        self.text = text
        self.n = len(text)
        self.limits = resolve(limits)
        self.pos = 0                                # where the next token not in buf starts
        self.buf: list[_Tok] = []                   # look-ahead tokens, buf[0] the current one
        self.defined: dict[str, Node] = {}          # DEF name -> the current Node of that name
        self.def_types: dict[str, list[tuple[int, str]]] = {}   # DEF name -> (pos, node type)
        self.forward: dict[str, Node] = {}          # USE'd before its DEF: the Node to fill
        self.scope: set[str] = set()                # names DEF'd in the current command
        self.depth = 0
        self.nodes = 0
        self.decoded = 0                            # bytes of MF numbers read (8 per number)
        self.max_route_id = 0
        self.vrml = False
        self.pending_routes: list[Route] = []       # ROUTEs met inside node bodies
        self.warned_od = False                      # OD commands skipped (one warning)
        self.deferred_buffers: list = []            # command buffers with forward references
        self.protos: dict[str, Proto] = {}          # PROTOs declared so far, by name
        self.proto_alts: dict[str, list[Proto]] = {}  # every PROTO of a name (GPAC's Proto0s)
        self.proto_stack: list[Proto] = []          # the PROTO whose body is being read
        self.scene_protos: list[Proto] = []
        self.od_only_block = False
        self.main_es_id = 1                 # AT ... IN <ES_ID>: the stream read
        self.warned_stream = False
        self.node_ids, self.route_ids = self._prepass()

    # positions and errors
    def line_col(self, pos: int) -> tuple[int, int]:
        return self.text.count("\n", 0, pos) + 1, pos - self.text.rfind("\n", 0, pos)

    def error(self, msg: str, tok: _Tok | None = None) -> ParseError:
        tok = tok or self.peek()
        line, col = self.line_col(tok.pos)
        return ParseError(msg, source=self.source, line=line, column=col)

    def limit(self, name: str, value: int, what: str, tok: _Tok | None = None) -> LimitError:
        tok = tok or self.peek()
        line, col = self.line_col(tok.pos)
        return LimitError(name, value, getattr(self.limits, name), what,
                          source=self.source, line=line, column=col)

    def expected(self, what: str, tok: _Tok | None = None) -> ParseError:
        tok = tok or self.peek()
        return self.error(f"expected {what}, found {tok.describe()}", tok)

    # the scanner
    def scan(self, pos: int) -> _Tok:
        """The token at or after text position ``pos`` (separators and comments skipped)."""
        text = self.text
        m = _COMMON_TOKEN.match(text, pos)            # a brace or a plain word: one match
        if m is not None:
            if m.group(1):
                return _Tok("punct", m.group(1), m.start(1), m.end())
            if m.end() - m.start(2) <= self.limits.max_string_length:
                return _Tok("word", m.group(2), m.start(2), m.end())
        pos = _SKIP.match(text, pos).end()
        if pos >= self.n:
            return _Tok("eof", "", self.n, self.n)
        c = text[pos]
        if c in "{}[]" or (c == "." and not (pos + 1 < self.n and text[pos + 1].isdigit())):
            return _Tok("punct", c, pos, pos + 1)
        if c == '"':
            if pos and text[pos - 1] not in _TOKEN_BOUNDARY:
                # a quote glued to a word ('x.mp4"'): GPAC reads on to the end of the line
                # with quotes only toggling (_gpac_word), not to a closing quote
                value, end = _gpac_word(text, pos)
                return _Tok("str", value, pos, end)
            m = (_MP4BOX_STRING_RE if self.gpac_strings else _STRING_RE).match(text, pos)
            if m is None:
                raise self.error("unterminated string", _Tok("str", "", pos, pos))
            body = m.group(1)
            if len(body) > self.limits.max_string_length:
                raise self.limit("max_string_length", len(body), "string length",
                                 _Tok("str", "", pos, pos))
            if "\\" in body:
                body = body.replace('\\"', '"') if self.gpac_strings else _UNESCAPE.sub(r"\1", body)
            return _Tok("str", body, pos, m.end())
        m = (_NUMTOK_RE if c in "+-0123456789." else _WORD_RE).match(text, pos)
        word = m.group()
        if len(word) > self.limits.max_string_length:
            raise self.limit("max_string_length", len(word), "token length",
                             _Tok("word", "", pos, pos))
        if c in "+-0123456789.":
            if not _NUMBER.match(word):
                raise self.error(f"bad number {word[:60]!r}", _Tok("num", word, pos, pos))
            return _Tok("num", word, pos, m.end())
        return _Tok("word", word, pos, m.end())

    def _proto_body_end(self, pos: int) -> int:
        """After ``PROTO``: the end of ``name [ interface ] { body }`` (or where it stops
        making sense; the parser reports the error)."""
        t = self.scan(pos)                          # the name
        for opener in ("[", "{"):
            t = self.scan(t.end)
            if t.kind != "punct" or t.text != opener:
                return t.pos
            depth = 1
            while depth:
                t = self.scan(t.end)
                if t.kind == "eof":
                    return t.pos
                if t.kind == "punct" and t.text in "[{":
                    depth += 1
                elif t.kind == "punct" and t.text in "]}":
                    depth -= 1
        return t.end

    def _prepass(self) -> tuple[dict[str, int], dict[str, int]]:
        """DEF names in text order (node and route IDs depend on all of them, so they are found
        first, by one regular-expression pass over the text) and the ids pragma."""
        node_names: list[_Tok] = []
        route_names: list[_Tok] = []
        inserted: set[int] = set()          # positions of the names of INSERT ROUTE DEF
        pragmas: list[tuple[str, int, _Tok]] = []
        distinct: set[str] = set()
        text, n, pos = self.text, self.n, 0
        ahead = {'"': -1, "#": -1, "DEF": -1, "PROTO": -1, "USE": -1}   # next occurrence
        defs_seen: set[str] = set()
        while True:
            for key, at in ahead.items():
                if at < pos:
                    at = text.find(key, pos)
                    ahead[key] = n if at < 0 else at
            i = min(ahead.values())
            if i >= n:
                break
            if text[i] == '"':
                if i and text[i - 1] not in _TOKEN_BOUNDARY:   # inside a GPAC word (below)
                    pos = _gpac_word(text, i)[1]
                    continue
                sm = (_MP4BOX_STRING_RE if self.gpac_strings else _STRING_RE).match(text, i)
                if sm is None:
                    raise self.error("unterminated string", _Tok("str", "", i, i))
                pos = sm.end()
                continue
            if text[i] == "#":
                j = text.find("\n", i)
                pos = n if j < 0 else j
                comment = text[i + 1:pos].strip()
                if comment.startswith("fbacodec:ids"):
                    tok = _Tok("word", "#", i, i)
                    for item in comment[len("fbacodec:ids"):].split():
                        name, _, num = item.rpartition("=")
                        if not name or not re.fullmatch(r"[0-9]{1,10}", num) or \
                                not 1 <= int(num) <= INT32_MAX:
                            raise self.error(f"bad fbacodec:ids entry {item[:60]!r}, expected "
                                             f"NAME=ID", tok)
                        pragmas.append((name, int(num), tok))
                continue
            if text.startswith("PROTO", i):
                pos = i + 5
                if (not i or text[i - 1] in _TOKEN_BOUNDARY) and (pos >= n or
                                                                 text[pos] in _TOKEN_BOUNDARY):
                    # a PROTO body numbers its own DEFs (proto_declaration): skip past it
                    pos = self._proto_body_end(pos)
                continue
            pos = i + 3
            if (i and text[i - 1] not in _TOKEN_BOUNDARY) or (pos < n and
                                                              text[pos] not in _TOKEN_BOUNDARY):
                continue                    # part of a longer word
            name = self.scan(pos)
            if name.kind != "word":
                continue
            if text.startswith("USE", i):
                # MP4Box gives a name USE'd before its DEF its ID where the USE is (its loader
                # makes a placeholder node there); the default reading numbers by DEFs only
                if self.mp4box and name.text not in defs_seen:
                    defs_seen.add(name.text)
                    node_names.append(name)
                continue
            nxt = self.scan(name.end)
            if nxt.kind == "word" and nxt.text != "ROUTE":
                self.def_types.setdefault(name.text, []).append((name.pos, nxt.text))
            defs_seen.add(name.text)
            # "DEF R ROUTE ..." or GPAC's "INSERT ROUTE DEF R ..." name a route
            before = text[max(0, i - 40):i].rstrip()
            after_route = before.endswith("ROUTE") and (len(before) == 5 or
                                                        before[-6] in _TOKEN_BOUNDARY)
            is_route = (nxt.kind == "word" and nxt.text == "ROUTE") or after_route
            (route_names if is_route else node_names).append(name)
            if after_route:
                inserted.add(name.pos)
            if name.text not in distinct:
                distinct.add(name.text)
                if len(distinct) > self.limits.max_def_names:
                    raise self.limit("max_def_names", len(distinct), "DEF names", name)
        return _assign_ids(node_names, route_names, pragmas, lambda msg, tok: self.error(msg, tok),
                           self.mp4box, inserted)

    # token helpers
    def peek(self, ahead: int = 0) -> _Tok:
        buf = self.buf
        while len(buf) <= ahead:
            buf.append(self.scan(buf[-1].end if buf else self.pos))
        return buf[ahead]

    def next(self) -> _Tok:
        t = self.peek()
        if t.kind != "eof":
            self.buf.pop(0)
            self.pos = t.end
        return t

    def is_word(self, text: str, ahead: int = 0) -> bool:
        t = self.peek(ahead)
        return t.kind == "word" and t.text == text

    def is_punct(self, ch: str, ahead: int = 0) -> bool:
        t = self.peek(ahead)
        return t.kind == "punct" and t.text == ch

    def expect_punct(self, ch: str, context: str = "") -> _Tok:
        if not self.is_punct(ch):
            raise self.expected(f"'{ch}'" + (f" {context}" if context else ""))
        return self.next()

    def expect_word(self, what: str) -> _Tok:
        t = self.peek()
        if t.kind != "word":
            raise self.expected(what)
        return self.next()

    def expect_keyword(self, word: str) -> _Tok:
        if not self.is_word(word):
            raise self.expected(word)
        return self.next()

    # numbers
    def int_text(self, t: _Tok) -> int:
        """The integer of a token matching ``_INT`` (decimal or 0x hex, signed)."""
        body = t.text.lstrip("+-")
        if len(body) > _MAX_INT_DIGITS:       # int() refuses > 4300 digits; nothing needs 40
            raise self.error(f"integer {t.text[:20]}... ({len(body)} digits) is out of range", t)
        v = int(body, 16) if body[:2].lower() == "0x" else int(body)
        return -v if t.text.startswith("-") else v

    def number(self, what: str) -> float:
        t = self.peek()
        if t.kind != "num":
            raise self.expected(f"a number ({what})")
        self.next()
        if _INT.match(t.text) and "x" in t.text.lower():
            return float(self.int_text(t))
        return float(t.text)             # keeps the sign of "-0"

    def float32(self, what: str) -> float:
        t = self.peek()
        v = self.number(what)
        try:
            return to_float32(v)
        except OverflowError:
            raise self.error(f"{t.text} is out of float32 range ({what})", t) from None

    def int32(self, what: str) -> int:
        t = self.peek()
        if t.kind != "num" or not _INT.match(t.text):
            raise self.expected(f"an integer ({what})")
        self.next()
        v = self.int_text(t)
        if t.text.lstrip("+-").lower().startswith("0x") and 0 <= v <= 0xFFFFFFFF:
            v = v - (1 << 32) if v > INT32_MAX else v
        if not INT32_MIN <= v <= INT32_MAX:
            raise self.error(f"integer {t.text} out of SFInt32 range ({what})", t)
        return v

    # field values
    def sf_value(self, ftype: str, what: str, ndt: str | None = None) -> Any:
        if ftype == "SFBool":
            t = self.peek()
            if t.kind == "word" and t.text in ("TRUE", "true"):
                self.next()
                return True
            if t.kind == "word" and t.text in ("FALSE", "false"):
                self.next()
                return False
            raise self.expected(f"TRUE or FALSE ({what})")
        if ftype == "SFInt32":
            return self.int32(what)
        if ftype == "SFFloat":
            return self.float32(what)
        if ftype == "SFTime":
            return self.number(what)
        if ftype == "SFColor" and self.peek().kind == "word" and self.peek().text[:1] == "$":
            return self.hex_color(what)
        if ftype in nt.NCOMP:
            n = nt.NCOMP[ftype]
            return tuple(self.float32(f"{what}, {ftype} component {i + 1} of {n}")
                         for i in range(n))
        if ftype == "SFString":
            t = self.peek()
            if t.kind != "str":
                raise self.expected(f"a string ({what})")
            self.next()
            # MP4Box's loader skips the blanks after an opening quote (suite:
            # bifs-2D-interactivity-touchsensor-move_over, " Mouse has " -> "Mouse has ")
            return t.text.lstrip(" \t") if self.mp4box else t.text
        if ftype == "SFURL":
            t = self.peek()
            if t.kind == "num":
                return ODUrl(self._od_id(t, t.text, what))
            if t.kind == "word" and t.text[:3].lower() == "od:":
                # GPAC's unquoted OD reference: url [od:10]
                return ODUrl(self._od_id(t, t.text[3:], what))
            if t.kind == "str" and re.fullmatch(r"\d+", t.text):
                # MP4Box codes a quoted all-digit URL as an OD ID (suite: url "5" -> OD 5)
                return ODUrl(self._od_id(t, t.text, what))
            if t.kind != "str":
                raise self.expected(f"a URL string or OD ID ({what})")
            self.next()
            if t.text[:3].lower() == "od:" and t.text[3:].strip().isdigit():
                return ODUrl(self._od_id(t, t.text[3:], what, consumed=True))
            return t.text
        if ftype == "SFImage":
            return self.sf_image(what)
        if ftype == "SFNode":
            return self.sf_node(ndt, what)
        if ftype == "SFCommandBuffer":
            return self.command_buffer(what)
        if ftype == "SFScript":
            # the script text, kept as written (the SFScript coder reads it)
            t = self.peek()
            if t.kind != "str":
                raise self.expected(f"a script string ({what})")
            self.next()
            return SourceText(t.text, self.source, self.line_col(t.pos)[0])
        raise self.error(f"field type {ftype} is not supported ({what})")

    def hex_color(self, what: str) -> tuple:
        """GPAC's ``$RRGGBB`` colour: three bytes scaled to [0, 1].  ``$AARRGGBB`` (8 digits)
        keeps the last three bytes (suite: bifs-all ``$FFAA00FF`` is dumped 0.666667 0 1)."""
        t = self.next()
        if not re.fullmatch(r"\$(?:[0-9A-Fa-f]{2})?[0-9A-Fa-f]{6}", t.text):
            raise self.expected(f"a colour $RRGGBB ({what})", t)
        v = int(t.text[1:], 16) & 0xFFFFFF
        return tuple(to_float32(((v >> sh) & 0xFF) / 255.0) for sh in (16, 8, 0))

    def command_buffer(self, what: str) -> list:
        """SFCommandBuffer (Conditional.buffer, InputSensor.buffer): ``{ commands }``.  A buffer
        that names a node DEF'd further on (GPAC's "non-linear parsing") is read again at the
        end of the text."""
        start = self.mark()
        defined, scope = dict(self.defined), set(self.scope)
        try:
            return self._command_buffer_now(what)
        except ParseError as e:
            if "is not defined in this text" not in str(e) and "undefined" not in str(e):
                raise
        # the names DEF'd by the part read are DEF'd again when it is read again
        self.defined, self.scope = defined, scope
        self.rewind(start)
        self.skip_balanced()
        cmds: list = []
        self.deferred_buffers.append((cmds, start, what))
        return cmds

    def parse_deferred_buffers(self) -> None:
        end = self.mark()
        while self.deferred_buffers:
            cmds, start, what = self.deferred_buffers.pop(0)
            self.rewind(start)
            cmds.extend(self._command_buffer_now(what))
        self.rewind(end)

    def mark(self) -> int:
        """The text position of the current token (for :meth:`rewind`)."""
        return self.peek().pos

    def rewind(self, pos: int) -> None:
        self.buf = []
        self.pos = pos

    def _command_buffer_now(self, what: str) -> list:
        self.expect_punct("{", f"opening the command buffer ({what})")
        cmds: list = []
        scope, pending = self.scope, self.pending_routes
        self.pending_routes = []
        try:
            while not self.is_punct("}"):
                if self.peek().kind == "eof":
                    raise self.expected(f"'}}' closing the command buffer ({what})")
                self.scope = set()
                self.command(cmds)
        finally:
            self.scope, self.pending_routes = scope, pending
        self.next()
        return cmds

    def _od_id(self, tok: _Tok, text: str, what: str, consumed: bool = False) -> int:
        if not consumed:
            self.next()
        if not re.fullmatch(r"\d+", text.strip()):
            raise self.error(f"bad object descriptor ID {text[:60]!r} ({what})", tok)
        if len(text.strip()) > 10:
            raise self.error(f"object descriptor ID {text.strip()[:20]}... does not fit 10 bits "
                             f"({what})", tok)
        v = int(text)
        if v > 1023:
            raise self.error(f"object descriptor ID {v} does not fit 10 bits ({what})", tok)
        return v

    def sf_image(self, what: str) -> SFImage:
        t0 = self.peek()
        w = self.int32(f"{what}, SFImage width")
        h = self.int32(f"{what}, SFImage height")
        c = self.int32(f"{what}, SFImage components")
        if not (0 <= w < 4096 and 0 <= h < 4096 and 1 <= c <= 4):
            raise self.error(f"bad SFImage size {w} x {h} x {c} (width, height < 4096, 1..4 "
                             f"components) ({what})", t0)
        if w * h > (self.n - self.peek().pos + 1) // 2:     # a pixel takes 2 characters or more
            raise self.error(f"SFImage {w} x {h} needs {w * h} pixels, the file has fewer "
                             f"values left ({what})", t0)
        if w * h > self.limits.max_mf_values:
            raise self.limit("max_mf_values", w * h, f"SFImage pixels ({what})", t0)
        self.count_decoded(w * h * c, t0)
        out = bytearray()
        limit = 1 << (8 * c)
        for p in range(w * h):
            t = self.peek()
            if t.kind != "num" or not _INT.match(t.text):
                raise self.expected(f"pixel {p + 1} of {w * h} ({what})")
            self.next()
            v = self.int_text(t)
            if not 0 <= v < limit:
                raise self.error(f"pixel value {t.text} does not fit {c} components ({what})", t)
            out += v.to_bytes(c, "big")
        return SFImage(w, h, c, bytes(out))

    def count_decoded(self, nbytes: int, tok: _Tok) -> None:
        self.decoded += nbytes
        if self.decoded > self.limits.max_decoded_bytes:
            raise self.limit("max_decoded_bytes", self.decoded, "bytes of field values", tok)

    def mf_numbers(self, sft: str, open_tok: _Tok, what: str) -> list | None:
        """A whole MF field of numbers after its '[' in one pass (validated by one regular
        expression, converted by numpy), or None when the field needs the token-by-token path
        (hex integers, comments, an error to report with its position, ...)."""
        start = open_tok.end
        end = self.text.find("]", start)
        if end < 0:
            return None
        seg = self.text[start:end]
        is_int = sft == "SFInt32"
        if not (_INT_CHARS if is_int else _FLOAT_CHARS).match(seg) or \
                (_BAD_INT_START if is_int else _BAD_FLOAT_START).search(seg):
            return None
        ncomp = nt.NCOMP.get(sft, 1)
        sep = _SEP_LUT[np.frombuffer(seg.encode("ascii"), np.uint8)]
        first = ~sep                                   # the first character of each token
        first[1:] &= sep[:-1]
        ntok = int(np.count_nonzero(first))
        del first
        if ntok % ncomp:
            return None
        if ntok // ncomp > self.limits.max_mf_values:     # before the numbers are allocated
            raise self.limit("max_mf_values", ntok // ncomp, f"values of {what}", open_tok)
        self.count_decoded(8 * ntok, open_tok)
        del sep
        if is_int and _LONG_TOKEN.search(seg):        # at most a sign and 10 digits a token
            return None
        if not ntok:
            arr = np.zeros(0, np.int64 if is_int else np.float64)
        else:
            try:
                arr = np.fromstring(seg.replace(",", " ") if "," in seg else seg,
                                    dtype=np.int64 if is_int else np.float64, sep=" ")
            except ValueError:                        # a malformed token: reported below
                return None
        if arr.size != ntok:
            return None
        if is_int:
            if arr.size and (arr.min() < INT32_MIN or arr.max() > INT32_MAX):
                return None
            out = arr.tolist()
        elif sft == "SFTime":
            out = arr.tolist()
        else:
            with np.errstate(over="ignore"):
                f = arr.astype(np.float32)
            if not np.isfinite(f).all():
                return None                 # float32 overflow: reported with its token below
            out = f.tolist() if ncomp == 1 else _vectors(f.reshape(-1, ncomp))
        self.buf.clear()
        self.pos = end
        self.next()                         # the ']'
        return out

    def mf_value(self, ftype: str, what: str, ndt: str | None = None) -> list:
        sft = nt.sf_type(ftype)
        if not self.is_punct("["):
            if ftype == "MFNode":
                node = self.sf_node(ndt, what)
                return [] if node is None else [node]
            return [self.sf_value(sft, what, ndt)]
        open_tok = self.next()
        if sft in _FAST_MF:
            out = self.mf_numbers(sft, open_tok, what)
            if out is not None:
                return out
        out = []
        ncomp = nt.NCOMP.get(sft, 1)
        while not self.is_punct("]"):
            if self.peek().kind == "eof":
                raise self.expected(f"']' closing {what}")
            i = len(out)
            if i >= self.limits.max_mf_values:
                raise self.limit("max_mf_values", i + 1, f"values of {what}")
            if sft in _FAST_MF:
                self.count_decoded(8 * ncomp, self.peek())
            if ftype == "MFNode":
                node = self.sf_node(ndt, f"{what}[{i}]", allow_null=False)
                out.append(node)
            else:
                out.append(self.sf_value(sft, f"{what}[{i}]"))
        self.next()
        return out

    def field_value(self, fd: nt.FieldDef, what: str) -> Any:
        if fd.is_mf:
            return self.mf_value(fd.type, what, fd.ndt)
        return self.sf_value(fd.type, what, fd.ndt)

    # nodes
    def sf_node(self, ndt: str | None, what: str, allow_null: bool = True) -> Node | None:
        t = self.peek()
        if t.kind != "word":
            raise self.expected(f"a node ({what})")
        if t.text == "NULL":
            if not allow_null:
                raise self.error(f"NULL is not allowed in an MFNode list ({what})")
            self.next()
            return None
        if t.text == "USE":
            self.next()
            nt_ = self.expect_word(f"a DEF name after USE ({what})")
            node = self.defined.get(nt_.text) or self.forward.get(nt_.text)
            if node is None:
                node = self.forward_use(nt_)
            if node.proto is None and not _node_in_ndt(node.type, ndt):
                raise self.error(f"node {node.type} (USE {nt_.text}) is not valid in {what} "
                                 f"(expects {ndt})", nt_)
            return node
        return self.node(ndt, what)

    def node(self, ndt: str | None, what: str) -> Node:
        name_tok = None
        if self.is_word("DEF"):
            self.next()
            name_tok = self.expect_word("a name after DEF")
        t = self.expect_word(f"a node type ({what})")
        if t.text in ("PROTO", "EXTERNPROTO"):
            raise self.error("a PROTO declaration is not a node value", t)
        proto = self._instance_proto(t.text)
        ahead = self.forward.pop(name_tok.text, None) if name_tok is not None else None
        if ahead is not None and ahead.type == t.text and not self.proto_stack:
            node, nd = ahead, _node_def(ahead)        # the node a USE before this DEF made
        elif proto is not None:
            node, nd = Node(t.text, proto=proto), proto_node_def(proto)
        elif not nt.is_known_node(t.text):
            raise self.error(f"unknown node type {t.text!r} ({what}); expected one of "
                             f"{', '.join(sorted(nt.known_nodes()))}", t)
        elif not _node_in_ndt(t.text, ndt):
            raise self.error(f"node {t.text} is not valid in {what} (expects {ndt})", t)
        else:
            node, nd = Node(t.text), nt.node_def(t.text)
        if name_tok is not None:
            name = name_tok.text
            if name in self.scope:
                raise self.error(f"name {name!r} is DEF'd twice", name_tok)
            if self.proto_stack:
                # a PROTO body numbers its DEF'd nodes from 1 in text order
                ids = self.proto_node_ids
                if name not in ids:
                    ids[name] = len(ids) + 1
                node.node_id = ids[name]
            elif name in self.node_ids:
                node.node_id = self.node_ids[name]
            else:       # defensive: the pre-pass and the parser disagree on the text
                raise self.error(f"DEF {name!r} where the pre-pass saw none (a string or "
                                 f"comment read two ways?)", name_tok)
            m = _AUTO_NODE.match(name)
            node.name = None if m and int(m.group(1)) + 1 == node.node_id else name
            # known from its DEF on, as in GPAC's loader: a USE inside its own fields makes a
            # cycle, which BIFS allows (suite: bifs-misc-cyclic-graph, bifs-keynavigator)
            self.defined[name] = node
            self.scope.add(name)
        self.nodes += 1
        if self.nodes > self.limits.max_nodes:
            raise self.limit("max_nodes", self.nodes, "nodes", t)
        self.depth += 1
        if self.depth > self.limits.max_depth:
            raise self.limit("max_depth", self.depth, "nodes nested deeper than max_depth", t)
        # MP4Box reads a node type without '{' as the node with all fields default (suite:
        # bifs-3D-positioning-gravity, "USE B Shape ]")
        braced = self.peek().kind == "punct" and self.peek().text == "{"
        if braced:
            self.next()
        while braced:
            ft = self.peek()
            if ft.kind == "punct" and ft.text == "}":
                self.next()
                break
            if ft.kind != "word":
                raise self.expected(f"a field name of {t.text} or '}}'")
            if ft.text in ("ROUTE", "DEF") and (ft.text == "ROUTE" or self.is_word("ROUTE", 2)):
                self.pending_routes.append(self.route_statement())
                continue
            if ft.text in ("PROTO", "EXTERNPROTO"):
                raise self.error("a PROTO cannot be declared inside a node", ft)
            self.next()
            fd = _field_of(nd, ft.text)
            if fd is None and proto is None and t.text == "Script" and \
                    ft.text in _SCRIPT_EVENTS:
                self.script_declaration(node, ft)
                nd = _node_def(node)
                continue
            if fd is None:
                raise self.error(f"unknown field {ft.text!r} of node {t.text}; expected one of "
                                 f"{', '.join(f.name for f in nd.fields)}", ft)
            if self.is_word("IS"):
                node.fields[fd.name] = self.is_binding(fd, t.text)
                continue
            if fd.event in ("eventIn", "eventOut"):
                raise self.error(f"{t.text}.{fd.name} is an {fd.event} and cannot have a value", ft)
            if fd.name in node.fields:
                raise self.error(f"field {fd.name} of {t.text} given twice", ft)
            node.fields[fd.name] = self.field_value(fd, f"{t.text}.{fd.name}")
            if (t.text, fd.name) in _BYTE_FIELDS and isinstance(node.fields[fd.name], str):
                node.fields[fd.name] = self._byte_string(node.fields[fd.name], ft)
        self.depth -= 1
        return node

    def forward_use(self, name_tok: _Tok) -> Node:
        """``USE name`` before ``DEF name``: GPAC's loader accepts it (a placeholder node that
        the DEF later replaces everywhere), so the USE is the node DEF'd further on, of the type
        named there (suite: bifs-keynavigator, ``right USE KN2`` before ``DEF KN2``)."""
        name = name_tok.text
        later = [typ for pos, typ in self.def_types.get(name, ()) if pos > name_tok.pos]
        if self.proto_stack or not later or name not in self.node_ids:
            raise self.error(f"USE of undefined name {name!r}; expected a name DEF'd before",
                             name_tok)
        proto = self.protos.get(later[0])
        if proto is None and not nt.is_known_node(later[0]):
            raise self.error(f"USE {name}: its DEF names an unknown node type {later[0]!r}",
                             name_tok)
        node = Node(later[0], proto=proto)
        node.node_id = self.node_ids[name]
        m = _AUTO_NODE.match(name)
        node.name = None if m and int(m.group(1)) + 1 == node.node_id else name
        self.forward[name] = node
        return node

    def _byte_string(self, text: str, tok: _Tok) -> str:
        """An SFString that carries bytes (BitWrapper.buffer, CacheTexture.image and
        .decoderSpecificInfo): GPAC's dumps print the bytes as a ``data:...;base64,`` URL
        (suite: bifs-all_dec.bt), and MP4Box's loader also reads an even run of hex digits as
        bytes (bifs-all.bt ``buffer "01A2B8"`` is coded 01 A2 B8).  The bytes are kept as the
        decoder keeps them: text if they are UTF-8, else Latin-1."""
        data = None
        if text[:5].lower() == "data:" and ";base64," in text:
            try:
                data = base64.b64decode(text.split(";base64,", 1)[1], validate=True)
            except (binascii.Error, ValueError):
                raise self.error("bad base64 data in a data: URL", tok) from None
        elif self.mp4box and text and len(text) % 2 == 0 and \
                all(c in "0123456789abcdefABCDEF" for c in text):
            data = bytes.fromhex(text)
        if data is None:
            return text
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError:
            return data.decode("latin-1")

    # references
    def node_ref(self, what: str) -> tuple[str, Node | None, int, _Tok]:
        """A DEF name used by a command: (name, node or None, node ID, token)."""
        t = self.expect_word(f"a node name ({what})")
        node = self.defined.get(t.text)
        if node is not None:
            return t.text, node, node.node_id, t
        m = _AUTO_NODE.match(t.text)
        if m:                 # GPAC dump name of a node this text does not define
            return t.text, None, int(m.group(1)) + 1, t
        raise self.error(f"undefined node name {t.text!r}; expected a name DEF'd before", t)

    def typed_ref(self, what: str) -> tuple[str, Node, _Tok]:
        name, node, _, t = self.node_ref(what)
        if node is None:
            raise self.error(f"node {name!r} is not defined in this text, its type (needed for "
                             f"{what}) is unknown", t)
        return name, node, t

    def field_ref(self, node: Node, name: str, what: str) -> nt.FieldDef:
        self.expect_punct(".", f"after node name {name}")
        ft = self.expect_word(f"a field name of {node.type}")
        fd = _field_of(_node_def(node), ft.text)
        if fd is None:
            raise self.error(f"unknown field {ft.text!r} of node {node.type} ({name})", ft)
        return fd

    def index(self) -> int:
        self.expect_punct("[")
        t = self.peek()
        if t.kind == "word" and t.text in ("LAST", "END"):
            self.next()
            v = -1
        else:
            v = self.int32("index")
            if v < -1:
                raise self.error(f"bad index {v}", t)
        self.expect_punct("]", "closing the index")
        return v

    def route_statement(self, route_done: bool = False) -> Route:
        rid = name = None
        if self.is_word("DEF"):
            self.next()
            nt_ = self.expect_word("a route name")
            name = nt_.text
            if self.proto_stack:
                # a PROTO body numbers its DEF'd routes from 1 in text order
                ids = self.proto_route_ids
                rid = ids.setdefault(name, len(ids) + 1)
            else:
                rid = self.route_ids[name]
            self.max_route_id = max(self.max_route_id, rid)
            m = _AUTO_ROUTE.match(name)
            if m and int(m.group(1)) + 1 == rid:
                name = None
        if not route_done:
            self.expect_keyword("ROUTE")
        out_node, out_field = self.route_end("eventOut")
        self.expect_keyword("TO")
        in_node, in_field = self.route_end("eventIn")
        return Route(out_node, out_field, in_node, in_field, rid, name)

    def route_end(self, kind: str) -> tuple[int, str]:
        name, node, t = self.typed_ref(f"route {kind}")
        self.expect_punct(".", f"after node name {name}")
        ft = self.expect_word(f"a field name of {node.type}")
        nd = _node_def(node)
        fname = ft.text
        if not nd.has_field(fname):
            base = fname
            if kind == "eventIn" and fname.startswith("set_"):
                base = fname[4:]
            elif kind == "eventOut" and fname.endswith("_changed"):
                base = fname[:-8]
            if nd.has_field(base) and nd.field(base).event == "exposedField":
                fname = base
            else:
                raise self.error(f"unknown field {ft.text!r} of node {node.type} ({name})", ft)
        fd = nd.field(fname)
        ok = fd.out is not None if kind == "eventOut" else fd.in_ is not None
        if not ok:
            raise self.error(f"{node.type}.{fname} cannot be a route {kind}", ft)
        return node.node_id, fname

    def route_id_ref(self) -> int:
        t = self.expect_word("a route name")
        if self.proto_stack and t.text in getattr(self, "proto_route_ids", {}):
            return self.proto_route_ids[t.text]
        if t.text in self.route_ids:
            return self.route_ids[t.text]
        m = _AUTO_ROUTE.match(t.text)
        if m:
            return int(m.group(1)) + 1
        raise self.error(f"undefined route name {t.text!r}", t)

    # top level
    def parse(self) -> BtDocument:
        doc = BtDocument(BifsStream(BifsConfig()))
        if self.is_word("InitialObjectDescriptor"):
            self.next()
            doc.iod = self.descriptor_body("InitialObjectDescriptor")
            es = _scene_es(doc.iod)
            es_id = _ci(es, "ES_ID") if es is not None else None
            if isinstance(es_id, int):
                self.main_es_id = es_id
        roots: list[Node] = []
        top_routes: list[Route] = []
        aus: list[AccessUnit] = []
        first_root_tok = None
        while True:
            t = self.peek()
            if t.kind == "eof":
                break
            if t.kind == "word" and t.text in ("AT", "RAP"):
                au = self.at_block()
                if au.commands or not self.od_only_block:
                    aus.append(au)
                continue
            if t.kind == "word" and (t.text == "ROUTE" or (t.text == "DEF" and
                                                            self.is_word("ROUTE", 2))):
                top_routes.append(self.route_statement())
                continue
            if t.kind == "word" and t.text in ("PROTO", "EXTERNPROTO"):
                if roots:
                    raise self.error("PROTO declarations must come before the scene node")
                self.scene_protos.append(self.proto_declaration())
                continue
            if t.kind == "word" and t.text in ("InitialObjectDescriptor", "ObjectDescriptor"):
                raise self.error(f"{t.text} must come first")
            if t.kind != "word":
                raise self.expected("a node, ROUTE or AT block")
            if aus:
                raise self.error("the scene node must come before the AT blocks")
            first_root_tok = first_root_tok or t
            roots.append(self.node(None, "the scene"))
        self.parse_deferred_buffers()
        for name in self.forward:       # the DEF after the USE was not read as predicted
            raise self.error(f"USE of {name!r} before its DEF, which does not define a "
                             f"{self.forward[name].type} where the text said", self.scan(0))
        top_routes = self.pending_routes + top_routes
        self.pending_routes = []
        root = None
        if roots:
            root = roots[0]
            top_ok = len(roots) == 1 and _node_in_ndt(root.type, "SFTopNode")
            if not top_ok:
                if not self.vrml:
                    if len(roots) > 1:
                        raise self.error("more than one top node (BT has one scene root)",
                                         first_root_tok)
                    raise self.error(f"node {root.type} cannot be the scene root (expects "
                                     f"SFTopNode: Group, OrderedGroup, Layer2D, Layer3D)",
                                     first_root_tok)
                root = Node("Group", {"children": roots})     # VRML: several roots -> a Group
        stream = doc.stream
        # MP4Box's BT loader opens AU 0 with a SceneReplace whatever the file holds, so a file
        # without a scene node still codes one with a NULL root (suite: bifs-remoteiod, an IOD
        # only), unless an AT 0 block replaces the scene itself or the scene stream is imported
        # (an ES_Descriptor with a muxInfo: a wrapper); an empty text stays an empty stream
        scene_at_0 = any(isinstance(c, SceneReplace) for au in aus if au.time == 0
                         for c in au.commands)
        es = _scene_es(doc.iod) if doc.iod is not None else None
        imported = es is not None and _ci(es, "muxInfo") is not None
        empty = doc.iod is None and not aus
        if root is not None or top_routes or self.scene_protos or not (
                scene_at_0 or imported or empty):
            stream.access_units.append(AccessUnit(
                0, [SceneReplace(root, top_routes, False, self.scene_protos)], True))
        stream.access_units.extend(aus)
        # MP4Box makes one access unit of the commands of one time: an "AT 0" block after the
        # scene joins the scene's AU (suite: bifs-2D-viewport-simple)
        merged: list[AccessUnit] = []
        for au in stream.access_units:
            if merged and merged[-1].time == au.time:
                merged[-1].commands.extend(au.commands)
                merged[-1].is_rap = merged[-1].is_rap or au.is_rap
            else:
                merged.append(au)
        stream.access_units[:] = merged
        doc.names = dict(self.node_ids)
        doc.route_names = dict(self.route_ids)
        max_id = max(self.node_ids.values(), default=0)
        max_rid = max([self.max_route_id, *self.route_ids.values()])
        need_bits = max(1, max_id.bit_length())
        if doc.iod is not None:
            doc.config = _config_from_iod(doc.iod, need_bits, max_rid.bit_length(), self)
            ts = _find_key(doc.iod, "timeStampResolution")
            if isinstance(ts, int) and not isinstance(ts, bool) and ts > 0:
                stream.timescale = ts
        if doc.config is not None:
            stream.config = doc.config
        else:       # MP4Box's defaults for a scene without BIFSConfig
            stream.config = BifsConfig(node_id_bits=need_bits, route_id_bits=max_rid.bit_length())
        return doc

    # PROTOs (docs/bifs-nodes.md)
    def _declare(self, proto: Proto) -> None:
        self.protos[proto.name] = proto
        self.proto_alts.setdefault(proto.name, []).append(proto)

    def _instance_proto(self, name: str) -> Proto | None:
        """The PROTO an instance of ``name`` refers to.  GPAC's dumps call every unnamed PROTO
        of a list ``Proto0`` (suite: bifs-all_dec.bt, an EXTERNPROTO and a PROTO both
        Proto0): of several PROTOs of one name, the latest whose interface takes every field
        the instance gives a value (looked ahead up to its closing brace)."""
        cands = self.proto_alts.get(name)
        if not cands or len(cands) < 2:
            return self.protos.get(name)
        known = {f.name for p in cands for f in p.fields}
        given, depth, k = {}, 0, 0
        while True:
            t = self.peek(k)
            k += 1
            if t.kind == "eof" or (k == 1 and not (t.kind == "punct" and t.text == "{")):
                break
            if t.kind == "punct" and t.text in "{[":
                depth += 1
            elif t.kind == "punct" and t.text in "}]":
                depth -= 1
                if depth == 0:
                    break
            elif depth == 1 and t.kind == "word" and t.text in known:
                given[t.text] = self.peek(k)           # the value's first token

        def takes(ftype: str, v: _Tok) -> bool:
            # the value's first token fits the field type (the PROTOs of one name in a dump
            # may differ in their fields' types only: bifs-misc-hc-proto-depthgroup_dec.bt)
            if v.kind == "punct" and v.text == "[":
                return ftype.startswith("MF")
            if v.kind == "num":
                return ftype[2:] in ("Int32", "Float", "Time", "Vec2f", "Vec3f", "Vec4f",
                                     "Color", "Rotation", "Image", "URL")
            if v.kind == "str":
                return ftype[2:] in ("String", "URL", "Script")
            if v.kind == "word" and v.text in ("TRUE", "FALSE", "true", "false"):
                return ftype[2:] == "Bool"
            if v.kind == "word":
                return ftype[2:] in ("Node", "Color")
            return True
        for p in reversed(cands):
            ok = {f.name: f.type for f in p.fields if f.event in ("field", "exposedField")}
            if all(n in ok and takes(ok[n], v) for n, v in given.items()):
                return p
        return self.protos.get(name)

    def proto_declaration(self) -> Proto:
        """``PROTO Name [ interface ] { body }`` or ``EXTERNPROTO Name [ interface ] urls``.
        PROTO IDs are given in declaration order from 1 (MP4Box: protoIDbits = bitsize of
        the count)."""
        kw = self.next()
        extern = kw.text == "EXTERNPROTO"
        nt_ = self.expect_word(f"a name after {kw.text}")
        if nt.is_known_node(nt_.text):
            raise self.error(f"PROTO name {nt_.text!r} is already a node type", nt_)
        self.next_proto_id = getattr(self, "next_proto_id", 0) + 1
        proto = Proto(self.next_proto_id, nt_.text)
        self.expect_punct("[", f"opening the interface of {nt_.text}")
        while not self.is_punct("]"):
            et = self.expect_word("an event type (field, exposedField, eventIn, eventOut)")
            ev = _EVENT_ALIASES.get(et.text)
            if ev is None:
                raise self.expected("field, exposedField, eventIn or eventOut", et)
            tt = self.expect_word("a field type")
            if tt.text not in nt.FIELD_TYPE_CODES:
                raise self.error(f"unknown field type {tt.text!r} in PROTO {nt_.text}", tt)
            fn = self.expect_word("a field name")
            pf = ProtoField(fn.text, tt.text, ev)
            if ev in ("field", "exposedField"):
                fd = proto_node_def(Proto(0, nt_.text, [pf])).fields[0]
                nxt = self.peek()
                if extern and (self.is_punct("]") or (nxt.kind == "word"
                                                      and nxt.text in _EVENT_ALIASES)):
                    # an EXTERNPROTO field without a default: the type's empty value
                    pf.default = nt.parse_default(tt.text, "[]" if tt.text.startswith("MF")
                                                  else _EMPTY_DEFAULT.get(tt.text, "0"))
                else:
                    pf.default = self.field_value(fd, f"{nt_.text}.{fn.text}")
            proto.fields.append(pf)
        self.next()
        if extern:
            fd = nt.FieldDef("url", "MFURL", "field", 0, 0, None, None, None, None, "", None)
            a = self.peek()
            if a.kind == "str" and a.end < self.n and self.text[a.end] not in _TOKEN_BOUNDARY \
                    and "\n" not in self.text[a.pos:a.end]:
                # GPAC writes (and reads) ""od:20"" / ""lib.bt#NAME"": one word in which
                # quotes only toggle quoting (_gpac_word)
                w, end = _gpac_word(self.text, a.pos)
                self.buf.clear()
                self.pos = end
                proto.extern_urls = [ODUrl(self._od_id(a, w[3:], "EXTERNPROTO url", True))
                                     if w[:3].lower() == "od:" else w]
            else:
                proto.extern_urls = (self.mf_value("MFURL", f"EXTERNPROTO {nt_.text} url")
                                     if self.is_punct("[") else
                                     [self.sf_value("SFURL", f"EXTERNPROTO {nt_.text} url")])
            del fd
            self._declare(proto)
            return proto
        # the name is bound after the body: inside it, the name is still an earlier PROTO's
        # (GPAC's dumps name several PROTOs "Proto0": bifs-proto-multiple_dec.bt)
        self.expect_punct("{", f"opening the body of PROTO {nt_.text}")
        pending, self.pending_routes = self.pending_routes, []
        outer_deferred, self.deferred_buffers = self.deferred_buffers, []
        # a PROTO body has its own DEF names
        outer = (self.defined, self.scope, getattr(self, "next_proto_id", 0),
                 getattr(self, "proto_node_ids", {}), getattr(self, "proto_route_ids", {}),
                 self.protos)
        outer_alts, self.proto_alts = self.proto_alts, {k: list(v) for k, v in
                                                        self.proto_alts.items()}
        # ... its own node, route and PROTO IDs, from 1 (suite: bifs-proto-nested), and the
        # PROTOs it declares are its own (VRML's scoping: not known after the body)
        (self.defined, self.scope, self.next_proto_id, self.proto_node_ids,
         self.proto_route_ids, self.protos) = {}, set(), 0, {}, {}, dict(self.protos)
        self.proto_stack.append(proto)
        try:
            while not self.is_punct("}"):
                t = self.peek()
                if t.kind == "eof":
                    raise self.expected(f"'}}' closing PROTO {nt_.text}")
                if t.kind == "word" and t.text in ("PROTO", "EXTERNPROTO"):
                    proto.protos.append(self.proto_declaration())
                elif t.kind == "word" and (t.text == "ROUTE" or (t.text == "DEF" and
                                                                  self.is_word("ROUTE", 2))):
                    self.pending_routes.append(self.route_statement())
                else:
                    proto.body.append(self.sf_node("SFWorldNode", f"PROTO {nt_.text}",
                                                   allow_null=False))
            self.next()
            # buffers that name the body's later nodes/routes: read in the body's scope
            self.parse_deferred_buffers()
            proto.routes = self.pending_routes
        finally:
            self.deferred_buffers = outer_deferred
            self.proto_stack.pop()
            self.pending_routes = pending
            (self.defined, self.scope, self.next_proto_id, self.proto_node_ids,
             self.proto_route_ids, self.protos) = outer
        self.proto_alts = outer_alts
        self._declare(proto)
        return proto

    def script_declaration(self, node: Node, et: _Tok) -> None:
        """``eventIn SFTime act``, ``eventOut SFFloat x``, ``field SFInt32 count 0``: one of a
        Script's own fields (VRML's ``inputOnly``/``outputOnly``/``initializeOnly`` too); a
        field takes a value (or ``IS`` inside a PROTO), events take none."""
        ev = _SCRIPT_EVENTS[et.text]
        tt = self.expect_word("a field type")
        if tt.text not in nt.FIELD_TYPE_CODES or tt.text in ("SFScript", "MFScript"):
            raise self.error(f"unknown field type {tt.text!r} in a Script field declaration", tt)
        fn = self.expect_word("a field name")
        if _field_of(_node_def(node), fn.text) is not None:
            raise self.error(f"Script field {fn.text!r} declared twice", fn)
        pf = ProtoField(fn.text, tt.text, ev, nt.parse_default(tt.text,
                                                              empty_default_text(tt.text)))
        if node.script_fields is None:
            node.script_fields = []
        node.script_fields.append(pf)
        fd = _node_def(node).field(fn.text)
        if self.is_word("IS"):
            node.fields[fd.name] = self.is_binding(fd, "Script")
        elif ev == "field":
            node.fields[fd.name] = self.field_value(fd, f"Script.{fd.name}")

    def is_binding(self, fd: nt.FieldDef, ntype: str) -> IS:
        t = self.next()                                          # IS
        if not self.proto_stack:
            raise self.error(f"IS outside a PROTO body ({ntype}.{fd.name})", t)
        proto = self.proto_stack[-1]
        pt = self.expect_word(f"an interface field of PROTO {proto.name}")
        try:
            pf = proto.field(pt.text)
        except KeyError:
            raise self.error(f"PROTO {proto.name} has no interface field {pt.text!r}",
                             pt) from None
        if pf.type != fd.type and not (pf.type in ("MFString", "MFURL")
                                       and fd.type in ("MFString", "MFURL")):
            raise self.error(f"{ntype}.{fd.name} ({fd.type}) IS {pt.text} ({pf.type}): the "
                             f"types differ", pt)
        return IS(pf.name)

    def skip_od_command(self, t: _Tok) -> None:
        """``UPDATE OD [...]``, ``REMOVE ESD [...]``, ...: object descriptor commands belong to
        the OD stream, not to the BIFS stream; read past them (one warning per document)."""
        target = self.next()
        if not self.warned_od:
            self.warned_od = True
            warnings.warn(f"{self.source}:{self.line_col(t.pos)[0]}: {t.text} {target.text} and "
                          f"other object "
                          f"descriptor commands belong to the OD stream; skipped",
                          FormatWarning, stacklevel=4)
        # up to its bracketed list: "REMOVE ESD FROM 10 [20]", "UPDATE OD [ ... ]"
        for _ in range(4):
            if self.is_punct("["):
                break
            self.next()
        # only the square brackets count: GPAC's dumps of some descriptors (ociDescr's
        # DefaultDescriptor, suite: bifs-timeline-mediasensor-segment_dec.bt) leave braces open
        self.skip_balanced("[]")

    def skip_balanced(self, pairs: str = "[]{}") -> None:
        """Read past one value: a word/number/string, or a group bracketed by ``pairs``."""
        opening, closing = pairs[0::2], pairs[1::2]
        t = self.next()
        if t.kind != "punct" or t.text not in opening:
            return
        depth = 1
        while depth:
            t = self.next()
            if t.kind == "eof":
                raise self.expected("a closing bracket", t)
            if t.kind == "punct" and t.text in opening:
                depth += 1
            elif t.kind == "punct" and t.text in closing:
                depth -= 1

    def at_block(self) -> AccessUnit:
        rap = False
        if self.is_word("RAP"):
            self.next()
            rap = True
        self.expect_keyword("AT")
        t = self.peek()
        if t.kind == "word" and re.fullmatch(r"D[0-9]{1,19}", t.text):
            # "AT D<t>": t after the previous AT block (MP4Box's loader; suite: bifs-all.bt)
            self.next()
            time = getattr(self, "last_at_time", 0) + int(t.text[1:])
        else:
            if t.kind != "num" or not _INT.match(t.text):
                raise self.expected("an integer time after AT")
            self.next()
            time = self.int_text(t)
        if time < 0:
            raise self.error("negative AT time", t)
        if time >= 1 << 63:
            raise self.error(f"AT time {t.text} does not fit 63 bits", t)
        self.last_at_time = time
        if self.is_word("IN"):
            # the block belongs to the stream of that ES_ID: the main scene stream's (the
            # IOD's first scene ES_Descriptor, ES_ID 1 without one) is read, another stream's
            # block is skipped with one warning (suite: bifs-linking-animationstream, ES 5)
            self.next()
            et = self.peek()
            if et.kind != "num" or not _INT.match(et.text):
                raise self.expected("an ES_ID after AT ... IN", et)
            self.next()
            es_id = self.int_text(et)
            if es_id != self.main_es_id:
                if not self.warned_stream:
                    self.warned_stream = True
                    warnings.warn(f"{self.source}:{self.line_col(t.pos)[0]}: AT blocks of "
                                  f"stream ES_ID {es_id} (not the main scene stream, ES_ID "
                                  f"{self.main_es_id}) skipped", FormatWarning, stacklevel=4)
                if not self.is_punct("{"):
                    raise self.expected("'{' opening the AT block")
                self.skip_balanced("{}")
                self.od_only_block = True
                return AccessUnit(time, [], rap)
        self.expect_punct("{", "opening the AT block")
        cmds: list = []
        skipped = False
        while not self.is_punct("}"):
            if self.peek().kind == "eof":
                raise self.expected("'}' closing the AT block")
            if skipped and not cmds and (self.is_word("RAP") or self.is_word("AT")):
                # GPAC's dumps leave a block of OD commands unclosed before the next block
                self.od_only_block = True
                return AccessUnit(time, cmds, rap)
            self.scope = set()
            n = len(cmds)
            self.command(cmds)
            skipped = skipped or len(cmds) == n
        self.next()
        # a block of OD commands only makes no BIFS access unit
        self.od_only_block = skipped and not cmds
        return AccessUnit(time, cmds, rap)

    def command(self, cmds: list) -> None:
        t = self.peek()
        if t.kind != "word":
            raise self.expected("a command (REPLACE, INSERT, APPEND, DELETE, ROUTE, ...)")
        w = t.text
        if w == "ROUTE" or (w == "DEF" and self.is_word("ROUTE", 2)):
            r = self.route_statement()
            if cmds and isinstance(cmds[-1], SceneReplace):
                cmds[-1].routes.append(r)        # as MP4Box folds them (bifs.md 2.1)
            else:
                cmds.append(RouteInsert(r))
            return
        self.next()
        if w == "REPLACE":
            self.replace(cmds)
        elif w in ("INSERT", "APPEND"):
            self.insert(cmds, w == "APPEND")
        elif w == "DELETE":
            if self.is_word("ROUTE"):
                self.next()
                cmds.append(RouteDelete(self.route_id_ref()))
            elif self.is_punct(".", 1):
                name, node, _ = self.typed_ref("DELETE")
                fd = self.field_ref(node, name, "DELETE")
                self._need_mf(fd, node)
                cmds.append(IndexedValueDelete(node.node_id, fd.name, self.index()))
            else:
                cmds.append(NodeDelete(self.node_ref("DELETE")[2]))
        elif w == "XDELETE":
            cmds.append(NodeDeleteEx(self.node_ref("XDELETE")[2]))
        elif w == "GLOBALQP":
            cmds.append(GlobalQuantizer(self.sf_node("SFWorldNode", "GLOBALQP")))
        elif w == "MULTIPLEREPLACE":
            name, node, _ = self.typed_ref("MULTIPLEREPLACE")
            nd = _node_def(node)
            self.expect_punct("{", "after the MULTIPLEREPLACE node name")
            values: dict[str, Any] = {}
            while not self.is_punct("}"):
                ft = self.expect_word(f"a field name of {node.type} or '}}'")
                fd = _field_of(nd, ft.text)
                if fd is None or fd.def_ is None:
                    raise self.error(f"unknown field {ft.text!r} of node {node.type}", ft)
                values[fd.name] = self.field_value(fd, f"{node.type}.{fd.name}")
            self.next()
            cmds.append(MultipleReplace(node.node_id, values))
        elif w == "MULTIPLEINDREPLACE":
            name, node, _ = self.typed_ref("MULTIPLEINDREPLACE")
            fd = self.field_ref(node, name, "MULTIPLEINDREPLACE")
            self._need_mf(fd, node)
            self.expect_punct("[", "opening the MULTIPLEINDREPLACE list")
            vals: dict[int, Any] = {}
            while not self.is_punct("]"):
                if self.peek().kind == "eof":
                    raise self.expected("']'")
                if self.is_punct("["):
                    pos = self.index()
                else:               # GPAC's dumps: "pos BY value"
                    pt = self.peek()
                    pos = self.int32("a position")
                    if pos < 0:
                        raise self.error(f"bad position {pos}", pt)
                    self.expect_keyword("BY")
                vals[pos] = self._indexed_value(fd, f"{node.type}.{fd.name}[{pos}]")
            self.next()
            cmds.append(MultipleIndexedReplace(node.node_id, fd.name, vals))
        elif w in ("UPDATE", "REMOVE") and self.peek().kind == "word" and \
                self.peek().text in _OD_COMMAND_TARGETS:
            self.skip_od_command(t)
            return
        elif w == "XREPLACE":
            cmds.append(self.xreplace())
        elif w == "INSERTPROTO":
            # INSERTPROTO [ PROTO ... ]: extended update 0 (ProtoListInsert)
            self.expect_punct("[", "opening the INSERTPROTO list")
            protos = []
            while not self.is_punct("]"):
                if not (self.is_word("PROTO") or self.is_word("EXTERNPROTO")):
                    raise self.expected("PROTO, EXTERNPROTO or ']' (INSERTPROTO)")
                protos.append(self.proto_declaration())
            self.next()
            cmds.append(ProtoInsert(protos))
        elif w == "DELETEPROTO":
            # DELETEPROTO ALL | DELETEPROTO [ name-or-ID ... ]: extended updates 2 and 1; GPAC's
            # dumps print the IDs (bifs-all_dec.bt "DELETEPROTO [3]")
            if self.is_word("ALL"):
                self.next()
                cmds.append(ProtoDeleteAll())
                self.protos, self.proto_alts = {}, {}
                return
            self.expect_punct("[", "opening the DELETEPROTO list")
            ids = []
            while not self.is_punct("]"):
                pt = self.peek()
                if pt.kind == "num":
                    pid = self.int32("a PROTO ID")
                    if pid < 0:
                        raise self.error(f"bad PROTO ID {pid}", pt)
                elif pt.kind == "word" and pt.text in self.protos:
                    self.next()
                    pid = self.protos[pt.text].proto_id
                else:
                    raise self.expected("a declared PROTO name, a PROTO ID or ']' (DELETEPROTO)")
                ids.append(pid)
            self.next()
            self.protos = {k: v for k, v in self.protos.items() if v.proto_id not in ids}
            self.proto_alts = {k: [p for p in v if p.proto_id not in ids]
                               for k, v in self.proto_alts.items()}
            cmds.append(ProtoDelete(ids))
        elif w == "UPDATE":
            raise self.error(f"command {w} is not supported", t)
        else:
            raise self.error(f"unknown command {w!r}; expected REPLACE, INSERT, APPEND, DELETE, "
                             f"XDELETE, GLOBALQP, MULTIPLEREPLACE, MULTIPLEINDREPLACE or ROUTE", t)
        if self.pending_routes:             # ROUTEs written inside the command's node bodies
            routes, self.pending_routes = self.pending_routes, []
            if isinstance(cmds[-1], SceneReplace):
                cmds[-1].routes.extend(routes)
            else:
                cmds.extend(RouteInsert(r) for r in routes)

    def xreplace(self) -> XReplace:
        """``XREPLACE [LAST] N.f[index | M.g][.childField] BY value | O.h`` (docs/bifs-nodes.md;
        GPAC dumps a last-element replace as ``XREPLACE LAST N.f``)."""
        last = False
        if self.is_word("LAST") and not self.is_punct(".", 1):
            self.next()
            last = True
        name, node, _ = self.typed_ref("XREPLACE")
        fd = self.field_ref(node, name, "XREPLACE")
        cmd = XReplace(node.node_id, fd.name)
        indexed = last
        if last:
            self._need_mf(fd, node)
            cmd.index = -1
        elif self.is_punct("["):
            self._need_mf(fd, node)
            indexed = True
            if self.peek(1).kind == "word" and self.is_punct(".", 2):
                self.next()
                iname, inode, _ = self.typed_ref("XREPLACE index")
                ifd = self.field_ref(inode, iname, "XREPLACE index")
                cmd.index_node, cmd.index_field = inode.node_id, ifd.name
                self.expect_punct("]", "closing the index")
            else:
                cmd.index = self.index()
        vnode, vfd = node, fd
        if fd.type == "MFNode" and self.is_punct("."):
            # a field of the child at that index (XReplace.child: as GPAC's decoder resolves it)
            child = cmd.child(node)
            if child is None:
                raise self.error(f"XREPLACE {name}.{fd.name}: no child node there, its field "
                                 f"cannot be resolved")
            vfd = self.field_ref(child, f"{name}.{fd.name}[...]", "XREPLACE")
            vnode, indexed = child, False
            cmd.child_field = vfd.name
        self.expect_keyword("BY")
        if self.peek().kind == "word" and self.is_punct(".", 1):
            fname, fnode, _ = self.typed_ref("XREPLACE source")
            cmd.from_node = fnode.node_id
            cmd.from_field = self.field_ref(fnode, fname, "XREPLACE source").name
        elif indexed:
            cmd.value = self._indexed_value(vfd, f"{vnode.type}.{vfd.name}[]")
        else:
            cmd.value = self.field_value(vfd, f"{vnode.type}.{vfd.name}")
        return cmd

    def _need_mf(self, fd: nt.FieldDef, node: Node) -> None:
        if not fd.is_mf:
            raise self.error(f"{node.type}.{fd.name} is {fd.type}, an indexed command needs an "
                             f"MF field")

    def _indexed_value(self, fd: nt.FieldDef, what: str) -> Any:
        if fd.type == "MFNode":
            # one element coded as an SFNode, so NULL is codable (suite:
            # bifs-command-route-add-children, REPLACE N2.children[0] BY NULL)
            return self.sf_node(fd.ndt, what)
        return self.sf_value(fd.sftype, what)

    def replace(self, cmds: list) -> None:
        if self.is_word("SCENE"):
            self.next()
            self.expect_keyword("BY")
            # the new scene's PROTO list comes between BY and its root (MP4Box's dumps:
            # bifs-all_dec.bt); its PROTO IDs count from 1 again
            protos, self.next_proto_id = [], 0
            while self.is_word("PROTO") or self.is_word("EXTERNPROTO"):
                protos.append(self.proto_declaration())
            root = self.sf_node("SFTopNode", "REPLACE SCENE")
            cmds.append(SceneReplace(root, [], False, protos))
            return
        if self.is_word("ROUTE"):
            self.next()
            rid = self.route_id_ref()
            self.expect_keyword("BY")
            on, of = self.route_end("eventOut")
            self.expect_keyword("TO")
            inn, inf = self.route_end("eventIn")
            cmds.append(RouteReplace(rid, on, of, inn, inf))
            return
        if not self.is_punct(".", 1):
            _, _, nid, _ = self.node_ref("REPLACE")
            self.expect_keyword("BY")
            cmds.append(NodeReplace(nid, self.sf_node("SFWorldNode", "REPLACE")))
            return
        name, node, _ = self.typed_ref("REPLACE")
        fd = self.field_ref(node, name, "REPLACE")
        if self.is_punct("["):
            self._need_mf(fd, node)
            pos = self.index()
            self.expect_keyword("BY")
            val = self._indexed_value(fd, f"{node.type}.{fd.name}[{pos}]")
            cmds.append(IndexedValueReplace(node.node_id, fd.name, val, pos))
            return
        self.expect_keyword("BY")
        cmds.append(FieldReplace(node.node_id, fd.name, self.field_value(fd, f"{node.type}."
                                                                          f"{fd.name}")))

    def insert(self, cmds: list, append: bool) -> None:
        if not append and self.is_word("ROUTE") and self.is_word("DEF", 1):
            self.next()                 # GPAC's "INSERT ROUTE DEF name a.b TO c.d"
            cmds.append(RouteInsert(self.route_statement(route_done=True)))
            return
        if not append and (self.is_word("ROUTE") or (self.is_word("DEF") and
                                                      self.is_word("ROUTE", 2))):
            cmds.append(RouteInsert(self.route_statement()))
            return
        at = False
        if append and self.is_word("TO"):
            self.next()
            at = True
        elif not append and self.is_word("AT"):
            self.next()
            at = True
        name, node, nid, t = self.node_ref("INSERT")
        self.expect_punct(".", f"after node name {name}")
        ft = self.expect_word("a field name")
        pos = -1 if append else self.index()
        if ft.text == "children" and (at or node is None or not _node_def(node).has_field(
                "children")):
            # NodeInsert into the target's child list.  GPAC's own dump can print this for a node
            # without a "children" field (fba_body_dec.bt), so the field is not checked here.
            ndt = None
            if node is not None and _node_def(node).has_field("children"):
                ndt = _node_def(node).field("children").ndt
            cmds.append(NodeInsert(nid, self.sf_node(ndt, f"INSERT into {name}.children"), pos))
            return
        if node is None:
            raise self.error(f"node {name!r} is not defined in this text", t)
        fd = _field_of(_node_def(node), ft.text)
        if fd is None:
            raise self.error(f"unknown field {ft.text!r} of node {node.type} ({name})", ft)
        self._need_mf(fd, node)
        val = self._indexed_value(fd, f"{node.type}.{fd.name}")
        cmds.append(IndexedValueInsert(node.node_id, fd.name, val, pos))

    # descriptors (IOD)
    def descriptor_body(self, dtype: str) -> dict:
        self.depth += 1
        if self.depth > self.limits.max_depth:
            raise self.limit("max_depth", self.depth, "descriptors nested deeper than max_depth")
        self.expect_punct("{", f"after {dtype}")
        out: dict[str, Any] = {"_type": dtype}
        if dtype == "DefaultDescriptor":
            # GPAC dumps a DefaultDescriptor (ociDescr, langDescr) as "DefaultDescriptor {"
            # and, at most, "data" with no value, never closed (suite: bifs-od-language-code,
            # bifs-timeline-mediacontrol-inline-segments-inline _dec.bt); only a "data" with a
            # value is read as a closed block
            if self.is_word("data") and self.peek(1).kind in ("str", "num"):
                self.next()
                out["data"] = self.descriptor_value("data")
                self.expect_punct("}", "closing the DefaultDescriptor")
            elif self.is_word("data"):
                self.next()
            self.depth -= 1
            return out
        while not self.is_punct("}"):
            kt = self.expect_word(f"a {dtype} field name or '}}'")
            out[kt.text] = self.descriptor_value(kt.text)
        self.next()
        self.depth -= 1
        return out

    def descriptor_value(self, key: str) -> Any:
        t = self.peek()
        if t.kind == "num":
            self.next()
            return self.int_text(t) if _INT.match(t.text) else float(t.text)
        if t.kind == "str" and t.end < self.n and self.text[t.end] not in _TOKEN_BOUNDARY \
                and "\n" not in self.text[t.pos:t.end]:
            # a string glued to more text ('""http://x.mp4"', suite:
            # bifs-timeline-mediacontrol-http): MP4Box reads a descriptor value as one word
            # in which quotes only toggle quoting, up to a blank or the end of the line (not a
            # string over several lines: the ID pre-pass reads that one as a string, and the
            # DEF names it holds must stay hidden alike - a mutated IOD fuzz case)
            value, end = _gpac_word(self.text, t.pos)
            self.buf.clear()
            self.pos = end
            return value
        if t.kind == "str":
            self.next()
            return t.text
        if t.kind == "word" and t.text in ("TRUE", "true", "FALSE", "false"):
            self.next()
            return t.text in ("TRUE", "true")
        if t.kind == "word" and self.is_punct("{", 1):
            self.next()
            return self.descriptor_body(t.text)
        if t.kind == "punct" and t.text == "[":
            self.next()
            items = []
            while not self.is_punct("]"):
                if self.peek().kind == "eof":
                    raise self.expected("']'")
                items.append(self.descriptor_value(key))
            self.next()
            return items
        if t.kind == "word":
            self.next()
            return t.text
        raise self.expected(f"a value for {key}")


def _gpac_word(text: str, pos: int) -> tuple[str, int]:
    """(value, end) of the word at ``pos`` as GPAC's BT loader reads descriptor values and
    keywords: a quote toggles quoting and is dropped; outside quotes a blank, ``{ } [ ] ,``
    ends the word; the end of the line always does."""
    out = []
    quoted = False
    i, n = pos, len(text)
    while i < n:
        c = text[i]
        if c in "\r\n":
            break
        if c == '"':
            quoted = not quoted
        elif not quoted and c in " \t{}[],":
            break
        else:
            out.append(c)
        i += 1
    return "".join(out), i


def _vectors(a: np.ndarray) -> list[tuple]:
    """The rows of ``a`` as tuples of Python floats: the columns' floats zipped (no list per row),
    with the cyclic garbage collector paused (millions of new tuples would trigger it over and
    over, for nothing: they hold no cycles)."""
    import gc
    enabled = gc.isenabled()
    gc.disable()
    try:
        return list(zip(*a.T.tolist()))
    finally:
        if enabled:
            gc.enable()


def _field_of(nd: nt.NodeDef, name: str) -> nt.FieldDef | None:
    return nd.field(name) if nd.has_field(name) else None


def _find_key(obj: Any, key: str) -> Any:
    if isinstance(obj, dict):
        if key in obj:
            return obj[key]
        for v in obj.values():
            r = _find_key(v, key)
            if r is not None:
                return r
    elif isinstance(obj, list):
        for v in obj:
            r = _find_key(v, key)
            if r is not None:
                return r
    return None


def _ci(d: Any, key: str, default: Any = None) -> Any:
    """``d[key]`` with GPAC's case-insensitive descriptor field names (``esdescr``, ``es_id``)."""
    if not isinstance(d, dict):
        return default
    if key in d:
        return d[key]
    k = key.lower()
    for name, v in d.items():
        if isinstance(name, str) and name.lower() == k:
            return v
    return default


def _scene_es(iod: dict) -> dict | None:
    for es in _ci(iod, "esDescr", []) or []:
        if isinstance(es, dict):
            dc = _ci(es, "decConfigDescr")
            if isinstance(dc, dict) and _ci(dc, "streamType", 3) == 3:
                return es
    return None


def _config_from_iod(iod: dict, need_bits: int, route_bits: int,
                     p: _Parser) -> BifsConfig | None:
    es = _scene_es(iod)
    dc = _ci(es, "decConfigDescr", {}) if es else {}
    dsi = _ci(dc, "decSpecificInfo") if isinstance(dc, dict) else None
    if not isinstance(dsi, dict):
        return None         # e.g. a wrapper whose config comes from a muxInfo file
    oti = _ci(dc, "objectTypeIndication", 1) if isinstance(dc, dict) else 1
    version = 2 if oti == 2 or dsi.get("_type") == "BIFSv2Config" else 1

    def get(key: str, default: Any, kind: type) -> Any:
        v = _ci(dsi, key, default)
        if kind is bool and isinstance(v, int) and not isinstance(v, bool) and v in (0, 1):
            v = bool(v)
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise p.error(f"BIFSConfig {key}: expected {kind.__name__}, found {v!r}",
                          p.scan(0))
        return v

    cfg = BifsConfig(
        version=version,
        node_id_bits=max(get("nodeIDbits", 0, int), need_bits),
        route_id_bits=route_bits,
        proto_id_bits=0,
        use_3d_mesh_coding=get("use3DMeshCoding", False, bool),
        use_predictive_mf_field=get("usePredictiveMFField", False, bool),
        is_command_stream=get("isCommandStream", True, bool),
        # MP4Box's BIFSConfig default is pixelMetric false (suite scenes without the key)
        pixel_metric=get("pixelMetric", False, bool),
        pixel_width=get("pixelWidth", 0, int),
        pixel_height=get("pixelHeight", 0, int),
    )
    if not 0 <= cfg.node_id_bits <= 31:
        raise p.error(f"nodeIDbits {cfg.node_id_bits} does not fit 5 bits", p.scan(0))
    return cfg


def _drop_if0(text: str) -> str:
    """GPAC's BT preprocessor: ``#if 0`` ... ``#endif`` lines are left out (blanked, so that
    line numbers stay).  Other ``#`` lines are comments anyway."""
    out = []
    depth = 0
    for line in text.split("\n"):
        t = line.strip()
        if depth:
            if t.startswith("#if"):
                depth += 1
            elif t.startswith("#endif"):
                depth -= 1
            out.append("")
            continue
        if re.match(r"#if\s+0\b", t):
            depth = 1
            out.append("")
            continue
        out.append(line)
    return "\n".join(out)


def read_bt(text: str, source: str = "<bt>", *, limits: Limits | None = None,
            mp4box: bool = False, gpac_strings: bool = False) -> BtDocument:
    """Parse BT (or VRML97) text into a :class:`BtDocument`.  Bad input -> ParseError; an input
    beyond ``limits`` (default: :func:`fbacodec.limits.current_limits`) -> LimitError."""
    limits = resolve(limits)
    if text.startswith("\ufeff"):
        text = text[1:]
    # mp4box: read as MP4Box's loader does (its node numbering, blanks after an opening quote
    # dropped), for byte-exact encoding of sources; the default reads GPAC's dumps, N<k> =
    # ID k+1, back to their bitstream IDs, and keeps every string as written (VRML escapes).
    # gpac_strings (implied by mp4box): strings as GPAC's loader reads and its dumper writes
    # them, only a backslash before a quote an escape: a coded `\"` is dumped as `\\"` (suite:
    # bifs-text-unicode_dec.bt), so GPAC's dumps are read with it
    if "#if" in text:
        text = _drop_if0(text)
    p = _Parser(text, source, limits, mp4box, gpac_strings)
    p.vrml = text.lstrip().startswith("#VRML")
    try:
        doc = p.parse()
    except RecursionError:          # defensive: depth is limited above
        raise ParseError("input nested too deep", source=source) from None
    doc.vrml = p.vrml
    return doc
