"""Reading YAML with source locations and without YAML 1.1's traps.

* Scalars resolve by the YAML 1.2 core schema: ``1e-3`` is a float (PyYAML's 1.1 rules make
  it a string), only ``true``/``false`` are booleans (``on``, ``no``, ``y`` stay strings),
  ``010`` is ten, dates stay strings, ``1:30`` is a string.
* Duplicate keys in a mapping are an error naming both lines.
* Mappings come back as :class:`LocDict` and sequences as :class:`LocList`, which remember
  the file, line and column of themselves and of every key/item, so later stages can point
  at the offending text.
"""

from __future__ import annotations

import hashlib
import re
import threading
from collections import OrderedDict

import yaml

from rastflow.errors import DiagramError, Location


class LocDict(dict):
    """A dict that remembers where it and each of its keys were written."""

    loc: Location
    key_locs: dict
    value_locs: dict

    def loc_of(self, key) -> Location:
        """Location of ``key``'s value (falls back to the key, then the mapping)."""
        return self.value_locs.get(key) or self.key_locs.get(key) or self.loc


class LocList(list):
    """A list that remembers where it and each item were written."""

    loc: Location
    item_locs: list

    def loc_of(self, index: int) -> Location:
        return self.item_locs[index] if index < len(self.item_locs) else self.loc


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 core scalar resolution, locations and duplicate-key checks."""


#: the same loader on libyaml's parser where PyYAML was built with it (about 10x faster on
#: the RA diagrams' 16 files); any error is reported by re-reading with the pure-Python
#: parser, so messages and locations do not depend on the build
_FastLoader = type("_FastLoader", (yaml.CSafeLoader,), {}) \
    if hasattr(yaml, "CSafeLoader") else None

_Loader.yaml_implicit_resolvers = {}
_RESOLVERS = [
    ("tag:yaml.org,2002:bool", r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
    ("tag:yaml.org,2002:int", r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$",
     "-+0123456789"),
    ("tag:yaml.org,2002:float",
     r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
     r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$",
     "-+.0123456789"),
    ("tag:yaml.org,2002:null", r"^(?:~|null|Null|NULL|)$", ["~", "n", "N", ""]),
]
_LOADERS = (_Loader,) if _FastLoader is None else (_Loader, _FastLoader)
for _cls in _LOADERS:
    _cls.yaml_implicit_resolvers = {}
    for _tag, _pattern, _first in _RESOLVERS:
        _cls.add_implicit_resolver(_tag, re.compile(_pattern), list(_first))


def _construct_int(loader, node):
    text = loader.construct_scalar(node)
    if text.startswith("0x"):
        return int(text, 16)
    if text.startswith("0o"):
        return int(text[2:], 8)
    return int(text, 10)


def _construct_float(loader, node):
    text = loader.construct_scalar(node).lower()
    if text.endswith(".inf"):
        return float("-inf") if text.startswith("-") else float("inf")
    if text == ".nan":
        return float("nan")
    return float(text)


def _loc(loader, node) -> Location:
    mark = node.start_mark
    return Location(loader.filename, mark.line + 1, mark.column + 1)


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    out = LocDict()
    out.loc = _loc(loader, node)
    out.key_locs = {}
    out.value_locs = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise DiagramError("a mapping key must be a plain value",
                               _loc(loader, key_node)) from None
        if key in out:
            first = out.key_locs[key]
            raise DiagramError(f"duplicate key `{key}` (first given at line {first.line})",
                               _loc(loader, key_node), key=str(key))
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_locs[key] = _loc(loader, key_node)
        out.value_locs[key] = _loc(loader, value_node)
    return out


def _construct_sequence(loader, node):
    out = LocList(loader.construct_object(child, deep=True) for child in node.value)
    out.loc = _loc(loader, node)
    out.item_locs = [_loc(loader, child) for child in node.value]
    return out


for _cls in _LOADERS:
    _cls.add_constructor("tag:yaml.org,2002:int", _construct_int)
    _cls.add_constructor("tag:yaml.org,2002:float", _construct_float)
    _cls.add_constructor("tag:yaml.org,2002:map", _construct_mapping)
    _cls.add_constructor("tag:yaml.org,2002:seq", _construct_sequence)


#: parsed texts kept per process, keyed by file name and the text's hash: a sweep, a report
#: or a comparison loads the same dozen files once per run (the RA diagrams: 18 files,
#: a third of a load's time in PyYAML's constructor), and a copy costs a fifth of a parse
_CACHE: OrderedDict[tuple[str, str], object] = OrderedDict()
_CACHE_SIZE = 128
_CACHE_LOCK = threading.Lock()


def _clone(value, memo: dict | None = None):
    """A deep copy of parsed YAML (LocDict, LocList, scalars; locations are immutable).
    A node reached twice (a YAML alias) is copied once and shared, as the parse shared it:
    a file of nested aliases stays as small in the copy as in the parse."""
    memo = {} if memo is None else memo
    if not isinstance(value, (dict, list)):
        return value
    known = memo.get(id(value))
    if known is not None:
        return known
    if isinstance(value, LocDict):
        out = memo[id(value)] = LocDict()
        out.update((k, _clone(v, memo)) for k, v in value.items())
        out.loc, out.key_locs, out.value_locs = value.loc, dict(value.key_locs), \
            dict(value.value_locs)
        return out
    if isinstance(value, LocList):
        out = memo[id(value)] = LocList()
        out.extend(_clone(v, memo) for v in value)
        out.loc, out.item_locs = value.loc, list(value.item_locs)
        return out
    if isinstance(value, dict):
        out = memo[id(value)] = {}
        out.update((k, _clone(v, memo)) for k, v in value.items())
        return out
    out = memo[id(value)] = []
    out.extend(_clone(v, memo) for v in value)
    return out


def load_yaml_text(text: str, filename: str):
    """Parse YAML ``text`` (from ``filename``, used in error locations). Every call returns
    its own objects (a parse seen before in this process is copied, not re-parsed)."""
    key = (filename, hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest())
    with _CACHE_LOCK:
        hit = _CACHE.get(key, _CACHE)
        if hit is not _CACHE:
            _CACHE.move_to_end(key)
    if hit is not _CACHE:
        return _clone(hit)
    data = _parse(text, filename)
    with _CACHE_LOCK:
        _CACHE[key] = data
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return _clone(data)


def _parse(text: str, filename: str):
    if _FastLoader is not None and "\t" not in text:
        # (libyaml accepts tabs where PyYAML's own scanner refuses them: such text goes to
        # the pure-Python parser, so a file loads alike on every build)
        fast = None
        try:
            fast = _FastLoader(text)
            fast.filename = filename
            return fast.get_single_data()
        except Exception:  # noqa: BLE001 - the pure-Python parser reports it
            pass
        finally:
            if fast is not None:
                fast.dispose()
    loader = None
    try:
        loader = _Loader(text)      # its reader refuses control characters here already
        loader.filename = filename
        return loader.get_single_data()
    except DiagramError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        loc = Location(filename, mark.line + 1, mark.column + 1) if mark else Location(filename)
        problem = exc.problem or exc.context or "invalid YAML"
        ctx = exc.context_mark
        if exc.context and ctx is not None and exc.problem_mark is not None and \
                (ctx.line, ctx.column) != (exc.problem_mark.line, exc.problem_mark.column):
            # e.g. an unclosed quote: the problem is found at the end, the cause is where
            # the scalar started
            problem += f" ({exc.context} at line {ctx.line + 1}, column {ctx.column + 1})"
        raise DiagramError(f"invalid YAML: {problem}", loc) from None
    except yaml.reader.ReaderError as exc:
        # a control character: PyYAML gives its position in the text
        head = text[:exc.position]
        line = head.count("\n") + 1
        col = exc.position - (head.rfind("\n") + 1) + 1
        char = exc.character if isinstance(exc.character, str) else chr(exc.character)
        raise DiagramError(f"invalid YAML: control character {ord(char):#06x} is not allowed "
                           f"in YAML text", Location(filename, line, col)) from None
    except yaml.YAMLError as exc:
        raise DiagramError(f"invalid YAML: {exc}", Location(filename)) from None
    except RecursionError:
        raise DiagramError("invalid YAML: nested too deeply (more levels than rastflow "
                           "reads)", Location(filename)) from None
    finally:
        if loader is not None:
            loader.dispose()


#: the largest YAML file read (a diagram, params, scenario or sweep file): far above any
#: hand-written one (the RA parameter set is 20 kB), so a stray binary or /dev/zero is
#: refused at once instead of read until memory runs out
MAX_YAML_BYTES = 1024 * 1024
#: how an MCAP file starts (a run file given where a YAML file goes)
MCAP_MAGIC = b"\x89MCAP0\r\n"


def load_yaml_file(path: str):
    """Read and parse a YAML file; a missing, unreadable, oversized or non-UTF-8 file is a
    one-line :class:`DiagramError` (at the offending line and column where there is one)."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise DiagramError(f"cannot read file: {exc.strerror}", Location(path)) from None
    if data.startswith(MCAP_MAGIC):
        raise DiagramError("this is an MCAP run file, not YAML; `rastflow inspect` shows what "
                           "it holds, `rastflow replay` runs it again", Location(path))
    if len(data) > MAX_YAML_BYTES:
        raise DiagramError(f"the file is larger than {MAX_YAML_BYTES // (1024 * 1024)} MB; "
                           f"rastflow reads YAML files up to that size", Location(path))
    text = decode_text(data, path)
    return load_yaml_text(text, path), text


def decode_text(data: bytes, path: str) -> str:
    """UTF-8 text of a file, or a located error: a UTF-16/32 file (a byte-order mark, or
    NUL bytes) is named as such, a stray byte by its line and column."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or (b"\x00" in data[:4096]):
        raise DiagramError("the file is not UTF-8 text (UTF-16 or binary); save it as UTF-8",
                           Location(path, 1, 1))
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        head = data[:exc.start]
        line = head.count(b"\n") + 1
        col = exc.start - (head.rfind(b"\n") + 1) + 1
        raise DiagramError(f"the file is not UTF-8 text: byte 0x{data[exc.start]:02x} cannot "
                           f"be read; save the file as UTF-8", Location(path, line, col)) \
            from None
