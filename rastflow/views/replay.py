"""Re-running a recorded run from what its MCAP file embeds: :func:`replay`.

A run file carries every input file as an attachment ``input/<path>`` (paths relative to the
main diagram's folder; files outside it by absolute path), the ``--set`` overrides, the
scenario path and the ``sim.*`` settings (solver, dt, seed, t_end, backend, tolerances). The
replay

1. extracts the inputs into a temporary folder, keeping their relative layout, so the main
   diagram's subsystems, params files and CSV tables resolve exactly as they did;
2. loads the main diagram with the recorded overrides and scenario and runs it with the
   recorded settings into a new MCAP file (by default a temporary one);
3. compares the two runs: the same log ticks, and every field of every signal equal bit for
   bit (the float64 bit patterns, so ``-0.0 != 0.0`` and NaN payloads count). Where they
   differ it reports the largest absolute and relative difference per signal. It also
   re-hashes the embedded inputs and overrides: a ``diagram_hash`` other than the recorded
   one means they were changed after the run.

Bit-for-bit equality is promised for the same rastflow version, backend and platform; the
report lists the environment entries (versions, platform) that differ from the recording.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rastflow.errors import DiagramError, RastflowError

if TYPE_CHECKING:
    from rastflow.recording.result import Result

INPUT_PREFIX = "input/"
#: metadata entries that must agree for bit-for-bit equality to be expected.
ENVIRONMENT_KEYS = ("rastflow_version", "numpy_version", "python_version", "platform")


class ReplayError(RastflowError):
    """A run file cannot be replayed (no embedded inputs, or they no longer load)."""


@dataclass(frozen=True)
class SignalDiff:
    """How one signal of the replay compares with the recording.

    ``max_abs`` and ``max_rel`` are over the common ticks whose values are finite in both
    runs; ``max_rel`` divides by ``max(|a|, |b|)`` where that is non-zero. ``nan_mismatch``
    counts ticks where exactly one run is NaN/inf.
    """

    name: str
    unit: str
    identical: bool
    max_abs: float | None = None
    max_rel: float | None = None
    nan_mismatch: int = 0

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class ReplayReport:
    """The outcome of :func:`replay`; ``identical`` is the verdict."""

    source: str
    output: str
    identical: bool
    ticks: tuple[int, int]
    ticks_equal: bool
    signals: tuple[SignalDiff, ...]
    missing: tuple[str, ...] = ()
    extra: tuple[str, ...] = ()
    status: dict[str, Any] = field(default_factory=dict)
    hash_recorded: str = ""
    hash_inputs: str = ""
    environment: dict[str, tuple[str, str]] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def differing(self) -> list[SignalDiff]:
        return [s for s in self.signals if not s.identical]

    @property
    def hash_matches(self) -> bool:
        return bool(self.hash_recorded) and self.hash_recorded == self.hash_inputs

    def as_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["signals"] = [s.as_dict() for s in self.signals]
        out["differing"] = [s.name for s in self.differing]
        out["hash_matches"] = self.hash_matches
        out["environment"] = {k: {"recorded": a, "replay": b}
                              for k, (a, b) in self.environment.items()}
        return out


# -- extracting the inputs ---------------------------------------------------------------


@dataclass(frozen=True)
class _Inputs:
    diagram: str                 # extracted main diagram
    scenario: str | None         # extracted scenario file
    root: str                    # the temporary folder standing for the diagram's folder
    keys: dict[str, str]         # extracted path -> attachment key (for error messages)
    base: str = ""               # the folder holding every extracted input
    guessed_root: bool = False   # outside inputs placed relative to the current folder


def _safe_join(base: str, rel: str, source: str) -> str:
    full = os.path.normpath(os.path.join(base, rel))
    if os.path.commonpath([base, full]) != base:
        raise ReplayError(f"{source}: attachment `{INPUT_PREFIX}{rel}` points outside its "
                          f"folder; refusing to extract it")
    return full


def _extract(source: str, attachments: dict[str, bytes], meta: dict[str, str],
             folder: str) -> _Inputs:
    inputs = {k[len(INPUT_PREFIX):]: v for k, v in attachments.items()
              if k.startswith(INPUT_PREFIX)}
    diagram = meta.get("diagram", "")
    if not inputs or not diagram:
        raise ReplayError(f"{source}: the file embeds no input files (`{INPUT_PREFIX}...` "
                          f"attachments) or names no diagram; it was not written by "
                          f"`rastflow run`, or by a rastflow too old to replay")
    main_key = os.path.basename(diagram)
    if main_key not in inputs:
        raise ReplayError(f"{source}: the main diagram `{main_key}` is not among the embedded "
                          f"inputs ({', '.join(sorted(inputs))})")
    outside = sorted(k for k in inputs if os.path.isabs(k))
    base = os.path.join(folder, "fs")
    if outside:
        # Files outside the diagram's folder were recorded by absolute path: rebuild the
        # layout from their common ancestor so the diagram's `../x.yaml` still resolves.
        # The run recorded the diagram's folder; a file from before it did names the
        # diagram as given, relative to the folder `rastflow run` ran in: that is then
        # assumed to be the current one (if not, the references fail to resolve and the
        # load error names the attachment).
        root_abs = meta.get("diagram_folder") or os.path.dirname(os.path.abspath(diagram))
        common = os.path.commonpath([root_abs, *outside])
        root = _safe_join(base, os.path.relpath(root_abs, common), source)
    else:
        common, root = "", base
    os.makedirs(root, exist_ok=True)
    keys: dict[str, str] = {}
    for key, data in inputs.items():
        target = (_safe_join(base, os.path.relpath(key, common), source) if os.path.isabs(key)
                  else _safe_join(root, key, source))
        os.makedirs(os.path.dirname(target), exist_ok=True)
        with open(target, "wb") as fh:
            fh.write(data)
        keys[target] = INPUT_PREFIX + key
    scenario = _scenario_key(meta.get("scenario", ""), diagram, inputs)
    if meta.get("scenario") and scenario is None:
        raise ReplayError(f"{source}: the scenario `{meta['scenario']}` is not among the "
                          f"embedded inputs")
    scenario_path = None
    if scenario is not None:
        scenario_path = (_safe_join(base, os.path.relpath(scenario, common), source)
                         if os.path.isabs(scenario) else os.path.join(root, scenario))
    return _Inputs(os.path.join(root, main_key), scenario_path, root, keys, base=base,
                   guessed_root=bool(outside) and not os.path.isabs(diagram)
                   and not meta.get("diagram_folder"))


def inputs_hash(attachments: dict[str, bytes], overrides: list[str]) -> str:
    """The ``diagram_hash`` the embedded inputs and overrides give (what the run recorded,
    unless they were changed afterwards)."""
    from types import SimpleNamespace

    from rastflow.diagram import diagram_hash

    files = {k[len(INPUT_PREFIX):]: v for k, v in attachments.items()
             if k.startswith(INPUT_PREFIX)}
    # diagram_hash reads only `files` and `overrides` of the spec
    return diagram_hash(SimpleNamespace(files=files, overrides=tuple(overrides)))


def _scenario_key(scenario: str, diagram: str, inputs: dict[str, bytes]) -> str | None:
    """The attachment key of the scenario file, which was recorded as given on the command
    line (relative to the then current folder, like the diagram path)."""
    if not scenario:
        return None
    candidates = []
    if os.path.isabs(scenario) == os.path.isabs(diagram):
        rel = os.path.normpath(os.path.relpath(scenario, os.path.dirname(diagram) or "."))
        candidates.append(rel)
    candidates.append(os.path.normpath(scenario))
    for key in candidates:
        if key in inputs:
            return key
    same_name = [k for k in inputs if os.path.basename(k) == os.path.basename(scenario)]
    return same_name[0] if len(same_name) == 1 else None


def _overrides(source: str, meta: dict[str, str], attachments: dict[str, bytes]
               ) -> tuple[list[str], list[str]]:
    notes = []
    recorded = meta.get("overrides")
    try:
        overrides = json.loads(recorded) if recorded else None
    except ValueError:
        raise ReplayError(f"{source}: the `overrides` metadata is not a JSON list") from None
    attached = attachments.get("overrides.json")
    if attached is not None:
        try:
            listed = json.loads(attached)
        except ValueError:
            listed = None
        if overrides is None:
            overrides = listed
        elif listed is not None and list(listed) != list(overrides):
            notes.append("the `overrides` metadata and the overrides.json attachment "
                         "disagree; the metadata was used")
    if overrides is None:
        overrides = []
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise ReplayError(f"{source}: the recorded overrides are not a list of strings")
    return overrides, notes


def _relocated(exc: DiagramError, inputs: _Inputs, source: str) -> str:
    text = exc.message
    if exc.loc is not None:
        where = str(exc.loc)
        for path, key in inputs.keys.items():
            where = where.replace(path, f"{source}[{key}]")
        text = f"{where}: {text}"
    for path, key in inputs.keys.items():
        text = text.replace(path, key)
    return text


# -- comparing ---------------------------------------------------------------------------


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype="<f8").view(np.uint64)


def compare_signal(name: str, unit: str, a: np.ndarray, b: np.ndarray) -> SignalDiff:
    """Compare two sample vectors of one signal at the same ticks."""
    if a.shape == b.shape and np.array_equal(_bits(a), _bits(b)):
        return SignalDiff(name, unit, True, 0.0, 0.0)
    n = min(a.size, b.size)
    a, b = a[:n], b[:n]
    fa, fb = np.isfinite(a), np.isfinite(b)
    both = fa & fb
    nan_mismatch = int(np.count_nonzero(fa != fb))
    if not np.any(both):
        return SignalDiff(name, unit, False, None, None, nan_mismatch)
    diff = np.abs(a[both] - b[both])
    scale = np.maximum(np.abs(a[both]), np.abs(b[both]))
    rel = np.divide(diff, scale, out=np.zeros_like(diff), where=scale > 0)
    return SignalDiff(name, unit, False, float(diff.max()), float(rel.max()), nan_mismatch)


def compare_results(recorded: Result, replayed: Result, prefix: bool = False
                    ) -> tuple[bool, tuple[SignalDiff, ...], tuple[str, ...], tuple[str, ...]]:
    """(ticks equal, per-signal diffs, signals missing from the replay, extra signals).

    With ``prefix``, the recording only needs to match the start of the replay (a recording
    that was interrupted). Values are compared at the ticks both runs logged.
    """
    ta, tb = recorded.t_ns, replayed.t_ns
    if prefix and tb.size >= ta.size:
        tb_cmp = tb[:ta.size]
        ticks_equal = bool(np.array_equal(ta, tb_cmp))
    else:
        ticks_equal = bool(np.array_equal(ta, tb))
    names_a, names_b = list(recorded.names), set(replayed.names)
    diffs = []
    for name in names_a:
        if name not in names_b:
            continue
        # each signal at its own ticks (a two-rate log writes slow blocks at every k-th)
        sa, sb = recorded.t_ns_of(name), replayed.t_ns_of(name)
        own_equal = np.array_equal(sa, sb[:sa.size] if prefix else sb)
        if own_equal:
            ia = np.arange(sa.size)
            ib = ia
        else:
            _, ia, ib = np.intersect1d(sa, sb, assume_unique=True, return_indices=True)
        diff = compare_signal(name, recorded.unit(name), recorded[name][ia], replayed[name][ib])
        if not (ticks_equal and own_equal) and diff.identical:
            diff = dataclasses.replace(diff, identical=False)  # same values, other ticks
        diffs.append(diff)
    missing = tuple(n for n in names_a if n not in names_b)
    extra = tuple(n for n in replayed.names if n not in set(names_a))
    return ticks_equal, tuple(diffs), missing, extra


# -- the replay ----------------------------------------------------------------------------


@contextlib.contextmanager
def _folder() -> Iterator[str]:
    with tempfile.TemporaryDirectory(prefix="rastflow-replay-") as folder:
        yield os.path.realpath(folder)


def recorded_t_end(path: str | os.PathLike[str]) -> float | None:
    """The simulated duration a run file was recorded with (``sim.t_end``), or None."""
    from rastflow.recording import RUN_METADATA_NAME, read_metadata
    from rastflow.views.inspect import decode_setting

    value = decode_setting(read_metadata(path).get(RUN_METADATA_NAME, {}).get("sim.t_end", ""))
    return float(value) if isinstance(value, int | float) else None


class _PrefixReached(KeyboardInterrupt):
    """Ends the replay of an interrupted recording where the recording stopped (the replay's
    file says ``interrupted by ...`` this)."""

    signal_name = "the replay at the end of the recorded run"


def replay(path: str | os.PathLike[str], out: str | os.PathLike[str] | None = None,
           progress: Callable[[float], None] | None = None, trust: bool = False
           ) -> ReplayReport:
    """Re-run the run file ``path`` from its embedded inputs and compare (module docstring).

    ``out`` is the new MCAP file (default: ``<stem>.replay.mcap`` in a new temporary folder,
    kept for inspection). ``progress`` receives the fraction of simulated time done.

    A run file is data: without ``trust`` the replay reads only the files it carries and
    uses only the installed block registry. An embedded diagram whose block ``type`` names a
    module (``package.module:Class``), or that reads a file outside the embedded set (an
    absolute or ``../`` path), is refused with a located error; ``trust=True`` (``rastflow
    replay --trust``) allows both, for a run file one wrote oneself. A recording that was
    interrupted is replayed only up to where it stopped.

    Raises :class:`ReplayError` when ``path`` cannot be replayed; a run that fails in the
    replay is not an error (its status is compared with the recording's).
    """
    from rastflow.api import load
    from rastflow.engine.runner import RunOptions
    from rastflow.engine.runner import run as run_engine
    from rastflow.recording import McapRecorder, read_attachments, read_mcap
    from rastflow.solvers.settings import check_settings
    from rastflow.views.inspect import sim_settings

    source = os.fspath(path)
    try:
        recorded = read_mcap(source)
    except ValueError as exc:
        raise ReplayError(f"{source}: not a rastflow run file: {exc}") from None
    attachments = read_attachments(source)
    meta = recorded.metadata
    overrides, notes = _overrides(source, meta, attachments)
    if out is not None and os.path.abspath(out) == os.path.abspath(source):
        raise ReplayError(f"{source}: the replay would overwrite the recording; choose "
                          f"another -o file")

    with _folder() as folder:
        inputs = _extract(source, attachments, meta, folder)
        if inputs.guessed_root:
            notes.append(f"inputs outside the diagram's folder were recorded by absolute path "
                         f"and the diagram path `{meta.get('diagram')}` is relative; it was "
                         f"taken as relative to the current folder")
        try:
            # a run recorded before units were inferred along wires may fail that check:
            # it is replayed as it ran, with a note
            model = load(inputs.diagram, overrides, inputs.scenario,
                         confine_to=None if trust else inputs.base, check_units=False)
            if model.unit_check_skipped:
                notes.append(f"the embedded diagram fails this rastflow's unit check "
                             f"({model.unit_check_skipped}); replayed as recorded")
        except DiagramError as exc:
            raise ReplayError(f"cannot replay {source}: its embedded diagram does not load "
                              f"with this rastflow: {_relocated(exc, inputs, source)}") from None
        options = RunOptions.from_model(model)
        fields = {f.name for f in dataclasses.fields(RunOptions)}
        settings = {k: v for k, v in sim_settings(meta).items() if k in fields}
        if settings.get("log_signals") is not None:
            settings["log_signals"] = tuple(settings["log_signals"])
        try:
            options = dataclasses.replace(options, **settings)
        except (TypeError, ValueError) as exc:
            raise ReplayError(f"{source}: the recorded run settings do not apply: "
                              f"{exc}") from None
        problems = check_settings(options.__dict__)
        if problems:
            raise ReplayError(f"{source}: the recorded run settings are invalid: "
                              f"{problems[0][1]}")
        if out is None:  # only now: a file that cannot be replayed leaves nothing behind
            stem = os.path.splitext(os.path.basename(source))[0]
            out = os.path.join(tempfile.mkdtemp(prefix="rastflow-replay-out-"),
                               f"{stem}.replay.mcap")
        out = os.fspath(out)
        # an output that cannot be written is the caller's error, not the replay's failure
        McapRecorder.check_target(out)
        extra = {"replay_of": os.path.abspath(source), "diagram": meta.get("diagram", ""),
                 "scenario": meta.get("scenario", "")}
        status = recorded.status
        last_ns = None
        if status is not None and status.state == "interrupted":
            last_ns = int(recorded.t_ns[-1]) if recorded.t_ns.size else -1
        end_ns = round(float(options.t_end) * 1e9)

        def tick(fraction: float) -> None:
            if progress is not None:
                progress(fraction)
            # strictly past the recording's last tick: progress at a time comes before the
            # tick logged there, so stopping at it would lose that tick
            if last_ns is not None and round(fraction * end_ns) > last_ns:
                raise _PrefixReached

        try:
            run_engine(model, McapRecorder(out), options, progress=tick,
                       extra_metadata=extra)
        except RastflowError as exc:  # compared below: the recording may have failed too
            notes.append(f"the replay failed: {exc}")
        except _PrefixReached:
            pass

    if not os.path.isfile(out):
        raise ReplayError(f"{source}: the replay wrote no file: {notes[-1] if notes else ''}")
    replayed = read_mcap(out)
    state_a = recorded.status.state if recorded.status else "unknown"
    state_b = replayed.status.state if replayed.status else "unknown"
    t_stop_a = recorded.status.t_stop if recorded.status else None
    t_stop_b = replayed.status.t_stop if replayed.status else None
    interrupted = state_a == "interrupted"
    if interrupted:
        notes.append(f"the recording was interrupted at t = {t_stop_a:g} s; the replay ran "
                     f"to t = {t_stop_b:g} s and the ticks the recording logged were "
                     f"compared")
    ticks_equal, diffs, missing, extra_sig = compare_results(recorded, replayed, interrupted)
    status_same = interrupted or (state_a == state_b and t_stop_a == t_stop_b)
    environment = {k: (meta.get(k, ""), replayed.metadata.get(k, "")) for k in ENVIRONMENT_KEYS
                   if meta.get(k, "") != replayed.metadata.get(k, "")}
    hash_a, hash_b = meta.get("diagram_hash", ""), inputs_hash(attachments, overrides)
    if hash_a and hash_a != hash_b:
        notes.append("the embedded inputs and overrides do not hash to the recorded "
                     "diagram_hash: they were changed after the run")
    identical = (ticks_equal and status_same and not missing and not extra_sig
                 and all(d.identical for d in diffs))
    return ReplayReport(
        source=source, output=out, identical=identical,
        ticks=(int(recorded.t_ns.size), int(replayed.t_ns.size)), ticks_equal=ticks_equal,
        signals=diffs, missing=missing, extra=extra_sig,
        status={"recorded": {"state": state_a, "t_stop": t_stop_a},
                "replayed": {"state": state_b, "t_stop": t_stop_b}, "same": status_same},
        hash_recorded=hash_a, hash_inputs=hash_b, environment=environment,
        notes=tuple(notes))
