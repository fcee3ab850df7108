"""The layers point one way: core <- jobs <- worker, service, cli. Checked on the imports themselves."""
import ast
import pkgutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _imports(package: str) -> dict[str, set[str]]:
    """module file -> the top-level modules it imports (absolute imports)."""
    out = {}
    for path in (ROOT / package).rglob("*.py"):
        if "migrations" in path.parts:
            continue
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def test_the_core_imports_no_layer_above_it():
    for path, names in _imports("freefree").items():
        bad = {n for n in names if n.split(".")[0] in ("jobs", "worker", "service", "cli", "fastapi", "celery")}
        assert not bad, f"{path} imports {sorted(bad)}"


def test_the_jobs_layer_imports_neither_fastapi_nor_celery_nor_its_adapters():
    for path, names in _imports("jobs").items():
        bad = {n for n in names if n.split(".")[0] in ("worker", "service", "cli", "fastapi", "starlette", "celery")}
        assert not bad, f"{path} imports {sorted(bad)}"
    modules = [m.name for m in pkgutil.iter_modules([str(ROOT / "jobs")])]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module('jobs.' + m)\n"
            "print(sorted(k for k in sys.modules if k.split('.')[0] in ('fastapi', 'celery', 'starlette')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_service_uses_one_worker_module_the_message_sender():
    used = {n for names in _imports("service").values() for n in names if n.split(".")[0] == "worker"}
    assert used == {"worker.celery_app"}, used
    for path, names in _imports("worker").items():
        bad = {n for n in names if n.split(".")[0] in ("service", "cli")}
        assert not bad, f"{path} imports {sorted(bad)}"
