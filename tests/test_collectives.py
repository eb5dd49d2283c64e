"""tools/collectives.py: the collectives of a traced program, counted through its scans."""

import importlib.util
from collections import Counter
from pathlib import Path

import jax
import jax.numpy as jnp
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

TOOL = Path(__file__).resolve().parent.parent / "tools" / "collectives.py"
spec = importlib.util.spec_from_file_location("collectives", TOOL)
collectives = importlib.util.module_from_spec(spec)
spec.loader.exec_module(collectives)


def test_collectives_in_a_scan_count_once_per_iteration_with_their_bytes():
    mesh = Mesh(jax.devices()[:1], ("devices",))

    def body(x):
        def step(carry, _):
            return carry + jax.lax.psum(x, "devices").sum(), None

        total, _ = jax.lax.scan(step, jnp.float32(0), None, length=5)
        return total + jax.lax.psum(jnp.ones(3, jnp.float32), "devices").sum()

    program = jax.shard_map(body, mesh=mesh, in_specs=P("devices"), out_specs=P(), check_vma=False)
    closed = jax.make_jaxpr(program)(jnp.ones((1, 4), jnp.float32))
    totals, sizes, unbounded = Counter(), Counter(), []
    collectives.count(closed.jaxpr, 1, totals, sizes, unbounded)
    # Five psums of 4 floats in the scan, one of 3 floats after it.
    assert totals == Counter({"psum": 6}) and sizes == Counter({"psum": 5 * 16 + 12}) and unbounded == []
