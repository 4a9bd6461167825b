"""Every DVC stage lists, among its deps, all of the repository's code that its command can run.

A stage whose code changes must rerun on `dvc repro`; otherwise the committed metrics describe code
that is no longer there (the pipeline stages once missed `sim`, whose geometry they project with).
The import graph is read statically (imports inside functions included), from each stage's
`python -m MODULE` command."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.dvcstages import ROOT, read_stages

PACKAGES = ("sim", "pipeline")


def _module_file(name: str) -> Path | None:
    path = ROOT.joinpath(*name.split("."))
    for candidate in (path.with_suffix(".py"), path / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _package(name: str, file: Path) -> str:
    return name if file.name == "__init__.py" else name.rpartition(".")[0]


def _imports(name: str, file: Path) -> set[str]:
    """Repository modules named by import statements anywhere in `file` (module `name`)."""
    found = set()
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = _package(name, file).split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}     # `from pkg import module`
    out = set()
    for mod in found:
        parts = mod.split(".")
        if parts[0] not in PACKAGES:
            continue
        for i in range(1, len(parts) + 1):                # importing a.b.c runs a and a.b as well
            if _module_file(".".join(parts[:i])):
                out.add(".".join(parts[:i]))
    return out


def _code_files(entry: str) -> set[Path]:
    seen, todo = set(), [entry]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        file = _module_file(name)
        if file is not None:
            todo.extend(_imports(name, file) - seen)
            for i in range(1, name.count(".") + 1):
                todo.append(name.rsplit(".", i)[0])
    return {f for f in map(_module_file, seen) if f is not None}


STAGES = read_stages()


def test_the_stage_list_is_read():
    assert len(STAGES) >= 20 and all(s.commands for s in STAGES)


@pytest.mark.parametrize("stage", STAGES, ids=[s.name for s in STAGES])
def test_stage_deps_cover_the_code_it_runs(stage):
    dep_paths = [(stage.wdir / d).resolve() for d in stage.deps if "${" not in d]
    missing = set()
    for module, _ in stage.commands:
        for file in _code_files(module):
            if not any(file == d or d in file.parents for d in dep_paths):
                missing.add(str(file.relative_to(ROOT)))
    assert not missing, f"{stage.name}: deps miss code the stage runs: {sorted(missing)}"
