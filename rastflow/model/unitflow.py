"""Units along wires: the ports a block declares ``?`` (a gain's input, a sum's ports, an
expression's unannotated inputs) get the unit that wires and the blocks' unit rules
(:meth:`rastflow.block.Block.unit_rules`) give them, so a diagram built from generic
blocks is checked as far as its units allow.

Every port is a variable. A wire makes its two ends one unit; a :class:`SameUnit` rule
makes several ports one unit (union-find over both, each class remembering the port its
unit comes from). :class:`UnitProduct` and :class:`UnitFunction` rules then run to a fixed
point, each giving the unit of a port from others. Two units meeting in one class, or a
rule's result against a known unit, that differ in dimension or scale is a located
:class:`UnitError` naming both origins. What no rule reaches stays ``?`` and is listed
(:attr:`Inference.unresolved`); nothing is checked across it, as before.

Units are composed with pint and kept as SI-coherent text: ports carry SI values, so a
product of SI units has scale 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from rastflow.block import SameUnit, UnitFunction, UnitProduct
from rastflow.errors import CompileError, InferredUnitError, RegistryError
from rastflow.units import (
    WILDCARD,
    conversion_factor,
    registry,
    same_dimension,
    si_base_text,
    si_coherent,
)

if TYPE_CHECKING:
    from rastflow.model.compile import Drivers, _Inst

Node = tuple[str, str, str]          # ("in" | "out", block path, port)


@dataclass
class Inference:
    """The result: every port's unit where one is known, and the wires left without."""

    #: (kind, path, port) -> SI unit text, for every port whose unit is known
    units: dict[Node, str] = field(default_factory=dict)
    #: ``src -> dst`` of each wire whose unit stays unknown, in diagram order
    unresolved: list[str] = field(default_factory=list)


def _name(node: Node) -> str:
    return f"{node[1]}.{node[2]}"


def _agree(a: str, b: str) -> bool:
    if a == b:
        return True
    return same_dimension(a, b) and math.isclose(conversion_factor(a, b), 1.0,
                                                 rel_tol=1e-12)


def _compose(unit: str, factors: list[tuple[str, float]]) -> str:
    """``unit * prod(u ** p)`` as unit text (``1`` if dimensionless); every part is
    SI-coherent (checked by the caller), so the product is too."""
    ureg = registry()
    out = ureg.dimensionless if unit in ("", "1") else ureg.Unit(unit)
    for u, power in factors:
        base = ureg.dimensionless if u in ("", "1") else ureg.Unit(u)
        out = out * base ** power
    text = f"{out:~C}"
    if not text or text == "dimensionless":
        return "1"
    return text


def _require_coherent(units: dict[str, str], where: str, inst) -> None:
    """A rule composes only SI units: ports carry SI values, so a port declared in ``kN``
    (a value 1000x off) would be carried through as if it were ``N``."""
    for name, unit in units.items():
        if not si_coherent(unit):
            raise InferredUnitError(f"{where}: {name} is in {unit}, which is not an SI unit; ports "
                            f"carry SI values (write `unit:` as an SI unit, e.g. "
                            f"{si_base_text(unit)})", inst.spec.loc)


class _Classes:
    """Union-find over ports; each class's unit and the port it came from."""

    def __init__(self):
        self.parent: dict[Node, Node] = {}
        self.unit: dict[Node, str] = {}
        self.origin: dict[Node, str] = {}

    def add(self, node: Node, unit: str, origin: str) -> None:
        self.parent.setdefault(node, node)
        if unit != WILDCARD:
            self.unit[node] = unit
            self.origin[node] = origin

    def find(self, node: Node) -> Node:
        root = node
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[node] != root:
            self.parent[node], node = root, self.parent[node]
        return root

    def known(self, node: Node) -> tuple[str, str] | None:
        root = self.find(node)
        return (self.unit[root], self.origin[root]) if root in self.unit else None

    def union(self, a: Node, b: Node) -> tuple[tuple[str, str], tuple[str, str]] | None:
        """Join; the two (unit, origin) if they disagree (then nothing is joined)."""
        ra, rb = self.find(a), self.find(b)
        if ra == rb:
            return None
        ua, ub = self.unit.get(ra), self.unit.get(rb)
        if ua is not None and ub is not None and not _agree(ua, ub):
            return (ua, self.origin[ra]), (ub, self.origin[rb])
        self.parent[rb] = ra
        if ua is None and ub is not None:
            self.unit[ra], self.origin[ra] = ub, self.origin[rb]
        return None

    def settle(self, node: Node, unit: str, origin: str) -> tuple[str, str] | None:
        """Give ``node``'s class ``unit``; its (unit, origin) if it has another."""
        root = self.find(node)
        have = self.unit.get(root)
        if have is None:
            self.unit[root], self.origin[root] = unit, origin
            return None
        return None if _agree(have, unit) else (have, self.origin[root])


