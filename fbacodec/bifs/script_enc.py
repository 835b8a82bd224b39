"""SFScript encoder: JavaScript text to the syntax tree of :mod:`fbacodec.bifs.script`, with the
choices MP4Box makes (docs/bifs-nodes.md, "Script"; bifs.md §11).

MP4Box does not parse JavaScript with a grammar.  It reads tokens on demand; a statement's
expression is first *loaded* as a flat token list (up to the ``;`` or ``)`` that closes it, with
bracketed groups taken whole), and each expression is then coded by splitting that list at the
operator of highest *rank* (its own table, not JavaScript's precedence: ``RANK`` below), the
rightmost of equal rank except for the unary rank and rank 14 (assignments, ``?:``, ``||``,
``var``), where the leftmost wins.  The identifiers, numbers, strings and booleans of a loaded
expression are queued in text order and taken from the queue as the tree is written.  This
module reproduces that procedure, quirks included, so that the bits are MP4Box's:

* ``a+b+c`` is ``(a+b)+c``, ``a=b=c`` is ``a=(b=c)``, ``a||b||c`` is ``a||(b||c)``;
* ``var i = 0`` codes ``var`` with the identifiers ``i`` and ``0`` (a ``var`` takes every
  queued value);
* a unary ``+`` is dropped; a ``-`` after an operand is binary, otherwise a negation;
* a number without ``.``, ``e``, ``E`` or ``-`` is an integer (decimal, ``0x`` hex or leading-0
  octal, as C's ``strtoul`` reads a prefix), anything else its characters as 4-bit symbols;
* a ``switch`` is read twice: once without writing, to find the widest case value (plus one bit);
* only ``/* */`` comments exist (``//`` is two divisions).

What MP4Box refuses or would write unreadably (``===``, a ``++`` in the middle of an
expression, an unterminated string, comment or block, an integer literal of 32 bits, ...) is an
:class:`~fbacodec.errors.EncodeError` naming the Script, the construct and the line.
"""

from __future__ import annotations

from collections import deque
from typing import Callable

from ..bits import BitWriter, bitsize
from ..errors import EncodeError
from .script import (BINARY, E_BOOL, E_CALL, E_COND, E_FUNCTION, E_IDENT, E_INDEX, E_MEMBER,
                     E_METHOD, E_NEW, E_NUMBER, E_PAREN, E_STRING, E_VAR, ST_BREAK,
                     ST_CONTINUE, ST_EXPR, ST_FOR, ST_IF, ST_RETURN, ST_SWITCH, ST_WHILE)

__all__ = ["ScriptTextWriter", "script_body"]

KEYWORDS = ("function", "if", "else", "for", "while", "return", "break", "continue", "new",
            "switch", "case", "default", "var")
# token kinds that carry a text, queued when an expression is loaded
IDENT, NUMBER, STRING, BOOL, EOF = "identifier", "number", "string", "boolean", "end of script"
VALUES = (IDENT, NUMBER, STRING, BOOL)
NEG = "unary -"                         # a '-' read as a negation (what precedes it decides)

E_NEG, E_NOT, E_COMP, E_INC, E_DEC, E_POSTINC, E_POSTDEC = 1, 2, 3, 4, 5, 6, 7
_OP_CODE = {op: code for code, op in BINARY.items()}
_UNARY_CODE = {"!": E_NOT, "~": E_COMP, "++": E_INC, "--": E_DEC}
_ASSIGN = range(17, 29)
# MP4Box's rank of each expression code (0..50); higher splits first
RANK = [1, 2, 2, 2, 2, 2, 2, 2, 14, 0, 0, 0, 1, 2, 1, 1, 1] + [14] * 12 + [
    8, 9, 6, 6, 7, 7, 5, 5, 3, 3, 3, 13, 14, 10, 12, 11, 5, 6, 6, 0, 14, 0]
