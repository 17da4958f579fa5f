"""The command line's workflows as library calls: the demo, scoring many datasets, servo
runs with recordings; progress and messages through callbacks."""

import contextlib
from pathlib import Path

from vsreplay.errors import InputError

#: The demo's rendered servo run (its law, source and loop).
DEMO_SERVO = {"law": "hybrid", "source": "rendered:seed",
              "control": {"gain": 1.0, "tolerance": 2e-3, "converge_steps": 10,
                          "max_steps": 250}}


class _Counter:
    """What a progress bar offers the workflows (``update(k)``, ``n``) when there is none."""

    n = 0

    def update(self, k=1):
        self.n += k


@contextlib.contextmanager
def no_bar(desc, total, unit):
    """A progress bar factory that shows nothing."""
    yield _Counter()


def _say_nothing(text):
    pass


def generate_dataset(spec, path, out, *, force=False, allow_outside=False, bar=no_bar):
    """Render ``spec`` (read from ``path``) into ``out`` (default: the output root's
    folder of its name); the folder written."""
    from vsreplay.synth.generate import generate
    from vsreplay.synth.scenarios import default_output_root

    out = out or default_output_root() / spec.name
    with bar(f"generate {spec.name}", spec.frames, "frame") as b:
        return generate(spec, out, base_dir=path.parent, force=force, inputs=[path],
                        progress=lambda n: b.update(n - b.n), allow_outside=allow_outside)


def write_contact_sheet(ds, path):
    """Write the contact sheet of dataset ``ds`` to the PNG file ``path``, atomically."""
    from vsreplay.dataset import encode_png
    from vsreplay.outputs import check_destination, write_file_atomic
    from vsreplay.synth.sheet import contact_sheet

    if Path(path).suffix.lower() != ".png":
        raise InputError(f"--sheet {path}: expected a .png file name, found "
                         f"{Path(path).suffix or 'no suffix'!r}")
    check_destination(path, [ds.path], "--sheet")
    write_file_atomic(path, encode_png(contact_sheet(ds), 6, "default"), inputs=[ds.path],
                      what="contact sheet")


def same_dataset(out, spec):
    """Whether ``out`` is a dataset generated from exactly ``spec`` with the package
    versions installed now (the same bytes a new generation would write)."""
    from vsreplay.dataset import is_dataset, open_dataset
    from vsreplay.synth.generate import generator_packages

    if not is_dataset(out):
        return False
    m = open_dataset(out).manifest
    return m["spec"] == spec.resolved() and \
        m["generator"].get("packages") == generator_packages()


def resolve_trackers(names, trackers_file=None, timeout_s=None):
    """The registry entries of ``names``; two that would share a run folder are refused."""
    from vsreplay.replay.registry import resolve

    if timeout_s is not None and not (0 < timeout_s <= 86400):
        raise InputError(f"--tracker-timeout {timeout_s}: expected seconds in (0, 86400]")
    entries, seen = [], {}
    for name in names:
        entry = resolve(name, trackers_file, timeout_s=timeout_s)
        if entry.label in seen:
            raise InputError(f"--tracker {name!r}: its runs would share the folder "
                             f"'{entry.label}' with --tracker {seen[entry.label]!r}")
        seen[entry.label] = name
        entries.append(entry)
    return entries


def run_labels(datasets):
    """The run folder of each dataset: its folder's name (the same whatever else is
    scored, in this call or another); InputError when two datasets share one."""
    from vsreplay.outputs import single_component

    seen = {}
    for path in datasets:
        label = single_component(Path(path).resolve().name, f"dataset folder name of {path}:")
        if label in seen:
            raise InputError(f"{path}: its runs would go to the same folder '{label}' as "
                             f"those of {seen[label]}; rename one, or score them with "
                             f"different --out")
        seen[label] = path
    return list(seen)


def compiling_notice(entries):
    """The line to show before the seed tracker's kernels compile (first run), or None."""
    from vsreplay.replay.scoring import kernels_cached

    if any(e.name == "seed" for e in entries) and not kernels_cached():
        return "vsreplay: compiling the seed tracker's kernels (first run only, about 10 s)"
    return None


def replay_recorder(ds, out, record):
    """None, or the hook that adds ``recording.rrd`` to a replay run folder being written."""
    if not record:
        return None

    def hook(folder):
        from vsreplay.reports.recording import record_replay_run

        record_replay_run(folder, folder / "recording.rrd", ds.path, check=False,
                          name=Path(out).name, validate=False)
    return hook


def servo_recorder(out, record):
    """None, or the hook that adds ``recording.rrd`` and ``trajectory.tum`` to a servo run
    folder being written."""
    if not record:
        return None

    def hook(folder):
        from vsreplay.reports.exports import servo_tum
        from vsreplay.reports.recording import record_servo_run

        frames = folder / "frames" if (folder / "frames" / "manifest.json").is_file() else None
        record_servo_run(folder, folder / "recording.rrd", frames, check=False,
                         name=Path(out).name, validate=False)
        servo_tum(folder, folder / "trajectory.tum", into_run=True)
    return hook


