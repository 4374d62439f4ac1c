"""How the maths runs: compiled by numba, or the same functions executed as plain Python.

Every function of the closed loop and the integrators is written once, UAV by UAV, on small
tuples (``vec3``), and decorated with :data:`jit` (callable from Python), :data:`inner` (called
only from compiled code) or :data:`inline` (part of its caller), and a few large ones
:func:`separate` (callers call their machine code, not a copy). numba compiles it on first use
and caches the machine code on disk, so the compile (tens of seconds) is paid once per machine.
:func:`plain_python` gives the same functions as ordinary Python (numba's ``py_func``, with every
call between them rebound to the plain version): identical operations in the same order, about
100 times slower, available at once. The playground runs on it while the compile runs in a
background process (``warm_up.compile_in_background``).

numba's cache checks the source file of each compiled function, not of the functions it calls;
the maths is spread over several modules, so each of them is stamped with a hash of all of them:
editing any one recompiles every function that may inline it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib
import os
import sys
import threading
import time
import types
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from numba.core import caching, sigutils
from numba.core import types as numba_types
from numba.core.callwrapper import PyCallWrapper
from numba.core.codegen import CPUCodeLibrary
from numba.core.compiler_lock import global_compiler_lock
from numba.core.dispatcher import Dispatcher
from numba.core.registry import CPUDispatcher

PACKAGE = Path(__file__).resolve().parent

#: The modules holding compiled maths, in dependency order.
MODULES = (
    "vec3",
    "model",
    "jets",
    "saturation",
    "links",
    "tilt",
    "path",
    "formation",
    "reference",
    "controller",
    "dynamics",
    "closed_loop",
    "rkmk4",
    "hybrid",
    "dop853",
)


def _package_stamp() -> str:
    digest = hashlib.sha256()
    for name in MODULES:
        digest.update((PACKAGE / f"{name}.py").read_bytes())
    return digest.hexdigest()


_STAMP = _package_stamp()
_file_stamp = caching._SourceFileBackedLocatorMixin.get_source_stamp


def _stamp(self: Any) -> object:
    own = _file_stamp(self)
    if Path(self._py_file).resolve().parent == PACKAGE:
        return (own, _STAMP)
    return own


caching._SourceFileBackedLocatorMixin.get_source_stamp = _stamp  # type: ignore[method-assign]

# numba saves a version into its cache by reading the function's index, adding a data file
# and writing the index back, with no lock: two processes compiling at once (a first start
# compiles in two) could each number a different version 1, and one would load the other's
# code. An exclusive lock on the index, around each save and load, makes that one step.
_save, _load = caching.IndexDataCacheFile.save, caching.IndexDataCacheFile.load


@contextlib.contextmanager
def _exclusive(path: str) -> Iterator[None]:
    """Hold an exclusive lock on the file ``path`` for the body. Where there can be none (no
    cache folder yet, one this process may only read, a file system without locks) the body
    runs unlocked, as numba alone would run it."""
    try:
        lock = open(path, "a")
    except OSError:
        lock = None
    if lock is not None:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)
        except OSError:
            lock.close()
            lock = None
    try:
        yield
    finally:
        if lock is not None:
            lock.close()  # releases the lock


def _locked_save(self: caching.IndexDataCacheFile, key: object, data: object) -> None:
    with _exclusive(self._index_path + ".lock"):
        _save(self, key, data)


def _locked_load(self: caching.IndexDataCacheFile, key: object) -> object:
    with _exclusive(self._index_path + ".lock"):
        return _load(self, key)


caching.IndexDataCacheFile.save = _locked_save  # type: ignore[method-assign]
caching.IndexDataCacheFile.load = _locked_load  # type: ignore[method-assign]

# Two processes that start on an empty cache at once (a first start's two children, or the
# test workers, serve's workers) would each compile the functions they share. An exclusive
# lock per version of a function, held while it compiles, makes the second wait and then load
# the first one's code from the cache. Locks are taken in call order (a version's lock, then
# its callees' as they compile); none of the maths is recursive, so two processes cannot each
# hold what the other waits for. In a process, numba's own compiler lock lets one thread
# compile at a time, and a version's lock is taken once however deep its compile re-enters.
_compile = Dispatcher.compile
_held: set[str] = set()


def _index_path(dispatcher: Dispatcher) -> str | None:
    """The file of numba's cache index for ``dispatcher`` (None if it is not cached on disk)."""
    cache_file = getattr(dispatcher._cache, "_cache_file", None)
    if not isinstance(cache_file, caching.IndexDataCacheFile):
        return None
    return cache_file._index_path


