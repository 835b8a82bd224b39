"""SFScript encoding (fbacodec.bifs.script_enc): exact bits of MP4Box's choices (operator ranks,
numbers, var, switch), the suite's Script scenes byte for byte, round trips text -> bits -> text
on the decoder's printed form (hypothesis over generated programs), Script declarations in
PROTOs and field replacements, and the errors for what MP4Box's encoder cannot code."""

from __future__ import annotations

import warnings

import pytest
from hypothesis import given, settings, strategies as st

from fbacodec.bifs.codec import decode_stream, encode_stream
from fbacodec.bifs.script import ScriptTextReader
from fbacodec.bifs.script_enc import ScriptTextWriter, script_body
from fbacodec.bits import BitReader, BitWriter
from fbacodec.errors import EncodeError
from fbacodec.scene.bt import read_bt
from fbacodec.scene.compare import diff

from paths import SHARED

SUITE = SHARED / "vectors" / "gpac-suite"
needs_suite = pytest.mark.skipif(not (SUITE / "manifest.json").is_file(),
                                 reason=f"GPAC suite not found in {SUITE}")


def _name(w: BitWriter, s: str):
    w.write_bytes(s.encode() + b"\0")


def _read_name(r: BitReader) -> str:
    out = bytearray()
    while (b := r.read(8, "name")) != 0:
        out.append(b)
    return out.decode()


def _encode(text: str, names=(), **kw) -> BitWriter:
    w = BitWriter()
    ScriptTextWriter(w, _name, list(names), where="Script S", **kw).functions(script_body(text))
    return w


def _decode(w: BitWriter, names=()) -> str:
    r = BitReader(w.getvalue(), 0, w.pos)
    text = ScriptTextReader(r, _read_name, list(names)).functions()
    assert r.pos == w.pos                        # every bit read back, no more
    return text


def _round(text: str, names=()) -> str:
    return _decode(_encode(text, names), names)


class _Bits:
    """Builds the expected bits of one function ``f()`` with a compound body, by hand."""

    def __init__(self):
        self.w = BitWriter()
        self.names: list[str] = []
        self.bits(1, 1)                          # hasFunction
        self.ident("f")
        self.bits(0, 1)                          # no argument
        self.bits(1, 1)                          # compound body

    def bits(self, v, n):
        self.w.write(v, n)
        return self

    def ident(self, s):
        if s in self.names:
            self.bits(1, 1).bits(self.names.index(s), max(0, (len(self.names) - 1).bit_length()))
        else:
            self.bits(0, 1)
            self.names.append(s)
            _name(self.w, s)
        return self

    def e(self, code):
        return self.bits(code, 6)

    def var(self, s):
        return self.e(11).ident(s)

    def statement(self):
        return self.bits(1, 1).bits(4, 3)        # hasStatement, compound expression

    def end_expr(self):
        return self.bits(0, 1)

    def done(self) -> BitWriter:
        self.bits(0, 1)                          # no more statements
        self.bits(0, 1)                          # no more functions
        return self.w


def _same_bits(a: BitWriter, b: BitWriter):
    assert (a.pos, a.getvalue()) == (b.pos, b.getvalue())


# --- MP4Box's splitting rules, bit for bit ---------------------------------------------------

def test_equal_ranks_split_at_the_rightmost_operator():
    # x=a-b-c is x=((a-b)-c): '-' is left-associative in GPAC's rank table
    exp = _Bits().statement().e(17).var("x").e(36).e(36).var("a").var("b").var("c") \
        .end_expr().done()
    _same_bits(_encode("function f() { x = a - b - c; }"), exp)


def test_assignments_and_or_split_at_the_leftmost():
    # x=y=z is x=(y=z); a||b||c is a||(b||c) (rank 14 is right-associative)
    exp = _Bits().statement().e(17).var("x").e(17).var("y").var("z").end_expr() \
        .statement().e(41).var("a").e(41).var("b").var("c").end_expr().done()
    _same_bits(_encode("function f() { x=y=z; a||b||c; }"), exp)


def test_ranks_are_gpacs_not_javascripts():
    # '==' (rank 8) splits before '!=' (rank 9) would in JavaScript; here a==b!=c is (a==b)!=c
    # and '<<' shares rank 5 with '+': a+b<<c is (a+b)<<c, a<<b+c is (a<<b)+c
    exp = _Bits().statement().e(30).e(29).var("a").var("b").var("c").end_expr() \
        .statement().e(35).e(45).var("a").var("b").var("c").end_expr().done()
    _same_bits(_encode("function f() { a==b!=c; a<<b+c; }"), exp)


