"""The maths' compiler (maths/compiler.py) customises numba for the maths alone: a user's own
numba code in the same process (a notebook, a test suite) compiles, caches and runs exactly as
it would without formation_playground, and none of numba's classes or modules is modified."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

# A user's module: numba's defaults, cached on disk.
USER_CODE = """
import numba
import numpy as np


@numba.njit(cache=True)
def doubled(n):
    return np.arange(n) * 2.0


@numba.njit(cache=True)
def tail(x):
    return x[1:], 1.0


@numba.njit(cache=True)
def broken(x):
    return x + "one"


@numba.njit(cache=True)
def scalar(x):
    return 3.0 * x + 1.0
"""

# What a process sees of the user's module: argv[1] "with" imports formation_playground
# first, argv[2] is the folder holding user_code.py.
_RUN_USER_CODE = r"""
import json, os, re, sys
if sys.argv[1] == "with":
    import formation_playground  # noqa: F401
    from formation_playground.maths import compiler  # noqa: F401
sys.path.insert(0, sys.argv[2])
import numpy as np
import user_code as m


def entry_attributes(dispatcher):
    (cres,) = dispatcher.overloads.values()
    ir = cres.library.get_llvm_str()
    name = cres.fndesc.llvm_cpython_wrapper_name
    define = next(l for l in ir.splitlines() if l.startswith("define ") and name in l)
    tail = define.rsplit(")", 1)[1]
    words = set(tail.split())
    for group in re.findall(r"#(\d+)", tail):
        body = re.search(rf"^attributes #{group} = {{(.*)}}", ir, re.MULTILINE)
        words |= set(body.group(1).split())
    return sorted(w for w in words if not w.startswith("#") and w != "{")


out = {}
for _ in range(2):  # the second call runs the version the first compiled or loaded
    doubled = m.doubled(5)
    view, one = m.tail(np.arange(4.0))
    out.setdefault("doubled", []).append([doubled.tolist(), str(doubled.dtype)])
    out.setdefault("tail", []).append([view.tolist(), view.shape, one])
    out.setdefault("scalar", []).append(m.scalar(2.0))
    try:
        m.broken(1.0)
        out.setdefault("broken", []).append(None)
    except Exception as e:
        out.setdefault("broken", []).append([type(e).__module__, type(e).__qualname__, str(e)])
for f in (m.doubled, m.tail, m.scalar, m.broken):
    out[f.__name__ + " stats"] = [
        sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())
    ]
