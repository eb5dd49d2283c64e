"""``mujoco.mjx`` as every module of the package imports it.

MJX prints "Failed to import warp" twice at import where its optional Warp backend is absent,
which this package does not use: those lines are kept off every command's output, the rest of
what it prints is passed on.
"""

import contextlib
import io
import sys

with contextlib.redirect_stdout(io.StringIO()) as _import_output:
    from mujoco import mjx
sys.stdout.writelines(
    line for line in _import_output.getvalue().splitlines(keepends=True) if not line.startswith("Failed to import")
)

__all__ = ["mjx"]
