"""``torch.compile`` for the renderer's opt-in compiled path: lazy kernels, the on-disk cache, the fallback.

* :func:`kernel` wraps a plain tensor function; it is compiled on its first call (``dynamic=True``,
  ``fullgraph=True``: one graph per kernel), once per process, and reused for every later shape. Dynamo
  specialises sizes 0 and 1 (one more compile the first time a kernel sees such a size; callers never pass
  empty inputs); treating them as general sizes (``backed_size_oblivious``) gave 30 % slower kernels.
* The compiled code is cached on disk by inductor (its FX graph cache), in ``$TORCHINDUCTOR_CACHE_DIR`` when
  set, else ``<trumans_vision cache>/inductor`` (``$TRUMANS_VISION_CACHE``, ``$XDG_CACHE_HOME/trumans_vision``
  or ``~/.cache/trumans_vision``, as the mannequins): a later process skips the C++ compilation (it still
  traces each kernel once, seconds).
* :func:`available` tries a tiny kernel once per process. Without a working compiler (no C++ compiler
  for the CPU, no Triton for CUDA, ...) it logs ONE warning and returns False; callers then run the eager
  path, whose outputs are the reference. A kernel whose compilation fails later does the same
  (:class:`CompileUnavailable` is raised to the caller, which falls back).

Nothing here runs, and ``torch._dynamo`` is not imported, unless the compiled path is asked for.
"""

from __future__ import annotations

import logging
import os

__all__ = ["kernel", "available", "CompileUnavailable", "disabled_reason"]

log = logging.getLogger(__name__)

_STATE: dict = {"disabled": None}


class CompileUnavailable(RuntimeError):
    """``torch.compile`` cannot compile here (the reason is in the message); use the eager path."""


def disabled_reason() -> str | None:
    """Why the compiled path is off in this process (None while it works or was not tried)."""
    return _STATE["disabled"]


def _set_cache_dir() -> None:
    if "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
        from trumans_vision.body.mannequin import cache_root

        os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(cache_root() / "inductor")


def _is_compile_failure(e: BaseException) -> bool:
    """True for errors of the compiler backend (no C++ compiler, compiler crash, no Triton), not for errors
    of the traced code itself (those are bugs and propagate)."""
    import torch

    kinds = [torch._dynamo.exc.BackendCompilerFailed]
    inductor_error = getattr(getattr(torch._inductor, "exc", None), "InductorError", None)
    if inductor_error is not None:
        kinds.append(inductor_error)
    return isinstance(e, tuple(kinds))


def _disable(e: BaseException) -> CompileUnavailable:
    first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    reason = f"{type(e).__name__}: {first}"[:300]
    if _STATE["disabled"] is None:
        _STATE["disabled"] = reason
        log.warning("torch.compile is not available here (%s); rendering with the eager path", reason)
    return CompileUnavailable(reason)


class _Kernel:
    """A tensor function compiled on first use (see the module docstring)."""

    def __init__(self, fn):
        self.fn = fn
        self.__name__ = fn.__name__
        self.__doc__ = fn.__doc__
        self._compiled = None

    def __call__(self, *args):
        import torch

        if _STATE["disabled"] is not None:
            raise CompileUnavailable(_STATE["disabled"])
        if self._compiled is None:
            _set_cache_dir()
            self._compiled = torch.compile(self.fn, dynamic=True, fullgraph=True)
        try:
            return self._compiled(*args)
        except Exception as e:  # noqa: BLE001 - sorted by _is_compile_failure, the rest re-raised
            if _is_compile_failure(e):
                raise _disable(e) from e
            raise


def kernel(fn) -> _Kernel:
    """``fn`` (a function of tensors and Python scalars) compiled on its first call."""
    return _Kernel(fn)


def _probe(x):
    return x * 2.0 + 1.0


def available(device="cpu") -> bool:
    """Whether ``torch.compile`` works for ``device`` in this process (tried once per device type, with a
    tiny kernel; one warning if not)."""
    import torch

    kind = torch.device(device).type
    probes = _STATE.setdefault("probes", {})
    if _STATE["disabled"] is None and kind not in probes:
        x = torch.arange(4, dtype=torch.float32, device=device)
        try:
            probes[kind] = bool(torch.equal(kernel(_probe)(x), x * 2.0 + 1.0))
        except CompileUnavailable:
            probes[kind] = False
    return _STATE["disabled"] is None and probes.get(kind, False)
