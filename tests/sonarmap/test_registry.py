"""The plugin host: entry-point discovery, duplicates, broken plugins, blocking."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import sonarmap as sm
from sonarmap.registry import MethodRegistry

DATA = Path(__file__).resolve().parents[1] / "data"


def _cli(*args: str, pythonpath: Path | None = None, env: dict[str, str] | None = None):
    full = dict(os.environ)
    if pythonpath is not None:
        full["PYTHONPATH"] = os.pathsep.join([str(pythonpath), full.get("PYTHONPATH", "")])
    full.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "sonarmap", *args],
        capture_output=True,
        text=True,
        env=full,
        timeout=120,
    )


class _Named:
    def __init__(self, name: str) -> None:
        self.name = name


def test_third_party_plugin_is_listed_beside_the_builtins():
    base = _cli("methods", "--json")
    assert base.returncode == 0, base.stderr
    builtin = {row["name"] for row in json.loads(base.stdout)}
    res = _cli("methods", "--json", pythonpath=DATA / "thirdparty")
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    names = {row["name"] for row in rows}
    assert names == builtin | {"midpoint_demo"}
    demo = next(r for r in rows if r["name"] == "midpoint_demo")
    assert demo["provider"] == "plugin 'thirdparty'"
    assert demo["kind"] == "vector"


def test_plugins_can_be_disabled_by_name():
    res = _cli(
        "methods",
        "--json",
        pythonpath=DATA / "thirdparty",
        env={"SONARMAP_DISABLE_PLUGINS": "thirdparty"},
    )
    assert res.returncode == 0, res.stderr
    assert "midpoint_demo" not in {r["name"] for r in json.loads(res.stdout)}


def test_a_plugin_that_fails_to_import_is_one_clear_line():
    res = _cli("methods", pythonpath=DATA / "brokenplugin")
    assert res.returncode == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "plugin 'broken'" in lines[0] and "failed to import" in lines[0]
    assert "deliberately broken" in lines[0]
    assert "Traceback" not in res.stderr


def test_duplicate_names_name_both_providers():
    class A:
        @sm.hookimpl
        def sonarmap_register_methods(self, methods):
            methods.add(_Named("same"))

    class B:
        @sm.hookimpl
        def sonarmap_register_methods(self, methods):
            methods.add(_Named("same"))

    pm = sm.plugin_manager(entry_points=False)
    pm.register(A(), name="alpha")
    pm.register(B(), name="beta")
    with pytest.raises(
        sm.RegistryError,
        match=r"registered twice: by plugin '(alpha|beta)' and by plugin '(alpha|beta)'",
    ):
        sm.load_registries(pm)


def test_a_hook_that_raises_names_the_plugin():
    class Bad:
        @sm.hookimpl
        def sonarmap_register_formats(self, formats):
            raise RuntimeError("boom")

    pm = sm.plugin_manager(entry_points=False, plugins=[Bad()])
    with pytest.raises(
        sm.PluginLoadError, match="failed in sonarmap_register_formats: RuntimeError: boom"
    ):
        sm.load_registries(pm)


def test_a_misspelt_hook_is_rejected():
    class Typo:
        @sm.hookimpl
        def sonarmap_register_method(self, methods):  # missing "s"
            pass

    with pytest.raises(sm.PluginLoadError, match="unknown hook"):
        sm.plugin_manager(entry_points=False, plugins=[Typo()])


def test_unknown_names_list_the_choices():
    reg = MethodRegistry()
    reg.add(_Named("dm"))
    reg.add(_Named("vt"))
    with pytest.raises(sm.UnknownNameError, match="no method named 'xx'; choose from: dm, vt"):
        reg["xx"]
    assert reg.names() == ["dm", "vt"] and "dm" in reg and len(reg) == 2


def test_invalid_names_are_rejected():
    reg = MethodRegistry()
    with pytest.raises(sm.RegistryError, match="invalid"):
        reg.add(_Named("has space"))


def test_every_builtin_module_has_an_entry_point_that_loads():
    import importlib.metadata

    eps = {ep.value for ep in importlib.metadata.entry_points(group="sonarmap")}
    root = Path(__file__).resolve().parents[2]
    modules = {
        f"{pkg}.{p.stem}"
        for pkg, folder in (("sonarmap_plugins", "plugins"), ("sonarmap_formats", "formats"))
        for p in (root / folder / pkg).glob("*.py")
        if not p.name.startswith("_")
    }
    assert modules <= eps, f"modules without an entry point: {sorted(modules - eps)}"
    sm.load_registries()  # every entry point imports and registers


def test_import_sonarmap_has_no_side_effects():
    code = (
        "import sys, sonarmap; "
        "bad = [m for m in sys.modules if m.startswith(('sonarmap_plugins', 'sonarmap_formats'))]; "
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
