"""SFScript: the JavaScript of a Script node's ``url`` coded as a syntax tree (docs/bifs-nodes.md,
"Script"; bifs.md §11).

An SFScript value is: the Script's own field declarations (a list like a node's field list:
``isList`` 1 then ``endFlag``-terminated, else 4 bits of width and a count), one reserved bit,
then the functions (``hasFunction`` 1 before each).  Statements take 3 bits, expressions 6 bits;
identifiers are coded once by name and then by their index in the list of names seen so far
(the declared field names come first).  The decoder rebuilds the text as GPAC prints it in its
BT dumps (one space of indentation per block level, ``javascript:`` and a newline first, one
blank line after each function), so that a decoded scene compares equal to MP4Box's ``_dec.bt``.

This module knows the syntax only; the field values of the declarations are read by the BIFS
decoder through the ``read_decl`` callback.  The encoder of the same syntax, with MP4Box's
choices, is :mod:`fbacodec.bifs.script_enc`.
"""

from __future__ import annotations

from typing import Callable

from ..bits import BitReader, bitsize

# statement codes (3 bits)
ST_IF, ST_FOR, ST_WHILE, ST_RETURN, ST_EXPR, ST_BREAK, ST_CONTINUE, ST_SWITCH = range(8)

# expression codes (6 bits); the binary operators 17..47 print as "<a><op><b>"
BINARY = dict(zip(range(17, 48), (
    "=", "+=", "-=", "*=", "/=", "%=", "&=", "|=", "^=", "<<=", ">>=", ">>>=",
    "==", "!=", "<", "<=", ">", ">=", "+", "-", "*", "/", "%", "&&", "||",
    "&", "|", "^", "<<", ">>", ">>>")))
PREFIX = {1: "-", 2: "!", 3: "~", 4: "++", 5: "--"}
POSTFIX = {6: "++", 7: "--"}
E_PAREN, E_COND, E_STRING, E_NUMBER, E_IDENT, E_CALL, E_NEW, E_MEMBER, E_METHOD, E_INDEX = (
    0, 8, 9, 10, 11, 12, 13, 14, 15, 16)
E_BOOL, E_VAR, E_FUNCTION = 48, 49, 50
# the 4-bit symbols of a real number literal; 15 ends it, 13 and 14 print nothing
NUMBER_SYMBOLS = "0123456789.E-"

MAX_EXPR_DEPTH = 200        # nested expressions; deeper is refused (Python's stack, not GPAC's)
SCRIPT_EVENTS = ("field", "eventIn", "eventOut")   # the 2-bit event codes of a declaration
# the value a declared field has when none is coded (GPAC creates it empty), as table text
_EMPTY_TEXT = {"SFBool": "FALSE", "SFString": '""', "SFURL": '""', "SFNode": "NULL",
               "SFImage": "0 0 0", "SFVec2f": "0 0", "SFVec3f": "0 0 0", "SFColor": "0 0 0",
               "SFRotation": "0 0 1 0", "SFVec4f": "0 0 0 0", "SFCommandBuffer": "[] (empty)"}


def empty_default_text(ftype: str) -> str:
    return "[]" if ftype.startswith("MF") else _EMPTY_TEXT.get(ftype, "0")