def version_lock(dispatcher: Dispatcher, sig: Any) -> str | None:
    """The file whose lock a compile of ``dispatcher``'s version ``sig`` holds (None if numba
    does not cache it on disk: there is nothing to share)."""
    index = _index_path(dispatcher)
    if index is None:
        return None
    args, _ = sigutils.normalize_signature(sig)
    version = hashlib.sha256(str(tuple(args)).encode()).hexdigest()[:16]
    return f"{index}.{version}.lock"


def has_cache_index(dispatcher: Dispatcher) -> bool:
    """numba's cache holds some version of ``dispatcher`` (its index file exists): where it
    does not, nothing of it can load."""
    index = _index_path(dispatcher)
    return index is not None and Path(index).exists()


class NotCachedError(Exception):
    """A version :func:`loading_only` did not find in numba's cache."""


_loading = threading.local()  # .only: this thread's compiles load from the cache or raise


@contextlib.contextmanager
def loading_only() -> Iterator[None]:
    """In the body, this thread compiles nothing: each version it needs is loaded from numba's
    cache, and one that is not there raises :class:`NotCachedError` (a warm start can then load
    everything where it runs, with no compiling process)."""
    before = getattr(_loading, "only", False)
    _loading.only = True
    try:
        yield
    finally:
        _loading.only = before


def _load_cached(self: Dispatcher, sig: Any) -> Any:
    """numba's ``Dispatcher.compile`` on a cache hit, and NotCachedError where it would compile."""
    args, _ = sigutils.normalize_signature(sig)
    with global_compiler_lock:
        existing = self.overloads.get(tuple(args))
        if existing is not None:
            return existing.entry_point
        cres = self._cache.load_overload(sig, self.targetctx)
        if cres is None:
            raise NotCachedError(f"{self.py_func.__module__}.{self.py_func.__qualname__}{args}")
        self._cache_hits[sig] += 1
        self.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
        self.add_overload(cres)
        return cres.entry_point


#: The environment variable naming a file where each process notes every wait of more than
#: 10 ms for a version another process was compiling (a first start's children, for one): how
#: a priority inversion between them was found (README: Performance, The first start).
WAIT_LOG = "FORMATION_PLAYGROUND_WAIT_LOG"


def _log_wait(dispatcher: Dispatcher, sig: Any, asked: float) -> None:
    waited = time.time() - asked
    log = os.environ.get(WAIT_LOG)
    if log and waited > 0.01:
        f = dispatcher.py_func
        with open(log, "a") as out:  # one short line per write: whole lines, even from two
            out.write(
                f"{asked:.2f} {' '.join([Path(sys.argv[0]).name, *sys.argv[1:]])} "
                f"(pid {os.getpid()}) waited "
                f"{waited:.2f} s for {f.__module__}.{f.__qualname__}{tuple(sig)}\n"
            )


def _compile_once(self: Dispatcher, sig: Any) -> Any:
    if getattr(_loading, "only", False):
        try:
            return _called_by_symbol(self, sig, _load_cached(self, sig))
        except StaleCallerError as e:
            raise NotCachedError(str(e)) from e
    path = version_lock(self, sig)
    if path is None:
        return _compile_or_rebuild(self, sig)
    with global_compiler_lock:
        if path in _held:
            return _compile_or_rebuild(self, sig)
        asked = time.time()
        with _exclusive(path):
            _log_wait(self, sig, asked)
            _held.add(path)
            try:
                return _compile_or_rebuild(self, sig)  # loads it if another process compiled it
            finally:
                _held.discard(path)


