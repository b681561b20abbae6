"""How much one seed's layout decides the outcome of every colour-swapped instruction (session 33).

    python benchmarks/results/layout_seed/clusters.py   # -> clusters.txt beside it

Reads the shipped composed checkpoint's own episodes (side A) of two paired runs, at seeds from 1000 and 3000
(benchmarks/results/loop_paired/s33_replan8[_seed3000]_<set>.json; A is the checkpoint as shipped in session 32).
A cluster is (episode set, instruction template with the colours blanked, seed): with layout_seed="episode" its
episodes share one geometry. Reports the intraclass correlation of success (one-way ANOVA estimator), the design
effect 1 + (m - 1) ICC, and a permutation test of within-cluster agreement with the seeds shuffled within each
instruction (2,000 permutations).
"""

from __future__ import annotations

import json
import random
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RUNS = HERE.parent / "loop_paired"
COLOURS = r"\b(red|green|blue|yellow)\b"


def episodes(split: str) -> list[tuple[str, str, int, int]]:
    """(episode set, instruction, seed, success of A) for both episode sets of `split`."""
    rows = []
    for name in (f"s33_replan8_{split}", f"s33_replan8_seed3000_{split}"):
        for e in json.loads((RUNS / f"{name}.json").read_text())["episodes"]:
            rows.append((name, e["instruction"], e["seed"], int(e["a"])))
    return rows


def clusters(rows) -> list[np.ndarray]:
    groups = defaultdict(list)
    for run, text, seed, success in rows:
        groups[(run, re.sub(COLOURS, "C", text), seed)].append(success)
    return [np.array(g) for g in groups.values()]


def icc(groups: list[np.ndarray]) -> tuple[float, float]:
    """(intraclass correlation, design effect) of success over the clusters."""
    n, k = sum(len(g) for g in groups), len(groups)
    p = sum(g.sum() for g in groups) / n
    between = sum(len(g) * (g.mean() - p) ** 2 for g in groups) / (k - 1)
    within = sum(((g - g.mean()) ** 2).sum() for g in groups) / (n - k)
    m0 = (n - sum(len(g) ** 2 for g in groups) / n) / (k - 1)
    rho = (between - within) / (between + (m0 - 1) * within)
    mean_size = sum(len(g) ** 2 for g in groups) / n
    return rho, 1 + (mean_size - 1) * rho


def agreement(groups: list[np.ndarray]) -> float:
    """Sum over clusters of size x the fraction of its episode pairs with the same outcome."""
    total = 0.0
    for g in groups:
        n, s = len(g), g.sum()
        if n > 1:
            total += (s * (s - 1) + (n - s) * (n - s - 1)) / (n - 1)
    return total


def permutation_test(rows, permutations: int = 2000, seed: int = 0) -> tuple[float, float, float, float]:
    """(observed agreement, null mean, null sd, p) with seeds shuffled within each (episode set, instruction)."""
    observed = agreement(clusters(rows))
    by_instruction = defaultdict(list)
    for row in rows:
        by_instruction[row[:2]].append(row)
    rng, null = random.Random(seed), []
    for _ in range(permutations):
        shuffled = []
        for group in by_instruction.values():
            seeds = [r[2] for r in group]
            rng.shuffle(seeds)
            shuffled += [(r[0], r[1], s, r[3]) for r, s in zip(group, seeds)]
        null.append(agreement(clusters(shuffled)))
    null = np.array(null)
    return observed, float(null.mean()), float(null.std()), float((null >= observed).mean())


def main() -> str:
    lines = []
    for split in ("test_seen", "test_unseen"):
        rows = episodes(split)
        rho, effect = icc(clusters(rows))
        lines.append(f"{split}: {len(rows)} episodes, {len(clusters(rows))} clusters, ICC {rho:.2f}, design effect {effect:.2f}")
    both = episodes("test_seen") + episodes("test_unseen")
    observed, mean, sd, p = permutation_test(both)
    lines.append(f"both sets: within-cluster agreement {observed:.0f} against {mean:.0f} +- {sd:.0f} with seeds "
                 f"shuffled (p = {p:.4f} over 2000 permutations)")
    text = "\n".join(lines) + "\n"
    (HERE / "clusters.txt").write_text(text)
    return text


if __name__ == "__main__":
    print(main(), end="")
