"""The cross-device collectives of one training chunk: how many run and how many bytes each device
sends into them, per chunk and per strike, for a training config split over N devices.

Where the devices belong to several processes (hosts) these are what crosses the network, so they
bound how training scales beyond one host. Counted in the chunk's traced program (every ``scan``
multiplies what its body runs by its length), on N forced CPU devices; the counts and sizes do not
depend on the backend.

    python tools/collectives.py                          # the low-level agent's defaults on 4 devices
    python tools/collectives.py --agent global --devices 8
    python tools/collectives.py --agent global --algorithm pqn --num-envs 2048
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

COLLECTIVES = ("psum", "all_gather", "pmax", "pmin", "ppermute", "all_to_all", "reduce_scatter")


def count(jaxpr, repeat: int, totals: Counter, sizes: Counter, unbounded: list) -> None:
    """Add ``jaxpr``'s collectives, run ``repeat`` times, to ``totals`` (calls) and ``sizes`` (bytes)."""
    from jax.extend import core

    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        if name in COLLECTIVES:
            totals[name] += repeat
            sizes[name] += repeat * sum(var.aval.size * var.aval.dtype.itemsize for var in eqn.invars)
        inner = repeat * eqn.params["length"] if name == "scan" else repeat
        before = sum(totals.values())
        for sub in core.jaxprs_in_params(eqn.params):
            count(sub, inner, totals, sizes, unbounded)
        if name == "while" and sum(totals.values()) > before:
            unbounded.append(eqn)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="collectives.py", description=__doc__.splitlines()[0])
    parser.add_argument("--agent", choices=("lowlevel", "global"), default="lowlevel", help="default lowlevel")
    parser.add_argument("--algorithm", choices=("dqn", "pqn"), default="dqn", help="default dqn")
    parser.add_argument("--devices", type=int, default=4, help="devices the chunk is split over (default 4)")
    parser.add_argument("--num-envs", type=int, default=None, help="default: the agent's")
    args = parser.parse_args(argv)
    if args.devices < 2:
        print("collectives.py: error: --devices must be at least 2 (one device has no collectives)", file=sys.stderr)
        return 2
    os.environ["JAX_PLATFORMS"] = "cpu"
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={args.devices}"
    import dataclasses

    import jax

    from mjx_strike.agent.config import default_config
    from mjx_strike.agent.train import make_train

    config = dataclasses.replace(default_config(args.agent, args.algorithm), devices=args.devices)
    if args.num_envs is not None:
        config = dataclasses.replace(config, num_envs=args.num_envs)
    try:
        config.validate()
    except ValueError as error:
        print(f"collectives.py: error: {error}", file=sys.stderr)
        return 2
    fns = make_train(config)
    closed = jax.make_jaxpr(fns.run_chunk)(fns.state_shapes)
    totals, sizes, unbounded = Counter(), Counter(), []
    count(closed.jaxpr, 1, totals, sizes, unbounded)
    strikes = config.strikes_per_chunk
    print(f"{config.agent} agent, {config.algorithm}, {config.num_envs} environments on {config.devices} devices: "
          f"{strikes} strikes per chunk ({config.iterations_per_chunk} iterations)")
    print(f"{'collective':<12} {'per chunk':>10} {'MB per chunk':>13} {'bytes per strike':>17}")
    for name in sorted(totals):
        print(f"{name:<12} {totals[name]:>10} {sizes[name] / 1e6:>13.3f} {sizes[name] / strikes:>17.1f}")
    print(f"{'all':<12} {sum(totals.values()):>10} {sum(sizes.values()) / 1e6:>13.3f} "
          f"{sum(sizes.values()) / strikes:>17.1f}")
    if unbounded:
        print(f"note: {len(unbounded)} while loop(s) of unknown length holding collectives, counted once")
    return 0


if __name__ == "__main__":
    sys.exit(main())
