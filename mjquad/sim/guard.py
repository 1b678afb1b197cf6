"""MuJoCo's C ``mj_step`` for compiled code, failing closed: an ``mju_error`` inside it becomes a
return code and a message, never a process exit.

Why: the compiled chunks (:mod:`mjquad.sim.kernel`) call the C ``mj_step`` directly, outside the
bindings. There MuJoCo's default error handler prints the error and exits the process, so a run
that MuJoCo refuses mid-flight would end with nothing saved. The bindings avoid this with a
``setjmp`` before each call and a thread-local log handler that ``longjmp``\\ s back on an error
(mujoco/python/mujoco/errors.h); this module does the same for compiled callers, in a few lines of
LLVM IR jitted once a process (llvmlite, numba's own dependency):

``guarded_step(model, data, n, ctx) -> 0 | 1`` installs :func:`handler` as this thread's log
handler (MuJoCo's exported ``_mjPRIVATE_setTlsLogHandler``, the one the bindings use), records
``ctx`` for this thread (a pthread key), calls ``setjmp(ctx)`` and ``mj_step`` n times, and
restores the previous handler. The handler forwards warnings and info to the handler that was
active (so mjquad's warning capture still sees them) and, on an error, copies the message into
``ctx`` and ``longjmp``\\ s back: ``guarded_step`` returns 1. The model's data is then mid-step
and is not stepped again (the run stops with status ``failed``, as the bindings' FatalError does).

Each thread has its own handler slot and context, so fleets stepping on threads fail separately.
Where a piece is missing (no glibc-style ``_setjmp``, a MuJoCo without the TLS handler),
:func:`address` is None, :func:`unavailable` says why, and the kernel ticks from Python through
the bindings.
"""

from __future__ import annotations

import ctypes
import os
import threading

import mujoco
import numpy as np

CTX_WORDS = 512  # int64 words of one context: 4 KiB
_JMP, _PREV, _FORWARD, _OUTER, _SUBJECT, _FUNC = 0, 1024, 1032, 1040, 2048, 3072  # byte offsets in a context
_SUBJECT_LEN, _FUNC_LEN = 1023, 127
_ERROR = 3  # mjtLogLevel.mjLOG_ERROR
_SETJMP = "mjquad_guard_setjmp"


class _LogMessage(ctypes.Structure):  # mjLogMessage (include/mujoco/mjtype.h)
    _fields_ = [("level", ctypes.c_int), ("topic", ctypes.c_int), ("subject", ctypes.c_char * 1024),
                ("body", ctypes.c_char_p), ("func", ctypes.c_char_p), ("file", ctypes.c_char_p),
                ("line", ctypes.c_int), ("timestamp", ctypes.c_int)]


def context() -> np.ndarray:
    """A fresh context for :func:`guarded_step` (one per MjData stepping on a thread at a time)."""
    return np.zeros(CTX_WORDS, dtype=np.int64)


def message(ctx: np.ndarray) -> str:
    """The error a failed :func:`guarded_step` recorded: ``"func: subject"``, as the bindings'
    FatalError reads."""
    raw = ctx.view(np.uint8)
    subject = bytes(raw[_SUBJECT:_SUBJECT + _SUBJECT_LEN]).split(b"\0", 1)[0].decode(errors="replace")
    func = bytes(raw[_FUNC:_FUNC + _FUNC_LEN]).split(b"\0", 1)[0].decode(errors="replace")
    return f"{func}: {subject}" if func else subject


def reason(text: str) -> str:
    """A run's reason for an mju_error inside mj_step: the bindings' FatalError text or :func:`message`."""
    return f"MuJoCo error in mj_step: {' '.join(text.split())}"


def _addresses() -> dict[str, int]:
    libc = ctypes.CDLL(None)
    lib = ctypes.CDLL(os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}"))
    out = {}
    for owner, names in ((libc, ("_setjmp", "longjmp", "strncpy", "pthread_getspecific", "pthread_setspecific")),
                         (lib, ("mj_step", "_mjPRIVATE_setTlsLogHandler", "_mjPRIVATE_getGlobalLogHandler"))):
        for name in names:
            out[name] = ctypes.cast(getattr(owner, name), ctypes.c_void_p).value
    return out


