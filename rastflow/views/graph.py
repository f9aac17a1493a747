"""Drawing a compiled diagram: Graphviz DOT text from ``CompiledModel.graph``.

One node per block (label: block id, type, and the sample period of a discrete block), one
edge per wire labelled ``port -> port``, subsystems (block paths with ``/``) as nested DOT
clusters. Feedback wires -- wires that close a cycle of the block-level graph -- are drawn
dashed and red with ``constraint=false``, so Graphviz ranks the forward signal flow left to
right and the loops bend back.

Which wire of a loop counts as "feedback": the one that runs against the execution order
(a wire into a block that executes no later than its source, within one strongly connected
component of the block graph). The execution order is a topological order of the
direct-feedthrough graph at output-call granularity, so these wires end at an input that
the block's first output call does not read (an integrator's, a state read-out's; with
feedthrough declared per output, an input only a later ``output_<port>`` kernel reads), and
removing them leaves an acyclic block graph.

The DOT text is written here (no pydot/pygraphviz); SVG, PNG and PDF need Graphviz's ``dot``
on ``PATH`` (Debian/Ubuntu package ``graphviz``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rastflow.errors import RastflowError

if TYPE_CHECKING:
    from rastflow.model.compiled import CompiledModel

#: output suffix -> Graphviz ``-T`` format (None: DOT text, no Graphviz needed).
FORMATS: dict[str, str | None] = {".dot": None, ".gv": None, ".svg": "svg", ".png": "png",
                                  ".pdf": "pdf"}

FEEDBACK_COLOUR = "#c0392b"
DISCRETE_FILL = "#fff4d6"
DOT_TIMEOUT_S = 120


class GraphvizError(RastflowError):
    """Graphviz is missing or failed to render a diagram."""


@dataclass(frozen=True)
class Wire:
    """One connection ``src_block.src_port -> dst_block.dst_port``."""

    src: str
    src_port: str
    dst: str
    dst_port: str
    feedback: bool

    def as_dict(self) -> dict[str, Any]:
        return {"from": f"{self.src}.{self.src_port}", "to": f"{self.dst}.{self.dst_port}",
                "feedback": self.feedback}


def wires(model: CompiledModel) -> list[Wire]:
    """Every wire of ``model``, in execution order of the source block, feedback flagged."""
    import networkx as nx

    order = {blk.path: i for i, blk in enumerate(model.blocks)}
    raw = [(u[1], u[2], v[1], v[2]) for u, v, data in model.graph.edges(data=True)
           if data.get("kind") == "wire"]
    blocks = nx.DiGraph()
    blocks.add_nodes_from(order)
    blocks.add_edges_from((s, d) for s, _, d, _ in raw)
    component = {}
    for i, scc in enumerate(nx.strongly_connected_components(blocks)):
        for path in scc:
            component[path] = i
    out = []
    for s, sp, d, dp in raw:
        in_cycle = component[s] == component[d]  # s == d: a self-loop, also a cycle
        out.append(Wire(s, sp, d, dp, feedback=in_cycle and order[d] <= order[s]))
    out.sort(key=lambda w: (order[w.src], w.src_port, order[w.dst], w.dst_port))
    return out


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _period(period_ns: int) -> str:
    for scale, unit in ((1_000_000_000, "s"), (1_000_000, "ms"), (1_000, "us")):
        if period_ns >= scale:
            return f"{period_ns / scale:g} {unit}"
    return f"{period_ns} ns"


def diagram_dot(model: CompiledModel) -> str:
    """The DOT text of ``model``'s block diagram (see the module docstring)."""
    tree: dict[str, Any] = {"blocks": [], "subs": {}}
    for blk in model.blocks:
        node = tree
        parts = blk.path.split("/")
        for depth in range(1, len(parts)):
            node = node["subs"].setdefault("/".join(parts[:depth]), {"blocks": [], "subs": {}})
        node["blocks"].append(blk)

    lines = [f"// block diagram of `{model.name}` ({model.path}), written by rastflow graph",
             f"digraph {_quote(model.name)} {{",
             "  graph [rankdir=LR, compound=true, newrank=true, fontname=\"Helvetica\", "
             f"fontsize=12, labelloc=t, label={_quote(model.name)}];",
             "  node [shape=box, style=rounded, fontname=\"Helvetica\", fontsize=10];",
             "  edge [fontname=\"Helvetica\", fontsize=8, arrowsize=0.7];"]

    def emit(node: dict[str, Any], indent: str) -> None:
        for blk in node["blocks"]:
            label = f"{blk.path.rsplit('/', 1)[-1]}\n{blk.type_name}"
            attrs = [f"label={_quote(label)}"]
            if blk.discrete:
                label += f"\nevery {_period(blk.period_ns)}"
                attrs = [f"label={_quote(label)}", 'style="rounded,filled"',
                         f"fillcolor={_quote(DISCRETE_FILL)}"]
            lines.append(f"{indent}{_quote(blk.path)} [{', '.join(attrs)}];")
        for sub_path, sub in node["subs"].items():
            cid = "cluster_" + "".join(c if c.isalnum() else "_" for c in sub_path)
            lines.append(f"{indent}subgraph {_quote(cid)} {{")
            lines.append(f"{indent}  label={_quote(sub_path.rsplit('/', 1)[-1])}; "
                         f"style=\"rounded,dashed\"; color=\"#7f8c8d\"; fontsize=11;")
            emit(sub, indent + "  ")
            lines.append(f"{indent}}}")

    emit(tree, "  ")
    for w in wires(model):
        attrs = [f"label={_quote(f'{w.src_port} -> {w.dst_port}')}"]
        if w.feedback:
            attrs += ["style=dashed", f"color={_quote(FEEDBACK_COLOUR)}",
                      f"fontcolor={_quote(FEEDBACK_COLOUR)}", "constraint=false"]
        lines.append(f"  {_quote(w.src)} -> {_quote(w.dst)} [{', '.join(attrs)}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def find_dot() -> str | None:
    """The Graphviz ``dot`` executable on ``PATH``, or None."""
    return shutil.which("dot")


def output_format(out: str | os.PathLike[str]) -> str | None:
    """The Graphviz format for file ``out`` (None for DOT text); ValueError if unknown."""
    suffix = os.path.splitext(os.fspath(out))[1].lower()
    if suffix not in FORMATS:
        raise ValueError(f"cannot tell the format of `{os.fspath(out)}`; end it in "
                         f"{', '.join(FORMATS)}")
    return FORMATS[suffix]


def render_dot(text: str, out: str | os.PathLike[str], fmt: str,
               shown: str | None = None) -> None:
    """Run Graphviz ``dot -T<fmt>`` on ``text`` into ``out``; :class:`GraphvizError` if
    ``dot`` is missing or fails (naming ``shown``, the file the user asked for, if given)."""
    target = os.fspath(out)
    out = shown or target
    dot = find_dot()
    if dot is None:
        stem = os.path.splitext(out)[0]
        raise GraphvizError(
            f"Graphviz `dot` is not on PATH, so {out} cannot be drawn: install Graphviz "
            f"(Debian/Ubuntu: `sudo apt-get install graphviz`; others: "
            f"https://graphviz.org/download/) or write DOT text with `-o {stem}.dot`, "
            f"which needs nothing")
    try:
        proc = subprocess.run([dot, f"-T{fmt}", "-o", target], input=text.encode(),
                              capture_output=True, timeout=DOT_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        raise GraphvizError(f"Graphviz `dot` took over {DOT_TIMEOUT_S} s on {out}") from None
    if proc.returncode != 0:
        detail = proc.stderr.decode(errors="replace").strip().splitlines()
        raise GraphvizError(f"Graphviz `dot -T{fmt}` failed on {out}: "
                            f"{detail[0] if detail else f'exit code {proc.returncode}'}")


def write_graph(model: CompiledModel, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``model``'s diagram to ``out`` (``.dot``/``.gv`` text; ``.svg``, ``.png``,
    ``.pdf`` through Graphviz). Returns a summary: output, format, blocks, wires, feedback
    wires and subsystems."""
    from rastflow.files import atomic_write

    out = os.fspath(out)
    fmt = output_format(out)
    text = diagram_dot(model)

    def write(tmp: str) -> None:
        if fmt is None:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text)
        else:
            render_dot(text, tmp, fmt, shown=out)

    if fmt is not None and find_dot() is None:
        render_dot(text, out, fmt)          # the missing-Graphviz error, nothing written
    # a missing folder is one line naming it; a failed render leaves the old file
    atomic_write(out, write)
    return describe_graph(model) | {"output": out, "format": fmt or "dot"}


def describe_graph(model: CompiledModel) -> dict[str, Any]:
    """Blocks, wires (feedback flagged) and subsystems of ``model``, JSON-able."""
    all_wires = wires(model)
    subs = sorted({"/".join(b.path.split("/")[:k]) for b in model.blocks
                   for k in range(1, b.path.count("/") + 1)})
    return {"diagram": model.path, "name": model.name, "blocks": len(model.blocks),
            "wires": len(all_wires), "subsystems": subs,
            "feedback": [w.as_dict() for w in all_wires if w.feedback]}