def test_unary_minus_plus_and_postfix():
    # x=-p.q/2 is x=((-(p.q))/2); a unary '+' is not coded; i++ is postfix (6)
    exp = _Bits().statement().e(17).var("x").e(38).e(1).e(14).var("p").ident("q") \
        .e(10).bits(1, 1).bits(2, 5).bits(2, 2).end_expr() \
        .statement().e(17).var("y").var("p").end_expr() \
        .statement().e(6).var("i").end_expr().done()
    _same_bits(_encode("function f() { x = - p.q / 2; y = +p; i++; }"), exp)


def test_var_takes_every_queued_value():
    # MP4Box codes "var i = 0, j" as var with the identifiers i, 0 and j
    exp = _Bits().statement().e(49).bits(1, 1).ident("i").bits(1, 1).ident("0") \
        .bits(1, 1).ident("j").bits(0, 1).end_expr().done()
    w = _encode("function f() { var i = 0, j; }")
    _same_bits(w, exp)
    assert _decode(w) == "javascript:\nfunction f() {\n var i,0,j;\n}\n\n"


@pytest.mark.parametrize("literal, bits", [
    ("0x1F", [(1, 1), (5, 5), (31, 5)]),             # hex
    ("010", [(1, 1), (4, 5), (8, 4)]),               # leading 0: octal
    ("08", [(1, 1), (0, 5)]),                        # octal prefix "0" (strtoul stops at 8)
    ("0", [(1, 1), (0, 5)]),                         # zero: no value bits
    ("1.5e-3", [(0, 1)] + [(s, 4) for s in (1, 10, 5, 11, 12, 3, 15)]),
    (".5", [(0, 1), (10, 4), (5, 4), (15, 4)]),
])
def test_number_literals(literal, bits):
    exp = _Bits().statement().e(17).var("x").e(10)
    for v, n in bits:
        exp.bits(v, n)
    _same_bits(_encode(f"function f() {{ x = {literal}; }}"), exp.end_expr().done())


def test_switch_case_width_is_the_widest_value_plus_one():
    w = _encode("function f() { switch (n) { case 0: a=1; break; case 5: b=2; "
                "default: c=3; } }")
    exp = _Bits().bits(1, 1).bits(7, 3).var("n").end_expr().bits(4, 5)
    exp.bits(0, 4).bits(1, 1)                            # case 0, compound
    exp.statement().e(17).var("a").e(10).bits(1, 1).bits(1, 5).bits(1, 1).end_expr()
    exp.bits(1, 1).bits(5, 3).bits(0, 1).bits(1, 1)      # break; end of case; more cases
    exp.bits(5, 4).bits(1, 1)                            # case 5
    exp.statement().e(17).var("b").e(10).bits(1, 1).bits(2, 5).bits(2, 2).end_expr()
    exp.bits(0, 1).bits(0, 1).bits(1, 1).bits(1, 1)      # end; no more cases; default
    exp.statement().e(17).var("c").e(10).bits(1, 1).bits(2, 5).bits(3, 2).end_expr()
    exp.bits(0, 1)
    _same_bits(w, exp.done())


def test_var_in_a_switch_leaks_bits_only_under_gpac_compat():
    # MP4Box writes var's hasArgument bits even in its silent first pass over the cases
    text = "function f() { switch (n) { case 1: var a, b; } }"
    plain = _encode(text)
    assert _round(text) == ("javascript:\nfunction f() {\n switch (n){\n case 1:\n {\n"
                            "  var a,b;\n }\n}\n}\n\n")
    compat = _encode(text, leak_emulated_bits=True)
    assert compat.pos == plain.pos + 3           # 1, 1, 0 written twice


def test_identifiers_start_with_the_given_names():
    # a declared field name is sent as its index (received = 1), a new one by name
    exp = BitWriter()
    exp.write(1, 1)
    exp.write(0, 1); _name(exp, "act")
    exp.write(1, 1); exp.write(1, 1); exp.write(0, 2)    # (value: index 0 of 3 names, 2 bits
    exp.write(0, 1)                              # )
    exp.write(0, 1)                              # single statement body
    exp.write(4, 3); exp.write(6, 6)
    exp.write(11, 6); exp.write(1, 1); exp.write(1, 2)                   # count: index 1 of 3
    exp.write(0, 1)
    exp.write(0, 1)
    _same_bits(_encode("javascript:function act(value) count++;", ["value", "count"]), exp)


