"""Helpers shared by the tests (importable: ``pythonpath = ["tests"]`` in pyproject)."""

from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario

#: the compiled stages' tests' scenarios (textured, plain with the colour check, a conic)
#: and length (conftest.kernel_datasets)
KERNEL_SCENARIOS = ("book-clean", "card-plain-occlusion", "disc-on-box")
KERNEL_FRAMES = 25


def make_dataset(tmp_root, name, overrides=(), sub=None, **kwargs):
    """Generate scenario ``name`` with ``--set`` overrides into ``tmp_root/sub``."""
    spec, path = load_scenario(name, list(overrides))
    return generate(spec, tmp_root / (sub or name), base_dir=path.parent, **kwargs)
