"""A stand-in for PyAV on the GPU machine, whose image lacks it (its wheel alone is 40 MB of the 64 MiB that travel).

LeRobot 0.6.1 imports ``av`` at the top of ``lerobot.datasets.video_utils`` (and uses ``av.logging.WARNING`` as a
default argument), so the plugin cannot be imported without it. The GPU recipe stores its demonstrations as images
(``--no-video``), so no frame is ever decoded or encoded: attribute chains resolve to placeholders, and calling any
of them raises an error that names what is missing. ``run_h100.sh`` puts this folder on PYTHONPATH only where
``import av`` fails.
"""

from __future__ import annotations


class _Missing:
    """Any ``av.<name>...``: a placeholder that fails when it is used."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str) -> _Missing:
        if attr.startswith("__"):
            raise AttributeError(attr)
        return _Missing(f"{self._name}.{attr}")

    def __call__(self, *args, **kwargs):
        raise ImportError(
            f"{self._name} needs PyAV, which is not installed here (benchmarks/recipes/gpu/av_stub stands in for it so "
            "that LeRobot imports). The GPU recipe's datasets store images; install PyAV (pip install av) for video."
        )

    def __or__(self, other):  # ``av.codec.Codec | None`` in annotations that are evaluated at import
        return self

    __ror__ = __or__

    def __repr__(self) -> str:
        return f"<missing PyAV: {self._name}>"


def __getattr__(name: str) -> _Missing:
    if name.startswith("__"):
        raise AttributeError(name)
    return _Missing(f"av.{name}")
