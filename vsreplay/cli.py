"""Command line: parse, call one library function, write, map errors to exit codes.

Exit status: 0 success, 1 a failed gate (or a sweep unit whose files changed, under
``sweep --verify``), 2 bad input (one line on stderr naming the file, field or frame).
"""

import contextlib
import json
import os
import sys
from pathlib import Path

from vsreplay import clitext
from vsreplay.cliargs import DEFAULT_DEMO_FRAMES, DEFAULT_SCENARIO, build_parser
from vsreplay.errors import InputError, VsreplayError

__all__ = ["DEFAULT_DEMO_FRAMES", "DEFAULT_SCENARIO", "main"]


def _bars(quiet=False, leave=False):
    """A progress bar factory for the library's workflows: tqdm on stderr (none when
    ``quiet``; tqdm's own choice, a terminal or not, otherwise)."""
    @contextlib.contextmanager
    def bar(desc, total, unit):
        from tqdm import tqdm

        with tqdm(total=total, desc=desc, unit=unit, disable=True if quiet else None,
                  file=sys.stderr, leave=leave) as b:
            yield b
    return bar


def _note(text):
    print(text, file=sys.stderr)


def _load(args):
    from vsreplay.synth.generate import with_image_size
    from vsreplay.synth.scenarios import load_scenario

    overrides = list(args.overrides)
    if args.frames is not None:
        overrides.append(f"frames={args.frames}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    spec, path = load_scenario(args.scenario, overrides)
    if args.size is not None:
        spec = with_image_size(spec, *args.size)
    return spec, path


def cmd_list(args):
    from vsreplay.synth.scenarios import list_scenarios

    for name, desc, _ in list_scenarios():
        print(f"{name:<24} {desc}")


def cmd_generate(args):
    from vsreplay.dataset import dataset_summary, open_dataset
    from vsreplay.jobs import generate_dataset

    spec, path = _load(args)
    out = generate_dataset(spec, path, args.out, force=args.force, bar=_bars(args.quiet),
                           allow_outside=args.allow_outside_files)
    print(f"wrote {out}")
    print(clitext.summary_lines(dataset_summary(open_dataset(out))))


def cmd_validate(args):
    from vsreplay.dataset import open_dataset, validate_dataset

    report = validate_dataset(open_dataset(args.dataset))
    print(f"{args.dataset}: valid ({report['frames']} frames, {report['files']} files hashed, "
          f"{report['images']} images decoded, {report['truth_columns']} truth columns)")


def cmd_info(args):
    from vsreplay.dataset import dataset_summary, open_dataset
    from vsreplay.jobs import write_contact_sheet

    ds = open_dataset(args.dataset)
    s = dataset_summary(ds)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(f"{args.dataset}:\n{clitext.summary_lines(s)}")
    if args.sheet:
        write_contact_sheet(ds, args.sheet)
        print(f"contact sheet: {args.sheet}")


def cmd_demo(args):
    from vsreplay.jobs import run_demo

    run_demo(args.scenario, args.frames, args.out, args.runs, force=args.force,
             bar=_bars(), say=print, note=_note)


def _external(args, trackers):
    """``(results file, name, format)`` of ``score --external``, checked; or None."""
    from vsreplay.jobs import resolve_trackers
    from vsreplay.outputs import single_component

    if args.external is None:
        return None
    if len(args.datasets) != 1:
        raise InputError(f"--external: give exactly one dataset, found {len(args.datasets)}")
    name = single_component(args.name, "--name")
    if name in [e.label for e in resolve_trackers(trackers, args.trackers_file)]:
        raise InputError(f"--name {name!r}: also given as --tracker; the runs would share "
                         f"one folder, choose another --name")
    return args.external, name, args.results_format


def cmd_score(args):
    from vsreplay.jobs import score_datasets, score_image_folder

    if args.images is not None:
        _, rows = score_image_folder(
            args.images, args.init, args.trackers or ["seed", "ecc"], args.out,
            init_kind=args.init_kind, corners=args.corners, fps=args.fps, replace=args.force,
            trackers_file=args.trackers_file, timeout_s=args.tracker_timeout, note=_note)
        print(clitext.image_runs_table(rows))
        print(f"runs: {args.out} (scorecard.json)")
        return
    if not args.datasets:
        raise InputError("score: give dataset folders, or --images DIR --init CONTOUR.txt")
    trackers = args.trackers or ([] if args.external is not None else ["seed", "ecc"])
    card, _ = score_datasets(args.datasets, trackers, args.out,
                             external=_external(args, trackers), replace=args.force,
                             record=args.record, trackers_file=args.trackers_file,
                             timeout_s=args.tracker_timeout, bar=_bars(), note=_note)
    print(clitext.scorecard_table(card))
    print(f"runs: {args.out} (scorecard.json)")


def cmd_sweep(args):
    from vsreplay.outputs import single_component
    from vsreplay.sweeps.run import check_sweep_destination, estimate, plan_sweep, run_sweep
    from vsreplay.sweeps.spec import load_sweep_spec

    if args.workers < 1:
        raise InputError(f"--workers: expected at least 1, found {args.workers}")
    spec, base = load_sweep_spec(args.spec)
    out = args.out or Path("sweeps") / single_component(spec.name, "sweep name")
    if args.verify:
        return _verify_sweep(spec, base, out, args.allow_outside_files)
    jobs = plan_sweep(spec, base, args.allow_outside_files)
    check_sweep_destination(out, spec, [args.spec])
    print(clitext.sweep_plan_text(spec.name, estimate(jobs)))
    if args.dry_run:
        print(clitext.sweep_jobs_text(jobs))
        if args.scheduler:
            _print_workers(args.scheduler, jobs, out)
        return
    what = "unit" if any(j["domain"] for j in jobs) else "sequence"
    with _bars(args.quiet, leave=True)(f"sweep {spec.name}", len(jobs), what) as bar:
        doc = run_sweep(spec, base, out, workers=args.workers, scheduler=args.scheduler,
                        progress=lambda rows: bar.update(1), inputs=[args.spec],
                        allow_outside=args.allow_outside_files)
    print(clitext.sweep_done_text(spec.name, doc, out))


def _verify_sweep(spec, base, out, allow_outside):
    """``sweep --verify``: each unit against its digest; exit 1 if any is not as written."""
    from vsreplay.sweeps.run import verify_sweep

    if not out.is_dir():
        raise InputError(f"sweep folder {out}: does not exist; nothing to verify")
    results = verify_sweep(spec, base, out, allow_outside)
    print(clitext.verify_text(spec.name, results))
    return 1 if any(p is not None for *_, p in results) else 0


def _print_workers(address, jobs, out):
    """The workers the scheduler sees and whether each can run this sweep."""
    from vsreplay.sweeps.run import cluster_workers, connect

    client = connect(address)
    try:
        root = (out / "units") if (out / ".vsreplay-sweep").is_file() else None
        workers = cluster_workers(client, jobs[0]["versions"] if jobs else None, root)
    finally:
        client.close()
    print(clitext.workers_text(workers, root is not None))


def _export_vot(args):
    from vsreplay.reports.vot_export import export_vot

    if args.out is not None or len(args.paths) < 3:
        raise InputError("export vot: expected 'vsreplay export vot DATASET ... OUT' (the "
                         "VOT dataset folder to write last, no --out)")
    *datasets, out = args.paths[1:]
    for name, frames in export_vot(datasets, out, replace=args.force):
        print(f"vot {name}: {frames} frames -> {out / name}")
    print(f"VOT dataset: {out} (list.txt)")


def cmd_export(args):
    if str(args.paths[0]) == "vot":
        return _export_vot(args)
    if args.out is None:
        raise InputError("export: --out DIR is required (or 'export vot DATASET ... OUT')")
    from vsreplay.reports.exports import export_files

    for kind, path, target in export_files(args.paths, args.out, replace=args.force):
        print(f"{kind} {path} -> {target}")


def _runs_and_sweeps(paths):
    """Sweep folders as they are, and the run folders given or below the other paths."""
    from vsreplay.replay.runfolder import find_runs
    from vsreplay.sweeps.run import is_sweep

    sweeps = [p for p in paths if is_sweep(p)]
    others = [p for p in paths if not is_sweep(p)]
    return (find_runs(others) if others else []), sweeps


def cmd_report(args):
    from vsreplay.reports.html import write_report

    runs, sweeps = _runs_and_sweeps(args.runs)
    with _bars()(f"report {args.out.name}", len(runs), "run") as bar:
        write_report([*runs, *sweeps], args.out, progress=bar.update)
    what = [f"{len(runs)} runs"] if runs else []
    what += [f"{len(sweeps)} sweep" + ("s" if len(sweeps) != 1 else "")] if sweeps else []
    print(f"report: {args.out} ({', '.join(what)})")


def cmd_gate(args):
    from vsreplay.outputs import check_destination
    from vsreplay.reports.gate import load_gate_config, run_gate
    from vsreplay.reports.gate_output import format_text, write_junit, write_markdown

    found, sweeps = _runs_and_sweeps(args.runs)
    runs = [*found, *sweeps]
    inputs = [*runs, args.config] + ([args.baseline] if args.baseline else [])
    outs = [(p, w) for p, w in ((args.junit, "--junit"), (args.markdown, "--markdown")) if p]
    for p, what in outs:
        check_destination(p, inputs, what)
    if len(outs) == 2 and outs[0][0].resolve() == outs[1][0].resolve():
        raise InputError(f"--junit and --markdown: both are {args.junit}; give two files")
    config = load_gate_config(args.config)
    result = run_gate(runs, config, baseline_dir=args.baseline, any_baseline=args.any_baseline)
    if args.junit:
        write_junit(result, args.junit, inputs)
    if args.markdown:
        write_markdown(result, args.markdown, inputs)
    print(format_text(result))
    return result.exit_code


def cmd_servo(args):
    if args.scenarios == ["list"]:
        print(clitext.servo_catalogue_text())
        return
    from vsreplay.jobs import prepare_servo_runs, run_servo, servo_fields

    fields = servo_fields(source=args.source, robot=args.robot, gain=args.gain, dt_s=args.dt,
                          max_steps=args.steps, interaction=args.interaction,
                          trackers_file=args.trackers_file)
    specs = prepare_servo_runs(args.scenarios, args.out, args.overrides, fields, law=args.law)
    for spec, base, out in specs:
        quiet = args.quiet or not spec.source.startswith("rendered")
        result, summary = run_servo(spec, base, out, replace=args.force, record=args.record,
                                    bar=_bars(quiet))
        print(clitext.servo_line(spec, result, summary, out))
    print(f"servo runs: {args.out} ({len(specs)} run folder{'s' if len(specs) != 1 else ''}"
          f"; vsreplay report {args.out} --out REPORT.html draws them)")


def cmd_trackers(args):
    from vsreplay.replay.registry import OUTPUTS, list_trackers

    print(clitext.trackers_text(list_trackers(args.trackers_file), OUTPUTS))


_COMMANDS = {"demo": cmd_demo, "trackers": cmd_trackers, "score": cmd_score,
             "report": cmd_report, "gate": cmd_gate,
             "servo": cmd_servo, "export": cmd_export, "sweep": cmd_sweep,
             "list": cmd_list, "generate": cmd_generate,
             "validate": cmd_validate, "info": cmd_info}


def main(argv=None):
    """Entry point of the ``vsreplay`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    from vsreplay.outputs import interrupt_on_sigterm, interrupted

    interrupt_on_sigterm()  # clean up partial output on kill -TERM
    name = args.synth_command if args.command == "synth" else args.command
    try:
        rc = _COMMANDS[name](args)
    except KeyboardInterrupt:
        print("vsreplay: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader left (| head): no traceback, the shell's status
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except BaseException as e:
        if interrupted():  # what the interruption broke on its way out
            print("vsreplay: interrupted", file=sys.stderr)
            return 130
        if isinstance(e, VsreplayError):
            print(f"vsreplay: error: {e}", file=sys.stderr)
            return 2
        raise
    return rc or 0


if __name__ == "__main__":
    sys.exit(main())
