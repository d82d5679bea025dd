"""Formula progression over a hash-consed negation normal form (the compiler's front half).

A formula is put in negation normal form over a small core: literals (one per *letter*: a
Boolean atom or a numeric predicate), n-ary ``And``/``Or`` (flattened, sorted, deduplicated,
constant-folded, complementary pairs and absorption removed), weak/strong next, and (bounded)
strong until ``U`` and weak release ``R``: ``F[a:b] φ = X[!]^a (true U<=b-a φ)``,
``G[a:b] φ = X^a (false R<=b-a φ)``, ``φ W ψ = ψ R (ψ | φ)``, ``φ M ψ = ψ U (φ & ψ)``.
Same-operand bounded obligations merge (``F<=3 s & F<=5 s = F<=3 s``), which keeps response
properties small. Nodes are integers (hash-consed keys), so memo tables are cheap.

:meth:`Nodes.prog` gives, for an obligation φ and a letter σ, the pair (obligation on the
suffix after σ, truth of φ on the one-letter trace σ): weak ``X`` is true at the end, strong
``X[!]`` false, ``U`` and ``R`` need their right side now. :meth:`Nodes.canon` puts a state
obligation in a subsumption-free DNF, which makes the set of reachable obligations finite.
:mod:`ltlsafe.logic.automaton` builds the DFAs from these.
"""

from __future__ import annotations

from collections.abc import Iterable

from ltlsafe.errors import LtlsafeError
from ltlsafe.logic.syntax import (
    And,
    Atom,
    Const,
    Finally,
    Formula,
    Globally,
    Iff,
    Implies,
    Next,
    Not,
    Or,
    Predicate,
    Release,
    StrongRelease,
    Until,
    WeakUntil,
    Xor,
)

Letter = Atom | Predicate

__all__ = ["INF", "KIND_R", "Letter", "Nodes", "conjuncts", "formula_letters"]

MAX_NODES = 2_000_000
MAX_CLAUSES = 4096  # DNF size beyond which a state obligation is left in ACI form

_T, _F, _LIT, _AND, _OR, _X, _U, _R = range(8)
KIND_R = _R
INF = -1  # "unbounded" in node keys
_INF = INF

# --------------------------------------------------------------------------- letters


def _letter_key(x: Letter) -> tuple[int, str]:
    return (0, x.name) if isinstance(x, Atom) else (1, repr(x))


def formula_letters(f: Formula) -> tuple[Letter, ...]:
    """The distinct atoms and predicates of ``f``: atoms by name, then predicates."""
    found: set[Letter] = set()
    stack: list[Formula] = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, (Atom, Predicate)):
            found.add(g)
        elif isinstance(g, Const):
            continue
        elif isinstance(g, (Not, Next, Finally, Globally)):
            stack.append(g.operand)
        else:
            stack.extend((g.left, g.right))  # type: ignore[union-attr]
    return tuple(sorted(found, key=_letter_key))


def _chain(f: And | Or | Xor) -> list[Formula]:
    """The operands of a left-nested chain of one operator (``a & b & c``), in order."""
    operands: list[Formula] = []
    node: Formula = f
    while type(node) is type(f):
        operands.append(node.right)  # type: ignore[union-attr]
        node = node.left  # type: ignore[union-attr]
    operands.append(node)
    operands.reverse()
    return operands


def conjuncts(f: Formula) -> list[Formula]:
    """Split top-level conjunctions (``a & (b & c)`` → ``[a, b, c]``), dropping ``true``.

    Iterative, so a conjunction of thousands of clauses does not hit the recursion limit.
    """
    parts: list[Formula] = []
    stack: list[Formula] = [f]
    while stack:
        g = stack.pop()
        if isinstance(g, And):
            stack.append(g.right)
            stack.append(g.left)
        elif not (isinstance(g, Const) and g.value):
            parts.append(g)
    return parts


# --------------------------------------------------------------------------- core nodes


