"""Keep LeRobot's start quiet where torchcodec is installed but cannot load (no system FFmpeg).

`lerobot[dataset]` installs torchcodec, whose shared libraries need FFmpeg 4-8 from the system. Without it,
LeRobot's `get_safe_default_video_backend()` (the default of `--dataset.video_backend`, evaluated when every
`lerobot-train` parses its config) imports torchcodec, catches the error and logs it: a traceback of about
100 lines, then "Falling back to 'pyav'". Our plugin is imported before that parse, so it tries the import
once itself and, if it fails, marks torchcodec as absent (`sys.modules["torchcodec"] = None`, the standard
way to block an import). LeRobot then takes its other branch: one line, "'torchcodec' is not available in
your platform, falling back to 'pyav'". Nothing changes where torchcodec loads. `python -c "import torchcodec"`
shows the full error.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import sys

logger = logging.getLogger(__name__)


def hide_unloadable_torchcodec() -> bool:
    """Mark torchcodec absent if it is installed but its libraries cannot load; True if it was hidden."""
    if "torchcodec" in sys.modules or importlib.util.find_spec("torchcodec") is None:
        return False  # already imported (or already hidden), or not installed: LeRobot handles both quietly
    try:
        importlib.import_module("torchcodec")
        return False
    except (ImportError, OSError, RuntimeError) as error:  # the errors LeRobot's own check catches
        for name in [m for m in sys.modules if m.startswith("torchcodec.")]:
            del sys.modules[name]  # half-imported submodules of the failed import
        sys.modules["torchcodec"] = None
        first_line = str(error).strip().splitlines()[0]
        logger.debug("torchcodec cannot load (%s); hidden so that LeRobot falls back to PyAV quietly", first_line)
        return True