def infer_units(insts: list[_Inst], drivers: Drivers) -> Inference:
    """Infer the unit of every ``?`` port of ``insts`` wired by ``drivers`` (see the module
    docstring); raises a located :class:`UnitError` where two units meet and differ."""
    cls = _Classes()
    rules: list[tuple[_Inst, Any]] = []
    for inst in insts:
        path = inst.spec.path
        for p in inst.block.inputs:
            cls.add(("in", path, p.name), p.unit, f"`{path}.{p.name}` ({p.unit})")
        for p in inst.block.outputs:
            cls.add(("out", path, p.name), p.unit, f"`{path}.{p.name}` ({p.unit})")
        try:
            own = inst.block.unit_rules()
        except (ValueError, RegistryError) as exc:  # pragma: no cover - a block's own slip
            raise CompileError(f"block `{path}`: unit rules: {exc}", inst.spec.loc) from None
        rules.extend((inst, r) for r in own)
    for (dpath, dport), (spath, sport, conn) in drivers.items():
        clash = cls.union(("out", spath, sport), ("in", dpath, dport))
        if clash:
            (ua, oa), (ub, ob) = clash
            src = f"`{conn.src}`"
            said = "" if oa.startswith(src) else f" (as {oa} says)"
            raise InferredUnitError(f"unit mismatch on `{conn.src} -> {conn.dst}`: {src} carries "
                            f"{ua}{said} but `{conn.dst}` expects {ub}", conn.loc)
    for inst, rule in rules:
        if isinstance(rule, SameUnit):
            nodes = [_node(inst, name) for name in rule.ports]
            for other in nodes[1:]:
                clash = cls.union(nodes[0], other)
                if clash:
                    (ua, oa), (ub, ob) = clash
                    raise InferredUnitError(
                        f"unit mismatch at block `{inst.spec.path}` ({inst.spec.type}): "
                        f"its {', '.join(f'`{n}`' for n in rule.ports)} carry one unit, but "
                        f"{oa} makes it {ua} and {ob} makes it {ub}", inst.spec.loc)
    _run_rules(cls, [(i, r) for i, r in rules if not isinstance(r, SameUnit)])
    result = Inference()
    for node in cls.parent:
        known = cls.known(node)
        if known is not None:
            result.units[node] = known[0]
    for (_dpath, _dport), (spath, sport, conn) in drivers.items():
        if ("out", spath, sport) not in result.units:
            result.unresolved.append(f"{conn.src} -> {conn.dst}")
    return result


def _node(inst: _Inst, name: str) -> Node:
    if any(p.name == name for p in inst.block.outputs):
        return ("out", inst.spec.path, name)
    if any(p.name == name for p in inst.block.inputs):
        return ("in", inst.spec.path, name)
    raise CompileError(f"block `{inst.spec.path}` ({inst.spec.type}): a unit rule names "
                       f"`{name}`, which is not a port", inst.spec.loc)


def _run_rules(cls: _Classes, rules: list[tuple[_Inst, Any]]) -> None:
    """Apply the product and function rules until none gives anything new."""
    pending = list(rules)
    while pending:
        progress = False
        left = []
        for inst, rule in pending:
            if _apply(cls, inst, rule):
                progress = True
            else:
                left.append((inst, rule))
        pending = left
        if not progress:
            return