class Nodes:
    """Hash-consed NNF nodes of one automaton, progression memo included."""

    def __init__(self, letters: tuple[Letter, ...], max_chain: int = MAX_NODES):
        self.var = {x: j for j, x in enumerate(letters)}
        self.max_chain = max_chain  # a window start needs one state per step: guard it early
        self.ids: dict[tuple, int] = {}
        self.keys: list[tuple] = []
        self.now: list[int] = []  # bitmask of letters the node reads at the current step
        self.negs: dict[int, int] = {}
        self.memo: dict[tuple[int, int], tuple[int, bool]] = {}
        self.canons: dict[int, int] = {}
        self.T = self._new((_T,), 0)
        self.F = self._new((_F,), 0)

    def _new(self, key: tuple, now: int) -> int:
        i = self.ids.get(key)
        if i is None:
            i = len(self.keys)
            if i >= MAX_NODES:
                raise LtlsafeError(
                    f"formula progression produced more than {MAX_NODES} distinct "
                    "sub-obligations; split the formula or use smaller bounds"
                )
            self.ids[key] = i
            self.keys.append(key)
            self.now.append(now)
        return i

    # constructors (each simplifies) ------------------------------------------------------
    def lit(self, var: int, pos: bool) -> int:
        return self._new((_LIT, var, pos), 1 << var)

    def nxt(self, c: int, strong: bool) -> int:
        if c == self.T and not strong:
            return self.T
        if c == self.F and strong:
            return self.F
        return self._new((_X, c, strong), 0)

    def until(self, a: int, b: int, hi: int) -> int:
        if hi == 0 or b in (self.T, self.F) or a == self.F or a == b:
            return b
        return self._new((_U, a, b, hi), self.now[a] | self.now[b])

    def release(self, a: int, b: int, hi: int) -> int:
        if hi == 0 or b in (self.T, self.F) or a == self.T or a == b:
            return b
        return self._new((_R, a, b, hi), self.now[a] | self.now[b])

    def junction(self, kind: int, children: Iterable[int]) -> int:
        """n-ary And (kind=_AND) or Or (kind=_OR) in normal form."""
        unit, zero = (self.T, self.F) if kind == _AND else (self.F, self.T)
        items: set[int] = set()
        for c in children:
            key = self.keys[c]
            if key[0] == kind:
                items.update(key[1])
            elif c == zero:
                return zero
            elif c != unit:
                items.add(c)
        if not items:
            return unit
        for c in items:
            if self.neg(c) in items:
                return zero
        # same-operand bounded obligations: keep the strongest (And) / weakest (Or) one
        bounded: dict[tuple[int, int, int], int] = {}
        for c in list(items):
            key = self.keys[c]
            if key[0] in (_U, _R):
                g = (key[0], key[1], key[2])
                hi = key[3]
                prev = bounded.get(g)
                if prev is None:
                    bounded[g] = c
                    continue
                phi = self.keys[prev][3]
                # for And, U prefers the smaller bound and R the larger; Or the reverse
                smaller = phi if hi == _INF else (hi if phi == _INF else min(hi, phi))
                larger = _INF if _INF in (hi, phi) else max(hi, phi)
                want_small = (key[0] == _U) == (kind == _AND)
                keep_hi = smaller if want_small else larger
                winner = prev if phi == keep_hi else c
                loser = c if winner == prev else prev
                items.discard(loser)
                bounded[g] = winner
        # absorption: a & (a | b) = a, a | (a & b) = a
        dual = _OR if kind == _AND else _AND
        for c in list(items):
            key = self.keys[c]
            if key[0] == dual and any(d in items for d in key[1]):
                items.discard(c)
        if len(items) == 1:
            return next(iter(items))
        ordered = tuple(sorted(items))
        now = 0
        for c in ordered:
            now |= self.now[c]
        return self._new((kind, ordered), now)

    def conj(self, *cs: int) -> int:
        return self.junction(_AND, cs)

    def disj(self, *cs: int) -> int:
        return self.junction(_OR, cs)

    def neg(self, c: int) -> int:
        hit = self.negs.get(c)
        if hit is not None:
            return hit
        key = self.keys[c]
        k = key[0]
        if k == _T:
            r = self.F
        elif k == _F:
            r = self.T
        elif k == _LIT:
            r = self.lit(key[1], not key[2])
        elif k == _AND:
            r = self.disj(*(self.neg(d) for d in key[1]))
        elif k == _OR:
            r = self.conj(*(self.neg(d) for d in key[1]))
        elif k == _X:
            r = self.nxt(self.neg(key[1]), not key[2])
        elif k == _U:
            r = self.release(self.neg(key[1]), self.neg(key[2]), key[3])
        else:
            r = self.until(self.neg(key[1]), self.neg(key[2]), key[3])
        self.negs[c] = r
        self.negs[r] = c
        return r

    def _xor(self, a: int, b: int, *, same: bool) -> int:
        """``a <-> b`` (``same``) or ``a xor b`` in terms of ``& | !``."""
        na, nb = self.neg(a), self.neg(b)
        if same:
            return self.disj(self.conj(a, b), self.conj(na, nb))
        return self.disj(self.conj(a, nb), self.conj(na, b))

    # syntax → node ------------------------------------------------------------------------
    def from_formula(self, f: Formula, pos: bool = True) -> int:
        g = self.from_formula
        if isinstance(f, Const):
            return self.T if f.value == pos else self.F
        if isinstance(f, (Atom, Predicate)):
            return self.lit(self.var[f], pos)
        if isinstance(f, Not):
            return g(f.operand, not pos)
        if isinstance(f, (And, Or)):  # a flat chain: one n-ary node, no recursion along it
            junction = self.conj if isinstance(f, And) == pos else self.disj
            return junction(*(g(h, pos) for h in _chain(f)))
        if isinstance(f, Implies):
            if pos:
                return self.disj(g(f.left, False), g(f.right, True))
            return self.conj(g(f.left, True), g(f.right, False))
        if isinstance(f, Xor):  # a left chain folds pairwise; only the last step has polarity
            operands = _chain(f)
            acc = g(operands[0], True)
            for i, h in enumerate(operands[1:], start=2):
                acc = self._xor(acc, g(h, True), same=i == len(operands) and not pos)
            return acc
        if isinstance(f, Iff):
            return self._xor(g(f.left, True), g(f.right, True), same=pos)
        if isinstance(f, Next):
            return self.nxt(g(f.operand, pos), f.strong != (not pos))
        if isinstance(f, (Finally, Globally)):
            lo, hi = f.lo, f.hi
            if lo < 0 or (hi is not None and hi < lo):
                raise LtlsafeError(
                    f"bad bounds [{lo}:{hi}] on {type(f).__name__}: need 0 <= lo <= hi"
                )
            if lo >= self.max_chain:
                raise LtlsafeError(
                    f"the window [{lo}:{hi}] in `{f}` starts {lo} steps ahead, so its automaton "
                    f"needs more than {self.max_chain} states; use smaller bounds or raise "
                    "max_states"
                )
            span = _INF if hi is None else hi - lo
            c = g(f.operand, pos)
            eventually = isinstance(f, Finally) == pos
            if eventually:  # strong: X[!]^lo (true U<=span c)
                r, strong = self.until(self.T, c, span), True
            else:  # weak: X^lo (false R<=span c)
                r, strong = self.release(self.F, c, span), False
            for _ in range(lo):
                r = self.nxt(r, strong)
            return r
        if isinstance(f, Until):
            if f.hi is not None and f.hi < 0:
                raise LtlsafeError(f"bad bound U<={f.hi}: need a bound >= 0")
            hi = _INF if f.hi is None else f.hi
            a, b = g(f.left, pos), g(f.right, pos)
            return self.until(a, b, hi) if pos else self.release(a, b, hi)
        if isinstance(f, Release):
            a, b = g(f.left, pos), g(f.right, pos)
            return self.release(a, b, _INF) if pos else self.until(a, b, _INF)
        if isinstance(f, WeakUntil):  # φ W ψ = ψ R (ψ | φ); negated: !ψ U (!ψ & !φ)
            a, b = g(f.left, pos), g(f.right, pos)
            if pos:
                return self.release(b, self.disj(b, a), _INF)
            return self.until(b, self.conj(b, a), _INF)
        if isinstance(f, StrongRelease):  # φ M ψ = ψ U (φ & ψ); negated: !ψ R (!ψ | !φ)
            a, b = g(f.left, pos), g(f.right, pos)
            if pos:
                return self.until(b, self.conj(a, b), _INF)
            return self.release(b, self.disj(a, b), _INF)
        raise LtlsafeError(f"not a formula: {f!r}")

    # canonical form of state obligations ------------------------------------------------
    def _dnf(self, n: int) -> set[frozenset[int]] | None:
        key = self.keys[n]
        if key[0] == _OR:
            acc: set[frozenset[int]] = set()
            for c in key[1]:
                d = self._dnf(c)
                if d is None:
                    return None
                acc |= d
            return acc
        if key[0] == _AND:
            prod: set[frozenset[int]] = {frozenset()}
            for c in key[1]:
                d = self._dnf(c)
                if d is None:
                    return None
                prod = {x | y for x in prod for y in d}
                if len(prod) > MAX_CLAUSES:
                    return None
            return prod
        return {frozenset((n,))}

    def canon(self, n: int) -> int:
        """A canonical form of a state obligation: a subsumption-free DNF over its terms.

        Needed for termination: ACI-normalised progression alone can nest forever (e.g.
        ``(F a) U (F b)`` grows ``F b | (F a & (F b | (F a & …))))``); as an antichain of
        clauses over the finitely many terms progression can produce, the DNF cannot.
        """
        hit = self.canons.get(n)
        if hit is not None:
            return hit
        clauses = self._dnf(n)
        if clauses is None:  # too many clauses: keep the ACI form (max_states still guards)
            self.canons[n] = n
            return n
        normal: set[frozenset[int]] = set()
        for c in clauses:
            node = self.conj(*c)  # merges same-operand bounded terms, finds complements
            if node == self.F:
                continue
            if node == self.T:
                self.canons[n] = self.T
                return self.T
            k = self.keys[node]
            normal.add(frozenset(k[1]) if k[0] == _AND else frozenset((node,)))
        kept: list[frozenset[int]] = []
        for c in sorted(normal, key=lambda c: (len(c), sorted(c))):
            if not any(k <= c for k in kept):
                kept.append(c)
        r = self.disj(*(self.conj(*c) for c in kept))
        self.canons[n] = r
        self.canons[r] = r
        return r

    # progression ----------------------------------------------------------------------------
    def prog(self, n: int, letter: int) -> tuple[int, bool]:
        """(obligation on the suffix after ``letter``, truth if the trace ends at it)."""
        mkey = (n, letter & self.now[n])
        hit = self.memo.get(mkey)
        if hit is not None:
            return hit
        key = self.keys[n]
        k = key[0]
        if k == _T:
            r = (self.T, True)
        elif k == _F:
            r = (self.F, False)
        elif k == _LIT:
            val = bool((letter >> key[1]) & 1) == key[2]
            r = (self.T, True) if val else (self.F, False)
        elif k in (_AND, _OR):
            parts = [self.prog(c, letter) for c in key[1]]
            ends = [e for _, e in parts]
            r = (
                self.junction(k, [p for p, _ in parts]),
                all(ends) if k == _AND else any(ends),
            )
        elif k == _X:
            r = (key[1], not key[2])
        else:
            a, b, hi = key[1], key[2], key[3]
            pa, _ = self.prog(a, letter)
            pb, eb = self.prog(b, letter)
            nhi = _INF if hi == _INF else hi - 1
            if k == _U:  # b | (a & X[!] (a U<=hi-1 b))
                r = (self.disj(pb, self.conj(pa, self.until(a, b, nhi))), eb)
            else:  # b & (a | X (a R<=hi-1 b))
                r = (self.conj(pb, self.disj(pa, self.release(a, b, nhi))), eb)
        self.memo[mkey] = r
        return r
