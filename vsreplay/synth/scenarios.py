"""The catalogue of named scenarios: the ``datasets/*.toml`` files of the repository."""

import os
from pathlib import Path

from vsreplay.errors import SpecError


def catalogue_dir():
    """Folder of the named scenarios: ``$VSREPLAY_DATASETS`` or the repository's ``datasets/``."""
    env = os.environ.get("VSREPLAY_DATASETS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "datasets"


def default_output_root():
    """Where generated datasets go by default: ``<catalogue>/out``."""
    return catalogue_dir() / "out"


def list_scenarios():
    """Named scenarios as ``(name, description, path)``, sorted by name."""
    root = catalogue_dir()
    if not root.is_dir():
        raise SpecError(f"{root}: the scenario catalogue is missing (set VSREPLAY_DATASETS "
                        f"to a folder of scenario TOML files)")
    from vsreplay.synth.spec import read_spec_data

    out = []
    for p in sorted(root.glob("*.toml")):
        data = read_spec_data(p)
        out.append((p.stem, str(data.get("description", "")), p))
    return out


def resolve(name_or_path):
    """Path of a scenario given by catalogue name or as a TOML file path."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or os.sep in str(name_or_path):
        if not p.is_file():
            raise SpecError(f"{p}: no such spec file")
        return p
    candidate = catalogue_dir() / f"{name_or_path}.toml"
    if candidate.is_file():
        return candidate
    names = ", ".join(n for n, _, _ in list_scenarios()) or "(none)"
    raise SpecError(f"scenario '{name_or_path}': not in the catalogue {catalogue_dir()}; "
                    f"known: {names}")


def load_scenario(name_or_path, overrides=()):
    """Load and validate a named scenario or spec file, with ``--set`` overrides.

    Returns
    -------
    spec : ScenarioSpec
    path : Path
        The spec file (its folder is the base of relative file references).
    """
    from vsreplay.synth.spec import load_spec

    path = resolve(name_or_path)
    spec = load_spec(path, overrides)
    if spec.name != path.stem and path.parent == catalogue_dir():
        raise SpecError(f"{path}: field 'name': expected {path.stem!r} (the file name), "
                        f"found {spec.name!r}")
    return spec, path
