"""``mujoco.mjx`` as every module of the package imports it, and the choice of its implementation.

MJX has two implementations of the physics: ``"jax"`` (pure JAX, runs on any JAX device) and
``"warp"`` (MuJoCo Warp, an optional install; NVIDIA GPUs, and Warp's CPU backend). Where Warp is
absent MJX prints "Failed to import warp" twice at import: those lines are kept off every
command's output, the rest of what it prints is passed on. Where Warp is present it logs
warnings only (not its greeting or a line per kernel module loaded).
"""

import contextlib
import io
import sys

import jax

from mjx_strike.sim.options import DEFAULT_WARP_GRAPH_MODE, IMPLS, WARP_GRAPH_MODES

with contextlib.redirect_stdout(io.StringIO()) as _import_output:
    from mujoco import mjx
    from mujoco.mjx import warp as _mjx_warp
sys.stdout.writelines(
    line for line in _import_output.getvalue().splitlines(keepends=True) if not line.startswith("Failed to import")
)

WARP_INSTALL_COMMAND = 'pip install -e ".[warp]"'

if _mjx_warp.WARP_INSTALLED:
    _mjx_warp.warp.config.log_level = _mjx_warp.warp.LOG_WARNING


# MuJoCo Warp's name of each graph mode (sim.options.WARP_GRAPH_MODES).
_GRAPH_MODE_NAMES = {"staged": "WARP_STAGED", "staged_ex": "WARP_STAGED_EX", "warp": "WARP"}


class ImplUnavailableError(ValueError):
    """The physics implementation asked for is not installed (bad input to a command: exit 2)."""


def warp_available() -> bool:
    return bool(_mjx_warp.WARP_INSTALLED and _mjx_warp.mujoco_warp is not None)


def check_impl(impl: str) -> None:
    """Raise ValueError for an unknown implementation, ImplUnavailableError for a missing one."""
    if impl not in IMPLS:
        raise ValueError(f"impl must be one of {IMPLS}, got {impl!r}")
    if impl == "warp" and not warp_available():
        raise ImplUnavailableError(
            f"impl 'warp' needs MuJoCo Warp (the warp-lang package), which is not installed; "
            f"install it with: {WARP_INSTALL_COMMAND}"
        )


def check_warp_graph_mode(mode: str) -> None:
    if mode not in WARP_GRAPH_MODES:
        raise ValueError(f"warp_graph_mode must be one of {WARP_GRAPH_MODES}, got {mode!r}")


def put_model(mj_model, impl: str, warp_graph_mode: str = DEFAULT_WARP_GRAPH_MODE):
    """``mjx.put_model`` for ``impl``; under Warp, captured as ``warp_graph_mode`` says on a GPU
    and without line-search warnings (:func:`quiet_line_search`). The model goes onto this
    process's first device: MJX's default, the first device of all, belongs to process 0 where
    several processes train together, and the others could not use it."""
    check_impl(impl)
    device = jax.local_devices()[0]
    if impl != "warp":
        return mjx.put_model(mj_model, impl=impl, device=device)
    check_warp_graph_mode(warp_graph_mode)
    graph_mode = None
    if device.platform != "cpu":
        graph_mode = getattr(_mjx_warp.types.GraphMode, _GRAPH_MODE_NAMES[warp_graph_mode])
    return quiet_line_search(mjx.put_model(mj_model, impl="warp", device=device, graph_mode=graph_mode))


def data_batch_axes(data):
    """``data``'s pytree with each leaf's batch axis: 0, or None for the buffers that a batch of
    MJX-Warp environments shares (contacts are allocated for all worlds at once).

    The vmap axes of a batch of ``mjx.Data``; this is the rule ``mjx.Data.where`` applies.
    """
    if data.impl != mjx.Impl.WARP:
        return jax.tree.map(lambda _: 0, data)
    from mujoco.mjx._src.types import tree_path_to_attr_str

    batched = _mjx_warp.types._BATCH_DIM["Data"]
    return jax.tree_util.tree_map_with_path(
        lambda path, _: 0 if batched.get(tree_path_to_attr_str(path), True) else None, data
    )


def quiet_line_search(model):
    """An MJX-Warp model that does not print a warning each time the solver's line search stops
    at ``ls_iterations`` (MJX-JAX stops there silently; more line-search iterations do not move
    the target measurably here). Overflows of the contact and constraint buffers are still
    reported."""
    from mujoco.mjx.third_party.mujoco_warp._src.types import OverflowType

    option = model.opt._impl
    option = option.replace(warn_overflow=option.warn_overflow & ~int(OverflowType.LS_ITERATIONS))
    return model.replace(opt=model.opt.replace(_impl=option))


__all__ = [
    "DEFAULT_WARP_GRAPH_MODE",
    "IMPLS",
    "ImplUnavailableError",
    "WARP_GRAPH_MODES",
    "check_impl",
    "check_warp_graph_mode",
    "data_batch_axes",
    "mjx",
    "put_model",
    "quiet_line_search",
    "warp_available",
]
