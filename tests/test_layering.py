"""The architecture's import rules, checked on the source."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("common", "master", "slave", "teleforce")


def imports_of(package: str) -> dict[str, set[str]]:
    found = {}
    for path in (ROOT / package).rglob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
        found[str(path.relative_to(ROOT))] = names
    return found


def test_common_imports_neither_master_nor_slave():
    for path, names in imports_of("common").items():
        assert not names & {"master", "slave", "teleforce"}, path


def test_master_and_slave_never_import_each_other():
    for path, names in imports_of("master").items():
        assert not names & {"slave", "teleforce"}, path
    for path, names in imports_of("slave").items():
        assert not names & {"master", "teleforce"}, path


def test_one_module_each_imports_zenoh_can_and_each_joystick_driver():
    everything = {p: n for pkg in PACKAGES for p, n in imports_of(pkg).items()}
    for lib in ("zenoh", "can", "sdl2", "evdev"):
        users = [p for p, n in everything.items() if lib in n]
        assert len(users) <= 1, (lib, users)


def test_no_production_code_imports_tests():
    for pkg in PACKAGES:
        for path, names in imports_of(pkg).items():
            assert "tests" not in names, path


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def module_imports() -> dict[str, set[str]]:
    """Each module of the packages with the modules of the packages it imports, anywhere in its
    body (a lazy import inside a function is an import too); ``from a import b`` counts as
    ``a.b`` when that is a module, else as ``a``."""
    modules = {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    found = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                for a in node.names:
                    targets.add(f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base)
        found[name] = {t for t in targets if t in modules and t != name}
    return found


def test_no_two_modules_import_each_other():
    imports = module_imports()
    assert len(imports) > 100  # the walk found the packages' modules
    circles = sorted({tuple(sorted((a, b))) for a, bs in imports.items() for b in bs if a in imports.get(b, ())})
    assert not circles, circles


def test_numba_is_imported_by_one_module_and_loaded_only_when_a_cylinder_steps():
    """The compiled step costs the nodes that never simulate nothing: the command line, the plant
    file and the slave's and master's cores do not load numba (55 MB more in the router's RSS
    while they did); the simulated machine's first step does."""
    import subprocess
    import sys

    users = sorted(p for pkg in PACKAGES for p, names in imports_of(pkg).items() if "numba" in names)
    assert users == ["common/jit.py"], users
    probe = ("import sys, teleforce.cli, slave.core, master.core, slave.sim.plant, slave.sim.machine\n"
             "before = 'numba' in sys.modules\n"
             "slave.sim.machine.SimulatedMachine().advance(0.01)\n"
             "print(before, 'numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.stdout.split() == ["False", "True"], out.stdout + out.stderr
