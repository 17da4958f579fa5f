"""Write the tables of the papers' claims as domains from finished sampled sweeps.

    .venv/bin/python scripts/domain_tables.py SWEEP_DIR ... [--out docs/benchmarks]

Per sweep: each condition's counted trials, success rate and the rates of the outcomes
the claims are about (out of view, joint limit, local minimum, lost), each with its exact
95 % interval, the joint that came closest to its limit most often among the joint-limit
trials, and McNemar's test of every pair of conditions. Into
``docs/benchmarks/domain-claims.md`` (and ``.json``) with the commit, date and machine, as
the benchmarks write theirs: no figure of docs/domains.md is copied by hand.
"""

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from provenance import write_tables  # noqa: E402

from vsreplay.sweeps.run import read_domain, read_sweep  # noqa: E402

OUTCOMES = ("out_of_view", "joint_limit", "local_minimum", "lost")


def _pct(r):
    if r is None or r.get("rate") is None:
        return None
    return f"{100 * r['rate']:.1f} [{100 * r['low']:.1f}, {100 * r['high']:.1f}]"


def condition_rows(doc, df):
    rows = []
    for cond, s in doc["domain_statistics"]["laws"].items():
        g = df[(df["condition"] == cond) & (df["outcome"] == "joint_limit")]
        joint = g["closest_joint"].mode()
        rows.append({"condition": cond, "counted": s["counted"],
                     "invalid": s["trials"] - s["counted"],
                     "success": _pct(s["success"]),
                     **{o: _pct(s["rates"][o]) for o in OUTCOMES},
                     "joint": joint.iloc[0] if len(joint) else None})
    return rows


def pair_rows(doc):
    return [{"a": p["a"], "b": p["b"], "n": p["success"]["n"],
             "a_only": p["success"]["a_only"], "b_only": p["success"]["b_only"],
             "p": p["success"]["p"]} for p in doc["domain_statistics"]["pairs"]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--out", help="where to write the tables (default docs/benchmarks)")
    args = ap.parse_args()
    sections = []
    for path in args.sweeps:
        doc, _ = read_sweep(path)
        df = read_domain(path)
        spec = doc["spec"]
        sources = spec["servo"].get("sources") or [spec["servo"]["source"]]
        head = (f"{doc['name']}: {spec['samples']} initial poses, robot "
                f"{spec['servo']['robot']}, sources {', '.join(sources)}")
        sections.append((head + " — rates in % of the counted trials, [95 % exact interval]",
                         [("condition", "condition"), ("counted", "counted"),
                          ("invalid", "invalid starts"), ("success", "success"),
                          *((o, o.replace("_", " ")) for o in OUTCOMES),
                          ("joint", "joint at its limit (most often)")],
                         condition_rows(doc, df)))
        sections.append((f"{doc['name']}: conditions on the same poses (McNemar's exact test)",
                         [("a", "a"), ("b", "b"), ("n", "paired trials"),
                          ("a_only", "only a converged"), ("b_only", "only b converged"),
                          ("p", "p")], pair_rows(doc)))
    command = "python scripts/domain_tables.py " + " ".join(sys.argv[1:])
    md = write_tables("domain-claims", "The papers' claims as convergence domains", sections,
                      command, notes=["The sweeps: datasets/sweeps/domain-*.toml; what each "
                                      "outcome means: docs/domains.md."], out_dir=args.out)
    print(f"wrote {md}")


if __name__ == "__main__":
    main()