def _plan_scoring(datasets, entries, out_root, external, replace):
    """The ``(dataset, label, entry)`` jobs of :func:`score_datasets`, every destination
    checked (nothing written yet)."""
    from vsreplay.outputs import check_destination
    from vsreplay.replay.runfolder import check_run_destination

    labels = run_labels(datasets)
    inputs = [*datasets] + ([external[0]] if external else [])
    check_destination(out_root, inputs, "--out")
    jobs = [(path, label, entry) for path, label in zip(datasets, labels, strict=True)
            for entry in entries]
    if external:
        jobs.insert(0, (datasets[0], labels[0], None))
    for _, label, entry in jobs:
        name = external[1] if entry is None else entry.label
        check_run_destination(out_root / label / name, inputs, replace)
    return jobs, inputs


def score_datasets(datasets, trackers, out_root, *, external=None, replace=False,
                   record=False, trackers_file=None, timeout_s=None, bar=no_bar,
                   note=_say_nothing):
    """Score ``trackers`` (and an external results file ``(path, name, format)`` on the
    first dataset) into ``out_root/<dataset folder>/<tracker>``; every destination is
    checked before any work, so a refusal leaves everything as it was. Returns
    ``(scorecard, run folders)``; ``note`` gets the notices (compiling)."""
    from vsreplay.dataset import open_dataset, validate_dataset
    from vsreplay.replay.runfolder import write_scorecard
    from vsreplay.replay.scoring import check_scorable, score_dataset, score_external

    entries = resolve_trackers(trackers, trackers_file, timeout_s)  # bad names fail first
    jobs, inputs = _plan_scoring(datasets, entries, out_root, external, replace)
    opened = {path: open_dataset(path) for path in datasets}
    for ds in opened.values():
        check_scorable(ds)
    if (notice := compiling_notice(entries)) is not None:
        note(notice)
    run_dirs, validated = [], set()
    for path, label, entry in jobs:
        ds = opened[path]
        out = out_root / label / (external[1] if entry is None else entry.label)
        if path not in validated:
            validate_dataset(ds)
            validated.add(path)
        if entry is None:
            score_external(ds, external[0], external[1], out, replace=replace,
                           fmt=external[2])
        else:
            with bar(f"score {entry.label} on {label}", ds.n_frames, "frame") as b:
                score_dataset(ds, entry, out, progress=lambda n, b=b: b.update(n - b.n),
                              replace=replace, before_commit=replay_recorder(ds, out, record))
        run_dirs.append(out)
    return write_scorecard(out_root, run_dirs, inputs=inputs), run_dirs


def score_image_folder(images, init, trackers, out_root, *, init_kind=None, corners=None,
                       fps=25.0, replace=False, trackers_file=None, timeout_s=None,
                       note=_say_nothing):
    """Score ``trackers`` on a plain image folder from the initial contour file ``init``
    into ``out_root/<folder name>/<tracker>``; returns ``(run folders, rows)`` with a
    row ``(tracker name, lost summary)`` per run."""
    from vsreplay.dataset import ImageFolder
    from vsreplay.outputs import check_destination, single_component
    from vsreplay.replay.initcontour import read_init_contour
    from vsreplay.replay.runfolder import check_run_destination, read_run, write_scorecard
    from vsreplay.replay.scoring import lost_summary, score_images

    entries = resolve_trackers(trackers, trackers_file, timeout_s)
    if init is None:
        raise InputError("--images needs --init CONTOUR.txt (one 'u v' line per point)")
    label = single_component(images.resolve().name, f"folder name of --images {images}:")
    inputs = [p for p in (images, init, corners) if p is not None]
    check_destination(out_root, inputs, "--out")
    folder = ImageFolder(images, corners=corners, fps=fps)
    contour = read_init_contour(init, init_kind, size=folder.size)
    for entry in entries:
        check_run_destination(out_root / label / entry.label, inputs, replace)
    if (notice := compiling_notice(entries)) is not None:
        note(notice)
    outs = []
    for entry in entries:
        out = out_root / label / entry.label
        score_images(folder, contour, entry, out, fps=fps, replace=replace, inputs=inputs)
        outs.append(out)
    write_scorecard(out_root, outs, inputs=inputs)
    loaded = [read_run(out) for out in outs]
    return outs, [(run["tracker"]["name"], lost_summary(df)) for run, df in loaded]


def servo_fields(*, source=None, robot=None, gain=None, dt_s=None, max_steps=None,
                 interaction=None, trackers_file=None):
    """The servo spec fields set by command-line flags, as typed ``(path, value)``
    overrides (the ones given)."""
    fields = [(["source"], source), (["robot"], robot), (["control", "gain"], gain),
              (["control", "dt_s"], dt_s), (["control", "max_steps"], max_steps),
              (["control", "interaction"], interaction),
              (["trackers_file"], None if trackers_file is None
               else str(Path(trackers_file).resolve()))]
    return [(path, value) for path, value in fields if value is not None]