# per rank: 1 = of equal ranks the rightmost operator splits, 0 = the leftmost
RIGHTMOST = (1, 1, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0)
# tokens after which '+' / '-' are binary
_OPERAND_END = {")", "]", IDENT, NUMBER, STRING, "++", "--"}
_CLOSE = {"(": ")", "[": "]", "{": "}"}
_OPEN = {v: k for k, v in _CLOSE.items()}
_OPEN[":"] = "?"
# multi-character operators, longest first (the tokeniser's greedy choices)
_OPERATORS = (">>>=", "<<=", ">>=", ">>>", "==", "!=", "+=", "++", "-=", "--", "*=", "/=", "%=",
              "&=", "&&", "|=", "||", "^=", "<<", "<=", ">>", ">=",
              ".", "!", "=", "+", "-", "*", "/", "%", "&", "|", "^", "<", ">", "?", ":", "~",
              ",", ";", "{", "}", "(", ")", "[", "]")
# JavaScript keywords MP4Box's tokeniser does not know: it would take them for identifiers
NOT_KEYWORDS = frozenset(("do", "try", "catch", "finally", "throw", "typeof", "instanceof",
                          "delete", "void", "with", "in", "of", "const", "let", "class", "yield",
                          "await"))
MAX_EXPRESSIONS = 99                    # MP4Box's comma list holds 100 separators
_PREFIXES = ("javascript:", "vrmlscript:", "ecmascript:", "mpeg4script:")


def script_body(text: str) -> str:
    """The script text after its ``javascript:`` (``vrmlscript:``, ``ECMAScript:``,
    ``mpeg4script:``) prefix, any case; text without one is coded as it is."""
    low = text[:12].lower()
    for p in _PREFIXES:
        if low.startswith(p):
            return text[len(p):]
    return text


def _strtoul(s: str, base: int) -> int:
    """C's strtoul on a prefix of ``s`` (no sign, no spaces: a number token), truncated to
    32 bits as MP4Box stores it."""
    if base == 16 and s[:2].lower() == "0x":
        s = s[2:]
    digits = "0123456789abcdef"[:base]
    v = 0
    for c in s.lower():
        d = digits.find(c)
        if d < 0:
            break
        v = v * base + d
    return v


def _integer_value(text: str) -> int | None:
    """The value MP4Box gives an integer token (hex, leading-0 octal, decimal prefix), or None
    when it does not start with a digit."""
    if text[:2] in ("0x", "0X"):
        return _strtoul(text, 16)
    if text[:1] == "0" and text[1:2].isdigit():
        return _strtoul(text, 8)
    if text[:1].isdigit():
        return _strtoul(text, 10)
    return None


class _Token:
    __slots__ = ("kind", "text", "line")

    def __init__(self, kind: str, text: str, line: int):
        self.kind, self.text, self.line = kind, text, line


