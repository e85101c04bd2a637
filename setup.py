"""The one compiled part: umac_ctrl._dynamics, the emulated plant's right-hand side.

Everything else is in pyproject.toml. The extension is optional: without a C compiler the
install still succeeds and the plant runs its Python kernel (the same results, slower).
-ffp-contract=off keeps every multiply and add a separate IEEE operation, as in Python, so
that the compiled kernel gives the Python kernel's results bit for bit.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "umac_ctrl._dynamics",
            ["src/umac_ctrl/_dynamics.c"],
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        )
    ]
)
