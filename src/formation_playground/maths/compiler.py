"""How the maths runs: compiled by numba, or the same functions executed as plain Python.

Every function of the closed loop and the integrators is written once, UAV by UAV, on small
tuples (``vec3``), and decorated with :data:`jit` (callable from Python), :data:`inner` (called
only from compiled code) or :data:`inline` (part of its caller), and a few large ones
:func:`separate` (callers call their machine code, not a copy). numba compiles it on first use
and caches the machine code on disk, so the compile (tens of seconds) is paid once per machine.
:func:`plain_python` gives the same functions as ordinary Python (numba's ``py_func``, with every
call between them rebound to the plain version): identical operations in the same order, much
slower, available at once. The playground runs on it while the compile runs in a background
process (``warm_up.compile_in_background``).

This module is the package's only adapter to numba. It uses numba, it does not patch it: every
way the maths compiles differently lives in subclasses of numba's classes, which only the
maths' own dispatchers use (:class:`_Dispatcher`, built by the decorators here), so any other
numba code in the same process (a notebook's, a test suite's) compiles, caches and runs as
numba alone would run it. The subclasses:

- :class:`_Dispatcher` (numba's ``CPUDispatcher``): one version per argument type; a lock per
  version shared between processes while it compiles; :func:`loading_only`; the stale caller
  of a separate function compiled anew; and its own cache and pipeline, below.
- :class:`_FunctionCache` (numba's ``FunctionCache``) with :class:`_LockedIndex` (numba's
  ``IndexDataCacheFile``): numba's cache checks the source file of each compiled function, not
  of the functions it calls; the maths is spread over several modules, so each function is
  stamped with a hash of all of them as well (editing any one recompiles every function that
  may inline it), and the index is locked around each save and load.
- :class:`_Compiler` (numba's ``Compiler``) builds each version into a :class:`_Library`
  (numba's ``JITCodeLibrary``): a separate callee is called by its symbol, not linked in; the
  Python entry is left unoptimised; an array returned to Python is refused.

Where it relies on numba's private attributes (checked when this module is imported, or when a
dispatcher is created: a missing one fails there, naming it), it is written for numba 0.68.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import importlib
import inspect
import os
import sys
import threading
import time
import types
import weakref
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numba

#: The numba this adapter is written for and tested with.
TESTED_NUMBA = "0.68.1"
if not numba.__version__.startswith("0.68."):
    raise ImportError(
        f"formation_playground.maths.compiler is written for numba {TESTED_NUMBA} (it relies "
        f"on some of its private attributes); numba {numba.__version__} is installed"
    )

from numba.core import caching, codegen, sigutils  # noqa: E402
from numba.core import compiler as numba_compiler  # noqa: E402
from numba.core import types as numba_types  # noqa: E402
from numba.core.compiler_lock import global_compiler_lock  # noqa: E402
from numba.core.dispatcher import Dispatcher  # noqa: E402
from numba.core.registry import CPUDispatcher, cpu_target  # noqa: E402


class NumbaChangedError(ImportError):
    """numba lacks an attribute this adapter relies on (another numba than the tested one)."""


def _numba(owner: object, name: str) -> Any:
    """``owner.name``, an attribute of numba's (a class's, or an instance's) that this module
    relies on; where it is missing, a :class:`NumbaChangedError` naming it."""
    try:
        return getattr(owner, name)
    except AttributeError:
        mro = (owner if isinstance(owner, type) else type(owner)).__mro__
        cls = next(c for c in mro if c.__module__.split(".")[0] == "numba")  # not a subclass here
        raise NumbaChangedError(
            f"numba {numba.__version__} has no {cls.__module__}.{cls.__qualname__}.{name}, "
            f"which formation_playground.maths.compiler relies on (tested with numba "
            f"{TESTED_NUMBA})"
        ) from None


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


#: Part of every maths function's cache stamp, beside numba's stamp of its own file.
_STAMP = _package_stamp()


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


class _LockedIndex(caching.IndexDataCacheFile):
    """numba's index and data files of a function's cache, with an exclusive lock around each
    save and load. numba saves a version by reading the function's index, adding a data file
    and writing the index back, with no lock: two processes compiling at once (a first start
    compiles in two) could each number a different version 1, and one would load the other's
    code. The lock makes that one step."""

    def save(self, key: object, data: object) -> None:
        with _exclusive(self._index_path + ".lock"):
            super().save(key, data)

    def load(self, key: object) -> object:
        with _exclusive(self._index_path + ".lock"):
            return super().load(key)


class _FunctionCache(caching.FunctionCache):
    """numba's cache of a maths function on disk (same folder, same file names), whose index is
    a :class:`_LockedIndex` stamped with numba's stamp of the function's file and
    :data:`_STAMP`: a version cached before any maths module was edited is not loaded."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        numbas = _numba(self, "_cache_file")
        self._cache_file = _LockedIndex(
            cache_path=self.cache_path,
            filename_base=_numba(self, "_impl").filename_base,
            source_stamp=(_numba(numbas, "_source_stamp"), _STAMP),
        )

    @property
    def index_path(self) -> str:
        """The file of the function's index."""
        return self._cache_file._index_path


