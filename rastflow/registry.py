"""The block registry: stable type names -> block classes.

Blocks register with the :func:`register` decorator when their module is imported. The
registry imports, on first lookup, every module advertised in the ``rastflow.blocks``
entry-point group (rastflow's own ``rastflow.blocks`` and ``rastflow.controllers`` use the
same door as third-party packages). A package that declares ``BLOCK_INDEX`` (module name ->
the type names it registers) has only the module a lookup needs imported; the others come
in when every type is wanted (:func:`block_types`, an unknown name's hint, :func:`preload`).
A YAML ``type: "package.module:Class"`` imports that class directly. The engine never
imports the block library by name.
"""

from __future__ import annotations

import difflib
import importlib
import os
import re
import threading
from importlib.metadata import entry_points

from rastflow.block import Block, check_block_class
from rastflow.errors import RegistryError

_TYPES: dict[str, type[Block]] = {}


class PluginGroup:
    """The modules of one entry-point group, imported once, on first need, thread-safe;
    a module that fails to import raises ``error`` naming the plugin. The block registry
    uses ``rastflow.blocks``; the sweep metrics registry ``rastflow.metrics``.

    With ``index_attr``, a plugin whose module has that attribute (a dict: submodule name ->
    the names it registers) is imported lazily: :meth:`load_for` imports the submodule of
    one name, :meth:`load_all` every submodule."""

    def __init__(self, group: str, what: str, error: type[Exception],
                 index_attr: str | None = None):
        self.group, self.what, self.error = group, what, error
        self.index_attr = index_attr
        self._loaded = False      # set when the reading starts (a re-entrant call returns)
        self._ready = False       # ... and when it is done
        self._all = False
        #: (entry point, package name, {name: submodule}) of the lazily imported plugins
        self._indexed: list[tuple[object, str, dict[str, str]]] = []
        self._lock = threading.RLock()

    def load(self) -> None:
        with self._lock:
            if self._loaded:
                return
            self._loaded = True
            for ep in entry_points(group=self.group):
                module = self._import(ep, ep.load)
                index = getattr(module, self.index_attr, None) if self.index_attr else None
                if isinstance(index, dict):
                    self._indexed.append((ep, module.__name__, {
                        name: sub for sub, names in index.items()
                        for name in ((names,) if isinstance(names, str) else names)}))
            self._ready = True

    def _import(self, ep, how):
        try:
            return how()
        except Exception as exc:
            raise self.error(f"{self.what} plugin `{ep.name}` ({ep.value}) failed to "
                             f"import: {exc}") from exc

    def load_for(self, name: str) -> None:
        """The plugins, and the indexed submodule(s) that register ``name``."""
        with self._lock:
            self.load()
            for ep, package, where in self._indexed:
                if name in where:
                    self._import(ep, lambda p=package, m=where[name]:
                                 importlib.import_module(f"{p}.{m}"))

    def load_all(self) -> None:
        """The plugins and every submodule of the indexed ones."""
        with self._lock:
            self.load()
            if self._all:
                return
            for ep, package, where in list(self._indexed):
                for sub in sorted(set(where.values())):
                    self._import(ep, lambda p=package, m=sub:
                                 importlib.import_module(f"{p}.{m}"))
            # not from inside a plugin's own import (the list is still being read)
            self._all = self._ready

    def reset(self) -> None:
        """Forget what was loaded (a failed import is retried, and reported, next time)."""
        with self._lock:
            self._loaded = self._ready = self._all = False
            self._indexed = []


_PLUGINS = PluginGroup("rastflow.blocks", "block", RegistryError, index_attr="BLOCK_INDEX")


def register(cls: type[Block]) -> type[Block]:
    """Class decorator: register ``cls`` under ``cls.type_name``."""
    check_block_class(cls)
    existing = _TYPES.get(cls.type_name)
    if existing is not None and existing is not cls and (
            existing.__module__, existing.__qualname__) != (cls.__module__, cls.__qualname__):
        raise RegistryError(f"block type `{cls.type_name}` is registered twice: by "
                            f"{existing.__module__}.{existing.__qualname__} and "
                            f"{cls.__module__}.{cls.__qualname__}")
    _TYPES[cls.type_name] = cls
    return cls


def preload() -> bool:
    """Import the whole block library now (the pools' forkserver does, so a forked worker
    does not on its first lookup: 0.1 s each). A plugin that fails to import leaves the
    registry to load again: the first lookup that needs the failing module (a type it
    registers, or every type) raises the error naming it. True if every plugin imported."""
    try:
        _PLUGINS.load_all()
    except Exception:  # noqa: BLE001 - reported by the lookup that needs it
        _PLUGINS.reset()
        return False
    return True


#: ``package.module:Class``: dotted identifiers, then one identifier (full match: a trailing
#: newline or a relative `.module` is refused before anything is imported)
_MODULE_CLASS = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")


#: ``type: "myblocks.py:Product"``: a block class from a Python file (named relative to the
#: file where the type is written; for ``rastflow blocks``, to the current folder)
FILE_TYPE = re.compile(r"([^:\s][^:]*\.py):([A-Za-z_]\w*)")


