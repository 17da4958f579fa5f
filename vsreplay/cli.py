"""Command line: parse, call one library function, write, map errors to exit codes.

Exit status: 0 success, 1 a failed gate (later issues), 2 bad input (one line
on stderr naming the file, field or frame).
"""

import argparse
import json
import signal
import sys
from pathlib import Path

from vsreplay.errors import InputError, VsreplayError

DEFAULT_SCENARIO = "book-clutter-shadows"
DEFAULT_DEMO_FRAMES = 50


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT like 640x480, got {text!r}") from None
    return w, h


def _parser():
    p = argparse.ArgumentParser(prog="vsreplay", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="the main job on its default: generate the default "
                          "scenario, validate it, write a contact sheet, print a summary")
    demo.add_argument("--scenario", default=DEFAULT_SCENARIO)
    demo.add_argument("--frames", type=int, default=DEFAULT_DEMO_FRAMES)
    demo.add_argument("--out", type=Path, help="dataset folder (default datasets/out/NAME)")

    synth = sub.add_parser("synth", help="generate, validate and inspect datasets")
    ss = synth.add_subparsers(dest="synth_command", required=True)
    ss.add_parser("list", help="list the named scenarios")
    g = ss.add_parser("generate", help="render a scenario into a dataset folder")
    g.add_argument("scenario", help="a catalogue name (see 'synth list') or a SPEC.toml path")
    g.add_argument("--frames", type=int)
    g.add_argument("--seed", type=int)
    g.add_argument("--size", type=_size, help="WIDTHxHEIGHT; intrinsics are scaled to match")
    g.add_argument("--out", type=Path, help="dataset folder (default datasets/out/NAME)")
    g.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a spec field, e.g. --set clutter.density_per_m2=40")
    g.add_argument("--force", action="store_true", help="replace an existing dataset")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    v = ss.add_parser("validate", help="re-hash and check a dataset folder")
    v.add_argument("dataset", type=Path)
    i = ss.add_parser("info", help="summarise a dataset (and draw a contact sheet)")
    i.add_argument("dataset", type=Path)
    i.add_argument("--sheet", type=Path, help="write a contact sheet PNG here")
    i.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _print_summary(s):
    width = max(len(k) for k in s)
    for k, v in s.items():
        if isinstance(v, float):
            v = f"{v:.3f}"
        print(f"  {k:<{width}}  {v}")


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


def _generate(spec, path, out, force=False, quiet=False):
    from tqdm import tqdm

    from vsreplay.synth.generate import generate
    from vsreplay.synth.scenarios import default_output_root

    out = out or default_output_root() / spec.name
    with tqdm(total=spec.frames, desc=f"generate {spec.name}", unit="frame",
              disable=quiet, file=sys.stderr) as bar:
        return generate(spec, out, base_dir=path.parent, force=force,
                        progress=lambda n: bar.update(n - bar.n))


def cmd_list(args):
    from vsreplay.synth.scenarios import list_scenarios

    for name, desc, _ in list_scenarios():
        print(f"{name:<24} {desc}")


def cmd_generate(args):
    from vsreplay.synth.dataset import dataset_summary, open_dataset

    spec, path = _load(args)
    out = _generate(spec, path, args.out, force=args.force, quiet=args.quiet)
    print(f"wrote {out}")
    _print_summary(dataset_summary(open_dataset(out)))


def cmd_validate(args):
    from vsreplay.synth.dataset import open_dataset

    report = open_dataset(args.dataset).validate()
    print(f"{args.dataset}: valid ({report['frames']} frames, {report['files']} files hashed, "
          f"{report['images']} images decoded, {report['truth_columns']} truth columns)")


def cmd_info(args):
    from vsreplay.synth.dataset import dataset_summary, open_dataset

    ds = open_dataset(args.dataset)
    s = dataset_summary(ds)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(f"{args.dataset}:")
        _print_summary(s)
    if args.sheet:
        _write_sheet(ds, args.sheet)
        print(f"contact sheet: {args.sheet}")


def _write_sheet(ds, path):
    import cv2

    from vsreplay.synth.sheet import contact_sheet

    sheet = contact_sheet(ds)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR)):
        raise InputError(f"{path}: cannot write the contact sheet (expected a .png path)")


def cmd_demo(args):
    from vsreplay.synth.dataset import dataset_summary, open_dataset
    from vsreplay.synth.scenarios import load_scenario

    spec, path = load_scenario(args.scenario, [f"frames={args.frames}"])
    out = _generate(spec, path, args.out, force=True)
    ds = open_dataset(out)
    ds.validate()
    sheet = out.parent / f"{out.name}-sheet.png"
    _write_sheet(ds, sheet)
    print(f"dataset: {out} (validated)")
    _print_summary(dataset_summary(ds))
    print(f"contact sheet: {sheet}")


_COMMANDS = {"demo": cmd_demo, "list": cmd_list, "generate": cmd_generate,
             "validate": cmd_validate, "info": cmd_info}


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv=None):
    """Entry point of the ``vsreplay`` command; returns the exit status."""
    args = _parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)  # clean up partial output on kill -TERM
    name = args.synth_command if args.command == "synth" else args.command
    try:
        _COMMANDS[name](args)
    except VsreplayError as e:
        print(f"vsreplay: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("vsreplay: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
