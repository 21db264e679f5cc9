"""Benchmark: ``pbrtex evaluate`` of this checkout against a previous revision, same data, one run.

Target: the evaluation of a thesis-scale dataset (3 textures of ``scenes/thesis.toml``,
408 × 408 px, A/B/C, 28 tilts) at least 3 × faster than the previous implementation, with the
default ``--workers``, and every table the same to its printed precision.

The baseline revision's tree is exported (``git archive REV | tar -x``) into a temporary
folder and both ``python -m pbrtex.cli evaluate DATASET --no-figures`` run with the same
Python, each with its own tree as the working directory (so each imports its own
``pbrtex``; the script checks which one was imported).  ``--rounds`` runs alternate
(baseline, new, baseline, new, ...) so that a change of the machine's load hits both; the
medians of the wall times are compared, and the CPU times (user + system of the process and
its workers) are printed too.  Then every table of the baseline is compared with the new
one: the Markdown files byte for byte (4 significant digits) and the CSV files value by
value as printed (``%.10g``).

Usage::

    .venv/bin/python experiments/bench_evaluate.py DATASET [--baseline-rev REV]
        [--textures T1,T11] [--workers N] [--experiments IDS] [--config JSON] [--rounds 1] [--keep DIR]
        [--figures] [--new-cache none|cold|warm] [--new-cache-config JSON]

``--new-cache warm --new-cache-config '{"recognition": {"standardise": "minmax"}}'`` times a second
evaluation that changes one recognition option, through a cache the untimed first run filled.

``--baseline-rev`` defaults to the merge base of ``HEAD`` and ``main`` (the code before this
branch's changes).  ``--workers`` is passed to the new code only (default: its default).
``--config`` is an evaluation config (JSON text) for the new code only, e.g.
``'{"render_prediction": false}'`` so that it computes the same experiments as a baseline
without rendered predictions; tables that one side has and the other lacks, or that the two
revisions compute differently, are listed as differences (exit status 1).
The dataset is only read.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from study_runs import merge

REPO = Path(__file__).resolve().parents[1]


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=REPO, check=True, capture_output=True, text=True).stdout.strip()


def export_tree(rev: str, dest: Path) -> None:
    """The files of ``rev`` under ``dest`` (git archive | tar -x)."""
    dest.mkdir(parents=True)
    archive = subprocess.Popen(["git", "archive", rev], cwd=REPO, stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(dest)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"git archive {rev} failed")


def imported_from(tree: Path) -> str:
    out = subprocess.run([sys.executable, "-c", "import pbrtex; print(pbrtex.__file__)"], cwd=tree,
                         capture_output=True, text=True, check=True, env=_env(tree))
    return out.stdout.strip()


def _env(tree: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(tree) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def run_timed(cmd: list[str], tree: Path) -> tuple[float, float]:
    """Wall and CPU seconds (the child and its own children) of ``cmd`` run with ``tree``'s code
    (SystemExit with its error output when it fails)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=tree, env=_env(tree), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} (in {tree}) failed:\n{proc.stderr[-3000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def run_evaluate(tree: Path, dataset: Path, out: Path, extra: list[str], figures: bool = False) -> tuple[float, float]:
    """Wall and CPU seconds (this child and its own children) of one evaluate run."""
    cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(dataset), "--out", str(out), "--force",
           *([] if figures else ["--no-figures"]), "--quiet", *extra]
    return run_timed(cmd, tree)


def compare_tables(base: Path, new: Path) -> list[str]:
    """Differences between the tables of two results folders, as printed."""
    problems = []
    names = sorted(p.name for p in base.glob("*.md"))
    missing = [n for n in names if not (new / n).is_file()]
    problems += [f"{n}: missing in the new results" for n in missing]
    for n in names:
        if n in missing:
            continue
        if (base / n).read_bytes() != (new / n).read_bytes():
            problems.append(f"{n}: Markdown differs")
    for p in sorted(base.glob("*.csv")):
        q = new / p.name
        if not q.is_file():
            problems.append(f"{p.name}: missing in the new results")
            continue
        a, b = pd.read_csv(p, dtype=str, keep_default_na=False), pd.read_csv(q, dtype=str, keep_default_na=False)
        if list(a.columns) != list(b.columns) or a.shape != b.shape:
            problems.append(f"{p.name}: columns or shape differ ({a.shape} vs {b.shape})")
            continue
        diff = (a != b).to_numpy()
        if diff.any():
            r, c = map(int, divmod(int(diff.argmax()), diff.shape[1]))
            problems.append(f"{p.name}: {int(diff.sum())} value(s) differ as printed, first row {r} "
                            f"column {a.columns[c]}: {a.iat[r, c]} vs {b.iat[r, c]}")
    return problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--baseline-rev", default=None, help="default: git merge-base HEAD main")
    ap.add_argument("--textures", default=None)
    ap.add_argument("--experiments", default=None)
    ap.add_argument("--workers", type=int, default=None, help="--workers of the new code (default: its default)")
    ap.add_argument("--config", default=None, help="evaluation config (JSON text) of the new code only")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--keep", type=Path, default=None, help="keep both results folders here")
    ap.add_argument("--figures", action="store_true", help="both runs write their figures (default: --no-figures)")
    ap.add_argument("--new-cache", choices=("none", "cold", "warm"), default="none",
                    help="the new code's cache across runs: none (--no-cache, the default), cold (an empty "
                         "folder per round) or warm (a folder filled by one untimed run first, then "
                         "--new-cache-config's change timed: a second evaluation); a baseline without a cache "
                         "ignores it")
    ap.add_argument("--new-cache-config", default=None,
                    help="with --new-cache warm: the config (JSON text) of the timed runs, over --config "
                         "(e.g. a recognition option changed)")
    args = ap.parse_args()

    rev = args.baseline_rev or git("merge-base", "HEAD", "main")
    rev_id = git("rev-parse", "--short", rev)
    head = git("rev-parse", "--short", "HEAD")
    dirty = " (+ uncommitted changes)" if git("status", "--porcelain", "--untracked-files=no") else ""
    common = []
    if args.textures:
        common += ["--textures", args.textures]
    if args.experiments:
        common += ["--experiments", args.experiments]
    new_extra = common + (["--workers", str(args.workers)] if args.workers else [])
    config = None
    if args.config is not None:
        try:
            config = json.loads(args.config)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"--config: not JSON ({exc})") from None
        if not isinstance(config, dict):
            raise SystemExit(f"--config: expected a JSON object, got {args.config!r}")

    tmp = Path(tempfile.mkdtemp(prefix="pbrtex-bench-"))
    try:
        if config is not None:
            (tmp / "config.json").write_text(json.dumps(config))
        config_args = ["--config", str(tmp / "config.json")] if config is not None else []
        base_tree = tmp / "baseline"
        export_tree(rev, base_tree)
        for tree in (base_tree, REPO):
            where = imported_from(tree)
            if not where.startswith(str(tree)):
                raise SystemExit(f"running in {tree} imports pbrtex from {where}")
        out = args.keep or tmp
        times: dict[str, list[tuple[float, float]]] = {"baseline": [], "new": []}
        timed_extra = new_extra + config_args + (["--no-cache"] if args.new_cache == "none" else [])
        if args.new_cache == "warm":
            cache_args = ["--cache", str(tmp / "cache-warm"), "--cache-max-gb", "1000"]
            res = run_evaluate(REPO, args.dataset, tmp / "results-warm-up", new_extra + cache_args + config_args,
                               args.figures)
            print(f"warm-up:  new      wall {res[0]:7.1f} s   cpu {res[1]:7.1f} s (untimed: fills the cache)", flush=True)
            if args.new_cache_config is not None:
                (tmp / "config2.json").write_text(json.dumps(merge(config or {}, json.loads(args.new_cache_config))))
                config_args = ["--config", str(tmp / "config2.json")]
            timed_extra = new_extra + cache_args + config_args
        for k in range(args.rounds):
            for name, tree, extra in (("baseline", base_tree, common), ("new", REPO, timed_extra)):
                if name == "new" and args.new_cache == "cold":
                    extra = extra + ["--cache", str(tmp / f"cache-cold-{k}"), "--cache-max-gb", "1000"]
                res = run_evaluate(tree, args.dataset, out / f"results-{name}", extra, args.figures)
                times[name].append(res)
                print(f"round {k + 1}: {name:8s} wall {res[0]:7.1f} s   cpu {res[1]:7.1f} s", flush=True)
        problems = compare_tables(out / "results-baseline", out / "results-new")
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            shutil.rmtree(tmp / "baseline", ignore_errors=True)

    wb = statistics.median(t[0] for t in times["baseline"])
    wn = statistics.median(t[0] for t in times["new"])
    cb = statistics.median(t[1] for t in times["baseline"])
    cn = statistics.median(t[1] for t in times["new"])
    print(f"\ndataset {args.dataset}; baseline {rev_id}, new {head}{dirty}; python {sys.version.split()[0]}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"baseline: wall {wb:.1f} s, cpu {cb:.1f} s")
    print(f"new:      wall {wn:.1f} s, cpu {cn:.1f} s  (workers: {args.workers or 'default'}; cache {args.new_cache}"
          + (f"; config {json.dumps(config)}" if config is not None else "")
          + (f"; timed runs' change {args.new_cache_config}" if args.new_cache == "warm" and args.new_cache_config
             else "") + ")")
    print(f"speed-up: wall {wb / wn:.2f}x, cpu {cb / cn:.2f}x  (target: wall >= 3x)")
    if problems:
        print(f"\ntables differ ({len(problems)}):")
        for p in problems:
            print(f"  {p}")
        raise SystemExit(1)
    print("tables: every .md identical, every .csv value identical as printed")


if __name__ == "__main__":
    main()