class ScriptTextReader:
    """Reads one SFScript's function list from ``r`` and returns it as GPAC's text."""

    def __init__(self, r: BitReader, read_name: Callable[[BitReader], str], names: list[str]):
        self.r = r
        self.read_name = read_name
        self.names = list(names)
        self.out: list[str] = []
        self.level = 0
        self.depth = 0

    # -- text ---------------------------------------------------------------------------------
    def put(self, s: str):
        self.out.append(s)

    def newline(self):
        self.out.append("\n")

    def indent(self):
        self.out.append(" " * self.level)

    # -- items --------------------------------------------------------------------------------
    def bit(self, what: str) -> int:
        return self.r.read_bit(what)

    def identifier(self):
        r = self.r
        pos = r.pos
        if r.read_bit("identifier received"):
            if not self.names:
                raise r.error("SFScript: identifier index with no identifier defined", pos=pos)
            idx = r.read(bitsize(len(self.names) - 1), "identifier index")
            if idx >= len(self.names):
                raise r.error(f"SFScript: identifier index {idx}, {len(self.names)} defined",
                              pos=pos, expected=f"< {len(self.names)}", found=idx)
            self.put(self.names[idx])
        else:
            name = self.read_name(r)
            self.names.append(name)
            self.put(name)

    def arguments(self, parens: bool):
        if parens:
            self.put("(")
        first = True
        while self.bit("has argument"):
            if not first:
                self.put(",")
            self.identifier()
            first = False
        if parens:
            self.put(")")

    def params(self):
        first = True
        while self.bit("has parameter"):
            if not first:
                self.put(",")
            self.expression()
            first = False

    def number(self):
        r = self.r
        if r.read_bit("isInteger"):
            nb = r.read(5, "integer bits")
            self.put(str(r.read(nb, "integer")))
            return
        while True:
            sym = r.read(4, "number symbol")
            if sym == 15:
                return
            if sym < len(NUMBER_SYMBOLS):
                self.put(NUMBER_SYMBOLS[sym])

    # -- statements ---------------------------------------------------------------------------
    def functions(self) -> str:
        self.put("javascript:")
        self.newline()
        while self.bit("hasFunction"):
            self.put("function ")
            self.identifier()
            self.arguments(True)
            self.put(" ")
            self.block(True)
            self.newline()
        self.newline()
        return "".join(self.out)

    def block(self, function_body: bool):
        if self.bit("isCompoundStatement"):
            self.put("{")
            self.level += 1
            while self.bit("hasStatement"):
                self.newline()
                self.indent()
                self.statement()
            self.level -= 1
            self.newline()
            self.indent()
            self.put("}")
        elif function_body:
            self.put("{")
            self.statement()
            self.put("}")
        else:
            self.statement()

    def statement(self):
        code = self.r.read(3, "statement type")
        if code == ST_IF:
            self.put("if (")
            self.compound()
            self.put(") ")
            self.block(False)
            if self.bit("hasElse"):
                self.newline()
                self.indent()
                self.put("else ")
                self.block(False)
        elif code == ST_FOR:
            self.put("for (")
            for sep in (";", ";", ")"):
                if self.bit("has expression"):
                    self.compound()
                self.put(sep)
            self.block(False)
        elif code == ST_WHILE:
            self.put("while (")
            self.compound()
            self.put(")")
            self.block(False)
        elif code == ST_RETURN:
            self.put("return")
            if self.bit("has return value"):
                self.put(" ")
                self.compound()
            self.put(";")
            self.newline()
        elif code == ST_EXPR:
            self.compound()
            self.put(";")
        elif code == ST_BREAK:
            self.put("break;")
        elif code == ST_CONTINUE:
            self.put("continue;")
        else:
            self.switch()

    def switch(self):
        r = self.r
        self.put("switch (")
        self.compound()
        self.put("){")
        self.newline()
        nb = r.read(5, "case value bits")
        while True:
            self.indent()
            self.put(f"case {r.read(nb, 'case value')}:")
            self.newline()
            self.indent()
            self.block(False)
            self.newline()
            if not self.bit("has another case"):
                break
        if self.bit("has default"):
            self.put("default:")
            self.newline()
            self.block(False)
        self.put("}")

    # -- expressions --------------------------------------------------------------------------
    def compound(self):
        self.expression()
        while self.bit("has another expression"):
            self.put(",")
            self.expression()

    def expression(self):
        r = self.r
        pos = r.pos
        self.depth += 1
        if self.depth > MAX_EXPR_DEPTH:
            raise r.error(f"SFScript: expressions nested deeper than {MAX_EXPR_DEPTH}", pos=pos)
        code = r.read(6, "expression type")
        op = BINARY.get(code)
        if op is not None:
            self.expression()
            self.put(op)
            self.expression()
        elif code in PREFIX:
            self.put(PREFIX[code])
            self.expression()
        elif code in POSTFIX:
            self.expression()
            self.put(POSTFIX[code])
        elif code == E_PAREN:
            self.put("(")
            self.compound()
            self.put(")")
        elif code == E_COND:
            self.expression()
            self.put(" ? ")
            self.expression()
            self.put(" : ")
            self.expression()
        elif code == E_STRING:
            self.put("'" + self.read_name(r) + "'")
        elif code == E_NUMBER:
            self.number()
        elif code == E_IDENT:
            self.identifier()
        elif code == E_CALL:
            self.identifier()
            self.put("(")
            self.params()
            self.put(")")
        elif code == E_NEW:
            self.put("new ")
            self.identifier()
            self.put("(")
            self.params()
            self.put(") ")
        elif code in (E_MEMBER, E_METHOD):
            self.expression()
            self.put(".")
            self.identifier()
            if code == E_METHOD:
                self.put("(")
                self.params()
                self.put(")")
        elif code == E_INDEX:
            self.expression()
            self.put("[")
            self.compound()
            self.put("]")
        elif code == E_BOOL:
            self.put("true" if self.bit("boolean") else "false")
        elif code == E_VAR:
            self.put("var ")
            self.arguments(False)
        elif code == E_FUNCTION:
            self.put("function ")
            self.arguments(True)
            self.block(True)
        else:
            raise r.error(f"SFScript: invalid expression type {code}", pos=pos,
                          expected="0..50", found=code)
        self.depth -= 1
