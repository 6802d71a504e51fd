"""Build of the optional C extensions (the metadata is in pyproject.toml).

``swmr_cli.backends._native`` is the compiled interior-point solver of the "native" backend;
``swmr_cli._kernels`` the compiled numerics of the planner's step outside the solver (the
SE(2) rollout, the dynamics' linearisation, the exact check's steering cones, the plugin
guard's comparison; see ``swmr_cli/kernels.py``). Both are optional: where no C compiler
works the install still succeeds without them, ``swmr_cli.backends.default_backend()`` falls
back to Clarabel and the kernels to their Python twins. They use only the CPython C API and
the buffer protocol (no numpy headers), so the build needs nothing beyond setuptools.
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

#: Per extension, the flags gcc/clang get: -O3 (the solver's inner loops run a third faster
#: than at -O2) and -fno-math-errno (sqrt without its errno branch; nothing reads errno); the
#: kernels also -ffp-contract=off: no multiply-add is fused, so that they round exactly as the
#: Python they replace (IEEE double, one rounding per operation).
UNIX_FLAGS = {
    "swmr_cli.backends._native": ["-O3", "-std=c99", "-fno-math-errno"],
    "swmr_cli._kernels": ["-O3", "-std=c99", "-fno-math-errno", "-ffp-contract=off"],
}


class OptionalBuildExt(build_ext):
    """gcc/clang get :data:`UNIX_FLAGS`; a failed build of an ``optional`` extension is
    reported and skipped (setuptools' own rule)."""

    def build_extensions(self) -> None:
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = UNIX_FLAGS[ext.name]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "swmr_cli.backends._native",
            sources=["swmr_cli/backends/_native.c"],
            optional=True,
        ),
        Extension("swmr_cli._kernels", sources=["swmr_cli/_kernels.c"], optional=True),
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
