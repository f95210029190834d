"""Compiled kinematics of reach queries: the hand and its Jacobian at the J samples of a movement.

The reach solver evaluates the hand position and its Jacobian at every sample of a movement
once per iteration; CasADi's Python call costs ~40 ns per number, so the mapped CasADi
function's generated C is compiled once (:mod:`primopt.codegen`) and called through ctypes
on numpy buffers. May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.codegen`.
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.arm import ArmModel

#: gcc flags of the compiled reach kinematics.
_CFLAGS = ("-O2",)


class ReachKinematics:
    """Hand position and its Jacobian wrt q at the J samples of a movement.

    A CasADi SX function of one posture (fk and d fk/dq: 3 + 3n numbers),
    mapped over the J samples. When a C compiler is there, its CasADi-generated C code is
    compiled once (in the private cache of :mod:`primopt.codegen`, keyed by the source's hash)
    and called through ctypes on numpy buffers, which avoids the ~40 ns per number of CasADi's
    Python conversion (about 15 us for all J samples instead of ~0.5 ms); otherwise (with a
    warning, once) the CasADi function is called.
    """

    def __init__(self, arm: ArmModel, samples: int) -> None:
        n = arm.n
        q = ca.SX.sym("q", n)
        tip = arm.fk(q)
        full = ca.densify(ca.vertcat(tip, ca.vec(ca.jacobian(tip, q))))
        self.samples, self.n = samples, n
        self.functions = [
            ca.Function(name, [q], [out]).map(f"primopt_reach_{name}", "serial", samples, [], [])
            for name, out in (("full", full), ("tip", ca.densify(tip)))
        ]
        self.width = [int(f.size1_out(0)) for f in self.functions]
        self._input = np.zeros((samples, n))
        self._outputs = [np.zeros((samples, w)) for w in self.width]
        self._calls = None
        self._keep: list = []  # the buffers the compiled calls point into
        try:
            self._calls = self._compile()
            probe = np.linspace(-0.5, 0.5, samples * n).reshape(samples, n)
            for i, f in enumerate(self.functions):  # the compiled code must agree with CasADi
                if not np.allclose(self._call(i, probe), f(probe.T).full().T):
                    raise RuntimeError("they disagree with CasADi")
        except (OSError, AttributeError, RuntimeError) as exc:
            self._calls = None
            codegen.warn_once(f"cannot use the compiled reach kinematics ({exc}); uncompiled")

    def _compile(self) -> list | None:
        """The ctypes calls of the compiled functions (None when they cannot be compiled)."""
        import ctypes

        options = {"casadi_int": "long long int"}
        gen = ca.CodeGenerator("primopt_reach.c", {"with_header": False, **options})
        for f in self.functions:
            gen.add(f)
        key = hashlib.sha256((gen.dump() + " ".join(_CFLAGS)).encode()).hexdigest()[:24]
        lib = codegen.library(
            f"reach_points_{key}",
            self.functions,
            what="the reach kinematics",
            cflags=_CFLAGS,
            options=options,
            one_file=True,
        )
        if lib is None:
            return None
        dll = ctypes.CDLL(lib)
        calls = []
        for f, out in zip(self.functions, self._outputs, strict=True):
            fn = getattr(dll, f.name())
            fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
            fn.restype = ctypes.c_int
            arg = (ctypes.c_void_p * max(int(f.sz_arg()), 1))()
            res = (ctypes.c_void_p * max(int(f.sz_res()), 1))()
            iw = np.zeros(max(int(f.sz_iw()), 1), dtype=np.int64)
            w = np.zeros(max(int(f.sz_w()), 1))
            arg[0], res[0] = self._input.ctypes.data, out.ctypes.data
            # the pointers as plain ints, once: ``array.ctypes`` costs ~2 us per call
            self._keep.append((arg, res, iw, w))
            calls.append(
                (
                    fn,
                    ctypes.cast(arg, ctypes.c_void_p),
                    ctypes.cast(res, ctypes.c_void_p),
                    iw.ctypes.data,
                    w.ctypes.data,
                )
            )
        return calls

    def _call(self, i: int, q: np.ndarray) -> np.ndarray:
        if self._calls is None:
            return self.functions[i](q.T).full().T
        fn, arg, res, iw, w = self._calls[i]
        self._input[...] = q
        if fn(arg, res, iw, w, 0) != 0:
            raise RuntimeError("compiled kinematics failed")
        return self._outputs[i].copy()

    def full(self, q: np.ndarray) -> np.ndarray:
        """(J, 3 + 3n): hand, vec(d hand/dq) (column-major)."""
        return self._call(0, q)

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(J, 3): hand positions."""
        return self._call(1, q)
