"""The optional compiled build of the firmware's per-cycle modules (docs/TIMING.md, "The compiled
core"); everything else about the package is in pyproject.toml.

    pip install .                                             # pure Python (the default)
    SEAT_COMPILE=1 pip install --no-build-isolation .         # compiled in place of it
    SEAT_COMPILE=1 pip wheel --no-build-isolation -w dist .   # a platform wheel for the ECU

mypyc (part of mypy) compiles exactly the modules below, from the same source files that run
interpreted otherwise: the law, estimator, force loop, safety monitor, app and link objects are
the same objects, only compiled. The build needs mypy, setuptools and a C compiler in the build
environment (hence --no-build-isolation, after `pip install mypy 'setuptools>=77'`); what it builds
needs none of them. `-ffp-contract=off`: no compiler may fuse a*b + c into one rounding (GCC
does by default on aarch64, which has FMA), so the compiled core gives the interpreted one's
commands bit for bit (tests/test_compiled_core.py). `firmware_py.core_build()` says which build
a process runs.
"""

from __future__ import annotations

import os
import runpy

from setuptools import setup

# firmware_py.COMPILED_MODULES, read without importing the package (its __init__ imports only sys)
COMPILED_MODULES = [name.replace(".", "/") + ".py" for name in runpy.run_path(
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "firmware_py", "__init__.py"))[
    "COMPILED_MODULES"]]


def ext_modules() -> list:
    if os.environ.get("SEAT_COMPILE", "0") != "1":
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        raise SystemExit(
            "SEAT_COMPILE=1 needs mypy in the build environment: pip install mypy "
            "'setuptools>=77', then pip install --no-build-isolation ...") from None
    extensions = mypycify(COMPILED_MODULES, opt_level="3", group_name="firmware_py_compiled")
    for ext in extensions:
        ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
    return extensions


setup(ext_modules=ext_modules())