def _ir(addr: dict[str, int], key: int, key_bits: int) -> str:
    """The module of ``handler`` and ``guarded_step``, every external function called at its address."""
    from llvmlite import ir

    i8p, i32, i64, void = ir.IntType(8).as_pointer(), ir.IntType(32), ir.IntType(64), ir.VoidType()
    ikey = ir.IntType(key_bits)
    handler_t = ir.FunctionType(void, [i8p])
    sigs = {"_setjmp": ir.FunctionType(i32, [i8p]), "longjmp": ir.FunctionType(void, [i8p, i32]),
            "strncpy": ir.FunctionType(i8p, [i8p, i8p, i64]), "pthread_getspecific": ir.FunctionType(i8p, [ikey]),
            "pthread_setspecific": ir.FunctionType(i32, [ikey, i8p]), "mj_step": ir.FunctionType(void, [i8p, i8p]),
            "_mjPRIVATE_setTlsLogHandler": ir.FunctionType(handler_t.as_pointer(), [handler_t.as_pointer()]),
            "_mjPRIVATE_getGlobalLogHandler": ir.FunctionType(handler_t.as_pointer(), [])}
    module = ir.Module(name="mjquad_guard")
    # declared by name, not called at an address: LLVM keeps returns_twice on a declaration (the
    # optimiser must not cache values across it); _build binds the name to libc's _setjmp
    setjmp = ir.Function(module, sigs["_setjmp"], name=_SETJMP)
    setjmp.attributes.add("returns_twice")

    def fn(b, name):
        return b.inttoptr(ir.Constant(i64, addr[name]), sigs[name].as_pointer())

    def at(b, ctx, offset, ty):  # a pointer of type ty* to ctx + offset bytes
        return b.bitcast(b.gep(ctx, [ir.Constant(i64, offset)]), ty.as_pointer())

    handler = ir.Function(module, handler_t, name="handler")
    b = ir.IRBuilder(handler.append_basic_block("entry"))
    msg = handler.args[0]
    ctx = b.call(fn(b, "pthread_getspecific"), [ir.Constant(ikey, key)])
    with b.if_then(b.icmp_unsigned("==", ctx, ir.Constant(i8p, None))):
        # no guarded step on this thread (MuJoCo kept the handler past one): the global handler's
        # behaviour, an error included (it exits), as without a guard
        b.call(b.call(fn(b, "_mjPRIVATE_getGlobalLogHandler"), []), [msg])
        b.ret_void()
    level = b.load(b.bitcast(msg, i32.as_pointer()))
    with b.if_then(b.icmp_signed("!=", level, ir.Constant(i32, _ERROR))):
        forward = b.load(at(b, ctx, _FORWARD, handler_t.as_pointer()))
        with b.if_then(b.icmp_unsigned("!=", forward, ir.Constant(handler_t.as_pointer(), None))):
            b.call(forward, [msg])
        b.ret_void()
    b.call(fn(b, "strncpy"), [b.gep(ctx, [ir.Constant(i64, _SUBJECT)]),
                              b.gep(msg, [ir.Constant(i64, _LogMessage.subject.offset)]), ir.Constant(i64, _SUBJECT_LEN)])
    func = b.load(at(b, msg, _LogMessage.func.offset, i8p))
    with b.if_then(b.icmp_unsigned("!=", func, ir.Constant(i8p, None))):
        b.call(fn(b, "strncpy"), [b.gep(ctx, [ir.Constant(i64, _FUNC)]), func, ir.Constant(i64, _FUNC_LEN)])
    b.call(fn(b, "longjmp"), [ctx, ir.Constant(i32, 1)], attrs=("noreturn",))
    b.unreachable()

    guarded = ir.Function(module, ir.FunctionType(i32, [i8p, i8p, i64, i8p]), name="guarded_step")
    guarded.attributes.add("noinline")
    model, data, n, ctx = guarded.args
    b = ir.IRBuilder(guarded.append_basic_block("entry"))
    hp = handler_t.as_pointer()
    prev = b.call(fn(b, "_mjPRIVATE_setTlsLogHandler"), [handler])
    b.store(prev, at(b, ctx, _PREV, hp))  # in memory: read again after a longjmp
    outer = b.call(fn(b, "pthread_getspecific"), [ir.Constant(ikey, key)])  # a guarded step this one runs inside
    b.store(outer, at(b, ctx, _OUTER, i8p))
    # where warnings go: the handler that was active; inside another guarded step, where that one's go
    nested = b.icmp_unsigned("==", prev, handler)
    is_null = b.icmp_unsigned("==", prev, ir.Constant(hp, None))
    with b.if_else(nested) as (then, otherwise):
        with then:
            inherited = b.load(at(b, outer, _FORWARD, hp))
            then_block = b.block
        with otherwise:
            glob = b.select(is_null, b.call(fn(b, "_mjPRIVATE_getGlobalLogHandler"), []), prev)
            other_block = b.block
    forward = b.phi(hp)
    forward.add_incoming(inherited, then_block)
    forward.add_incoming(glob, other_block)
    b.store(forward, at(b, ctx, _FORWARD, hp))
    b.call(fn(b, "pthread_setspecific"), [ir.Constant(ikey, key), ctx])
    jumped = b.call(setjmp, [ctx])
    body, fail = guarded.append_basic_block("body"), guarded.append_basic_block("fail")
    b.cbranch(b.icmp_signed("==", jumped, ir.Constant(i32, 0)), body, fail)

    def restore(b):
        b.call(fn(b, "_mjPRIVATE_setTlsLogHandler"), [b.load(at(b, ctx, _PREV, hp))])
        b.call(fn(b, "pthread_setspecific"), [ir.Constant(ikey, key), b.load(at(b, ctx, _OUTER, i8p))])

    b = ir.IRBuilder(body)
    loop, after = guarded.append_basic_block("loop"), guarded.append_basic_block("after")
    b.cbranch(b.icmp_signed(">", n, ir.Constant(i64, 0)), loop, after)
    b = ir.IRBuilder(loop)
    i = b.phi(i64)
    i.add_incoming(ir.Constant(i64, 0), body)
    b.call(fn(b, "mj_step"), [model, data])
    nxt = b.add(i, ir.Constant(i64, 1))
    i.add_incoming(nxt, loop)
    b.cbranch(b.icmp_signed("<", nxt, n), loop, after)
    b = ir.IRBuilder(after)
    restore(b)
    b.ret(ir.Constant(i32, 0))
    b = ir.IRBuilder(fail)
    restore(b)
    b.ret(ir.Constant(i32, 1))
    return str(module)


