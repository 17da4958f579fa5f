"""Sweep specs: a base scenario, axes of ``--set`` overrides, seeds and trackers (TOML).

::

    name = "occlusion-clutter"
    scenario = "occlusion-sweep"          # a synth catalogue name or a SPEC.toml beside this
    set = ["frames=40"]                   # overrides of every sequence
    seeds = [1, 2, 3]
    trackers = ["seed", "ecc", "klt"]     # any tracker name: a plug-in, trax:NAME
    trackers_file = "trackers.toml"       # where trax: trackers are defined (optional)
    laws = ["hybrid", "2half-d"]          # servo trials on every sequence (optional)
    servo = { source = "truth" }          # their source, robot and --set overrides

    [[axes]]
    name = "clutter"                      # default: the path
    path = "clutter.density_per_m2"
    values = [0.0, 40.0]                  # or range = { start = 0, stop = 40, num = 2 }

    [[axes]]
    name = "occlusion"
    path = "occluders.0.coverage"
    values = [[[0.0, 0.0], [1.0, 0.0]], [[0.0, 0.0], [0.5, 0.4], [1.0, 0.4]]]
    labels = [0.0, 0.4]                   # what the reports plot (numbers or names)

With ``samples = N`` and ``[[sample]]`` entries (see :mod:`vsreplay.sweeps.sampling`), each
law instead runs N trials per combination from sampled initial poses, the same N for
every law (paired), in units of ``trials_per_unit`` trials::

    samples = 1000
    sample_seed = 7
    [[sample]]
    quantity = "rotation_deg"             # about a uniformly random axis
    uniform = [0.0, 90.0]

The plan is the product of the axes' values and the seeds (or only the combinations
listed in ``subset``, as ``{axis name = label}`` tables); every combination is one
rendered sequence, scored by every tracker, and one servo trial per law (the servo
scenario of that combination's synth spec, from its trajectory's first pose to the
desired one). A combination's synth spec is the base
scenario with ``set``, the axes' values and ``seed`` applied, validated like any spec: an
axis path the spec does not have is an error before any work.
"""

from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, ValidationError, model_validator

from vsreplay.errors import SpecError
from vsreplay.sweeps.sampling import Sample, check_samples
from vsreplay.synth.spec import _format_error, _Model

MAX_SWEEP_SEQUENCES = 10_000
#: The most servo trials a sampled sweep may plan (combinations x seeds x samples x laws).
MAX_SWEEP_TRIALS = 1_000_000


def _all_numbers(values):
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


class Range(_Model):
    """``num`` evenly spaced numbers from ``start`` to ``stop`` (both included)."""

    start: Annotated[float, Field(allow_inf_nan=False)]
    stop: Annotated[float, Field(allow_inf_nan=False)]
    num: Annotated[int, Field(ge=1, le=1000)]


class Axis(_Model):
    """One swept spec field."""

    path: Annotated[str, Field(min_length=1)]
    name: str | None = None
    values: list[Any] | None = None
    range: Range | None = None
    labels: list[float | str] | None = None

    @model_validator(mode="after")
    def _one_source(self):
        if (self.values is None) == (self.range is None):
            raise ValueError("give exactly one of 'values' and 'range'")
        n = len(self.resolved_values())
        if n == 0:
            raise ValueError("'values' is empty")
        if self.labels is not None and len(self.labels) != n:
            raise ValueError(f"'labels' has {len(self.labels)} entries, 'values' {n}")
        labels = self.resolved_labels()
        if len({repr(v) for v in labels}) != len(labels):
            raise ValueError(f"two values share a label: {labels}")
        if self.labels is not None and not (_all_numbers(self.labels)
                                            or all(isinstance(v, str) for v in self.labels)):
            raise ValueError(f"'labels' mixes numbers and names: {self.labels}")
        return self

    @property
    def label(self):
        """The axis's name in tables and reports."""
        return self.name or self.path

    def resolved_values(self):
        """The values set into the spec."""
        if self.range is not None:
            r = self.range  # 12 significant digits: 0.3, not 0.30000000000000004
            return [float(f"{v:.12g}") for v in np.linspace(r.start, r.stop, r.num)]
        return list(self.values)

    def resolved_labels(self):
        """What tables and reports show for each value (the labels, else the values when
        they are numbers or strings, else their position)."""
        vals = self.resolved_values()
        if self.labels is not None:
            return list(self.labels)
        if _all_numbers(vals) or all(isinstance(v, str) for v in vals):
            return vals
        return list(range(len(vals)))


