"""The package layering: one import direction, no cycles (README, Architecture)."""

import ast
from pathlib import Path

import vsreplay

ROOT = Path(vsreplay.__file__).parent
# each layer may import itself and the layers listed before it
LAYERS = ["errors", "limits", "fileio", "outputs", "geometry", "dataset", "features", "synth",
          "replay", "servo", "sweeps", "reports", "cli"]


def _layer(module):
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
        elif isinstance(node, ast.Import):
            yield from (a.name for a in node.names)


def test_every_import_goes_down_the_layers():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        own = rel.parts[0] if rel.parts[0] != "__init__" else None
        if own is None:
            continue
        assert own in LAYERS, f"{rel}: not in the layer list"
        for mod in _imports(path):
            if not mod.startswith("vsreplay.") or _layer(mod) is None:
                continue
            if LAYERS.index(_layer(mod)) > LAYERS.index(own):
                bad.append(f"{rel} imports {mod}")
    assert bad == []


def test_the_layer_list_names_every_package():
    found = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    found |= {p.stem for p in ROOT.glob("*.py") if p.stem != "__init__"}
    assert found <= set(LAYERS)