def _apply(cls: _Classes, inst: _Inst, rule: Any) -> bool:
    """Apply one rule if it can; True once it is fully resolved (checked)."""
    path = inst.spec.path
    where = f"block `{path}` ({inst.spec.type})"
    out = _node(inst, rule.out)
    if isinstance(rule, UnitFunction):
        units = {}
        for name in rule.inputs:
            known = cls.known(_node(inst, name))
            if known is None:
                return False
            units[name] = known[0]
        try:
            unit = rule.fn(units)
        except ValueError as exc:
            given = ", ".join(f"`{n}` in {u}" for n, u in units.items())
            raise InferredUnitError(f"{where}: with {given} (from what they are wired to): {exc}",
                            inst.spec.loc) from None
        _settle(cls, out, unit, f"`{path}.{rule.out}` ({unit}, through `{path}`)", where,
                inst, f"the expression with {given_text(units)}")
        return True
    if not isinstance(rule, UnitProduct):  # pragma: no cover - a block's own slip
        raise CompileError(f"{where}: unknown unit rule {rule!r}", inst.spec.loc)
    factors = [(_node(inst, n), power) for n, power in rule.factors]
    known = [cls.known(n) for n, _p in factors]
    missing = [i for i, k in enumerate(known) if k is None]
    if not missing:
        _require_coherent({f"`{n}`": k[0] for (n, _p), k in zip(rule.factors, known,
                                                                strict=True)}
                          | {"its own factor": rule.unit}, where, inst)
        unit = _compose(rule.unit, [(k[0], p) for k, (_n, p) in zip(known, factors,
                                                                      strict=True)])
        given = _product_text(rule, {n: k[0] for (n, _p), k in zip(rule.factors, known,
                                                                   strict=True)})
        _settle(cls, out, unit, f"`{path}.{rule.out}` ({unit}, through `{path}`)", where,
                inst, given)
        return True
    have_out = cls.known(out)
    if have_out is None or len(missing) != 1 or factors[missing[0]][1] == 0:
        return False
    i = missing[0]
    node, power = factors[i]
    _require_coherent({f"`{rule.out}`": have_out[0], "its own factor": rule.unit}
                      | {f"`{n}`": k[0] for j, ((n, _p), k) in
                         enumerate(zip(rule.factors, known, strict=True)) if j != i},
                      where, inst)
    rest = [(k[0], -p / power) for j, (k, (_n, p)) in enumerate(zip(known, factors,
                                                                    strict=True)) if j != i]
    inv = "1" if rule.unit in ("", "1") else f"1/({rule.unit})"
    unit = _compose(inv, [(have_out[0], 1.0 / power)] + rest)
    given = "back from " + given_text({rule.out: have_out[0]} | {
        n: k[0] for j, ((n, _p), k) in enumerate(zip(rule.factors, known, strict=True))
        if j != i})
    _settle(cls, node, unit, f"`{_name(node)}` ({unit}, back through `{path}`)", where, inst,
            given)
    return True


def given_text(units: dict[str, str]) -> str:
    """```u` in m, `v` in s``."""
    return ", ".join(f"`{n}` in {u}" for n, u in units.items())


def _product_text(rule: UnitProduct, units: dict[str, str]) -> str:
    """``u` (1/s) times s``: how a product rule's result is made."""
    parts = []
    for name, power in rule.factors:
        text = f"`{name}` ({units[name]})"
        if power != 1:
            text += f"^{power:g}"
        parts.append(text)
    if rule.unit not in ("", "1"):
        parts.append(rule.unit)
    return " times ".join(parts)


def _settle(cls: _Classes, node: Node, unit: str, origin: str, where: str, inst,
            given: str) -> None:
    clash = cls.settle(node, unit, origin)
    if clash:
        other = (f"it is declared {clash[0]}" if clash[1].startswith(f"`{_name(node)}` (")
                 else f"{clash[1]} makes it {clash[0]}")
        raise InferredUnitError(f"unit mismatch at {where}: `{_name(node)}` works out as {unit} "
                        f"({given}), but {other}",
                        inst.spec.loc)
