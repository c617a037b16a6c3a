"""Every dotted name of the project's own code in its docstrings, comments and docs names
something that exists (a module, or a top-level name of one): a moved or renamed function
leaves no stale pointer behind. The note of docs/performance.md on older records' command
names is the one place old names are meant."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fpid_jax", "sims", "optimise")
NAME = re.compile(r"\b((?:fpid_jax|sims|optimise)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")
OLD_NAMES = ("Older records",)  # a line that quotes the old names on purpose


def _module(parts):
    p = ROOT.joinpath(*parts)
    return (
        p / "__init__.py"
        if (p / "__init__.py").exists()
        else (p.with_suffix(".py") if p.with_suffix(".py").exists() else None)
    )


def _top_names(path: Path) -> set:
    names = set()
    for n in ast.parse(path.read_text()).body:
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(n.name)
        elif isinstance(n, ast.Assign):
            names |= {t.id for t in n.targets if isinstance(t, ast.Name)}
        elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
            names.add(n.target.id)
        elif isinstance(n, ast.Import | ast.ImportFrom):
            names |= {(a.asname or a.name).split(".")[0] for a in n.names}
    return names


def test_dotted_names_resolve():
    files = (
        [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
        + sorted((ROOT / "docs").glob("*.md"))
        + [ROOT / "README.md"]
    )
    stale = []
    for f in files:
        lines = f.read_text().splitlines()
        for i, line in enumerate(lines, 1):
            if any(w in "\n".join(lines[max(0, i - 3) : i]) for w in OLD_NAMES):
                continue
            for m in NAME.finditer(line):
                parts = m.group(1).split(".")
                k = next((k for k in range(len(parts), 0, -1) if _module(parts[:k])), 0)
                if k == 0:
                    stale.append(f"{f.relative_to(ROOT)}:{i} {m.group(1)}")
                elif k < len(parts) and parts[k] not in _top_names(_module(parts[:k])):
                    stale.append(f"{f.relative_to(ROOT)}:{i} {m.group(1)}")
    assert not stale, stale
