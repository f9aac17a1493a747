"""Block classes from Python files beside a diagram (``type: "myblocks.py:Product"``).

A file is imported as ``rastflow._user.f<hex of its absolute path>_<sha of its bytes>``:
the name says where the file is and which contents it had, so a worker process that
unpickles a model imports the same file under the same name (this package installs the
finder that decodes it), and an edited file is a new module, never a stale one. A file whose
bytes no longer match its name is an ImportError.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.util
import linecache
import sys

PREFIX = __name__ + "."


def module_name(path: str, data: bytes) -> str:
    """The module name of the file at absolute ``path`` holding ``data``."""
    return (f"{PREFIX}f{path.encode('utf-8', 'surrogateescape').hex()}_"
            f"{hashlib.sha256(data).hexdigest()[:16]}")


def _decode(name: str) -> tuple[str, str]:
    head, _, digest = name[len(PREFIX) + 1:].rpartition("_")
    return bytes.fromhex(head).decode("utf-8", "surrogateescape"), digest


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith(PREFIX + "f"):
            return None
        try:
            file, digest = _decode(fullname)
        except ValueError:
            return None
        return importlib.util.spec_from_file_location(fullname, file,
                                                      loader=_FileLoader(fullname, file,
                                                                         digest))


class _FileLoader(importlib.abc.Loader):
    def __init__(self, name: str, path: str, digest: str):
        self.name, self.path, self.digest = name, path, digest

    def create_module(self, spec):
        return None

    def exec_module(self, module) -> None:
        with open(self.path, "rb") as fh:
            data = fh.read()
        if hashlib.sha256(data).hexdigest()[:16] != self.digest:
            raise ImportError(f"{self.path} changed since the model was loaded")
        module.__file__ = self.path
        # compiled under a name of its own whose lines linecache holds: the generated code
        # reads a kernel's source (inspect.getsource) as it was imported, not as the file
        # on disk is now
        source_name = f"{self.path} @{self.digest}"
        text = data.decode("utf-8", "surrogateescape")
        linecache.cache[source_name] = (len(text), None, text.splitlines(True), source_name)
        code = compile(data, source_name, "exec")
        exec(code, module.__dict__)  # noqa: S102 - the user's own block file, named in their diagram


def import_file(path: str, data: bytes):
    """Import the block file at absolute ``path`` (its bytes ``data``, read once by the
    caller and attached to the run file)."""
    name = module_name(path, data)
    if name in sys.modules:
        return sys.modules[name]
    return importlib.import_module(name)


if not any(isinstance(f, _Finder) for f in sys.meta_path):
    sys.meta_path.append(_Finder())