compiled = sum(m.doubled.stats.cache_misses.values()) > 0
out["doubled entry"] = entry_attributes(m.doubled) if compiled else "loaded"
cache = os.environ["NUMBA_CACHE_DIR"]
out["cache files"] = sorted(
    os.path.relpath(os.path.join(d, f), cache) for d, _, fs in os.walk(cache) for f in fs
)
print(json.dumps(out))
"""


def _run_user_code(importing: str, code: Path, cache: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONDONTWRITEBYTECODE": "1"}
    env.pop("FORMATION_PLAYGROUND_WAIT_LOG", None)
    done = subprocess.run(
        [sys.executable, "-c", _RUN_USER_CODE, importing, str(code)],
        capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def test_a_users_numba_code_behaves_the_same_beside_formation_playground(tmp_path):
    """Two processes run the same user module, one after importing formation_playground and
    one without it, each on an empty cache of its own and then again from that cache: the
    results, the failing function's error, the files numba's cache holds and the attributes
    of a Python entry are the same (numba's: an array returned, no optnone)."""
    code = tmp_path / "code"
    code.mkdir()
    (code / "user_code.py").write_text(USER_CODE)
    runs = {
        importing: [_run_user_code(importing, code, tmp_path / f"cache-{importing}")
                    for _ in range(2)]
        for importing in ("without", "with")
    }  # fmt: skip
    without, beside = runs["without"], runs["with"]
    first, again = without
    assert first["doubled"][0] == [[0.0, 2.0, 4.0, 6.0, 8.0], "float64"]
    assert first["tail"][0] == [[1.0, 2.0, 3.0], [3], 1.0]  # the view, not the whole array
    assert first["scalar"][0] == 7.0
    assert first["broken"][0][1] == "TypingError"
    assert first["doubled stats"] == [0, 1] and again["doubled stats"] == [1, 0]
    assert "optnone" not in first["doubled entry"] and "noinline" not in first["doubled entry"]
    assert again["doubled entry"] == "loaded"
    assert len(first["cache files"]) == 6  # an index and a data file for each cached function
    assert again["cache files"] == first["cache files"]
    assert beside[0] == first
    assert beside[1] == again


# Every class and function of these numba modules, and every attribute of their classes, is
# the same object before and after formation_playground is imported and has compiled and
# loaded maths (the patch points named first, then everything beside them).
_NAMED = [
    ("numba.core.dispatcher", "Dispatcher", "compile"),
    ("numba.core.dispatcher", "Dispatcher", "enable_caching"),
    ("numba.core.caching", "IndexDataCacheFile", "save"),
    ("numba.core.caching", "IndexDataCacheFile", "load"),
    ("numba.core.caching", "_SourceFileBackedLocatorMixin", "get_source_stamp"),
    ("numba.core.codegen", "CPUCodeLibrary", "add_linking_library"),
    ("numba.core.codegen", "CPUCodeLibrary", "add_ir_module"),
    ("numba.core.callwrapper", "PyCallWrapper", "build"),
]
_MODULES = [
    "numba.core.dispatcher", "numba.core.registry", "numba.core.caching", "numba.core.codegen",
    "numba.core.callwrapper", "numba.core.compiler", "numba.core.compiler_machinery",
    "numba.core.typed_passes", "numba.core.cpu", "numba.core.base", "numba.core.lowering",
]  # fmt: skip

_CHECK_NUMBA = r"""
import importlib, inspect, json, sys
modules = json.loads(sys.argv[1])
named = json.loads(sys.argv[2])


def snapshot():
    seen = {}
    for name in modules:
        module = importlib.import_module(name)
        for key, value in list(vars(module).items()):
            if inspect.isclass(value) or inspect.isfunction(value):
                seen[f"{name}.{key}"] = value
                if inspect.isclass(value) and value.__module__ == name:
                    for attr, member in list(vars(value).items()):
                        if attr != "__slotnames__":  # copyreg's note, made at the first copy
                            seen[f"{name}.{key}.{attr}"] = member
    return seen


before = snapshot()
named_before = [vars(importlib.import_module(m))[c].__dict__[a] for m, c, a in named]
import numpy as np
import formation_playground  # noqa: F401
from formation_playground.maths import compiler
sys.path.insert(0, sys.argv[3])
import fp_user  # compiles a maths function (and a separate callee) into its cache, or loads it
assert fp_user.caller(1.5) == 2.0 * 1.5 + 1.5 + 1.0
after = snapshot()
named_after = [vars(importlib.import_module(m))[c].__dict__[a] for m, c, a in named]
print(json.dumps({
    "named": [
        [f"{m}.{c}.{a}", getattr(b, "__qualname__", repr(b)), getattr(b, "__module__", None),
         getattr(x, "__qualname__", repr(x)), getattr(x, "__module__", None), b is x]
        for (m, c, a), b, x in zip(named, named_before, named_after)
    ],
    "changed": sorted(k for k in before.keys() & after.keys() if before[k] is not after[k]),
    "added": sorted(after.keys() - before.keys()),
    "removed": sorted(before.keys() - after.keys()),
}))
"""

_FP_USER = (
    "from formation_playground.maths.compiler import jit, separate\n\n\n"
    "@separate\n@jit\ndef big(x):\n    return 2.0 * x\n\n\n"
    "@jit\ndef small(x):\n    return x + 1.0\n\n\n"
    "@jit\ndef caller(x):\n    return big(x) + small(x)\n"
)


def test_numbas_classes_and_modules_are_untouched_by_formation_playground(tmp_path):
    """Importing formation_playground, compiling maths with it and loading that from the
    cache leaves every class and function of numba's compiling modules, and every attribute
    of those classes, the very object it was in the fresh interpreter."""
    (tmp_path / "fp_user.py").write_text(_FP_USER)
    for attempt in ("compiled", "loaded"):
        done = subprocess.run(
            [sys.executable, "-c", _CHECK_NUMBA, json.dumps(_MODULES), json.dumps(_NAMED),
             str(tmp_path)],
            capture_output=True, text=True, timeout=300,
            env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")},
        )  # fmt: skip
        assert done.returncode == 0, done.stderr[-3000:]
        seen = json.loads(done.stdout.splitlines()[-1])
        for name, qualname, module, qualname_after, module_after, same in seen["named"]:
            assert (qualname_after, module_after) == (qualname, module), (attempt, name)
            assert module.startswith("numba."), (attempt, name, module)
            assert same, (attempt, name)
        assert seen["changed"] == [], attempt
        assert seen["added"] == [] and seen["removed"] == [], attempt


def _import_after(prelude: str) -> subprocess.CompletedProcess[str]:
    """A fresh interpreter that runs ``prelude`` (changing numba in it alone), then imports
    formation_playground's numba adapter (maths/compiler.py, imported by anything that runs the
    maths) and prints the type and message of what it raised."""
    script = (
        f"{prelude}\n"
        "try:\n"
        "    import formation_playground.maths.compiler\n"
        "    print('imported')\n"
        "except ImportError as e:\n"
        "    print(type(e).__name__, '|', e)\n"
    )
    return subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )


def test_another_numba_is_refused_at_import_naming_the_tested_one():
    """The adapter relies on numba 0.68's private attributes: another minor version is refused
    when it is imported, with the version it was tested with."""
    from formation_playground.maths import compiler

    done = _import_after("import numba\nnumba.__version__ = '0.69.0'")
    assert done.returncode == 0, done.stderr[-2000:]
    kind, message = done.stdout.strip().split(" | ")
    assert kind == "ImportError"
    assert compiler.TESTED_NUMBA == "0.68.1" and "0.68.1" in message and "0.69.0" in message


def test_a_private_attribute_numba_lacks_fails_at_import_naming_it():
    """A private method the adapter overrides, and an instance attribute it reads, are checked
    when it is imported: their absence is an ImportError naming them, not an AttributeError
    inside a compile."""
    import numba

    from formation_playground.maths import compiler

    done = _import_after("from numba.core import compiler\ndel compiler.CompilerBase._compile_core")
    assert done.stdout.strip() == (
        f"NumbaChangedError | numba {numba.__version__} has no "
        "numba.core.compiler.Compiler._compile_core, which formation_playground.maths.compiler "
        f"relies on (tested with numba {compiler.TESTED_NUMBA})"
    ), done.stderr[-2000:]
    done = _import_after(
        "from numba.core import caching\n"
        "init = caching.IndexDataCacheFile.__init__\n"
        "def without_stamp(self, *args):\n"
        "    init(self, *args)\n"
        "    del self._source_stamp\n"
        "caching.IndexDataCacheFile.__init__ = without_stamp"
    )
    assert "numba.core.caching.IndexDataCacheFile._source_stamp" in done.stdout, done.stderr
    assert done.stdout.startswith("NumbaChangedError | ")
