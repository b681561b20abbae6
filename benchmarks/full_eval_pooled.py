"""The shipped checkpoints' lerobot-eval success pooled over the README's four episode sets (issue 19): seeds from 1000,
2000 and 3000, and seeds from 1000 with each instruction's own layouts (`--env.layout_seed=instruction`).

    python benchmarks/full_eval_pooled.py robodreamer_tabletop_cpu monolithic_tabletop_cpu [--results DIR ...] [--sets ...]
        [--results-of NAME DIR ...] [--plot docs/results/full_eval.png]

Each set's report is the one `benchmarks/recipes/full_eval_cpu.sh` wrote (its "command" says how):
DIR/full_eval_NAME.json, DIR/seed2000/full_eval_NAME_seed2000.json, DIR/seed3000/full_eval_NAME_seed3000.json and
DIR/layout_seed/full_eval_NAME_layouts.json. Several DIRs (one per training seed, e.g. benchmarks/results and
benchmarks/results/wm_loop_states/seed1) are pooled together. Prints each checkpoint's per-set counts and the pooled
rate with its 95 % Wilson interval, then composed / monolithic on test_unseen when both are named; `--by-type` adds the
pooled success per instruction type (move, push, pick from bowl, into bowl, stacking: "on"). `--sets` pools fewer
sets (e.g. `--sets 1000 2000` for a row evaluated on two). `--results-of NAME DIR ...` reads one checkpoint's reports
from its own folders (a row trained by another recipe, e.g. Image-BC at the equal budget); `--plot` draws the pooled
rows' success bars with their intervals (needs matplotlib, the `results` extra). Every report pooled, and every row
compared, must come from one grasp rule of the env (a report's "grasp_rule"; "open_gap" for one written before session
42 recorded it), or the script stops and names them. The episodes of one
set are not independent (instructions of one template share a layout at each seed), so the interval is too narrow.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tabletop_results import rate

from lerobot_robodreamer.envs.split import split_instructions

RESULTS = Path(__file__).resolve().parent / "results"
SETS = {"1000": "full_eval_{}.json", "2000": "seed2000/full_eval_{}_seed2000.json",
        "3000": "seed3000/full_eval_{}_seed3000.json", "1000 own layouts": "layout_seed/full_eval_{}_layouts.json"}
SET_NAMES = {"1000": "1000", "2000": "2000", "3000": "3000", "layouts": "1000 own layouts"}  # --sets -> SETS' label
SPLITS = ("test_unseen", "test_seen")
LEGACY_GRASP_RULE = "open_gap"  # the env's only grasp rule before session 42, whose reports do not name it


def grasp_rule(reports: dict[str, dict], what: str) -> str:
    """The one grasp rule the `reports` ({label: report}) were evaluated under; SystemExit naming them if several."""
    rules = {label: r.get("grasp_rule", LEGACY_GRASP_RULE) for label, r in reports.items()}
    if len(set(rules.values())) > 1:
        raise SystemExit(f"{what}: the reports come from different grasp rules of the env ({rules}); success under "
                         "one rule does not pool or compare with the other (docs/results.md, session 42).")
    return next(iter(rules.values()))


def instruction_type(instruction) -> str:
    """The README's instruction types: stacking ("on"), into bowl, else the verb (move, push, pick)."""
    if instruction.relation == "on":
        return "stacking"
    return "into bowl" if instruction.relation == "into bowl" else instruction.verb


def load_reports(name: str, folders: list[Path], sets: list[str] | None = None) -> dict[str, dict]:
    """{label: report} for the sets (SETS' labels; default all four) of every folder; a set's label gets its folder's
    name when there are several folders."""
    reports = {}
    for folder in folders:
        for label in sets or SETS:
            pattern = SETS[label]
            path = Path(folder) / pattern.format(name)
            if not path.is_file():
                raise SystemExit(f"{path} is missing: expected full_eval_cpu.sh's report of {name} on seeds {label} "
                                 "(the commands are in docs/reproduce.md, 'The evaluation').")
            reports[f"{Path(folder).name}: {label}" if len(folders) > 1 else label] = json.loads(path.read_text())
    return reports