# ---- compiling a version once between processes -----------------------------------------
# Two processes that start on an empty cache at once (a first start's two children, or the
# test workers, serve's workers) would each compile the functions they share. An exclusive
# lock per version of a function, held while it compiles, makes the second wait and then load
# the first one's code from the cache. Locks are taken in call order (a version's lock, then
# its callees' as they compile); none of the maths is recursive, so two processes cannot each
# hold what the other waits for. In a process, numba's own compiler lock lets one thread
# compile at a time, and a version's lock is taken once however deep its compile re-enters.
_held: set[str] = set()


def version_lock(dispatcher: Dispatcher, sig: Any) -> str | None:
    """The file whose lock a compile of ``dispatcher``'s version ``sig`` holds (None if it is
    not a maths function cached on disk: there is nothing to share)."""
    index = getattr(getattr(dispatcher, "_cache", None), "index_path", None)
    if index is None:
        return None
    args, _ = sigutils.normalize_signature(sig)
    version = hashlib.sha256(str(tuple(args)).encode()).hexdigest()[:16]
    return f"{index}.{version}.lock"


def has_cache_index(dispatcher: Dispatcher) -> bool:
    """numba's cache holds some version of ``dispatcher`` (its index file exists): where it
    does not, nothing of it can load."""
    index = getattr(getattr(dispatcher, "_cache", None), "index_path", None)
    return index is not None and Path(index).exists()


class NotCachedError(Exception):
    """A version :func:`loading_only` did not find in numba's cache."""


_loading = threading.local()  # .only: this thread's compiles load from the cache or raise


@contextlib.contextmanager
def loading_only() -> Iterator[None]:
    """In the body, this thread compiles no maths: each version it needs is loaded from numba's
    cache, and one that is not there raises :class:`NotCachedError` (a warm start can then load
    everything where it runs, with no compiling process)."""
    before = getattr(_loading, "only", False)
    _loading.only = True
    try:
        yield
    finally:
        _loading.only = before


#: The environment variable naming a file where each process notes every wait of more than
#: 10 ms for a version another process was compiling (a first start's children, for one): how
#: a priority inversion between them was found (``benchmarks/first_start.py`` shows the waits).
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


# ---- separate functions: called by their symbol, not linked into each caller ----------------
# numba links a copy of every compiled callee into each caller's machine-code library, then
# optimises and translates the whole again: the closed loop would be translated once for each
# of its callers (evaluate_into, RKMK4's step, advance and run, DOP853's right-hand side and
# run, and the loop with messages likewise). A function marked :func:`separate` is compiled
# once, into its own library; a compiled caller calls its symbol, which the JIT resolves among
# the libraries already loaded. Its version is loaded before the caller's: at compile time
# numba compiles callees first, and a caller loaded from the cache first runs its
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
        if not _symbol_defined(callee.targetctx.codegen(), self.symbol):
            # Loaded, the caller would call an unresolved symbol (a segmentation fault, checked
            # without this): it is compiled again instead.
            raise StaleCallerError(f"{self.module}.{self.name}{self.args} is not {self.symbol}")


