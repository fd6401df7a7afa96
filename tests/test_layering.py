"""The packages layer: every import between two packages of `g4splat` runs downward.

Bottom to top (docs/ARCHITECTURE.md): core, geometry and layout, render -> job -> the stages, in their
dependency order -> config -> methods -> the adapters. A stage may use an earlier stage's
library modules (its data readers, its numerical cores) but never its `stage` module: only the
methods registry assembles stages. The graph is built from the source (every `import`, also
inside functions and under TYPE_CHECKING), so the check cannot miss a lazy import.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {
    "g4splat": ROOT / "services" / "reconstructor" / "src",
    "g4splat_inpainter": ROOT / "services" / "inpainter" / "src",
    "g4splat_shared": ROOT / "shared" / "src",
}

LAYERS: tuple[tuple[str, ...], ...] = (
    ("core",),
    # Single-view room layout (Manhattan frame, segments, orientation): numerics the planes use.
    ("geometry", "layout"),
    ("render",),
    ("job",),
    # The stages, each after what it reads; `synth` (the procedural benchmark rooms) stands beside them.
    ("synth", "ingest", "poses", "depth_init", "charts", "planes", "train", "mesh", "generative", "render_test",
     "export", "eval"),
    ("config",),
    ("methods",),
    ("inpaint", "worker", "api", "bench", "commands", "cli", "__main__"),
)
"""Each package may import the packages before it in this order (flattened), none after it."""

STAGE_PACKAGES = frozenset(LAYERS[4]) - {"synth"}

ALLOWED_UPWARD: dict[tuple[str, str], str] = {}
"""(importing module, imported module) -> why this upward import stays. At most 10."""


@dataclass(frozen=True)
class Edge:
    source: str  # importing module, e.g. g4splat.train.stage
    target: str  # imported module, e.g. g4splat.job.context
    line: int


def _module_name(path: Path, src: Path) -> str:
    parts = path.relative_to(src).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_edges(package: str) -> list[Edge]:
    """Every import statement in `package`'s source, resolved to absolute module names."""
    src = SOURCES[package]
    edges = []
    for path in sorted((src / package).rglob("*.py")):
        module = _module_name(path, src)
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                edges += [Edge(module, alias.name, node.lineno) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = module.split(".")
                    keep = len(base) - node.level + (1 if path.name == "__init__.py" else 0)
                    target = ".".join(base[:keep] + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                # `from g4splat import bench` imports the package g4splat.bench.
                names = [f"{target}.{alias.name}" for alias in node.names]
                edges += [Edge(module, t, node.lineno) for t in names if _is_module(t)] or [
                    Edge(module, target, node.lineno)
                ]
    return edges


def _is_module(name: str) -> bool:
    package, *rest = name.split(".")
    if package not in SOURCES or not rest:
        return False
    path = SOURCES[package].joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def unit(module: str) -> str | None:
    """The package of `g4splat` a module belongs to (`g4splat.train.stage` -> 'train')."""
    parts = module.split(".")
    return parts[1] if parts[0] == "g4splat" and len(parts) > 1 else None


RANK = {name: i for i, name in enumerate(name for layer in LAYERS for name in layer)}


def upward_edges() -> list[Edge]:
    out = []
    for edge in import_edges("g4splat"):
        source, target = unit(edge.source), unit(edge.target)
        if source is None or target is None or source == target:
            continue
        if RANK[target] > RANK[source] and (edge.source, edge.target) not in ALLOWED_UPWARD:
            out.append(edge)
    return out


def test_every_package_has_a_layer():
    root = SOURCES["g4splat"] / "g4splat"
    packages = {p.name for p in root.iterdir() if (p / "__init__.py").is_file()}
    packages |= {p.stem for p in root.glob("*.py") if p.stem != "__init__"}
    assert packages <= set(RANK), f"packages without a layer in LAYERS: {sorted(packages - set(RANK))}"
    assert not set(RANK) - packages, f"layers name packages that do not exist: {sorted(set(RANK) - packages)}"


def test_every_import_between_packages_runs_downward():
    upward = [f"{e.source}:{e.line} imports {e.target}" for e in upward_edges()]
    assert not upward, "imports against the layering:\n" + "\n".join(upward)


def test_the_listed_upward_imports_are_few_and_still_needed():
    assert len(ALLOWED_UPWARD) <= 10
    present = {(e.source, e.target) for e in import_edges("g4splat")}
    stale = [pair for pair in ALLOWED_UPWARD if pair not in present]
    assert not stale, f"ALLOWED_UPWARD lists imports that no longer exist: {stale}"


def test_only_the_methods_registry_assembles_stages():
    reaching = [
        f"{e.source}:{e.line} imports {e.target}"
        for e in import_edges("g4splat")
        if unit(e.target) in STAGE_PACKAGES
        and e.target.endswith(".stage")
        and unit(e.source) != unit(e.target)
        and unit(e.source) != "methods"
    ]
    assert not reaching, "a stage module is imported outside its package and the registry:\n" + "\n".join(reaching)


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [("g4splat_shared", ("g4splat", "g4splat_inpainter")), ("g4splat_inpainter", ("g4splat",))],
)
def test_the_lower_distributions_import_no_higher_one(package, forbidden):
    wrong = [
        f"{e.source}:{e.line} imports {e.target}"
        for e in import_edges(package)
        if e.target.split(".")[0] in forbidden
    ]
    assert not wrong, "\n".join(wrong)


def test_the_check_sees_an_upward_import(tmp_path, monkeypatch):
    """The graph is built from real files: a lazy upward import in a stage is reported."""
    src = tmp_path / "src"
    for name in ("job", "train"):
        (src / "g4splat" / name).mkdir(parents=True)
        (src / "g4splat" / name / "__init__.py").write_text("")
    (src / "g4splat" / "__init__.py").write_text("")
    (src / "g4splat" / "job" / "context.py").write_text("def f():\n    from g4splat.train import stage\n")
    (src / "g4splat" / "train" / "stage.py").write_text("from g4splat.job.context import f\n")
    monkeypatch.setitem(SOURCES, "g4splat", src)
    assert [(e.source, e.target) for e in upward_edges()] == [("g4splat.job.context", "g4splat.train.stage")]