# ---- separate functions: called by their symbol, not linked into each caller ----------------
# numba links a copy of every compiled callee into each caller's machine-code library, then
# optimises and translates the whole again: the closed loop was translated once for each of
# evaluate_into, RKMK4's step, advance and run, DOP853's right-hand side and run, and the loop
# with messages likewise (about 7 s of a first start's 44). A function marked :func:`separate`
# is compiled once, into its own library; a compiled caller calls its symbol, which the JIT
# resolves among the libraries already loaded. Its version is loaded before the caller's: at
# compile time numba compiles callees first, and a caller loaded from the cache first runs its
# ``reload_init`` hooks (numba's), where the callee's loader goes (:class:`_LoadVersion`).
class StaleCallerError(Exception):
    """A cached caller calls a version of a separate function whose machine code is not the
    one the cache holds now (compiled again elsewhere, under another symbol)."""


class _LoadVersion:
    """numba's reload hook of a caller: load (or compile) the version of a separate function
    that it calls, and check that its symbol is the one the caller calls. Picklable (the
    cache stores it with the caller) and compared by value (numba keeps the hooks in a set)."""

    def __init__(self, module: str, name: str, args: tuple[Any, ...], symbol: str) -> None:
        self.module, self.name, self.args, self.symbol = module, name, args, symbol

    def _key(self) -> tuple[Any, ...]:
        return (self.module, self.name, self.args, self.symbol)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_LoadVersion, self._key())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _LoadVersion) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __call__(self) -> None:
        callee = getattr(importlib.import_module(self.module), self.name)
        callee.compile(self.args)
        if not callee.targetctx.codegen()._engine.is_symbol_defined(self.symbol):
            # Loaded, the caller would call an unresolved symbol (a segmentation fault, checked
            # without this): it is compiled again instead.
            raise StaleCallerError(f"{self.module}.{self.name}{self.args} is not {self.symbol}")


def separate(dispatcher: _Dispatcher) -> _Dispatcher:
    """Compile ``dispatcher`` into machine code of its own, which compiled callers call rather
    than link a copy of: for a large function called once per evaluation or step, whose call
    costs nothing beside its body (a step at n = 5, 200, 1000 and whole runs: no difference
    measured)."""
    dispatcher.separate = True
    return dispatcher


def _called_by_symbol(dispatcher: Dispatcher, sig: Any, entry: Any) -> Any:
    """Mark the library of a separate function's version, so that callers do not link it."""
    if getattr(dispatcher, "separate", False):
        args, _ = sigutils.normalize_signature(sig)
        cres = dispatcher.overloads[tuple(args)]
        f = dispatcher.py_func
        cres.library._called_as = _LoadVersion(
            f.__module__, f.__qualname__, tuple(args), cres.fndesc.mangled_name
        )
    return entry


_link = CPUCodeLibrary.add_linking_library


def _link_or_call(self: CPUCodeLibrary, library: CPUCodeLibrary) -> None:
    load = getattr(library, "_called_as", None)
    if load is None:
        _link(self, library)
        return
    library._ensure_finalized()  # as numba's: its code is in the JIT before the caller's
    self._reload_init.add(load)  # numba stores it with the caller and runs it before a load


CPUCodeLibrary.add_linking_library = _link_or_call  # type: ignore[method-assign]

# The Python entry of a maths function unpacks every array of the model's, the evaluation's
# and the recording's tuples, each with its error path and the clean-up of the ones before it:
# about 0.7 s of LLVM for (model, evaluation, recording), though its work per call is a few
# microseconds of glue around numba's C helpers. LLVM leaves it unoptimised (optnone), and
# translates it with its fast instruction selector: 0.37 s of LLVM for that entry, a Python
# call 0.5-0.9 us slower (README: Performance, The first start). Only this package's.
_build_python_entry = PyCallWrapper.build


def _holds_array(t: Any) -> bool:
    if isinstance(t, numba_types.Array):
        return True
    return isinstance(t, numba_types.BaseTuple) and any(_holds_array(x) for x in t.types)