def _symbol_defined(cpu_codegen: Any, symbol: str) -> bool:
    """The JIT of ``cpu_codegen`` has the machine code of ``symbol``."""
    return bool(_numba(cpu_codegen, "_engine").is_symbol_defined(symbol))


def separate(dispatcher: _Dispatcher) -> _Dispatcher:
    """Compile ``dispatcher`` into machine code of its own, which compiled callers call rather
    than link a copy of: for a large function called once per evaluation or step, whose call
    costs nothing beside its body (a step at n = 5, 200, 1000 and whole runs: no difference
    measured)."""
    dispatcher.separate = True
    return dispatcher


#: The library of each loaded version of a separate function, with its callers' reload hook.
_CALLED_AS: weakref.WeakKeyDictionary[Any, _LoadVersion] = weakref.WeakKeyDictionary()


def _called_by_symbol(dispatcher: _Dispatcher, sig: Any, entry: Any) -> Any:
    """Note the library of a separate function's version, so that callers do not link it."""
    if dispatcher.separate:
        args, _ = sigutils.normalize_signature(sig)
        cres = dispatcher.overloads[tuple(args)]
        f = dispatcher.py_func
        _CALLED_AS[cres.library] = _LoadVersion(
            f.__module__, f.__qualname__, tuple(args), cres.fndesc.mangled_name
        )
    return entry


# ---- the machine code of a version: the maths' library and pipeline ------------------------
def _holds_array(t: Any) -> bool:
    if isinstance(t, numba_types.Array):
        return True
    return isinstance(t, numba_types.BaseTuple) and any(_holds_array(x) for x in t.types)


#: The name numba's CPUContext.create_cpython_wrapper gives the module of a Python entry.
_PYTHON_ENTRY_MODULE = "wrapper"


class _Library(codegen.JITCodeLibrary):
    """numba's library of a version's machine code, as the maths' pipeline builds it.

    - A separate callee (:data:`_CALLED_AS`) is not linked in: the caller declares its symbol,
      and gets the callee's reload hook, which numba stores with the caller in the cache.
    - The Python entry (the module numba's ``create_cpython_wrapper`` adds) is left unoptimised
      (LLVM's ``optnone``, with ``noinline`` as LLVM requires). The Python entry of a maths
      function unpacks every array of the model's, the evaluation's and the recording's tuples,
      each with its error path and the clean-up of the ones before it: a large function for
      LLVM to optimise, though its work per call is a few microseconds of glue around numba's C
      helpers. Unoptimised, it compiles much faster (translated by LLVM's fast instruction
      selector) and a call is a fraction of a microsecond slower (``benchmarks/first_start.py``
      and ``benchmarks/run.py`` measure both). The function it calls is optimised as before.
    - Without numba's reference counting, a Python entry that returns an array is refused
      (:func:`_refuse_array_to_python`).
    """

    def __init__(self, cpu_codegen: Any, name: str, state: Any = None) -> None:
        super().__init__(cpu_codegen, name)
        #: The pipeline's state while it compiles into this library (None before and after).
        self._pipeline_state = state

    def add_linking_library(self, library: Any) -> None:
        load = _CALLED_AS.get(library)
        if load is None:
            super().add_linking_library(library)
            return
        library._ensure_finalized()  # as numba's: its code is in the JIT before the caller's
        self._reload_init.add(load)  # numba stores it with the caller and runs it before a load

    def add_ir_module(self, ir_module: Any) -> None:
        if ir_module.name == _PYTHON_ENTRY_MODULE:
            if self._pipeline_state is not None:
                _refuse_array_to_python(self._pipeline_state)
            for function in ir_module.functions:
                if not function.is_declaration:
                    function.attributes.add("noinline")  # LLVM's condition for optnone
                    function.attributes.add("optnone")
        super().add_ir_module(ir_module)


