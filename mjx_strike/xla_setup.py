"""XLA settings the package needs, applied when it is imported: XLA reads its flags once, when
JAX starts its first backend, so they hold wherever ``mjx_strike`` is imported before the first
JAX computation (every command of this project does so)."""

import os

# Name -> value. On a CPU, XLA's concurrency-optimised scheduler lets two batched LAPACK
# factorisations (MJX's Newton solver factors with Cholesky) run at once inside a loop; each one
# parks its thread-pool thread waiting for work queued behind the other, and on two cores the
# program stops for good (an MJX lookahead over 128 sequences did). The flag touches only XLA's
# CPU compiler.
CPU_FLAGS = {"xla_cpu_enable_concurrency_optimized_scheduler": "false"}


def apply_flags(environ=os.environ) -> None:
    """Add ``CPU_FLAGS`` to ``XLA_FLAGS``, leaving any of them that the user set alone."""
    flags = environ.get("XLA_FLAGS", "")
    for name, value in CPU_FLAGS.items():
        if f"--{name}=" not in flags:
            flags = f"{flags} --{name}={value}".strip()
    environ["XLA_FLAGS"] = flags
