"""The `meta/robodreamer_components.json` side file of a LeRobotDataset.

RoboDreamer trains on the parsed components of each instruction. Every dataset this project writes (the
tabletop demonstrations, converted RT-1) stores them beside LeRobot's own metadata so that they travel
with the dataset to and from the Hub, and so that a change of parser is visible (``parser_version``).

File layout::

    {"parser_version": "rules-2", "tasks": {"move red block near blue block": ["move red block", "near blue block"], ...}}
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

COMPONENTS_FILE = "meta/robodreamer_components.json"


def components_for_tasks(tasks: Iterable[str]) -> dict[str, list[str]]:
    """Parse every distinct task string. Returns {task: components} in first-seen order."""
    from lerobot_robodreamer.language import parse_instruction

    table: dict[str, list[str]] = {}
    for task in tasks:
        if task not in table:
            table[task] = parse_instruction(task)
    return table


def write_components_file(dataset_root: str | Path, tasks: Iterable[str]) -> Path:
    """Write (atomically: temp file + rename) the side file for `tasks` under `dataset_root/meta/`."""
    from lerobot_robodreamer.language import PARSER_VERSION

    path = Path(dataset_root) / COMPONENTS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"parser_version": PARSER_VERSION, "tasks": components_for_tasks(tasks)}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=2, ensure_ascii=False) + "\n")
    os.replace(tmp, path)
    return path


def read_components_file(dataset_root: str | Path) -> dict[str, list[str]]:
    """Read {task: components} from a dataset root; raises FileNotFoundError naming the expected path."""
    path = Path(dataset_root) / COMPONENTS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"No parsed-components side file at {path}; expected one written by write_components_file().")
    payload = json.loads(path.read_text())
    if not isinstance(payload.get("tasks"), dict):
        raise ValueError(f"{path} is not a components file: expected a 'tasks' mapping, got keys {sorted(payload)}.")
    return {str(k): list(v) for k, v in payload["tasks"].items()}