def prepare_servo_runs(names, out_root, overrides=(), fields=(), law=None):
    """The ``(spec, base folder, run folder)`` of each servo scenario name (wildcards
    expanded), every input checked before any run."""
    from vsreplay.outputs import check_destination, single_component
    from vsreplay.servo.catalogue import expand_servo_names
    from vsreplay.servo.runs import prepare, replay_run_dir
    from vsreplay.servo.spec import load_servo_spec

    specs = []
    for name in expand_servo_names(names):
        spec, base = load_servo_spec(name, overrides, law=law, fields=fields)
        label = single_component(spec.name, "servo scenario name")
        prepare(spec, base)  # every bad input fails before any run
        specs.append((spec, base, out_root / label))
    check_destination(out_root, [replay_run_dir(sp.source) for sp, *_ in specs
                                 if sp.source.startswith("replay:")], "--out")
    names = [out.name for *_, out in specs]
    if len(set(names)) != len(names):
        raise InputError(f"servo: two scenarios share the name {names}; their runs would share "
                         f"a folder")
    return specs


def run_servo(spec, base, out, *, replace=False, record=False, bar=no_bar):
    """Run one servo spec into ``out``: ``(result, summary)``."""
    from vsreplay.servo.runs import run_to_folder

    with bar(f"servo {spec.name}", spec.control.max_steps, "step") as b:
        result, summary, _ = run_to_folder(spec, base, out, replace=replace,
                                           progress=b.update,
                                           before_commit=servo_recorder(out, record))
    return result, summary


def demo_dataset(spec, path, out, *, force=False, bar=no_bar, say=_say_nothing):
    """The demo's dataset in ``out``: reused when it was generated from the same spec and
    its files are as they were written, else rendered (again); validated."""
    from vsreplay.dataset import open_dataset, validate_dataset
    from vsreplay.outputs import digest_problem, record_digest

    same = same_dataset(out, spec)
    changed = same and digest_problem(out)
    if not force and same and not changed:
        say(f"dataset: {out} exists, generated from the same spec, its files as they were "
            f"written (use --force to render it again)")
    else:
        if changed:
            say(f"dataset: {out} rendered again: {changed}")
        out = generate_dataset(spec, path, out, force=force or bool(changed), bar=bar)
        record_digest(out)
    ds = open_dataset(out)
    validate_dataset(ds)
    return ds


def demo_servo(spec, path, root, *, bar=no_bar, say=_say_nothing):
    """The demo's rendered servo run: the hybrid law on the scenario's scene, each step
    rendered and tracked by the seed tracker, from the trajectory's first pose to its
    desired one; None (said) when the scenario's trajectory has no such ends."""
    from vsreplay.clitext import servo_line
    from vsreplay.servo.spec import parse_servo_spec

    if spec.trajectory.kind not in ("geodesic", "keyframes"):
        say(f"servo: skipped (scenario '{spec.name}' has a '{spec.trajectory.kind}' "
            f"trajectory, no initial and desired poses)")
        return None
    sspec = parse_servo_spec({"name": f"{spec.name}-hybrid-rendered", "scenario": str(path),
                              "description": "vsreplay demo: the hybrid law (Li, Chaumette "
                              "& Tahri) on the demo scene, every step rendered and tracked",
                              **DEMO_SERVO}, "the demo's servo run")
    out = root / sspec.name
    result, summary = run_servo(sspec, path.parent, out, replace=True, record=True, bar=bar)
    say(servo_line(sspec, result, summary, out))
    return out


def run_demo(scenario, frames, out=None, runs=None, *, force=False, bar=no_bar,
             say=_say_nothing, note=_say_nothing):
    """The main job on its default: generate ``scenario`` (``frames`` frames) into ``out``
    (or reuse it), draw its contact sheet, score the seed tracker and ECC on it with
    recordings, run the rendered servo demo, write the report; its path. ``say`` gets
    each result as it comes, ``note`` the notices (compiling)."""
    from vsreplay.clitext import scorecard_table, summary_lines
    from vsreplay.dataset import dataset_summary
    from vsreplay.reports.html import write_report
    from vsreplay.synth.scenarios import default_output_root, load_scenario

    spec, path = load_scenario(scenario, [f"frames={frames}"])
    out = out or default_output_root() / spec.name
    ds = demo_dataset(spec, path, out, force=force, bar=bar, say=say)
    runs_root = out.parent / "runs" if runs is None else runs
    sheet = out.parent / f"{out.name}-sheet.png"
    write_contact_sheet(ds, sheet)
    say(f"dataset: {out} (validated)\n{summary_lines(dataset_summary(ds))}\n"
        f"contact sheet: {sheet}")
    card, run_dirs = score_datasets([out], ["seed", "ecc"], runs_root, replace=True,
                                    record=True, bar=bar, note=note)
    say(scorecard_table(card))
    servo_dir = demo_servo(spec, path, runs_root / "servo", bar=bar, say=say)
    report = runs_root / f"{spec.name}-report.html"
    write_report(run_dirs + ([servo_dir] if servo_dir else []), report)
    say(f"report: {report}")
    return report