def _build():
    """(address of guarded_step, the engine that holds it), or raises OSError/AttributeError/RuntimeError."""
    import llvmlite.binding as llvm

    addr = _addresses()
    key_t = ctypes.c_uint  # pthread_key_t (glibc: unsigned int)
    key = key_t()
    libc = ctypes.CDLL(None)
    if libc.pthread_key_create(ctypes.byref(key), None) != 0:
        raise RuntimeError("pthread_key_create failed")
    for init in ("initialize_native_target", "initialize_native_asmprinter"):
        getattr(llvm, init)()
    llvm.add_symbol(_SETJMP, addr["_setjmp"])
    mod = llvm.parse_assembly(_ir(addr, key.value, 8 * ctypes.sizeof(key_t)))
    mod.verify()
    target = llvm.Target.from_default_triple().create_target_machine()
    engine = llvm.create_mcjit_compiler(mod, target)
    engine.finalize_object()
    return engine.get_function_address("guarded_step"), engine


_lock = threading.Lock()
_built: list = []  # [(address or None, the engine that owns the code, why not)], once a process


def _once() -> tuple:
    with _lock:  # fleets on threads may build their first compiled tick together
        return _build_once()


def _build_once() -> tuple:
    if not _built:
        try:
            _built.append((*_build(), ""))
        except (OSError, AttributeError, RuntimeError, ImportError) as e:  # no glibc-style symbols, or no TLS handler
            _built.append((None, None, f"{type(e).__name__}: {e}"))
    return _built[0]


def address() -> int | None:
    """The address of ``guarded_step(model, data, n, ctx) -> int``, jitted on the first call; None
    where it cannot be built (:func:`unavailable` says why)."""
    return _once()[0]


def unavailable() -> str:
    """Why :func:`address` is None ("" when it is not)."""
    return _once()[2]


def guarded_step(model, data, n: int, ctx: np.ndarray) -> int:
    """The guarded step from Python (the same machine code, through ctypes): ``model`` and ``data``
    are the bindings' MjModel and MjData; 0, or 1 with :func:`message` ``(ctx)`` on an mju_error."""
    if not _callable:
        _callable.append(ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int64,
                                          ctypes.c_void_p)(address()))
    try:
        return _callable[0](model._address, data._address, n, ctx.ctypes.data)
    except SystemError as e:
        raise_callback_error(e)


def raise_callback_error(e: SystemError):
    """A Python callback of MuJoCo's (``mjcb_*``) raised inside a guarded step: the bindings set
    its exception and called mju_error, and the compiled caller returned with the exception set,
    which CPython reports as this SystemError caused by it. Raise the callback's own exception, as
    the bindings' mj_step would (a KeyboardInterrupt stays one); any other SystemError as it is."""
    if e.__cause__ is None:
        raise e
    raise e.__cause__ from None


_callable: list = []
