"""The plan of the house, checked from the imports (``ast``): floors, faces and lazy loads.

The rule is the one ``DESIGN.md`` opens with:

- every production module belongs to one *floor*; a floor imports only floors at or below its own rank;
- a *family* (a subpackage whose ``__init__`` declares ``__all__``) is entered through that ``__init__``
  only: a module outside it never imports one of its modules, nor a private (underscored) name;
- no function-local import of the project's own modules, except the documented lazy loads of heavy
  optional libraries (``LAZY``);
- ``rerun``, ``dask``/``distributed`` and ``matplotlib`` are imported where ``THIRD_PARTY`` says only.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "policies", "constellations")

# floor -> rank; a module may import floors of rank <= its own
FLOORS = {
    "sim": 0,  # the package itself: __version__ only
    "sim.core": 0,
    "sim.kernels": 1,
    "sim.forces": 2,
    "sim.propagation": 3,
    "sim.io": 4,
    "sim.engine": 5,
    "sim.record": 6,
    "sim.conjunction": 7,
    "constellations": 8,
    "policies": 9,
    "sim.jobs": 10,
}

# function-local imports of project modules that are allowed: target family -> why
LAZY = {
    "sim.record.rerun": "loads rerun (heavy, needed only with --rrd/--spawn or replay)",
}

# third-party package -> the modules (prefixes) that may import it
THIRD_PARTY = {
    "rerun": ("sim.record.rerun",),
    "dask": ("sim.jobs.sweep",),
    "distributed": ("sim.jobs.sweep",),
    "matplotlib": ("sim.jobs.compare", "sim.jobs.sweep.table"),
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[_module_name(path)] = path
    return out


MODULES = _modules()


def _is_family(pkg: str) -> bool:
    path = MODULES.get(pkg)
    if path is None or path.name != "__init__.py":
        return False
    tree = ast.parse(path.read_text())
    return any(isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in n.targets)
               for n in tree.body)


FAMILIES = sorted((m for m in MODULES if _is_family(m)), key=len, reverse=True)


def floor_of(mod: str) -> str:
    best = None
    for floor in FLOORS:
        if (mod == floor or mod.startswith(floor + ".")) and (best is None or len(floor) > len(best)):
            best = floor
    if best is None:
        raise AssertionError(f"{mod}: not on any floor of FLOORS")
    return best


def family_of(mod: str) -> str | None:
    return next((f for f in FAMILIES if mod == f or mod.startswith(f + ".")), None)


def _imports(mod: str, path: Path):
    """Yield (target module, imported names, line, function-local?) for every import of ``mod``."""
    tree = ast.parse(path.read_text())
    local = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            local.update(id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom)))
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            for a in n.names:
                yield a.name, (), n.lineno, id(n) in local
        elif isinstance(n, ast.ImportFrom):
            if n.level:
                base = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
                base = base[: len(base) - (n.level - 1)]
                target = ".".join(base + ([n.module] if n.module else []))
            else:
                target = n.module or ""
            names = tuple(a.name for a in n.names)
            # ``from pkg import submodule`` imports the submodule
            subs = [f"{target}.{x}" for x in names if f"{target}.{x}" in MODULES]
            if subs:
                for s in subs:
                    yield s, (), n.lineno, id(n) in local
            else:
                yield target, names, n.lineno, id(n) in local


def _project(target: str) -> bool:
    return target.split(".")[0] in PACKAGES


def _violations():
    out = []
    for mod, path in MODULES.items():
        where = f"{path.relative_to(ROOT)}"
        rank = FLOORS[floor_of(mod)]
        fam = family_of(mod)
        for target, names, line, local in _imports(mod, path):
            top = target.split(".")[0]
            if top in THIRD_PARTY and not mod.startswith(THIRD_PARTY[top]):
                out.append(f"{where}:{line}: imports {top}, allowed only in {THIRD_PARTY[top]}")
            if not _project(target):
                continue
            t_floor = floor_of(target)
            if FLOORS[t_floor] > rank:
                out.append(f"{where}:{line}: {floor_of(mod)} (rank {rank}) imports {target} "
                           f"({t_floor}, rank {FLOORS[t_floor]})")
            t_fam = family_of(target)
            if t_fam and t_fam != fam and not (fam and fam.startswith(t_fam + ".")):
                if target != t_fam:
                    out.append(f"{where}:{line}: imports {target}, inside family {t_fam}: import from {t_fam}")
                private = [x for x in names if x.startswith("_")]
                if private:
                    out.append(f"{where}:{line}: imports private {private} of family {t_fam}")
            if t_fam and fam and fam.startswith(t_fam + ".") and target == t_fam:
                out.append(f"{where}:{line}: {mod} imports the face of its own family {t_fam}")
            if local and (t_fam or target) not in LAZY and target not in LAZY:
                out.append(f"{where}:{line}: function-local import of {target} (not a documented lazy load)")
    return out


def test_floors_faces_and_lazy_loads():
    bad = _violations()
    assert not bad, "\n".join(bad)


def test_every_floor_and_family_exists():
    for floor in FLOORS:
        assert floor in MODULES, f"floor {floor} has no package"
    for fam in FAMILIES:
        assert floor_of(fam) in FLOORS


def test_faces_export_what_they_import():
    for fam in FAMILIES:
        tree = ast.parse(MODULES[fam].read_text())
        imported = {a.asname or a.name for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names
                    if a.name != "annotations"}
        # names loaded on first use (a module ``__getattr__`` over a ``_LAZY`` table) count as exported
        for n in tree.body:
            if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "_LAZY" for t in n.targets):
                imported |= set(ast.literal_eval(n.value))
        all_names = next(ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                         and any(getattr(t, "id", "") == "__all__" for t in n.targets))
        assert sorted(all_names) == sorted(imported), f"{fam}: __all__ and the face's imports differ"


@pytest.mark.parametrize("mod", sorted(MODULES))
def test_every_module_imports_on_its_own(mod):
    importlib.import_module(mod)


def test_every_command_has_a_handler_and_the_parser_stays_light():
    """The CLI's command table resolves, every parsed command has an entry, and building the parser imports
    no job module (``keepsim --help`` must not load the engine, pandas or Dask)."""
    import subprocess
    import sys

    from sim.jobs.arguments import build_parser
    from sim.jobs.cli import COMMANDS, command_handler

    sub = next(a for a in build_parser()._actions if isinstance(a, __import__("argparse")._SubParsersAction))
    assert sorted(sub.choices) == sorted(COMMANDS)
    for command in COMMANDS:
        assert callable(command_handler(command))
    probe = ("import sys, sim.jobs.cli; sim.jobs.cli.build_parser(); "
             "print(sorted(m for m in sys.modules if m.startswith(('sim.engine', 'sim.conjunction', 'pandas', "
             "'dask', 'heyoka', 'policies'))))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "[]", out.stdout