def lookup_in_folder(type_name: str, folder: str | None = None) -> type[Block]:
    """:func:`lookup`, where a ``file.py:Class`` type reads the file relative to ``folder``
    (default: the current folder)."""
    match = FILE_TYPE.fullmatch(type_name)
    if match is None:
        return lookup(type_name)
    full = os.path.abspath(os.path.join(folder or os.getcwd(), match.group(1)))
    if not os.path.isfile(full):
        raise RegistryError(f"block file `{match.group(1)}` not found (looked for {full})")
    with open(full, "rb") as fh:
        data = fh.read()
    return lookup_file(full, data, match.group(2))


def lookup_file(path: str, data: bytes, attr: str) -> type[Block]:
    """The block class ``attr`` of the Python file at absolute ``path`` (its bytes
    ``data``): ``type: "myblocks.py:Product"``, see :mod:`rastflow._user`."""
    from rastflow._user import import_file

    try:
        module = import_file(path, data)
    except Exception as exc:  # noqa: BLE001 - the user's file: any error is its own
        where = ""
        tb = exc.__traceback__
        while tb is not None:
            if tb.tb_frame.f_code.co_filename.startswith(path + " @"):
                where = f" (line {tb.tb_lineno})"
            tb = tb.tb_next
        text = str(exc)
        if isinstance(exc, SyntaxError) and exc.lineno is not None:
            # str() names rastflow's internal copy of the file ("f.py @digest")
            text, where = exc.msg, f" (line {exc.lineno})"
        raise RegistryError(f"block file `{os.path.basename(path)}` does not import: "
                            f"{type(exc).__name__}: {text}{where}") from None
    cls = getattr(module, attr, None)
    if not (isinstance(cls, type) and issubclass(cls, Block)):
        classes = [n for n, v in vars(module).items()
                   if isinstance(v, type) and issubclass(v, Block) and v is not Block]
        near = difflib.get_close_matches(attr, classes, n=1)
        hint = (f"; did you mean `{near[0]}`?" if near else
                f"; its block classes: {', '.join(f'`{c}`' for c in classes)}" if classes else
                "; it defines no rastflow Block class")
        what = "has no class" if cls is None else "has a name that is not a rastflow Block class:"
        raise RegistryError(f"`{os.path.basename(path)}` {what} `{attr}`{hint}")
    check_block_class(cls)
    return cls


def lookup(type_name: str) -> type[Block]:
    """The block class for a YAML ``type``: a registered name or ``module:Class``."""
    if ":" in type_name:
        if not _MODULE_CLASS.fullmatch(type_name):
            raise RegistryError(f"block type `{type_name}` is neither a registered name nor "
                                f"`package.module:Class` (dotted Python names, no leading "
                                f"dot)")
        module_name, _, attr = type_name.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise RegistryError(f"cannot import module `{module_name}` for block type "
                                f"`{type_name}`: {exc}") from None
        cls = getattr(module, attr, None)
        if not (isinstance(cls, type) and issubclass(cls, Block)):
            raise RegistryError(f"`{type_name}` is not a rastflow Block class")
        check_block_class(cls)
        return cls
    # only the module that registers the name (rastflow's library is indexed), else all:
    # a module that registers a name its index does not list is still found
    _PLUGINS.load_for(type_name)
    if type_name not in _TYPES:
        _PLUGINS.load_all()
    try:
        return _TYPES[type_name]
    except KeyError:
        near = difflib.get_close_matches(type_name, _TYPES, n=1)
        described = [t for t in types_described_by(type_name) if t not in near]
        by_doc = ", ".join(f"`{t}`" for t in described)
        if near and described:
            hint = (f"; did you mean `{near[0]}` (by name) or {by_doc} (by description)? "
                    f"`rastflow blocks` lists the types")
        elif near:
            hint = f"; did you mean `{near[0]}`?"
        elif described:
            hint = (f"; did you mean {by_doc} (by description)? `rastflow blocks` lists "
                    f"the types")
        elif type_name.endswith(".py"):
            hint = (f"; a class from a block file is written `{type_name}:ClassName`")
        else:
            hint = "; `rastflow blocks` lists the types"
        raise RegistryError(f"unknown block type `{type_name}`{hint}") from None


def _plain(text: str) -> str:
    return "".join(ch for ch in text.lower() if ch.isalnum() or ch == " ")


def types_described_by(words: str, limit: int = 3) -> list[str]:
    """Registered types whose docstring holds every word of ``words`` (``low_pass`` and
    ``lowpass`` both find "low-pass"), for the hint of an unknown type."""
    wanted = [w for w in _plain(words.replace("_", " ")).split() if len(w) > 2]
    if not wanted:
        return []
    hits = []
    for name, cls in sorted(_TYPES.items()):
        doc = _plain((cls.__doc__ or "").replace("-", ""))
        squeezed = doc.replace(" ", "")
        if all(w in doc or w in squeezed for w in wanted):
            hits.append(name)
    return hits[:limit]


def block_types() -> dict[str, type[Block]]:
    """Every registered block type (loads the plugins)."""
    _PLUGINS.load_all()
    return dict(sorted(_TYPES.items()))