def _unoptimised_python_entry(self: PyCallWrapper) -> Any:
    if not self.context.enable_nrt and _holds_array(self.fndesc.restype):
        # Without reference counting numba boxes an array as the Python array it came from: a
        # view in a returned tuple comes back as the whole array (checked; numba refuses only a
        # view returned alone).
        raise TypeError(
            f"{self.fndesc.qualname} returns an array to Python: the maths is compiled without "
            "reference counting (compiler._OPTIONS), so it writes into arrays it is given"
        )
    built = _build_python_entry(self)
    if self.fndesc.modname.startswith(f"{__package__}."):
        for function in self.module.functions:
            if not function.is_declaration:
                function.attributes.add("noinline")  # LLVM's condition for optnone
                function.attributes.add("optnone")
    return built


PyCallWrapper.build = _unoptimised_python_entry  # type: ignore[method-assign]


class _NoCachedLoad:
    """A dispatcher's cache that finds nothing and saves as usual: compile a stale caller anew."""

    def __init__(self, cache: Any) -> None:
        self._cache = cache

    def load_overload(self, sig: Any, target_context: Any) -> None:
        return None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cache, name)


def _compile_or_rebuild(self: Dispatcher, sig: Any) -> Any:
    """numba's compile (or load); where the cached version calls a stale callee, a compile
    anew. A separate function's version is marked for its callers."""
    with global_compiler_lock:
        try:
            entry = _compile(self, sig)
        except StaleCallerError:
            cache = self._cache
            self._cache = _NoCachedLoad(cache)
            try:
                entry = _compile(self, sig)
            finally:
                self._cache = cache
    return _called_by_symbol(self, sig, entry)


Dispatcher.compile = _compile_once  # type: ignore[method-assign]

#: What every compiled function of the maths is compiled with:
#: - numpy's float semantics: a division by zero gives inf or nan, as in the plain execution;
#: - no C entry point: numba builds one for each version, for passing the function as a value,
#:   which the maths never does (about 1.6 s of a first start's stepping path and DOP853 runs);
#: - no reference counting (numba's NRT off). Every array the maths works in comes from the
#:   Python caller, which holds it for the call, so counting its references is work for
#:   nothing. numba counts each array of a tuple it passes, stores or unpacks, so for the
#:   model's and the evaluation's tuples that was about a fifth of the compile: 28.0-28.4 s of
#:   CPU for the whole compile against 34.4-34.6 s (README: Performance, The first start). The
#:   price: the compiled maths cannot allocate an array (numba refuses to compile np.empty
#:   then), so its work arrays are in the tuples (model.Frame, rkmk4.Stages, dop853.Solver,
#:   links.Inbox), and it cannot hand an array back to Python (:func:`_unoptimised_python_entry`
#:   refuses that).
_OPTIONS = {"error_model": "numpy", "no_cfunc_wrapper": True, "nopython": True, "_nrt": False}


class _Dispatcher(CPUDispatcher):
    """A compiled function of the maths: one version per set of argument types.

    numba compiles a function called from compiled code once per literal argument it is given
    (``matrix(frame.rotation, 1)``, ``received_input(model, rx, 2, ...)``), to fold the
    constant. LLVM folds it anyway where it inlines a small callee, and the maths passes row
    numbers and derivative orders as literals everywhere: 87 versions instead of 115, about
    4 s less of a first start's compile, most of it in the closed loop with messages (whose
    whole runs at n = 5 are then 5 to 8 % slower; at n = 1000 no slower). Calls from Python
    carry no literals."""

    #: Keep numba's version per literal argument (:func:`per_literal`).
    literal_versions = False

    def get_call_template(self, args: Any, kws: Any) -> Any:
        if not self.literal_versions:
            args = tuple(numba_types.unliteral(a) for a in args)
            kws = {k: numba_types.unliteral(v) for k, v in kws.items()}
        return super().get_call_template(args, kws)


