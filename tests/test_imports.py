"""Imports follow the pipeline dem_reference -> ensembles (stats, then forces and volumes) -> joint
-> studies, and the entry points load lazily.

Fresh interpreters (subprocesses) check what an import actually loads; a static pass over the
sources (ast) checks every import statement, the ones inside functions included.
"""
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "scipy", "tqdm", "matplotlib", "cvxpy")


def _loaded(code: str) -> list:
    """Modules loaded by ``code`` in a fresh interpreter started in the repository root."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                         timeout=120, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _under(modules, *roots):
    return [m for m in modules if m.split(".")[0] in roots]


def test_dem_reference_loads_no_ensembles_and_nothing_heavy():
    mods = _loaded("import dem_reference, dem_reference.errors")
    assert _under(mods, "ensembles", "studies") == [] and _under(mods, *HEAVY) == []


def test_dem_reference_analysis_loads_no_later_stage():
    mods = _loaded("from dem_reference import GrainTable, Packing, analyse, load, summary, reference\n"
                   "import dem_reference.provenance")
    assert _under(mods, "ensembles", "studies") == []
    assert _under(mods, "numba", "tqdm") == []           # the numba Voronoi backend loads on use


def test_ensembles_and_its_errors_load_no_numba_or_scipy():
    mods = _loaded("import ensembles, ensembles.errors, ensembles.forces, ensembles.volumes")
    assert _under(mods, *HEAVY) == [] and _under(mods, "studies") == []


def test_one_error_hierarchy():
    import dem_reference.errors as d
    import ensembles.errors as e
    assert e.EnsembleError is d.EnsembleError and e.InvalidInputError is d.InvalidInputError
    for cls in (d.DumpFormatError, d.LiggghtsRunError, e.FitError, e.SamplerError):
        assert issubclass(cls, e.EnsembleError)


def test_lazy_names_resolve():
    import dem_reference
    import ensembles
    import ensembles.forces
    import ensembles.volumes
    assert callable(dem_reference.reference) and callable(dem_reference.analyse)
    assert ensembles.SingleGrain is ensembles.forces.SingleGrain
    for pkg in (dem_reference, ensembles.forces, ensembles.volumes):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, (pkg.__name__, name)
        with pytest.raises(AttributeError, match="no attribute"):
            pkg.no_such_name


# --------------------------------------------------------------------------- the CLI
def test_help_lists_the_study_commands_without_loading_them():
    code = ("import contextlib, io, sys\nfrom ensembles.cli import main\nbuf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):\n"
            "    main(['--help'])\nsys.stderr.write(buf.getvalue())")
    run = subprocess.run([sys.executable, "-c", code + "\nimport json\n"
                          "print(json.dumps(sorted(sys.modules)))"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120, check=True)
    for name in ("grain", "analyse", "scan", "reproduce", "volumes", "forces", "link", "entropy",
                 "cluster", "cluster-tiles"):
        assert f"    {name} " in run.stderr, f"{name!r} not in --help (reinstall: pip install -e .)"
    mods = json.loads(run.stdout.strip().splitlines()[-1])
    assert _under(mods, *HEAVY) == [] and [m for m in mods if m.startswith("studies.")] == []


def test_study_commands_come_from_entry_points():
    from ensembles.cli import COMMANDS_GROUP, plugin_commands
    cmds = plugin_commands()
    assert {"scan", "reproduce"} <= set(cmds), f"no {COMMANDS_GROUP} entry points: pip install -e ."
    assert cmds["reproduce"].value == "studies.reproduce_paper:main"


def test_a_study_command_cannot_shadow_a_builtin_and_a_missing_module_still_lists(capsys):
    from importlib.metadata import EntryPoint

    from ensembles.cli import COMMANDS_GROUP, build_parser
    fake = {"grain": EntryPoint("grain", "nowhere.at_all:main", COMMANDS_GROUP),
            "ghost": EntryPoint("ghost", "nowhere.at_all:main", COMMANDS_GROUP)}
    parser = build_parser(fake)
    assert parser.parse_args(["grain", "--z", "5"]).z == 5       # the library's own grain command
    text = parser.format_help()
    assert "ghost" in text and "run it [nowhere.at_all; see its --help]" in text


def _options(parser):
    import argparse
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from ((f"{name} {a}", h) for a, h in _options(sub))
        elif action.option_strings and not isinstance(action, argparse._HelpAction):
            yield "/".join(action.option_strings), action.help or ""


def test_every_cli_option_says_its_default():
    import argparse

    from dem_reference.analysis_summary import add_analysis_options
    from ensembles.cli import build_parser
    analyse = argparse.ArgumentParser()
    add_analysis_options(analyse)
    opts = list(_options(build_parser({}))) + list(_options(analyse))
    assert len(opts) > 15
    missing = [name for name, text in opts if "default" not in text]
    assert missing == [], f"options without their default in the help text: {missing}"


# --------------------------------------------------------------------------- static check
def _imports(path: Path, package: str):
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    parts = package.split(".")
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from ((a.name, node.lineno) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = parts[:len(parts) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            yield name, node.lineno
            yield from ((f"{name}.{a.name}", node.lineno) for a in node.names)


def _modules(top: str):
    for path in sorted((ROOT / top).rglob("*.py")):
        # the package relative imports resolve against (the same for __init__ and its modules)
        yield path, ".".join(path.relative_to(ROOT).parts[:-1])


RULES = {   # package prefix -> module prefixes it must not import
    "dem_reference": ("ensembles", "studies"),
    "ensembles": ("studies",),
    "ensembles.stats": ("ensembles.joint", "ensembles.forces", "ensembles.volumes"),
    "ensembles.forces": ("ensembles.joint",),
    "ensembles.volumes": ("ensembles.joint",),
}


def _upward():
    bad = []
    for top in ("dem_reference", "ensembles"):
        for path, package in _modules(top):
            banned = [b for prefix, bs in RULES.items()
                      if package == prefix or package.startswith(prefix + ".") for b in bs]
            seen = set()
            for name, line in _imports(path, package):   # the module first, then its names
                if line not in seen and any(name == b or name.startswith(b + ".") for b in banned):
                    seen.add(line)
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    return bad


def test_no_module_imports_a_later_stage():
    assert _upward() == []