def test_comments_whitespace_and_prefixes():
    text = "function f() {\n /* a\n comment */ x = 1;\n}"
    want = "javascript:\nfunction f() {\n x=1;\n}\n\n"
    for prefix in ("javascript:", "vrmlscript:", "ECMAScript:", "mpeg4script:", "JavaScript:"):
        assert _round(prefix + " \n\t" + text) == want
    assert _round("") == "javascript:\n\n"


# --- round trips on the decoder's printed form -----------------------------------------------

NAMES = ["a", "b", "pos", "value", "x1", "_t"]
_idents = st.sampled_from(NAMES)
_atoms = st.one_of(
    _idents,
    st.integers(0, (1 << 31) - 1).map(str),
    st.tuples(st.integers(0, 999), st.integers(0, 999)).map(lambda t: f"{t[0]}.{t[1]}"),
    st.text("abc XYZ:.,!0123", max_size=8).map(lambda s: f"'{s}'"),
    st.sampled_from(["true", "false"]))
_binops = st.sampled_from(["+", "-", "*", "/", "%", "<", "<=", ">", ">=", "==", "!=", "&&",
                           "||", "&", "|", "^", "<<", ">>", ">>>"])


def _join(t):
    """operand (op operand)*, flat: MP4Box's split decides the tree, the printed text stays."""
    first, rest = t
    out = first
    for op, x in rest:
        if op == "-" and x.startswith("-"):
            x = f"({x})"                         # "a- -b" would print as "a--b"
        if op in "+-" and out.endswith(("true", "false")):
            op = "*"                             # MP4Box reads "true+1" as true, +1
        out += op + x
    return out


_exprs = st.deferred(lambda: st.one_of(_atoms, _flat))
_lhs = st.one_of(_idents, st.tuples(_idents, _idents).map(".".join),
                 st.tuples(_idents, _exprs).map(lambda t: f"{t[0]}[{t[1]}]"))
_args = st.lists(_exprs, max_size=3).map(",".join)
_operand = st.one_of(
    _atoms, _atoms, _atoms, _lhs,
    _exprs.map(lambda e: f"({e})"),
    st.tuples(_idents, _args).map(lambda t: f"{t[0]}({t[1]})"),
    st.tuples(_lhs, _idents, _args).map(lambda t: f"{t[0]}.{t[1]}({t[2]})"),
    st.tuples(_idents, _args).map(lambda t: f"new {t[0]}({t[1]}) "),
    st.tuples(st.sampled_from(["!", "~", "-", "++", "--"]), _lhs).map("".join),
    st.tuples(_lhs, st.sampled_from(["++", "--"])).map("".join))
_flat = st.tuples(_operand, st.lists(st.tuples(_binops, _operand), max_size=3)).map(_join)
_conds = st.one_of(_exprs, st.tuples(_exprs, _exprs, _exprs).map(
    lambda t: f"{t[0]} ? {t[1]} : {t[2]}"))
_simple = st.one_of(
    st.tuples(_idents, st.sampled_from(["=", "+=", "-=", "*=", "|=", ">>>="]), _conds)
    .map(lambda t: f"{t[0]}{t[1]}{t[2]};"),
    st.tuples(_idents, _idents, _conds).map(lambda t: f"{t[0]}.{t[1]}={t[2]};"),
    _idents.map(lambda s: f"{s}++;"),
    st.tuples(_idents, st.lists(_exprs, max_size=2)).map(
        lambda t: f"{t[0]}({','.join(t[1])});"),
    _exprs.map(lambda e: ("return", f"return {e};\n")),
    st.just(("return", "return;\n")))
_statements = st.deferred(lambda: st.one_of(
    _simple, _simple, _simple,
    st.tuples(_exprs, _bodies, st.one_of(st.none(), _bodies)).map(lambda t: ("if",) + t),
    st.tuples(_exprs, _bodies).map(lambda t: ("while",) + t),
    st.tuples(_idents, _exprs, _idents, _bodies).map(lambda t: ("for",) + t)))
_bodies = st.lists(_statements, max_size=3)


def _print_block(stmts, level):
    """A compound block as GPAC's decoder prints it (docs/bifs-nodes.md, "Script")."""
    out = "{"
    for s in stmts:
        out += "\n" + " " * (level + 1) + _print_statement(s, level + 1)
    return out + "\n" + " " * level + "}"


def _print_statement(s, level):
    if isinstance(s, str):
        return s
    if s[0] == "return":
        return s[1]
    if s[0] == "if":
        out = f"if ({s[1]}) " + _print_block(s[2], level)
        if s[3] is not None:
            out += "\n" + " " * level + "else " + _print_block(s[3], level)
        return out
    if s[0] == "while":
        return f"while ({s[1]})" + _print_block(s[2], level)
    _, i, cond, j, body = s
    return f"for ({i}=0;{cond};{j}++)" + _print_block(body, level)