def _refuse_array_to_python(state: Any) -> None:
    """Refuse the Python entry of a version compiled without reference counting that returns an
    array. Without it numba boxes an array as the Python array it came from: a view in a
    returned tuple comes back as the whole array (checked; numba refuses only a view returned
    alone)."""
    if not state.targetctx.enable_nrt and _holds_array(state.return_type):
        raise TypeError(
            f"{state.func_id.func_qualname} returns an array to Python: the maths is compiled "
            "without reference counting (compiler._OPTIONS), so it writes into arrays it is given"
        )


class _Compiler(numba_compiler.Compiler):
    """numba's pipeline (nopython mode), compiling into a :class:`_Library`."""

    def _compile_core(self) -> Any:
        state = self.state
        if state.library is None:  # else numba's lowering would create its own library
            library = _Library(state.targetctx.codegen(), state.func_id.func_qualname, state)
            library.enable_object_caching()  # as numba's lowering does: it can be cached
            state.library = library
        library = state.library
        try:
            return super()._compile_core()
        finally:
            if isinstance(library, _Library):
                library._pipeline_state = None


def _check_numba() -> None:
    """Fail now, naming it, where numba lacks what this module overrides or relies on, rather
    than inside a compile. Instance attributes are read from probes (an index, a library, the
    JIT), or where the instances are made (the cache in _FunctionCache, the dispatcher in
    _Dispatcher)."""
    for cls, names in (
        (Dispatcher, ("compile", "enable_caching", "get_call_template", "add_overload")),
        (caching.FunctionCache, ("load_overload", "cache_path")),
        (caching.IndexDataCacheFile, ("save", "load")),
        (codegen.JITCodeLibrary, ("add_linking_library", "add_ir_module", "_ensure_finalized")),
        (codegen.JITCodeLibrary, ("enable_object_caching",)),
        (numba_compiler.Compiler, ("_compile_core",)),
    ):
        for name in names:
            _numba(cls, name)
    if "pipeline_class" not in inspect.signature(Dispatcher.__init__).parameters:
        raise NumbaChangedError(
            f"numba {numba.__version__}'s Dispatcher takes no pipeline_class, which "
            f"formation_playground.maths.compiler relies on (tested with numba {TESTED_NUMBA})"
        )
    index = caching.IndexDataCacheFile("", "probe", None)
    _numba(index, "_index_path")
    _numba(index, "_source_stamp")
    cpu_codegen = cpu_target.target_context.codegen()
    _numba(_Library(cpu_codegen, "probe"), "_reload_init")
    _symbol_defined(cpu_codegen, "probe")


_check_numba()


class _NoCachedLoad:
    """A dispatcher's cache that finds nothing and saves as usual: compile a stale caller anew."""

    def __init__(self, cache: Any) -> None:
        self._cache = cache

    def load_overload(self, sig: Any, target_context: Any) -> None:
        return None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._cache, name)


#: What every compiled function of the maths is compiled with:
#: - numpy's float semantics: a division by zero gives inf or nan, as in the plain execution;
#: - no C entry point: numba builds one for each version, for passing the function as a value,
#:   which the maths never does (a share of the compile for nothing);
#: - no reference counting (numba's NRT off). Every array the maths works in comes from the
#:   Python caller, which holds it for the call, so counting its references is work for
#:   nothing. numba counts each array of a tuple it passes, stores or unpacks, so for the
#:   model's and the evaluation's tuples that was a large share of the compile
#:   (``benchmarks/first_start.py``). The price: the compiled maths cannot allocate an array
#:   (numba refuses to compile np.empty then), so its work arrays are in the tuples
#:   (model.Frame, rkmk4.Stages, dop853.Solver, links.Inbox), and it cannot hand an array back
#:   to Python (:func:`_refuse_array_to_python`).
_OPTIONS = {"error_model": "numpy", "no_cfunc_wrapper": True, "nopython": True, "_nrt": False}


