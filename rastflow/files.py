"""Writing result files safely: an output folder of regular files, each replaced atomically.

rastflow writes only regular files it names inside the folder the user gave, never through a
symbolic link or over anything else (:func:`check_writable`), and replaces each in one
rename from a temporary file beside it, so an interrupted write leaves the old file or the
new one, never half of one (:func:`atomic_write`). Used by the folder-writing commands
(``sweep``, ``linearize``).
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterable

from rastflow.errors import RastflowError


class OutputError(RastflowError):
    """An output folder or file that rastflow will not write, or a write that failed."""


class OutputRefused(OutputError):
    """An output the user named that cannot be written, found before any work (no such
    folder, a link, a folder or device in its place): a usage error, exit code 2."""

    exit_code = 2


def check_writable(out: str, names: Iterable[str], error: type[RastflowError] = OutputRefused,
                   folders: Iterable[str] = ()) -> None:
    """Make ``out`` (a folder) and check that every file rastflow will write there is a
    regular file or absent, never a link (entries in ``folders`` may be folders)."""
    out = os.path.normpath(out)
    if os.path.islink(out):
        raise error(f"{out}: the output folder is a symbolic link; name a real folder")
    if os.path.exists(out) and not os.path.isdir(out):
        raise error(f"{out}: exists and is not a folder")
    os.makedirs(out, exist_ok=True)
    folders = set(folders)
    for name in [*names, *folders]:
        path = os.path.join(out, name)
        if os.path.islink(path):
            raise error(f"{path}: is a symbolic link; rastflow writes only regular files "
                        f"in the output folder")
        if name not in folders and os.path.exists(path) and not os.path.isfile(path):
            raise error(f"{path}: exists and is not a regular file")


def check_folder(path: str, error: type[RastflowError] = OutputRefused) -> None:
    """The folder of ``path`` exists and is writable, else a one-line error naming it."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise error(f"{path}: the folder {folder} does not exist; create it or name a "
                    f"file in an existing folder")
    if not os.access(folder, os.W_OK):
        raise error(f"{path}: cannot write in {folder} (permission denied)")


def temp_beside(path: str, suffix: str = ".tmp") -> tuple[int, str]:
    """A new file beside ``path`` under a name no one else has, open for writing: (its
    descriptor, its path). Created as ``open()`` would create it, mode 0o666 less the
    umask (``tempfile.mkstemp`` gives 0o600: a plot or export renamed into place would be
    readable by its owner only)."""
    folder, name = os.path.split(path)
    while True:
        tmp = os.path.join(folder or ".", f".{name}.{os.getpid()}.{secrets.token_hex(4)}"
                                          f"{suffix}")
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue


def atomic_write(path: str, write: Callable[[str], None],
                 error: type[RastflowError] = OutputRefused) -> None:
    """``write(tmp)`` into a temporary file beside ``path``, then rename it over ``path``
    (which must be a regular file or absent, in a folder that exists: see
    :func:`check_folder`)."""
    if os.path.islink(path) or (os.path.exists(path) and not os.path.isfile(path)):
        raise error(f"{path}: exists and is not a regular file; not overwritten")
    check_folder(path, error)
    fd, tmp = temp_beside(path)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.unlink(tmp)


def inside(path: str, folder: str) -> bool:
    """Whether ``path`` (links resolved) is ``folder`` (already resolved) or below it."""
    full = os.path.realpath(path)
    try:
        return os.path.commonpath([folder, full]) == folder
    except ValueError:   # pragma: no cover - another drive on Windows
        return False


def lay_out_tight(fig) -> None:
    """``fig.tight_layout()`` for a matplotlib figure about to be saved, then no layout
    engine left on it.

    ``tight_layout`` leaves a placeholder engine behind, and ``savefig`` then makes one more
    pass over every artist (text laid out, nothing drawn) for that engine, which does
    nothing: a sixth of a sweep's heatmap time on the 2-core development VM. The pixels are
    the same (``tests/test_figures.py``)."""
    fig.tight_layout()
    fig.set_layout_engine(None)