_programs = st.lists(st.tuples(st.sampled_from(["f", "set_x", "initialize"]),
                               st.lists(_idents, max_size=3, unique=True),
                               st.lists(_statements, max_size=4)),
                     min_size=1, max_size=3)


def _print_program(funcs) -> str:
    out = "javascript:\n"
    for name, args, body in funcs:
        out += f"function {name}({','.join(args)}) " + _print_block(body, 0) + "\n"
    return out + "\n"


@settings(max_examples=200, deadline=None)
@given(_programs, st.lists(_idents, max_size=3, unique=True))
def test_printed_programs_round_trip(funcs, declared):
    """text -> bits -> text is the identity on the form GPAC's decoder prints, whatever tree
    MP4Box's rank splitting builds from the flat operator sequences."""
    text = _print_program(funcs)
    assert _round(text, declared) == text


@settings(max_examples=100, deadline=None)
@given(_programs)
def test_encoding_is_a_function_of_the_tokens(funcs):
    # spaces and newlines between tokens change nothing in the bits
    text = _print_program(funcs)
    spaced = text.replace("(", " ( ").replace(";", " ;\n ").replace("{", "{\n\t")
    _same_bits(_encode(text), _encode(spaced))


# --- the suite's Script scenes ---------------------------------------------------------------

SCRIPT_SCENES = [
    "bifs-2D-interactivity-mousesensor", "bifs-2D-texturing-lineargradient-simple",
    "bifs-game-breakout", "bifs-game-minesweeper", "bifs-media-audiosource-mixing",
    "bifs-script-char-to-int", "bifs-script-date", "bifs-script-event-out",
    "bifs-script-load-url", "bifs-script-node-create", "bifs-script-timestamp",
    "bifs-timeline-mediacontrol-complete", "bifs-timeline-mediacontrol-video",
    "bifs-timeline-mediasensor-segment-switch"]
# their decode drops a repeated ROUTE or cannot print a Conditional (docs/bifs-nodes.md)
NOT_REENCODABLE_FROM_DECODE = {"bifs-timeline-mediacontrol-complete",
                               "bifs-timeline-mediacontrol-video",
                               "bifs-timeline-mediasensor-segment-switch"}


def _suite_bt(name):
    data = (SUITE / f"{name}.bt").read_bytes()
    return read_bt(data.decode("utf-8"), source=f"{name}.bt")


def _scripts(stream):
    out = []

    def walk(n):
        if n is None or not hasattr(n, "fields"):
            return
        if n.type == "Script" and n not in out:
            out.append(n)
        for v in n.fields.values():
            for x in (v if isinstance(v, list) else [v]):
                walk(x)
    for au in stream.access_units:
        for c in au.commands:
            walk(getattr(c, "root", None))
    return out


