"""Package attributes loaded on first use, so that importing a package imports none of its
modules until one of its names is asked for (a command line must choose MuJoCo's OpenGL backend
before MuJoCo is imported)."""

import importlib


def lazy_attributes(package: str, exports: dict[str, str]):
    """A module ``__getattr__`` for ``package`` that loads each name of ``exports`` ({name:
    module}) from its module on first use."""

    def __getattr__(name):
        if name in exports:
            return getattr(importlib.import_module(exports[name]), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
