"""The house's shape: imports point one way (lab -> sims -> optimise -> fpid_jax), the core never
loads plotting or file formats, no import cycle inside a package, no module over 600 lines,
no function over 100, no side effect at import.

The sizes are counted on ``ruff format``'s output, which writes a call that does not fit one
line one argument a line: the code grew 19 % with it, so 500 and 80 hand-wrapped lines became
600 and 100."""

import ast
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fpid_jax", "optimise", "sims", "lab")
MODULE_LINES, FUNCTION_LINES = 600, 100


def test_import_linter_contracts_are_kept():
    """The contracts in pyproject.toml ([tool.importlinter]), checked by import-linter."""
    lint = Path(sys.executable).parent / "lint-imports"  # import-linter's command
    proc = subprocess.run([str(lint)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "3 kept, 0 broken" in proc.stdout


def test_no_module_over_600_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("*.py")
        if (n := len(p.read_text().splitlines())) > MODULE_LINES
    }
    assert not long, long


def test_no_function_over_100_lines():
    """A long function reads as named stages instead (tests aside)."""
    long = [
        f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({n})"
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("*.py")
        for node in ast.walk(ast.parse(p.read_text()))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and (n := node.end_lineno - node.lineno + 1) > FUNCTION_LINES
    ]
    assert not long, long


def test_importing_the_packages_changes_no_environment():
    """No XLA flag, no device count, no JAX backend started by an import."""
    code = (
        "import os; before = dict(os.environ); import fpid_jax, optimise, sims.cli, lab.__main__; "
        "import jax._src.xla_bridge as xb; "
        "assert dict(os.environ) == before, 'environment changed'; "
        "assert not xb._backends, 'a JAX backend started'"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT, timeout=120)