def pooled(name: str, folders: list[Path], sets: list[str] | None = None) -> dict[str, dict]:
    """{split: {"sets": {label: (k, n)}, **rate(k, n)}} over the sets (default all four) of every folder."""
    reports = load_reports(name, folders, sets)
    out = {}
    for split in SPLITS:
        try:
            sets = {label: (r[split]["success"]["successes"], r[split]["success"]["n"]) for label, r in reports.items()}
        except KeyError as missing:
            raise SystemExit(f"a report of {name} has no {split} success ({missing}): expected full_eval_cpu.sh's "
                             "report of both sets.") from None
        out[split] = {"sets": sets, **rate(sum(k for k, _ in sets.values()), sum(n for _, n in sets.values()))}
    out["grasp_rule"] = grasp_rule(reports, name)
    return out


def by_type(name: str, folders: list[Path], sets: list[str] | None = None) -> dict[str, dict[str, tuple[int, int]]]:
    """{split: {instruction type: (successes, episodes)}} over the sets (default all four) of every folder, from each
    report's per-instruction successes ("succeeded", which omits instructions with none) and its episodes per
    instruction."""
    reports = load_reports(name, folders, sets)
    out = {}
    for split in SPLITS:
        counts: dict[str, list[int]] = {}
        for label, report in reports.items():
            succeeded, per = report[split].get("succeeded"), report.get("episodes_per_instruction")
            if succeeded is None or per is None:
                raise SystemExit(f"{name}'s report on seeds {label} has no per-instruction successes: expected "
                                 "full_eval_cpu.sh's report, with 'succeeded' and 'episodes_per_instruction'.")
            for instruction in split_instructions(split):
                k_n = counts.setdefault(instruction_type(instruction), [0, 0])
                k_n[0] += succeeded.get(instruction.text, 0)
                k_n[1] += per
        out[split] = {kind: (k, n) for kind, (k, n) in counts.items()}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="+", help="checkpoint names as full_eval_cpu.sh's NAME (e.g. robodreamer_tabletop_cpu)")
    ap.add_argument("--results", type=Path, nargs="+", default=[RESULTS],
                    help="the folder(s) holding the reports (default benchmarks/results); several are pooled")
    ap.add_argument("--by-type", action="store_true", help="also the pooled success per instruction type")
    ap.add_argument("--sets", nargs="+", choices=list(SET_NAMES), default=list(SET_NAMES),
                    help="the episode sets to pool (default all four; layouts: seeds from 1000, each instruction's own)")
    ap.add_argument("--results-of", nargs="+", action="append", default=[], metavar=("NAME", "DIR"),
                    help="one checkpoint's own folder(s), in place of --results for it (repeatable); NAME is added "
                         "to the names if absent")
    ap.add_argument("--plot", type=Path, default=None, help="also draw the pooled success bars here (needs matplotlib)")
    args = ap.parse_args()
    sets = [SET_NAMES[s] for s in args.sets]
    folders = {name: args.results for name in args.names}
    for entry in args.results_of:
        if len(entry) < 2:
            raise SystemExit(f"--results-of {' '.join(entry)}: expected a checkpoint name, then at least one folder")
        folders[entry[0]] = [Path(d) for d in entry[1:]]
    table = {name: pooled(name, dirs, sets) for name, dirs in folders.items()}
    rule = grasp_rule({name: {"grasp_rule": splits.pop("grasp_rule")} for name, splits in table.items()}, "the rows")
    print(f"the env's grasp rule: {rule}")
    for name, splits in table.items():
        for split, p in splits.items():
            counts = ", ".join(f"{label}: {k}/{n}" for label, (k, n) in p["sets"].items())
            low, high = p["ci95"]
            print(f"{name} {split}: {p['successes']}/{p['n']} ({100 * p['rate']:.1f} %, [{100 * low:.1f}, {100 * high:.1f}]) "
                  f"over seeds {counts}")
        if args.by_type:
            for split, kinds in by_type(name, folders[name], sets).items():
                print(f"  {split} by type: " + ", ".join(f"{kind} {k}/{n}" for kind, (k, n) in kinds.items()))
    if {"robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"} <= table.keys():
        composed, mono = (table[n]["test_unseen"]["rate"] for n in ("robodreamer_tabletop_cpu", "monolithic_tabletop_cpu"))
        print(f"composed / monolithic on test_unseen: {composed / mono:.2f}x" if mono else "monolithic at 0 %: no ratio")
    if args.plot:
        from full_eval_table import plot

        plot({name: {split: {"success": p} for split, p in splits.items()} for name, splits in table.items()}, args.plot,
             title="every instruction, pooled over episode sets and training seeds, 95 % Wilson intervals")
        print("wrote", args.plot)


if __name__ == "__main__":
    main()