class ServoPart(_Model):
    """The servo trials of a sweep: every law of ``laws`` on every sequence, from the
    scenario's trajectory's first pose to its desired one; a sampled sweep may run every law
    on several ``sources`` (each law and source a condition: "ibvs @ noise:cervera")."""

    source: str = "truth"
    sources: tuple[str, ...] | None = None
    robot: str = "free"
    set: tuple[str, ...] = ()

    @model_validator(mode="after")
    def _one_source_field(self):
        if self.sources is not None:
            if "source" in self.model_fields_set:
                raise ValueError("give 'source' or 'sources', not both")
            if not self.sources or len(set(self.sources)) != len(self.sources):
                raise ValueError(f"'sources': expected distinct source names, got "
                                 f"{list(self.sources)}")
        return self

    def all_sources(self):
        """The sources the trials run on, in order."""
        return self.sources or (self.source,)


class SweepSpec(_Model):
    """A sweep (see the module docstring)."""

    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    scenario: str
    set: tuple[str, ...] = ()
    axes: tuple[Axis, ...] = ()
    seeds: Annotated[tuple[Annotated[int, Field(ge=0, le=2**63 - 1)], ...],
                     Field(min_length=1)] = (0,)
    trackers: tuple[str, ...] = ("seed",)
    laws: tuple[str, ...] = ()
    servo: ServoPart = ServoPart()
    subset: tuple[dict[str, float | str], ...] | None = None
    fail_px: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 10.0
    trackers_file: str | None = None
    samples: Annotated[int, Field(ge=1, le=MAX_SWEEP_TRIALS)] | None = None
    sample_seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = 0
    sample: tuple[Sample, ...] = ()
    trials_per_unit: Annotated[int, Field(ge=1, le=10_000)] = 50

    @model_validator(mode="after")
    def _names(self):
        labels = [a.label for a in self.axes]
        if len(set(labels)) != len(labels):
            raise ValueError(f"two axes share a name: {labels}")
        if len(set(self.trackers)) != len(self.trackers):
            raise ValueError(f"'trackers' lists a tracker twice: {self.trackers}")
        if len(set(self.laws)) != len(self.laws):
            raise ValueError(f"'laws' lists a law twice: {self.laws}")
        if self.samples is not None and not self.laws:
            raise ValueError("'samples' draws initial poses of servo trials: give 'laws'")
        if not self.trackers and not self.laws:
            raise ValueError("nothing to run: give 'trackers', 'laws' or both")
        if self.samples is not None and self.trackers:
            raise ValueError("'samples' draws servo trials, which score no tracker: leave "
                             "'trackers' out (a rendered source names its tracker)")
        if (self.samples is None) != (not self.sample):
            raise ValueError("give 'samples' (how many trials) and [[sample]] entries "
                             "together")
        if self.samples is None and self.servo.sources is not None:
            raise ValueError("'servo.sources' compares sources over sampled initial poses: "
                             "give 'samples' (or one 'servo.source')")
        check_samples(self.sample)
        return self

    @model_validator(mode="before")
    @classmethod
    def _sampled_renders_nothing(cls, data):
        """A sampled sweep's trackers default to none (it renders nothing)."""
        if isinstance(data, dict) and data.get("samples") is not None \
                and "trackers" not in data:
            data = {**data, "trackers": []}
        return data

    def resolved(self):
        """Every field, defaults filled in, as JSON-ready data (``trackers_file`` only where
        it is given)."""
        data = self.model_dump(mode="json")
        if data["trackers_file"] is None:
            del data["trackers_file"]
        if data["samples"] is None:  # a sweep without samples keeps the hash it had
            for k in ("samples", "sample_seed", "sample", "trials_per_unit"):
                del data[k]
        return data


def conditions(spec):
    """The sampled sweep's conditions in order: ``(label, law, source)``, the label the law
    alone with one source, else "LAW @ SOURCE"."""
    sources = spec.servo.all_sources()
    return [(law if len(sources) == 1 else f"{law} @ {src}", law, src)
            for law in spec.laws for src in sources]


def trackers_file(spec, base_dir):
    """The sweep's trackers file (its ``trax:`` trackers), relative to the spec's folder;
    None when it names none."""
    if spec.trackers_file is None:
        return None
    p = Path(spec.trackers_file)
    return (p if p.is_absolute() else Path(base_dir) / p).resolve()


def parse_sweep_spec(data, source="<sweep spec>"):
    """Validate a sweep spec given as a dict; SpecError naming ``source`` and the field."""
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as err:
        raise SpecError(_format_error(err, source)) from None


def load_sweep_spec(path):
    """A sweep spec from a TOML file: ``(spec, folder of the file)``."""
    from vsreplay.synth.spec import read_spec_data

    path = Path(path)
    return parse_sweep_spec(read_spec_data(path), str(path)), path.resolve().parent


