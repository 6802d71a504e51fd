"""Build of the optional C extension (the metadata is in pyproject.toml).

``swmr_cli.backends._native`` is the compiled interior-point solver of the "native" backend.
It is optional: where no C compiler works the install still succeeds without it, and
``swmr_cli.backends.default_backend()`` falls back to Clarabel. It uses only the CPython C
API and the buffer protocol (no numpy headers), so the build needs nothing beyond setuptools.
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext


class OptionalBuildExt(build_ext):
    """gcc/clang get -O3 (the solver's inner loops run a third faster than at -O2) and
    -fno-math-errno (sqrt without its errno branch; nothing reads errno); a failed
    build of an ``optional`` extension is reported and skipped (setuptools' own rule)."""

    def build_extensions(self) -> None:
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = ["-O3", "-std=c99", "-fno-math-errno"]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "swmr_cli.backends._native",
            sources=["swmr_cli/backends/_native.c"],
            optional=True,
        )
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
