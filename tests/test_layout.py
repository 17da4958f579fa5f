"""The package layering: one import direction, no cycles (docs/architecture.md).

Every import form counts: ``import vsreplay.x``, ``from vsreplay.x import y``, ``from
vsreplay import x``, relative imports, at module level or inside a function (an import
inside a function still makes a circle, only a later one). Each rule is shown to catch a
planted breach of it.
"""

import ast
import textwrap
from pathlib import Path

import vsreplay

ROOT = Path(vsreplay.__file__).parent
# each layer may import itself and the layers listed before it
LAYERS = ["errors", "limits", "fileio", "outputs", "geometry", "dataset", "features", "synth",
          "replay", "servo", "sweeps", "reports", "clitext", "jobs", "cliargs", "cli"]


def _module_name(root, path):
    rel = path.relative_to(root).with_suffix("")
    parts = [root.name, *rel.parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(root, dotted):
    """Whether ``dotted`` (``vsreplay.a.b``) names a module or package under ``root``."""
    rel = Path(*dotted.split(".")[1:]) if "." in dotted else Path()
    return (root / rel).with_suffix(".py").is_file() or (root / rel / "__init__.py").is_file()


def imported_modules(root, path):
    """The package's modules ``path`` imports, as dotted names, in every import form."""
    name = _module_name(root, path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if _is_module(root, f"{module}.{a.name}")
                       else module for a in node.names]
        else:
            continue
        yield from (t for t in targets if t == root.name or t.startswith(root.name + "."))


def upward_imports(root, layers):
    """``"<file> imports <module>"`` for each import of a layer listed after the file's."""
    bad = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).with_suffix("")
        own = rel.parts[0] if rel.parts[0] != "__init__" else None
        if own is None:
            continue
        assert own in layers, f"{rel}: not in the layer list"
        for mod in imported_modules(root, path):
            layer = mod.split(".")[1] if "." in mod else None  # None: the version only
            if layer is not None and layers.index(layer) > layers.index(own):
                bad.append(f"{rel} imports {mod}")
    return bad


def import_cycles(root):
    """Every import circle among the package's modules, each as a sorted list of names
    (strongly connected components of the import graph; Tarjan's algorithm)."""
    graph = {}
    for path in root.rglob("*.py"):
        graph.setdefault(_module_name(root, path), set()).update(imported_modules(root, path))
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                cycles.append(sorted(comp))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def test_every_import_goes_down_the_layers():
    assert upward_imports(ROOT, LAYERS) == []


def test_the_package_has_no_import_circle():
    assert import_cycles(ROOT) == []


def test_the_layer_list_names_every_package():
    found = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    found |= {p.stem for p in ROOT.glob("*.py") if p.stem != "__init__"}
    assert found <= set(LAYERS)


def _plant(tmp_path, files):
    root = tmp_path / "vsreplay"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(textwrap.dedent(text))
    for d in [root, *[p for p in root.rglob("*") if p.is_dir()]]:
        (d / "__init__.py").touch()
    return root


def test_each_import_form_going_up_is_caught(tmp_path):
    root = _plant(tmp_path, {
        "cli.py": "", "reports/html.py": "",
        "geometry/a.py": "from vsreplay import cli\n",
        "geometry/b.py": "import vsreplay.cli\n",
        "geometry/c.py": "def f():\n    from vsreplay.reports import html\n",
        "geometry/d.py": "from ..reports import html\n",
        "geometry/e.py": "from . import a\nfrom vsreplay.geometry import b\n"})
    bad = upward_imports(root, LAYERS)
    assert bad == ["geometry/a imports vsreplay.cli", "geometry/b imports vsreplay.cli",
                   "geometry/c imports vsreplay.reports.html",
                   "geometry/d imports vsreplay.reports.html"]


def test_a_circle_inside_a_package_is_caught(tmp_path):
    root = _plant(tmp_path, {
        "reports/html.py": "from vsreplay.reports.figures import x\n",
        "reports/figures.py": "def f():\n    from . import servo\n",
        "reports/servo.py": "from vsreplay.reports import html\n",
        "reports/other.py": "from vsreplay.reports import figures\n"})
    assert import_cycles(root) == [["vsreplay.reports.figures", "vsreplay.reports.html",
                                    "vsreplay.reports.servo"]]