def combinations(spec):
    """The plan's sequences: a list of ``(axis labels dict, axis values dict, seed)``.

    Raises
    ------
    SpecError
        An empty product (a ``subset`` that matches nothing), a subset entry naming an
        unknown axis or label, or more than :data:`MAX_SWEEP_SEQUENCES` sequences.
    """
    import itertools
    import math

    axes = spec.axes
    grids = [list(zip(a.resolved_labels(), a.resolved_values(), strict=True)) for a in axes]
    entries = _subset_indices(spec, axes) if spec.subset is not None else [{}]
    # counted before anything is built: a product of 10^9 is refused at once
    count = sum(math.prod(1 if i in e else len(g) for i, g in enumerate(grids))
                for e in entries) * len(spec.seeds)
    if count > MAX_SWEEP_SEQUENCES:
        raise SpecError(f"sweep '{spec.name}': {count} sequences, more than the limit "
                        f"{MAX_SWEEP_SEQUENCES}")
    trials = count * (spec.samples or 0) * len(spec.laws)
    if trials > MAX_SWEEP_TRIALS:
        raise SpecError(f"sweep '{spec.name}': {trials} servo trials ({count} sequences x "
                        f"{spec.samples} samples x {len(spec.laws)} laws), more than the "
                        f"limit {MAX_SWEEP_TRIALS}")
    chosen = set()
    for e in entries:
        ranges = [[e[i]] if i in e else range(len(g)) for i, g in enumerate(grids)]
        chosen.update(itertools.product(*ranges))
    combos = []
    for idx in sorted(chosen):  # the product's order
        picks = [g[j] for g, j in zip(grids, idx, strict=True)]
        labels = {a.label: lab for a, (lab, _) in zip(axes, picks, strict=True)}
        values = {a.path: val for a, (_, val) in zip(axes, picks, strict=True)}
        combos.append((labels, values))
    out = [(labels, values, seed) for labels, values in combos for seed in spec.seeds]
    if not out:
        raise SpecError(f"sweep '{spec.name}': the plan is empty (no combination of the axes "
                        f"matches 'subset')")
    return out


def _subset_indices(spec, axes):
    """Each ``subset`` entry as {axis position: label position}; SpecError naming the entry
    for an unknown axis or label."""
    known = {a.label: a.resolved_labels() for a in axes}
    position = {a.label: i for i, a in enumerate(axes)}
    out = []
    for i, entry in enumerate(spec.subset):
        picked = {}
        for k, v in entry.items():
            if k not in known:
                raise SpecError(f"subset.{i}: no axis named {k!r}; axes: "
                                f"{', '.join(known) or 'none'}")
            if v not in known[k]:
                raise SpecError(f"subset.{i}.{k}: {v!r} is not one of the axis's labels "
                                f"{known[k]}")
            picked[position[k]] = known[k].index(v)
        out.append(picked)
    return out


def sequence_spec(spec, base_dir, values, seed):
    """The synth ScenarioSpec of one combination (``set``, the axes' values, the seed)."""
    from vsreplay.synth.scenarios import resolve
    from vsreplay.synth.spec import apply_overrides, parse_override, parse_spec, read_spec_data

    name = spec.scenario
    p = Path(name)
    if (p.suffix == ".toml" or "/" in name) and not p.is_absolute():
        name = str(Path(base_dir) / p)
    path = resolve(name)
    data = read_spec_data(path)
    overrides = [parse_override(o) for o in spec.set]
    overrides += [(k.split("."), v) for k, v in values.items()]
    overrides.append((["seed"], int(seed)))
    data = apply_overrides(data, overrides)
    where = f"sweep '{spec.name}' ({path.name} with " + ", ".join(
        [*spec.set, *(f"{k}={v!r}" for k, v in values.items()), f"seed={seed}"]) + ")"
    return parse_spec(data, source=where), path



def toml_value(value):
    """``value`` as a TOML literal for a ``--set`` override (numbers, booleans, strings,
    arrays and tables)."""
    import json

    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return json.dumps(value)


def servo_spec_data(spec, scenario_path, values, seed, law, tracker_file=None, source=None):
    """The servo spec (as data) of one combination's trial of ``law`` on ``source``
    (default the sweep's one source; a rendered source's ``trax:`` tracker defined in
    ``tracker_file``, an absolute path)."""
    from vsreplay.synth.spec import apply_overrides, parse_override

    source = spec.servo.source if source is None else source
    data = {"name": f"{spec.name}-{law}", "scenario": str(scenario_path),
            "scenario_set": [*spec.set, *(f"{k}={toml_value(v)}" for k, v in values.items()),
                             f"seed={int(seed)}"],
            "law": law, "source": source, "robot": spec.servo.robot,
            "seed": int(seed)}
    if tracker_file is not None and source.startswith("rendered"):
        data["trackers_file"] = str(tracker_file)
    return apply_overrides(data, [parse_override(o) for o in spec.servo.set])