@needs_suite
@pytest.mark.parametrize("name", SCRIPT_SCENES)
def test_suite_script_scene_encodes_byte_identically(name):
    from fbacodec.containers.nhnt import read_nhnt
    from fbacodec.scene.files import encode_scene
    ref = read_nhnt(SUITE / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = _suite_bt(name)
        enc = encode_scene(doc.stream, doc.config)
    assert enc.dsi == ref.dsi
    assert [(s.time, s.data) for s in enc.samples] == [(s.time, s.data) for s in ref.samples]


@needs_suite
@pytest.mark.parametrize("name", SCRIPT_SCENES)
def test_suite_decoded_scripts_reencode(name):
    """MP4Box's bits -> our decoder's text -> our encoder: the same bits again (the whole
    scene where its decode is complete), and the printed texts are fixpoints."""
    from fbacodec.containers.nhnt import read_nhnt
    ref = read_nhnt(SUITE / name)
    dec = decode_stream(ref, gpac_compat=True)
    for s in _scripts(dec):
        names = [pf.name for pf in s.script_fields or ()]
        for text in s.fields["url"]:
            assert _round(text, names) == text
    if name not in NOT_REENCODABLE_FROM_DECODE:
        enc = encode_stream(dec)
        assert [a.data for a in enc.samples] == [b.data for b in ref.samples]


# --- declarations, PROTOs, field replacement -------------------------------------------------

PROTO_BT = '''
PROTO P [ eventIn SFBool go field SFInt32 n 3 ] {
 Group { children [
  DEF S Script {
   eventIn SFBool act IS go
   field SFInt32 k IS n
   field SFFloat z 2.5
   directOutput TRUE
   url ["javascript: function act(v) { k++; z = k*2; }"]
  }
 ] }
}
Group { children [
 P { n 5 }
 DEF S2 Script { field SFInt32 q 1 url "javascript: function initialize() { q = 2; }" }
] }
AT 500 { REPLACE S2.url BY ["javascript: function initialize() { q = 3; w = q; }"] }
'''


def test_script_in_a_proto_and_a_url_replacement_decode_back():
    doc = read_bt(PROTO_BT)
    back = decode_stream(encode_stream(doc.stream))
    body = back.access_units[0].commands[0].protos[0].body[0].fields["children"][0]
    assert [(f.event, f.type) for f in body.script_fields] == [
        ("eventIn", "SFBool"), ("field", "SFInt32"), ("field", "SFFloat")]
    assert [body.fields["act"].field, body.fields["k"].field] == ["_field0", "_field1"]
    assert body.fields["z"] == 2.5 and body.fields["directOutput"] is True
    assert body.fields["url"] == ["javascript:\nfunction act(v) {\n k++;\n z=k*2;\n}\n\n"]
    # a replaced url carries no declarations, and its identifiers start from none
    assert back.access_units[1].commands[0].value == [
        "javascript:\nfunction initialize() {\n q=3;\n w=q;\n}\n\n"]


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 16])
def test_declaration_lists_and_counts_decode_back(n):
    # MP4Box writes the count form when n + 1 > 4 + bitsize(n) (from 8 declarations)
    decls = "\n".join(f"field SFInt32 f{i} {i}" for i in range(n))
    uses = "".join(f"\n f{i}++;" for i in range(n))
    text = f"javascript:\nfunction initialize() {{{uses}\n done=true;\n}}\n\n"  # as printed
    bt = f'Group {{ children [ DEF S Script {{ {decls} eventOut SFBool done ' \
         f'url "{text}" }} ] }}'
    doc = read_bt(bt)
    back = decode_stream(encode_stream(doc.stream))
    assert diff(doc.stream, back, defaults=True, names=False) is None
    # (bytes: bifs-game-breakout's 22 declarations take the count form, the other suite
    # Scripts the list form)


# --- errors ----------------------------------------------------------------------------------

def _bt_error(js: str) -> str:
    bt = f'Group {{ children [\n DEF CLOCK Script {{\n  eventIn SFTime t\n  url ["javascript:\n' \
         f'function t(v) {{\n {js}\n}}"]\n }}\n] }}'
    with pytest.raises(EncodeError) as ei:
        encode_stream(read_bt(bt, source="clock.bt").stream)
    return str(ei.value)


@pytest.mark.parametrize("js, what", [
    ("if (a === b) x = 1;", "'==='"),
    ("x = 'open;", "string without its closing quote"),
    ("do { x++; } while (x < 3);", "'do'"),
    ("try { x(); } catch (e) {}", "'try'"),
    ("x = typeof y;", "'typeof'"),
    ("x = {a: 1};", "object literal"),
    ("x = a b;", "operands without an operator"),
    ("a ++ b;", "'++' inside an expression"),
    ("x = ;", "operator without an operand"),
    ("x = 4294967296;", "at most 31 bits"),
    ("x = 1 /* open", "comment without its closing"),
    ("a + b = c;", "assignment to something that is not a variable"),
    ("x = y # 2;", "character '#'"),
])
def test_unsupported_javascript_names_script_construct_and_line(js, what):
    msg = _bt_error(js)
    assert msg.startswith("Script CLOCK: JavaScript ") and what in msg
    assert "(line 6)" in msg                     # the BT line of the statement


def test_missing_semicolon_is_refused_not_guessed():
    msg = _bt_error("x = 1")
    assert "without its ';'" in msg and "Script CLOCK" in msg


def test_decoder_of_the_encoder_output_is_exact_on_the_bt_example():
    bt = '''Group { children [ DEF S Script {
 eventIn SFTime act
 field SFInt32 count 3
 eventOut MFString txt
 url ["javascript: function act(value, timestamp) { count++; if (count >= 20) count = 0;
  txt[0] = 'n: ' + count; }"]
} ] }'''
    doc = read_bt(bt)
    back = decode_stream(encode_stream(doc.stream))
    s = back.access_units[0].commands[0].root.fields["children"][0]
    assert s.fields["url"] == ["javascript:\nfunction act(value,timestamp) {\n count++;\n"
                               " if (count>=20) count=0;\n txt[0]='n: '+count;\n}\n\n"]
    assert s.fields["count"] == 3
