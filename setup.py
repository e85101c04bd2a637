"""The compiled parts: umac_ctrl._dynamics, the mechanism's kernels (the emulated plant's
right-hand side, the nominal model), umac_ctrl._iftstsmc, one controller step, and
umac_ctrl._pmactext, the cycle's PMAC text on both sides of the link.

Everything else is in pyproject.toml. The extensions are optional: without a C compiler the
install still succeeds and the Python kernels run (the same results, slower).
-ffp-contract=off keeps every multiply and add a separate IEEE operation, as in Python, so
that the compiled kernel gives the Python kernel's results bit for bit.
"""

from setuptools import Extension, setup


def kernel(name: str) -> Extension:
    """``umac_ctrl.<name>`` from ``src/umac_ctrl/<name>.c``, built as every kernel is."""
    return Extension(
        f"umac_ctrl.{name}",
        [f"src/umac_ctrl/{name}.c"],
        depends=["src/umac_ctrl/_floats.h"],
        extra_compile_args=["-O2", "-ffp-contract=off"],
        optional=True,
    )


setup(ext_modules=[kernel("_dynamics"), kernel("_iftstsmc"), kernel("_pmactext")])