class _Dispatcher(CPUDispatcher):
    """A compiled function of the maths: one version per set of argument types, compiled by
    :class:`_Compiler` and cached in a :class:`_FunctionCache`.

    numba compiles a function called from compiled code once per literal argument it is given
    (``matrix(frame.rotation, 1)``, ``received_input(model, rx, 2, ...)``), to fold the
    constant. LLVM folds it anyway where it inlines a small callee, and the maths passes row
    numbers and derivative orders as literals everywhere: one version per argument type
    compiles markedly fewer versions, at the price of the closed loop with messages running a
    few per cent slower at small n (``benchmarks/run.py``). Calls from Python carry no
    literals."""

    #: Keep numba's version per literal argument (:func:`per_literal`).
    literal_versions = False
    #: Callers call this function's machine code rather than link a copy (:func:`separate`).
    separate = False

    def __init__(
        self,
        py_func: Callable[..., Any],
        locals: dict[str, Any] | None = None,
        targetoptions: dict[str, Any] | None = None,
        pipeline_class: type = _Compiler,
    ) -> None:
        super().__init__(py_func, locals, targetoptions, pipeline_class)
        _numba(self, "_cache")
        _numba(self, "_cache_hits")

    def enable_caching(self) -> None:
        self._cache = _FunctionCache(self.py_func)

    def get_call_template(self, args: Any, kws: Any) -> Any:
        if not self.literal_versions:
            args = tuple(numba_types.unliteral(a) for a in args)
            kws = {k: numba_types.unliteral(v) for k, v in kws.items()}
        return super().get_call_template(args, kws)

    def compile(self, sig: Any) -> Any:
        """numba's compile of version ``sig`` (or its load from the cache), under the version's
        lock (:func:`version_lock`); under :func:`loading_only`, a load or NotCachedError."""
        if getattr(_loading, "only", False):
            try:
                return _called_by_symbol(self, sig, self._load_cached(sig))
            except StaleCallerError as e:
                raise NotCachedError(str(e)) from e
        path = version_lock(self, sig)
        if path is None:
            return self._compile_or_rebuild(sig)
        with global_compiler_lock:
            if path in _held:
                return self._compile_or_rebuild(sig)
            asked = time.time()
            with _exclusive(path):
                _log_wait(self, sig, asked)
                _held.add(path)
                try:
                    return self._compile_or_rebuild(sig)  # loads it if another process compiled it
                finally:
                    _held.discard(path)

    def _load_cached(self, sig: Any) -> Any:
        """numba's compile on a cache hit, and NotCachedError where it would compile."""
        args, _ = sigutils.normalize_signature(sig)
        with global_compiler_lock:
            existing = self.overloads.get(tuple(args))
            if existing is not None:
                return existing.entry_point
            cres = self._cache.load_overload(sig, self.targetctx)
            if cres is None:
                f = self.py_func
                raise NotCachedError(f"{f.__module__}.{f.__qualname__}{args}")
            self._cache_hits[sig] += 1
            self.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            self.add_overload(cres)
            return cres.entry_point

    def _compile_or_rebuild(self, sig: Any) -> Any:
        """numba's compile (or load); where the cached version calls a stale callee, a compile
        anew. A separate function's version is noted for its callers."""
        with global_compiler_lock:
            try:
                entry = super().compile(sig)
            except StaleCallerError:
                cache = self._cache
                self._cache = _NoCachedLoad(cache)
                try:
                    entry = super().compile(sig)
                finally:
                    self._cache = cache
        return _called_by_symbol(self, sig, entry)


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
# call then waiting for it to come back (fewer frames a second for a class of tabs,
# benchmarks/classroom_load.py). Whole runs (a sweep, the trade-off curve) release it.
jit_holding_gil = _compiled()
# Small functions that take tuples of arrays are inlined where they are called (first for
# numba's reference counts per array of a passed tuple; without them, see _OPTIONS, inlining
# still compiles faster). So are most steps that call the closed loop (an integrator's stage,
# say): each compiled function of its own is a library into which numba links, optimises and
# translates to machine code its callees again (:func:`separate` callees excepted). Against
# that, every inlined copy is compiled again, so a step called from several places can be
# cheaper compiled once (dop853.rhs; rkmk4.step, called by advance and run); which one wins is
# measured (``benchmarks/first_start.py``).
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
    such a function unpacks every array of those tuples from Python objects; numba would build
    and optimise it with every compile, and nothing calls it."""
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