def per_literal(dispatcher: _Dispatcher) -> _Dispatcher:
    """Compile ``dispatcher`` once per literal argument, as numba does by default: where that
    is measured to pay at run time (a derivative order whose other branches numba then prunes
    from the body)."""
    dispatcher.literal_versions = True
    return dispatcher


def _compiled(**options: Any) -> Callable[[Callable[..., Any]], _Dispatcher]:
    def decorate(f: Callable[..., Any]) -> _Dispatcher:
        dispatcher = _Dispatcher(py_func=f, locals={}, targetoptions={**_OPTIONS, **options})
        dispatcher.enable_caching()
        return dispatcher

    return decorate


jit = _compiled(nogil=True)
# The stepping call (rkmk4.advance) keeps the GIL: the playground makes hundreds of these short
# calls a second from one thread, and each release let viser's event loop take the GIL, the
# call then waiting for it to come back (40 tabs: about 13.5 frames/s with the release, 14.7
# without, benchmarks/classroom_load.py). Whole runs (a sweep, the trade-off curve) release it.
jit_holding_gil = _compiled()
# Small functions that take tuples of arrays are inlined where they are called (first for
# numba's reference counts per array of a passed tuple; without them, see _OPTIONS, inlining
# still compiles faster: every ``inline`` function compiled as a function of its own, the whole
# compile took 29.3 s of CPU against 27.4 s). So are most steps that call the closed loop (an
# integrator's stage, say): each compiled function of its own is a library into which numba
# links, optimises and translates to machine code its callees again (about 0.5 s of a first
# start each, measured with a function that only calls the closed loop; :func:`separate`
# callees excepted). Against that, every inlined copy is compiled again, so a step called from
# several places can be cheaper compiled once (dop853.rhs; rkmk4.step, called by advance and
# run: 1 to 2 s less of a first start, a step at n = 5 about 2 % slower); which one wins is
# measured.
inline = _compiled(nogil=True, inline="always")


class _Inner(_Dispatcher):
    """A compiled function that only compiled code calls: numba builds no Python entry for it
    (a Python call would jump into nothing, so this refuses it)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(
            f"{self.py_func.__module__}.{self.__name__} has no Python entry (compiled callers "
            "only): call it through closed_loop, or call its .py_func"
        )


def inner(f: Callable[..., Any]) -> _Dispatcher:
    """:data:`jit` without the Python entry, for functions that take the model, an evaluation
    or an integrator's work arrays and are called only from compiled code. The Python entry of
    such a function unpacks every array of those tuples from Python objects; numba builds and
    optimises it with every compile, and nothing calls it (about 4 s of a first start)."""
    options = {**_OPTIONS, "nogil": True, "no_cpython_wrapper": True}
    dispatcher = _Inner(py_func=f, locals={}, targetoptions=options)
    dispatcher.enable_caching()
    return dispatcher


def plain_python(modules: Iterable[types.ModuleType]) -> dict[str, Callable[..., Any]]:
    """Every compiled function of ``modules`` as plain Python, keyed "module.function" (the
    module's last name); calls between them stay plain: each function runs in a copy of its
    module's globals with the dispatchers replaced."""
    modules = list(modules)
    namespaces: dict[str, dict[str, Any]] = {m.__name__: {} for m in modules}
    plain: dict[int, types.FunctionType] = {}
    for module in modules:
        for value in vars(module).values():
            if isinstance(value, Dispatcher) and id(value) not in plain:
                f = value.py_func
                plain[id(value)] = types.FunctionType(
                    f.__code__, namespaces[f.__module__], f.__name__, f.__defaults__, f.__closure__
                )
    for module in modules:
        namespaces[module.__name__].update(
            {
                k: plain.get(id(v), v) if isinstance(v, Dispatcher) else v
                for k, v in vars(module).items()
            }
        )
    return {
        f"{module.__name__.rsplit('.', 1)[-1]}.{key}": plain[id(value)]
        for module in modules
        for key, value in vars(module).items()
        if isinstance(value, Dispatcher) and value.py_func.__module__ == module.__name__
    }
