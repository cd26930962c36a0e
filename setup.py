"""Build hook for the one compiled module; everything else is in pyproject.toml.

The solver's kernels (swarmd/core/_kernels.c) are optional: where no C compiler is
available the install still succeeds and the solver runs its numpy fallback
(`swarmd.core.search_kernels.COMPILED` says which one is in use).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "swarmd.core._kernels",
            sources=["swarmd/core/_kernels.c"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
            optional=True,
        )
    ]
)