class ScriptTextWriter:
    """Writes one SFScript's function list (after the declarations and the reserved bit).

    ``names`` are the identifiers known before the text (the declared field names);
    ``write_name`` writes a NUL-terminated string; ``where`` names the Script in messages;
    ``line`` is the line of the text's first character (its BT line) or None.
    ``leak_emulated_bits``: MP4Box writes the ``hasArgument`` bits of ``var`` and function
    expression arguments even in the silent first pass over a ``switch`` (a stream no decoder
    reads back); True reproduces that, False writes the stream as meant.
    """

    def __init__(self, w: BitWriter, write_name: Callable[[BitWriter, str], None],
                 names: list[str], *, where: str = "Script", line: int | None = None,
                 leak_emulated_bits: bool = False):
        self.w = w
        self.write_name = write_name
        self.names = list(names)
        self.where = where
        self.base_line = line
        self.leak = leak_emulated_bits
        self.text = ""
        self.pos = 0
        self.line = 1
        self.tok = _Token(EOF, "", 1)
        self.emul = False
        self.toks: list[str] = []        # the loaded expression's token kinds (reused buffer)
        self.ntoks = 0
        self.queue: deque[str] = deque()  # its values, in text order
        self.depth = 0

    # -- errors -------------------------------------------------------------------------------
    def error(self, what: str, line: int | None = None) -> EncodeError:
        ln = self.tok.line if line is None else line
        at = f"line {self.base_line + ln - 1}" if self.base_line is not None else \
            f"line {ln} of its text"
        return EncodeError(f"{self.where}: JavaScript {what} ({at}); MP4Box's SFScript "
                           f"encoder does not code it")

    # -- bits ---------------------------------------------------------------------------------
    def put(self, v: int, n: int):
        if not self.emul:
            self.w.write(v, n)

    def put_always(self, v: int, n: int):
        # the bits MP4Box writes without checking its silent (emulation) pass
        if not self.emul or self.leak:
            self.w.write(v, n)

    def identifier(self, name: str):
        if self.emul:
            return
        if name in self.names:
            self.w.write(1, 1)
            self.w.write(self.names.index(name), bitsize(len(self.names) - 1))
        else:
            self.w.write(0, 1)
            self.names.append(name)
            self.write_name(self.w, name)

    def number(self, text: str):
        if not any(c in text for c in ".eE-"):
            self.put(1, 1)
            v = _integer_value(text)
            if v is None:
                raise self.error(f"number {text!r}")
            if v >= 1 << 31:
                raise self.error(f"integer {text} (SFScript integers have at most 31 bits)")
            self.put(bitsize(v), 5)
            self.put(v, bitsize(v))
            return
        self.put(0, 1)
        for c in text:
            sym = "0123456789.".find(c)
            if sym < 0:
                sym = {"e": 11, "E": 11, "-": 12}.get(c, -1)
            if sym < 0:
                raise self.error(f"number {text!r} (not a real number)")
            self.put(sym, 4)
        self.put(15, 4)

    # -- tokens -------------------------------------------------------------------------------
    def next(self) -> _Token:
        t, i, n = self.text, self.pos, len(self.text)
        while True:
            while i < n and t[i] in " \t\r\n":
                if t[i] == "\n":
                    self.line += 1
                i += 1
            if t.startswith("/*", i):
                j = t.find("*/", i + 2)
                if j < 0:
                    self.pos = n
                    raise self.error("comment without its closing */", self.line)
                self.line += t.count("\n", i, j)
                i = j + 2
                continue
            break
        line = self.line
        if i >= n:
            self.pos = i
            self.tok = _Token(EOF, "", line)
            return self.tok
        c = t[i]
        if c.isascii() and (c.isalpha() or c == "_"):
            j = i + 1
            while j < n and t[j].isascii() and (t[j].isalnum() or t[j] == "_"):
                j += 1
            word = t[i:j]
            kind = word if word in KEYWORDS else \
                BOOL if word.lower() in ("true", "false") else IDENT
            self.pos = j
        elif c in "0123456789" or (c == "." and t[i + 1:i + 2].isdigit()):
            j = i
            exp = False
            while j < n and (t[j] in "0123456789abcdefABCDEFxX." or (exp and t[j] == "-")):
                if t[j] in "eE":
                    exp = True
                j += 1
            if j >= n:
                raise self.error(f"number {t[i:j]!r} at the end of the text", line)
            word, kind = t[i:j], NUMBER
            self.pos = j
        elif c in "'\"" or t.startswith('\\"', i):
            end = "\\" if c == "\\" else c
            k = i + (2 if c == "\\" else 1)
            j = t.find(end, k)
            if j < 0:
                raise self.error("string without its closing quote", line)
            word, kind = t[k:j], STRING
            self.line += word.count("\n")
            self.pos = j + (2 if c == "\\" else 1)
        else:
            if t.startswith("===", i):
                raise self.error("operator '===' (not in the MPEG-4 script syntax)", line)
            word = next((op for op in _OPERATORS if t.startswith(op, i)), None)
            if word is None:
                raise self.error(f"character {c!r}", line)
            kind = word
            self.pos = i + len(word)
        self.tok = _Token(kind, word, line)
        return self.tok

    def expect(self, kind: str):
        if self.tok.kind != kind:
            raise self.error(f"{self.tok.kind!r} where {kind!r} is expected")

    # -- functions and statements -------------------------------------------------------------
    def functions(self, text: str):
        """The function list of ``text`` (without its prefix) and the final hasFunction 0."""
        self.text, self.pos, self.line = text, 0, 1
        n = len(text)
        while True:
            while self.pos < n and text[self.pos] in "\r\n\t ":
                if text[self.pos] == "\n":
                    self.line += 1
                self.pos += 1
            if self.pos >= n or text[self.pos] == "}":
                break
            self.w.write(1, 1)                   # hasFunction
            self.next()
            self.expect("function")
            self.next()
            self.expect(IDENT)
            self.identifier(self.tok.text)
            self.next()
            self.expect("(")
            self.arguments()
            self.block()
        self.w.write(0, 1)

    def arguments(self):
        while True:
            t = self.next()
            if t.kind == ")":
                break
            if t.kind == ",":
                continue
            if t.kind == EOF:
                raise self.error("argument list without its ')'")
            self.put_always(1, 1)                # hasArgument
            self.identifier(t.text)
        self.put_always(0, 1)

    def block(self):
        t = self.next()
        if t.kind == "{":
            self.put(1, 1)                       # isCompoundStatement
            self.statements()
        else:
            self.put(0, 1)
            self.statement()

    def statements(self):
        while True:
            t = self.next()
            if t.kind == "}":
                break
            if t.kind == EOF:
                raise self.error("block without its closing '}'")
            self.put(1, 1)                       # hasStatement
            self.statement()
        self.put(0, 1)

    def statement(self):
        self.depth += 1
        if self.depth > 200:
            raise self.error("statements nested deeper than 200")
        k = self.tok.kind
        if k == "if":
            self.put(ST_IF, 3)
            self.next()
            self.expect("(")
            self.next()
            self.compound()
            self.expect(")")
            self.block()
            saved = self.pos, self.line, self.tok
            if self.next().kind == "else":
                self.put(1, 1)
                self.block()
            else:
                self.put(0, 1)
                self.pos, self.line, self.tok = saved
        elif k == "for":
            self.put(ST_FOR, 3)
            self.next()
            self.expect("(")
            for close in (";", ";", ")"):
                self.next()
                if self.tok.kind != ";":
                    self.put(1, 1)
                    self.compound()
                else:
                    self.put(0, 1)
                self.expect(close)
            self.block()
        elif k == "while":
            self.put(ST_WHILE, 3)
            self.next()
            self.expect("(")
            self.next()
            self.compound()
            self.expect(")")
            self.block()
        elif k == "return":
            self.put(ST_RETURN, 3)
            if self.next().kind != ";":
                self.put(1, 1)
                self.compound()
            else:
                self.put(0, 1)
        elif k in ("break", "continue"):
            self.put(ST_BREAK if k == "break" else ST_CONTINUE, 3)
            self.next()
        elif k == "switch":
            self.put(ST_SWITCH, 3)
            self.switch()
        elif k in ("else", "case", "default", EOF):
            raise self.error(f"{k!r} where a statement is expected")
        else:
            self.put(ST_EXPR, 3)
            self.compound()
        self.depth -= 1

    def case_value(self, nbits: int | None) -> int:
        self.next()
        self.expect(NUMBER)
        v = _integer_value(self.tok.text)
        if v is None:
            raise self.error(f"case value {self.tok.text!r} (an integer is needed)")
        if v >= 1 << 31:
            raise self.error(f"case value {self.tok.text} (at most 31 bits)")
        if nbits is not None:
            self.put(v, nbits)
        self.next()
        self.expect(":")
        return bitsize(v)

    def case_block(self):
        self.put(1, 1)                           # isCompoundStatement
        self.next()
        if self.tok.kind == "{":
            self.next()
            while self.tok.kind != "}":
                if self.tok.kind == EOF:
                    raise self.error("case block without its closing '}'")
                self.put(1, 1)
                self.statement()
                self.next()
            self.next()
        while self.tok.kind not in ("case", "default", "}"):
            if self.tok.kind == EOF:
                raise self.error("switch without its closing '}'")
            self.put(1, 1)
            self.statement()
            self.next()
        self.put(0, 1)

    def switch(self):
        self.next()
        self.expect("(")
        self.next()
        self.compound()
        self.expect(")")
        self.next()
        self.expect("{")
        # a silent pass over the cases finds the width of the case values
        saved = self.pos, self.line, self.tok, self.emul
        self.emul = True
        width = 0
        self.next()
        while self.tok.kind == "case":
            width = max(width, self.case_value(None))
            self.case_block()
        self.pos, self.line, self.tok, self.emul = saved
        width += 1                               # MP4Box's one bit more
        self.put(width, 5)
        self.next()
        while self.tok.kind == "case":
            self.case_value(width)
            self.case_block()
            self.put(int(self.tok.kind == "case"), 1)      # more cases
        if self.tok.kind == "default":
            self.put(1, 1)
            self.next()
            self.expect(":")
            self.case_block()
        else:
            self.put(0, 1)
        self.expect("}")

    # -- loading an expression ----------------------------------------------------------------
    def _push(self, kind: str):
        if self.ntoks < len(self.toks):
            self.toks[self.ntoks] = kind
        else:
            self.toks.append(kind)
        self.ntoks += 1

    def _at(self, i: int) -> str | None:
        return self.toks[i] if 0 <= i < len(self.toks) else None

    def load(self) -> list[int]:
        """Reads a compound expression from the current token up to ``;`` or ``)`` (or ``:``
        of a case, or ``function``) into the token buffer; returns the bounds of its
        comma-separated expressions as MP4Box's separator list."""
        self.ntoks = 0
        seps = [0]
        is_var = False
        indirections = 0
        first_line = self.tok.line
        while self.tok.kind not in (";", ")"):
            k = self.tok.kind
            if k == EOF:
                raise self.error("expression without its ';' or ')'", first_line)
            if k == "?":
                indirections += 1
            elif k == ":":
                if not indirections:
                    break
                indirections -= 1
            elif k in VALUES:
                if k == IDENT and self.tok.text in NOT_KEYWORDS:
                    raise self.error(f"{self.tok.text!r} (not a keyword of the MPEG-4 script "
                                     f"syntax)")
                self.queue.append(self.tok.text)
            elif k == "function":
                break
            if k == "var":
                is_var = True
            if not is_var or k != ",":
                self._push(k)
            if k == "," and self._at(0) != "var":
                seps.append(self.ntoks - 1)
                if len(seps) > MAX_EXPRESSIONS:
                    raise self.error(f"more than {MAX_EXPRESSIONS} comma-separated expressions")
            elif k in _CLOSE:
                close, count = _CLOSE[k], 1
                while count:
                    t = self.next()
                    if t.kind == EOF:
                        raise self.error(f"{k!r} without its {close!r}", first_line)
                    if t.kind in VALUES:
                        if t.kind == IDENT and t.text in NOT_KEYWORDS:
                            raise self.error(f"{t.text!r} (not a keyword of the MPEG-4 script "
                                             f"syntax)")
                        self.queue.append(t.text)
                    self._push(t.kind)
                    if t.kind == k:
                        count += 1
                    elif t.kind == close:
                        count -= 1
            self.next()
        seps.append(self.ntoks)
        if self.tok.kind not in (":", "}") and self._at(0) != "var":
            self._push(self.tok.kind)
        return seps

    def scan(self, start: int, end: int) -> list[int]:
        """The comma-separated expressions between ``start`` and ``end`` of the buffer."""
        seps = [start]
        n = start
        while n < end:
            k = self._at(n)
            n += 1
            if k in ("(", "["):
                n = self.match(_CLOSE[k], n - 1, end) + 1
            elif k == ",":
                seps.append(n - 1)
        seps.append(end)
        return seps

    def match(self, close: str, cur: int, end: int) -> int:
        """The index of the ``close`` token matching the opener at or after ``cur``."""
        opener = _OPEN[close]
        count = 0
        while True:
            k = self._at(cur)
            cur += 1
            if k == opener:
                count += 1
            elif k == close:
                count -= 1
            if (k == close and not count) or cur >= end:
                break
        if k != close or count:
            raise self.error(f"expression with an unmatched {opener!r}")
        return cur - 1

    # -- writing expressions ------------------------------------------------------------------
    def compound(self, start: int = 0, end: int = 0, params: bool = False):
        loaded = end == 0
        if loaded:
            line = self.tok.line
            seps = self.load()
        else:
            seps = self.scan(start, end)
        self.expression(seps[0], seps[1])
        for i in range(1, len(seps) - 1):
            self.put(1, 1)                       # hasExpression / hasParam
            self.expression(seps[i] + 1, seps[i + 1])
        self.put(0, 1)
        if loaded and self.queue and self._at(0) != "function":
            # operands no operator took (``a b``, ``typeof x``): MP4Box would hand them to the
            # next expressions, coding another text
            raise self.error(f"operands without an operator ({', '.join(self.queue)})", line)

    def take(self) -> str:
        if not self.queue:
            raise self.error("expression whose operands do not follow its operators")
        return self.queue.popleft()

    def check(self, i: int, kind: str):
        if self._at(i) != kind:
            raise self.error(f"{self._at(i)!r} where {kind!r} is expected in an expression")

    def expression(self, start: int, end: int) -> int:
        self.depth += 1
        if self.depth > 400:
            raise self.error("expressions nested deeper than 400")
        if start >= end and self._at(start) != "function":
            # an operator without its operand (MP4Box would recurse without end)
            raise self.error(f"operator without an operand before {self._at(start)!r}"
                             if self._at(start) else "operator without an operand")
        n = start
        cur = prev = self._at(n)
        best = final = expr = 0
        while True:
            here = n
            skip = False
            e = E_PAREN
            if cur == IDENT:
                e = E_IDENT
            elif cur == NUMBER:
                e = E_NUMBER
            elif cur == BOOL:
                e = E_BOOL
            elif cur == STRING:
                e = E_STRING
            elif cur == "(":
                e = E_CALL if prev == IDENT else E_PAREN
                n = self.match(")", n, end)
                cur = ")"
            elif cur == "[":
                e = E_INDEX
                n = self.match("]", n, end)
                cur = "]"
            elif cur == ".":
                n += 1
                cur = self._at(n)
                if cur != IDENT:
                    raise self.error(f"{cur!r} after '.' (a member name is expected)")
                if self._at(n + 1) == "(":
                    e = E_METHOD
                    n = self.match(")", n + 1, end)
                    cur = ")"
                else:
                    e = E_MEMBER
            elif cur == "new":
                e = E_NEW
                n += 1
                self.check(n, IDENT)
                n += 1
                self.check(n, "(")
                n = self.match(")", n, end)
                cur = ")"
            elif cur == "function":
                e = E_FUNCTION
            elif cur in ("+", "-"):
                if prev == BOOL:
                    # MP4Box takes it for a sign (a boolean does not end an operand for it)
                    # and codes two operands side by side
                    raise self.error(f"'{cur}' after a boolean")
                if prev in _OPERAND_END:
                    e = _OP_CODE[cur]
                elif cur == "+":
                    skip = True                  # a unary plus is not coded
                else:
                    e, cur = E_NEG, NEG
            elif cur in _UNARY_CODE:
                e = _UNARY_CODE[cur]
            elif cur == "?":
                e = E_COND
            elif cur == ":":
                e = -1
            elif cur == "{":
                # MP4Box would code the braces as parentheses and their content as a broken
                # expression
                raise self.error("object literal '{...}'")
            elif cur == "var":
                e = E_VAR
            elif cur in _OP_CODE:
                e = _OP_CODE[cur]
            else:
                raise self.error(f"{cur!r} inside an expression" if cur else
                                 "empty expression")
            if e == -1:
                prev = cur
            elif not skip:
                rank = RANK[e]
                if rank > best or (rank == best and RIGHTMOST[rank]):
                    best, expr, final = rank, e, here
                prev = cur
            n += 1
            cur = self._at(n)
            if n >= end:
                break
        if expr in (E_INC, E_DEC) and final != start:
            if final != end - 1:
                raise self.error(f"'{'++' if expr == E_INC else '--'}' inside an expression")
            expr += 2                            # the postfix form
        self.put(expr, 6)
        if expr in _ASSIGN:
            left = self.expression(start, final)
            if left not in (E_IDENT, E_MEMBER, E_INDEX):
                raise self.error(f"assignment to something that is not a variable, member "
                                 f"or array element (expression type {left})")
            self.expression(final + 1, end)
        elif expr in BINARY:
            self.expression(start, final)
            self.expression(final + 1, end)
        elif expr == E_IDENT:
            self.identifier(self.take())
        elif expr == E_NUMBER:
            self.number(self.take())
        elif expr == E_BOOL:
            v = self.take()
            self.put(0 if v.lower() == "false" or v == "0" else 1, 1)
        elif expr == E_STRING:
            s = self.take()
            if not self.emul:
                self.write_name(self.w, s)
        elif expr == E_VAR:
            while self.queue:                    # MP4Box's var takes every queued value
                self.put_always(1, 1)
                self.identifier(self.queue.popleft())
            self.put_always(0, 1)
        elif expr in (E_NEG, E_NOT, E_COMP, E_INC, E_DEC):
            self.expression(final + 1, end)
        elif expr in (E_POSTINC, E_POSTDEC):
            self.expression(start, final)
        elif expr == E_PAREN:
            self.compound(final + 1, end - 1)
        elif expr == E_CALL:
            self.check(start, IDENT)
            self.identifier(self.take())
            self.check(start + 1, "(")
            self.params(start + 2, end - 1)
            self.check(end - 1, ")")
        elif expr == E_MEMBER:
            self.expression(start, final)
            self.check(end - 1, IDENT)
            self.identifier(self.take())
        elif expr == E_METHOD:
            self.expression(start, final)
            self.check(final + 1, IDENT)
            self.identifier(self.take())
            self.check(final + 2, "(")
            self.params(final + 3, end - 1)
            self.check(end - 1, ")")
        elif expr == E_INDEX:
            self.expression(start, final)
            self.compound(final + 1, end - 1)
            self.check(end - 1, "]")
        elif expr == E_NEW:
            self.check(start + 1, IDENT)
            self.identifier(self.take())
            self.check(start + 2, "(")
            self.params(start + 3, end - 1)
            self.check(end - 1, ")")
        elif expr == E_COND:
            self.expression(start, final)
            colon = self.match(":", final, end - 1)
            self.expression(final + 1, colon)
            self.expression(colon + 1, end)
        elif expr == E_FUNCTION:
            self.next()
            self.expect("(")
            self.arguments()
            self.block()
            self.next()
            self.expect(";")
        self.depth -= 1
        return expr

    def params(self, start: int, end: int):
        if self._at(start) != ")":
            self.put(1, 1)
            self.compound(start, end, True)
        else:
            self.put(0, 1)
