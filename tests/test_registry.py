"""The block registry's lazy index: a lookup imports only the module that registers the
name; the index lists exactly what every module registers."""

from __future__ import annotations

import importlib
import pkgutil
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import pytest

from rastflow import registry
from rastflow.errors import RegistryError


@pytest.mark.parametrize("package", ["rastflow.blocks", "rastflow.controllers"])
def test_the_index_lists_what_each_module_registers(package):
    pkg = importlib.import_module(package)
    registered: dict[str, set[str]] = {}
    for info in pkgutil.iter_modules(pkg.__path__):
        module = importlib.import_module(f"{package}.{info.name}")
        names = {n for n, cls in registry._TYPES.items() if cls.__module__ == module.__name__}
        if names:
            registered[info.name] = names
    index = {sub: set(names) for sub, names in pkg.BLOCK_INDEX.items()}
    missing = {sub: sorted(names - index.get(sub, set()))
               for sub, names in registered.items() if names - index.get(sub, set())}
    assert not missing, (f"add to {package}.BLOCK_INDEX: " + ", ".join(
        f'"{sub}": {tuple(names)}' for sub, names in missing.items()))
    stale = {sub: sorted(names - registered.get(sub, set()))
             for sub, names in index.items() if names - registered.get(sub, set())}
    assert not stale, f"{package}.BLOCK_INDEX lists types no module registers: {stale}"


def _imported_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code) + textwrap.dedent("""
        import sys
        print(" ".join(m for m in sys.modules
                       if m.startswith(("rastflow.blocks.", "rastflow.controllers."))))
        """)], capture_output=True, text=True, check=True, timeout=120)
    return set(out.stdout.split())


def test_a_lookup_imports_only_the_module_of_its_type():
    loaded = _imported_after("""
        from rastflow.registry import lookup
        assert lookup("mass").__module__ == "rastflow.blocks.mechanical"
        assert lookup("pi").__module__ == "rastflow.controllers.pi"
        """)
    assert {"rastflow.blocks.mechanical", "rastflow.controllers.pi"} <= loaded
    assert "rastflow.blocks.pump" not in loaded and "rastflow.controllers.kalman" not in loaded


def test_listing_every_type_or_an_unknown_one_imports_the_whole_library():
    loaded = _imported_after("""
        from rastflow.registry import lookup
        from rastflow.errors import RegistryError
        try:
            lookup("pressure_compensated_pmp")
        except RegistryError as exc:
            assert "did you mean `pressure_compensated_pump`" in str(exc), exc
        """)
    assert {"rastflow.blocks.pump", "rastflow.controllers.kalman"} <= loaded


def test_a_type_its_index_omits_is_still_found(monkeypatch):
    """A module registering a name its package's index does not list (a forgotten line):
    the lookup imports every module of the index, and finds it."""
    from rastflow.block import Block

    module = SimpleNamespace(__name__="fakeblocks",
                             BLOCK_INDEX={"one": ("listed",), "two": "other",
                                          "three": ("third",)})
    imported: list[str] = []
    types = dict(registry._TYPES)

    def fake_import(name):
        imported.append(name)
        if name == "fakeblocks.three":     # registers a type the index does not list
            types["unlisted_fake"] = type("Unlisted", (Block,), {"type_name": "unlisted_fake"})
        return module

    ep = SimpleNamespace(name="fake", value="fakeblocks", load=lambda: module)
    group = registry.PluginGroup("rastflow.blocks", "block", RegistryError,
                                 index_attr="BLOCK_INDEX")
    monkeypatch.setattr(registry, "_PLUGINS", group)
    monkeypatch.setattr(registry, "_TYPES", types)
    monkeypatch.setattr(registry, "entry_points", lambda group: [ep])
    monkeypatch.setattr(registry.importlib, "import_module", fake_import)
    group.load_for("listed")
    assert imported == ["fakeblocks.one"]
    group.load_for("other")                # a string, not a tuple, in the index: one name
    assert imported == ["fakeblocks.one", "fakeblocks.two"]
    assert registry.lookup("unlisted_fake").type_name == "unlisted_fake"
    assert imported[2:] == ["fakeblocks.one", "fakeblocks.three", "fakeblocks.two"]
    registry.block_types()                 # every module was imported: not again
    assert len(imported) == 5


def test_a_listing_from_inside_a_plugins_import_does_not_end_the_loading(monkeypatch):
    """A plugin whose import lists the types (re-entrant, while the entry points are
    being read) sees what is loaded so far; a later listing still imports the rest."""
    imported: list[str] = []
    group = registry.PluginGroup("rastflow.blocks", "block", RegistryError,
                                 index_attr="BLOCK_INDEX")
    late = SimpleNamespace(__name__="late", BLOCK_INDEX={"mod": ("late_type",)})

    def early_load():
        group.load_all()                     # the plugin asks for every type on import
        return SimpleNamespace(__name__="early")

    eps = [SimpleNamespace(name="early", value="early", load=early_load),
           SimpleNamespace(name="late", value="late", load=lambda: late)]
    monkeypatch.setattr(registry, "entry_points", lambda group: eps)
    monkeypatch.setattr(registry.importlib, "import_module", imported.append)
    group.load_all()
    assert imported == ["late.mod"]


def test_a_failing_indexed_module_names_its_plugin(monkeypatch):
    module = SimpleNamespace(__name__="fakeblocks", BLOCK_INDEX={"bad": ("broken",)})

    def fake_import(name):
        raise ImportError("no module named shiny")

    ep = SimpleNamespace(name="fake", value="fakeblocks", load=lambda: module)
    group = registry.PluginGroup("rastflow.blocks", "block", RegistryError,
                                 index_attr="BLOCK_INDEX")
    monkeypatch.setattr(registry, "entry_points", lambda group: [ep])
    monkeypatch.setattr(registry.importlib, "import_module", fake_import)
    with pytest.raises(RegistryError, match="plugin `fake` .* failed to import: no module"):
        group.load_for("broken")
