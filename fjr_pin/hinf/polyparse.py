r"""A restricted parser for polynomials written as text (never evaluated as Python).

Experiment files and ``HinfProblem(output=["5000*q1 + 12000*q1**2"])`` carry polynomials
as strings.  Such files are data that people exchange, so the text is parsed here by a
small recursive-descent parser of this grammar and nothing else::

    expr   := term  (("+" | "-") term)*
    term   := unary (("*" | "/") unary)*
    unary  := ("+" | "-") unary | power
    power  := atom ("**" exponent)?
    exponent := INTEGER | "(" INTEGER ")"
    atom   := NUMBER | STATE | "(" expr ")"

``NUMBER`` is a decimal literal (``12``, ``0.5``, ``.5``, ``1e-3``), ``STATE`` one of the
state names given by the caller, ``INTEGER`` a non-negative integer.  Division is by a
non-zero constant only (a polynomial has no inverse).  ``-x**2`` is ``-(x**2)`` as in
Python.  The result is a dictionary ``{exponent tuple: coefficient}`` built from those
tokens only: no name lookup, no attribute access, no call is possible.

Every request is sized before work is done:

* the text is at most :data:`MAX_LENGTH` characters;
* nesting (parentheses and unary signs) is at most :data:`MAX_DEPTH` deep;
* the degree of every sub-expression is known before it is expanded: a product or power
  whose degree would exceed ``max_degree`` is refused before it is formed (or, with
  ``truncate=True``, its terms above ``max_degree`` are never formed); powers are
  computed by repeated squaring;
* the total work of the products (pairs of terms multiplied) is at most :data:`MAX_WORK`.

Errors are :class:`~fjr_pin.exceptions.ExpressionError` and point at the offending column
(1-based) and say what is allowed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

from fjr_pin.exceptions import ExpressionError

__all__ = ["MAX_DEPTH", "MAX_LENGTH", "MAX_WORK", "Terms", "parse_polynomial"]

#: Longest accepted text [characters].
MAX_LENGTH = 10_000
#: Deepest accepted nesting of parentheses and unary signs.
MAX_DEPTH = 50
#: Largest accepted number of term-by-term multiplications in one expression.
MAX_WORK = 2_000_000

#: A polynomial: exponent vector (one entry per state) -> coefficient.
Terms = dict[tuple[int, ...], float]

_NUMBER = re.compile(r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_NAME = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")
_ALLOWED = "numbers, the state names, + - * / ** (integer exponents) and parentheses"


class _Parser:
    def __init__(self, text: str, states: Sequence[str], max_degree: int, what: str,
                 truncate: bool = False) -> None:
        self.truncate = truncate
        self.text = text
        self.states = {s: i for i, s in enumerate(states)}
        self.n = len(states)
        self.max_degree = max_degree
        self.what = what
        self.pos = 0
        self.depth = 0
        self.work = 0

    # ------------------------------------------------------------ helpers
    def fail(self, msg: str, pos: int | None = None) -> ExpressionError:
        col = (self.pos if pos is None else pos) + 1
        pointer = " " * (col - 1) + "^"
        text = self.text if len(self.text) <= 120 else self.text[:117] + "..."
        pointer = pointer if col <= 120 else ""
        return ExpressionError(
            f"{self.what}: {msg} at column {col}:\n    {text}\n    {pointer}\n"
            f"allowed: {_ALLOWED}; states: {', '.join(self.states) or '(none)'}",
            text=self.text, column=col,
        )

    def skip(self) -> None:
        while self.pos < len(self.text) and self.text[self.pos] in " \t":
            self.pos += 1

    def peek(self, s: str) -> bool:
        self.skip()
        return self.text.startswith(s, self.pos)

    def enter(self) -> None:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            raise self.fail(f"nesting deeper than {MAX_DEPTH} levels")

    # ------------------------------------------------------------ algebra
    def degree(self, p: Terms) -> int:
        return max((sum(e) for e in p), default=0)

    def add(self, a: Terms, b: Terms, sign: float) -> Terms:
        out = dict(a)
        for e, c in b.items():
            out[e] = out.get(e, 0.0) + sign * c
        return out

    def mul(self, a: Terms, b: Terms, pos: int) -> Terms:
        deg = self.degree(a) + self.degree(b)
        if deg > self.max_degree and not self.truncate:
            raise self.fail(
                f"the product has degree {deg}, above the limit {self.max_degree} (the "
                f"degree of the design); lower the degree of this term", pos)
        self.work += len(a) * len(b)
        if self.work > MAX_WORK:
            raise self.fail(f"the expansion needs more than {MAX_WORK} term products; "
                            "write the polynomial expanded", pos)
        out: Terms = {}
        for ea, ca in a.items():
            da = sum(ea)
            for eb, cb in b.items():
                if da + sum(eb) > self.max_degree:  # truncated product (truncate=True)
                    continue
                e = tuple(x + y for x, y in zip(ea, eb, strict=True))
                out[e] = out.get(e, 0.0) + ca * cb
        return out

    def const(self, value: float) -> Terms:
        return {(0,) * self.n: value}

    def constant_value(self, p: Terms) -> float | None:
        if all(sum(e) == 0 for e in p):
            return sum(p.values())
        return None

    def finite(self, p: Terms, pos: int) -> Terms:
        if not all(math.isfinite(c) for c in p.values()):
            raise self.fail("a coefficient overflows (is not finite)", pos)
        return p

    # ------------------------------------------------------------ grammar
    def parse(self) -> Terms:
        self.skip()
        if self.pos >= len(self.text):
            raise self.fail("empty expression")
        p = self.expr()
        self.skip()
        if self.pos < len(self.text):
            raise self.fail(f"unexpected {self.text[self.pos]!r}")
        return {e: c for e, c in p.items() if c != 0.0}

    def expr(self) -> Terms:
        p = self.term()
        while True:
            if self.peek("+") or self.peek("-"):
                sign = 1.0 if self.text[self.pos] == "+" else -1.0
                self.pos += 1
                start = self.pos
                p = self.finite(self.add(p, self.term(), sign), start)
            else:
                return p

    def term(self) -> Terms:
        p = self.unary()
        while True:
            if self.peek("**"):
                raise self.fail("`**` must follow a number, a state or a parenthesis")
            if self.peek("*"):
                start = self.pos
                self.pos += 1
                p = self.finite(self.mul(p, self.unary(), start), start)
            elif self.peek("/"):
                start = self.pos
                self.pos += 1
                den = self.constant_value(self.unary())
                if den is None:
                    raise self.fail("division by a non-constant (only division by a "
                                    "number is a polynomial)", start)
                if den == 0.0:
                    raise self.fail("division by zero", start)
                p = self.finite({e: c / den for e, c in p.items()}, start)
            else:
                return p

    def unary(self) -> Terms:
        self.skip()
        if self.peek("+") or self.peek("-"):
            sign = 1.0 if self.text[self.pos] == "+" else -1.0
            self.pos += 1
            self.enter()
            p = self.unary()
            self.depth -= 1
            return {e: sign * c for e, c in p.items()}
        return self.power()

    def power(self) -> Terms:
        start = self.pos
        base = self.atom()
        if not self.peek("**"):
            return base
        op = self.pos
        self.pos += 2
        exp = self.exponent()
        if self.peek("**"):
            raise self.fail("chained `**`; use parentheses and an integer exponent")
        deg = self.degree(base)
        c = self.constant_value(base)
        if c is not None:
            try:
                value = math.pow(c, exp)
            except (OverflowError, ValueError):
                raise self.fail("the power overflows", op) from None
            return self.finite(self.const(value), op)
        if deg * exp > self.max_degree and not self.truncate:
            raise self.fail(
                f"this power has degree {deg}·{exp} = {deg * exp}, above the limit "
                f"{self.max_degree} (the degree of the design); lower the exponent", start)
        out, sq = self.const(1.0), base  # repeated squaring: O(log exp) products
        while exp:
            if exp & 1:
                out = self.finite(self.mul(out, sq, op), op)
            exp >>= 1
            if exp:
                sq = self.finite(self.mul(sq, sq, op), op)
        return out

    def exponent(self) -> int:
        self.skip()
        paren = self.peek("(")
        if paren:
            self.pos += 1
            self.skip()
        m = re.compile(r"\d+").match(self.text, self.pos)
        nxt = re.compile(r"[^\s*/+()]*").match(self.text, self.pos).group() or (  # type: ignore[union-attr]
            self.text[self.pos] if self.pos < len(self.text) else "end of text")
        if m is None or (self.pos + len(m.group()) < len(self.text)
                         and self.text[self.pos + len(m.group())] in ".eE"):
            raise self.fail(f"the exponent must be a non-negative integer, found {nxt!r}")
        if len(m.group()) > 9:
            raise self.fail("the exponent is too large")
        self.pos = m.end()
        if paren:
            if not self.peek(")"):
                raise self.fail("expected ')' after the exponent")
            self.pos += 1
        return int(m.group())

    def atom(self) -> Terms:
        self.skip()
        if self.pos >= len(self.text):
            raise self.fail("the expression ends too early; expected a number, a state or '('")
        ch = self.text[self.pos]
        if ch == "(":
            open_pos = self.pos
            self.pos += 1
            self.enter()
            p = self.expr()
            self.depth -= 1
            if not self.peek(")"):
                raise self.fail(f"'(' at column {open_pos + 1} is not closed")
            self.pos += 1
            return p
        m = _NUMBER.match(self.text, self.pos)
        if m is not None:
            value = float(m.group())
            if not math.isfinite(value):
                raise self.fail("the number overflows")
            self.pos = m.end()
            if self.pos < len(self.text) and (self.text[self.pos].isalpha()
                                              or self.text[self.pos] in "_."):
                raise self.fail(f"unexpected {self.text[self.pos]!r} after a number "
                                "(write `*` between a number and a state)")
            return self.const(value)
        m = _NAME.match(self.text, self.pos)
        if m is not None:
            name = m.group()
            if name not in self.states:
                raise self.fail(f"unknown name {name!r} (only state names are allowed)")
            e = [0] * self.n
            e[self.states[name]] = 1
            self.pos = m.end()
            if self.max_degree < 1:
                if self.truncate:
                    return {}
                raise self.fail(f"a state has degree 1, above the limit {self.max_degree}")
            return {tuple(e): 1.0}
        raise self.fail(f"unexpected {ch!r}")


def parse_polynomial(
    text: str, states: Sequence[str], *, max_degree: int, what: str = "expression",
    truncate: bool = False,
) -> Terms:
    r"""Parse ``text`` as a polynomial in ``states`` (see the module doc for the grammar).

    Parameters
    ----------
    text : str
        E.g. ``"5000*q1 + 12000*q1**2 + 15000*q1**3"``.
    states : sequence of str
        The allowed variable names, in the order of the exponent tuples.
    max_degree : int
        Largest total degree accepted (every product and power is checked before it is
        expanded).
    truncate : bool
        ``True``: drop the terms above ``max_degree`` instead of refusing them (a Taylor
        truncation; exact, since +, ×, ÷ by a number and powers never lower a degree).
    what : str
        Names the text in messages (e.g. ``"`output[0]`"``).

    Returns
    -------
    dict
        ``{(e_1, ..., e_n): c}``: the polynomial ``Σ c·x₁^e₁⋯xₙ^eₙ`` (zero terms dropped).

    Raises
    ------
    ExpressionError
        Anything outside the grammar or the limits, with the column.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{what} must be a string, got {type(text).__name__}",
                              text=repr(text), column=0)
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"{what} has {len(text)} characters, more than the limit {MAX_LENGTH}; write a "
            "shorter polynomial", text=text[:100], column=MAX_LENGTH + 1)
    return _Parser(text, states, int(max_degree), what, truncate).parse()


def terms_to_sympy(terms: Terms, symbols: Sequence[object]) -> object:
    """The sympy expression ``Σ c·∏ s_i^{e_i}`` of ``terms``, built term by term (no parsing)."""
    import sympy as sp

    out = sp.Integer(0)
    for e, c in terms.items():
        mon = sp.Mul(*[s**k for s, k in zip(symbols, e, strict=True) if k])  # type: ignore[operator]
        out = out + sp.Float(c) * mon
    return out
