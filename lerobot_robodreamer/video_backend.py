"""Keep LeRobot's start quiet where torchcodec is installed but cannot load (no system FFmpeg).

`lerobot[dataset]` installs torchcodec, whose shared libraries need FFmpeg 4-8 from the system. Without it,
LeRobot's `get_safe_default_video_backend()` (the default of `--dataset.video_backend`, evaluated when every
`lerobot-train` parses its config) imports torchcodec, catches the error and logs it with the whole error
text, about 100 lines, then "Falling back to 'pyav'". Our plugin is imported before that parse and puts a
filter on that one logger that shortens this one message to a line. Nothing else changes: torchcodec stays
importable as far as other libraries can tell (hiding it in `sys.modules` was tried and breaks the
`datasets` torch formatter, which then imports `torchcodec.decoders`). `python -c "import torchcodec"` shows
the full error.
"""

from __future__ import annotations

import logging

LEROBOT_LOGGER = "lerobot.utils.import_utils"  # the logger of get_safe_default_video_backend
MARKER = "'torchcodec' is installed but cannot be loaded"
SHORT = ("'torchcodec' is installed but cannot load here (its libraries need FFmpeg 4-8 from the system); "
         "falling back to 'pyav'. Run python -c 'import torchcodec' to see why.")


class ShortTorchcodecWarning(logging.Filter):
    """Rewrites LeRobot's torchcodec fallback warning (error text + fallback note) to one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        if MARKER in record.getMessage():
            record.msg, record.args = SHORT, ()
        return True


def shorten_torchcodec_warning() -> None:
    """Install the filter on LeRobot's logger, once."""
    logger = logging.getLogger(LEROBOT_LOGGER)
    if not any(isinstance(f, ShortTorchcodecWarning) for f in logger.filters):
        logger.addFilter(ShortTorchcodecWarning())
