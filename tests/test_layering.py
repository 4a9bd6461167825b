"""The layers run one way: sim/ never imports pipeline/, and the pose modules import in any order."""
import ast
import itertools
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIM_MODULES = sorted(".".join(p.relative_to(ROOT).with_suffix("").parts)
                     for p in (ROOT / "sim").rglob("*.py") if p.name != "__init__.py")
POSE = ("pipeline.pose.stage", "pipeline.pose.train", "pipeline.pose.predict")


def _imported_modules(path: Path) -> set[str]:
    """Every module an `import` statement of the file names, at any depth (function-level
    imports included); relative imports resolved against the file's package."""
    package = ".".join(path.relative_to(ROOT).parts[:-1])
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return names


def _run(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


def test_no_sim_source_names_pipeline():
    offenders = {str(p.relative_to(ROOT)): sorted(m for m in _imported_modules(p)
                                                  if m == "pipeline" or m.startswith("pipeline."))
                 for p in (ROOT / "sim").rglob("*.py")}
    assert not {k: v for k, v in offenders.items() if v}


def test_importing_each_sim_module_loads_no_pipeline_module():
    """A fresh interpreter imports every sim module in turn and, after each, finds no pipeline
    module in sys.modules (the first module that pulls one in is named)."""
    code = (
        "import importlib, sys\n"
        f"for name in {SIM_MODULES!r}:\n"
        "    importlib.import_module(name)\n"
        "    bad = sorted(m for m in sys.modules if m == 'pipeline' or m.startswith('pipeline.'))\n"
        "    if bad:\n"
        "        sys.exit(f'{name} imported {bad}')\n"
        "print(len(sys.modules))\n")
    res = _run(code)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "sim.geometry" in SIM_MODULES and "sim.dataset" in SIM_MODULES


def test_pose_stage_train_predict_form_no_import_cycle():
    """No import (not even one inside a function) closes a circle among stage, train and predict."""
    edges = {m: {n for n in _imported_modules(ROOT / Path(*m.split(".")).with_suffix(".py"))
                 if n in POSE and n != m} for m in POSE}
    for a, b in itertools.permutations(POSE, 2):
        assert not (b in edges[a] and a in edges[b]), (a, b, edges)
    for a, b, c in itertools.permutations(POSE, 3):
        assert not (b in edges[a] and c in edges[b] and a in edges[c]), (a, b, c, edges)


def test_pose_modules_import_in_any_order():
    procs = []
    for order in itertools.permutations(POSE):
        code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in order)
        env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "egl")}
        procs.append((order, subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env,
                                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    for order, p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, (order, err[-2000:])
