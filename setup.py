"""The build's one step beyond pyproject.toml: a plain install compiles the in-process flight's
loop with Cython.

The modules listed in pyproject.toml under [tool.fosmc-link] `compiled` (the loop, the
simulated vehicle around JSBSim, the state's conversions, the reference and the loss
monitor) are compiled as they are written: Python's semantics, no type taken from an
annotation, so that a compiled install flies the same floats as the source, bit for bit. A
.pxd beside a module gives C doubles to some of its float helpers, under rules that keep
those floats too (CONTRIBUTING.md; CI compares each such function with its source). What it
saves is the interpreter's work around the two parts this build leaves as they are, JSBSim's
steps and the controller's (BENCHMARKS.md). The .py files are installed beside the compiled
modules and stay what tracebacks point to.

The source stays the code that runs:
- in an editable install (`pip install -e .`), so that an edit takes effect;
- with FOSMC_LINK_PURE=1 set for the install;
- where no C compiler works: each module that fails to compile is installed as source,
  with a warning in the build's output.
A run's provenance (run.json) names the modules its install ran compiled.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent
COMPILED = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))[
    "tool"]["fosmc-link"]["compiled"]
# Python's semantics throughout: no C type taken from an annotation
DIRECTIVES = {"language_level": 3, "annotation_typing": False, "binding": True}


def _extension(path: str) -> Extension:
    if not (ROOT / path).is_file():  # a renamed module must not fall back quietly
        raise FileNotFoundError(f"pyproject.toml [tool.fosmc-link] compiled: no {path}")
    name = path.removesuffix(".py").replace("/", ".")
    # optional: a module that does not compile is installed as source; -g0: no debug
    # information, which made the compiled modules about ten times larger;
    # -ffp-contract=off: no a * b + c fused into one rounding (an FMA, where the machine has
    # one), so that the typed modules' doubles round as Python's floats do, operation by
    # operation; -fno-builtin-sin/-cos: no sin and cos of one angle merged into one sincos
    # call, so that they are libm's sin and cos, the functions Python's math calls
    return Extension(name, [path], optional=True,
                     extra_compile_args=["-g0", "-ffp-contract=off", "-fno-builtin-sin",
                                         "-fno-builtin-cos"])


class CompileFlightLoop(build_ext):
    """build_ext that cythonizes the listed modules first, or builds nothing where the source
    stays the code (an editable install, FOSMC_LINK_PURE=1)."""

    def run(self) -> None:
        if self.editable_mode:
            self.extensions = []
            return
        if os.environ.get("FOSMC_LINK_PURE", "") not in ("", "0"):
            for ext in self.extensions:  # an earlier build's, which the wheel would take
                Path(self.get_ext_fullpath(ext.name)).unlink(missing_ok=True)
            self.extensions = []
            return
        from Cython.Build import cythonize

        # the C files in place of each module's .py, on the extensions build_ext has readied
        generated = {ext.name: ext.sources for ext in cythonize(
            self.extensions, compiler_directives=DIRECTIVES, quiet=True,
            build_dir=str(Path(self.build_temp) / "cython"), nthreads=os.cpu_count() or 1)}
        for ext in self.extensions:
            ext.sources = generated[ext.name]
        self.parallel = self.parallel or os.cpu_count() or 1
        super().run()


setup(ext_modules=[_extension(p) for p in COMPILED], cmdclass={"build_ext": CompileFlightLoop})
