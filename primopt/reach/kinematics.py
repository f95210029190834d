"""Compiled kinematics of reach queries: the hand at a movement's samples, the GN model.

The reach solver evaluates the hand and its Jacobian at every sample of a movement once per
iteration; CasADi's Python call costs a conversion per number (docs/benchmarks.md), so the
mapped CasADi functions' generated C is compiled once (:mod:`primopt.codegen`) and called
through ctypes on numpy buffers. :class:`ReachKinematics` gives the hand (and its Jacobian
wrt q) at the samples; :class:`ReachModel` the whole Gauss-Newton model of a query in one
call (objective, gradient, terminal residual and its Jacobian, J'WJ + the prior's curvature
and the full Hessian), its terms those of :mod:`primopt.reach.objective`.
May use: casadi, numpy, :mod:`primopt.arm`, :mod:`primopt.codegen`,
:mod:`primopt.reach.objective`.
"""

from __future__ import annotations

import ctypes
import hashlib

import casadi as ca
import numpy as np

from primopt import codegen
from primopt.arm import ArmModel
from primopt.reach.objective import ReachObjective

#: gcc flags of the compiled reach kinematics.
_CFLAGS = ("-O2",)
#: gcc flags of the compiled Gauss-Newton model (-O3: faster than -O2 on it, the same
#: numbers; docs/benchmarks.md).
_MODEL_CFLAGS = ("-O3",)


class Compiled:
    """CasADi functions called through ctypes on fixed numpy buffers.

    Function i reads ``inputs[i]`` (numpy buffers holding each argument column-major, i.e. a
    C-order array of the transposed shape) and writes its outputs into the buffers
    ``outputs[i]`` (one per output, the same layout).
    Without a compiler (or when the compiled code disagrees with CasADi on a probe) the CasADi
    functions are called instead, with a warning once.
    """

    def __init__(self, name, functions, inputs, outputs, cflags, what: str) -> None:
        self.functions, self.inputs, self.outputs = functions, inputs, outputs
        self._calls = None
        self._keep: list = []  # the buffers the compiled calls point into
        try:
            self._calls = self._compile(name, cflags, what)
            if self._calls is not None and not self._agrees():
                raise RuntimeError("they disagree with CasADi")
        except (OSError, AttributeError, RuntimeError) as exc:
            self._calls = None
            codegen.warn_once(f"cannot use the compiled {what} ({exc}); uncompiled")

    @property
    def compiled(self) -> bool:
        """Whether the functions run as compiled code (else through CasADi)."""
        return self._calls is not None

    def _agrees(self) -> bool:
        """Whether the compiled functions agree with CasADi's on a probe (buffers restored)."""
        saved = [[b.copy() for b in bufs] for bufs in self.inputs]
        rng = np.random.default_rng(0)
        try:
            for bufs in self.inputs:  # positive: the weights and eps^2 are
                for b in bufs:
                    b[...] = rng.uniform(0.1, 0.6, b.shape)
            return all(
                np.allclose(a, b, rtol=1e-9, atol=1e-12)
                for i in range(len(self.functions))
                for a, b in zip([o.copy() for o in self.call(i)], self._casadi(i), strict=True)
            )
        finally:
            for bufs, old in zip(self.inputs, saved, strict=True):
                for b, o in zip(bufs, old, strict=True):
                    b[...] = o

    def _compile(self, name: str, cflags, what: str) -> list | None:
        """The ctypes calls of the compiled functions (None when they cannot be compiled)."""
        options = {"casadi_int": "long long int"}
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False, **options})
        for f in self.functions:
            gen.add(f)
        key = hashlib.sha256((gen.dump() + " ".join(cflags)).encode()).hexdigest()[:24]
        lib = codegen.library(
            f"{name}_{key}",
            self.functions,
            what=what,
            cflags=cflags,
            options=options,
            one_file=True,
        )
        if lib is None:
            return None
        dll = ctypes.CDLL(lib)
        calls = []
        for f, bufs, out in zip(self.functions, self.inputs, self.outputs, strict=True):
            fn = getattr(dll, f.name())
            fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
            fn.restype = ctypes.c_int
            arg = (ctypes.c_void_p * max(int(f.sz_arg()), 1))()
            res = (ctypes.c_void_p * max(int(f.sz_res()), 1))()
            iw = np.zeros(max(int(f.sz_iw()), 1), dtype=np.int64)
            w = np.zeros(max(int(f.sz_w()), 1))
            for i, b in enumerate(bufs):
                arg[i] = b.ctypes.data
            for i, b in enumerate(out):
                res[i] = b.ctypes.data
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

    def _casadi(self, i: int) -> list[np.ndarray]:
        """Function i evaluated by CasADi on its buffers (the outputs' C-order layouts)."""
        f = self.functions[i]
        args = [b.reshape(f.size2_in(a), f.size1_in(a)).T for a, b in enumerate(self.inputs[i])]
        out = f.call(args)
        return [
            np.asarray(o.full()).T.reshape(b.shape)
            for o, b in zip(out, self.outputs[i], strict=True)
        ]

    def call(self, i: int) -> list[np.ndarray]:
        """Function i on its buffers: its output buffers (overwritten by the next call)."""
        if self._calls is None:
            for b, o in zip(self.outputs[i], self._casadi(i), strict=True):
                b[...] = o
            return self.outputs[i]
        fn, arg, res, iw, w = self._calls[i]
        if fn(arg, res, iw, w, 0) != 0:
            raise RuntimeError("compiled kinematics failed")
        return self.outputs[i]


class ReachKinematics:
    """Hand position and its Jacobian wrt q at the J samples of a movement.

    A CasADi SX function of one posture (fk and d fk/dq: 3 + 3n numbers),
    mapped over the J samples. When a C compiler is there, its CasADi-generated C code is
    compiled once (in the private cache of :mod:`primopt.codegen`, keyed by the source's hash)
    and called through ctypes on numpy buffers, which avoids CasADi's Python conversion of
    every number (docs/benchmarks.md); otherwise (with a
    warning, once) the CasADi function is called.
    """

    def __init__(self, arm: ArmModel, samples: int) -> None:
        n = arm.n
        q = ca.SX.sym("q", n)
        tip = arm.fk(q)
        full = ca.densify(ca.vertcat(tip, ca.vec(ca.jacobian(tip, q))))
        self.samples, self.n = samples, n
        functions = [
            ca.Function(name, [q], [out]).map(f"primopt_reach_{name}", "serial", samples, [], [])
            for name, out in (("full", full), ("tip", ca.densify(tip)))
        ]
        self._input = np.zeros((samples, n))
        outputs = [[np.zeros((samples, int(f.size1_out(0))))] for f in functions]
        self._code = Compiled(
            "reach_points",
            functions,
            [[self._input]] * 2,
            outputs,
            _CFLAGS,
            "reach kinematics",
        )

    @property
    def compiled(self) -> bool:
        """Whether the hand runs as compiled code (else through CasADi)."""
        return self._code.compiled

    def _call(self, i: int, q: np.ndarray) -> np.ndarray:
        self._input[...] = q
        return self._code.call(i)[0].copy()

    def full(self, q: np.ndarray) -> np.ndarray:
        """(J, 3 + 3n): hand, vec(d hand/dq) (column-major)."""
        return self._call(0, q)

    def tip(self, q: np.ndarray) -> np.ndarray:
        """(J, 3): hand positions."""
        return self._call(1, q)


class ReachModel:
    """The Gauss-Newton model of a reach query, compiled: one call per iterate.

    For weights x (K,) of a movement q_j = s_j + P_j x over J samples (s_j = q1 + mean_j),
    the objective ``sum_j w_j d(|r_j|^2) + sum_k p_k (x_k - m_k)^2`` of
    :class:`primopt.reach.objective.ReachObjective` (its Gauss-Newton form) with
    r_j = fk(q_j) - g_j (m), the terminal residual c = r_J (3,) and its Jacobian (3, K), the
    gradient J'Wr + 2 p (x - m), the Gauss-Newton Hessian J'WJ + diag(2 p) and for ``paper``
    the full Hessian in the linearised residuals (:attr:`primopt.solvers.Model.full_hess`).
    The compiled call gives the rows A (3J, K) = (sqrt(W_j) Jr_j) and R (J, K) =
    (sqrt(w_j / e_j^3) Jr_j' r_j); BLAS forms A'A and R'R (faster than the scalar C code,
    docs/benchmarks.md). :meth:`load` sets a query's s, g and m; the basis P, w and the
    objective (eps, p) are the reacher's.

    Parameters
    ----------
    arm
        The arm.
    basis
        P, (J, n, K): d q_j / d x.
    block_weights
        w (J,).
    objective
        The objective's terms (its kind, eps in m, p (K,) or None for no prior term).
    """

    def __init__(
        self,
        arm: ArmModel,
        basis: np.ndarray,
        block_weights: np.ndarray,
        objective: ReachObjective,
    ) -> None:
        j, n, k = basis.shape
        loss, eps, prior_scale = objective.loss, objective.eps, objective.prior_scale
        terms, residual = objective.gn_sample_terms(arm, k)
        x, s = ca.MX.sym("x", k), ca.MX.sym("s", n, j)
        p, g = ca.MX.sym("P", n, k * j), ca.MX.sym("g", 3, j)
        w, e2 = ca.MX.sym("w", 1, j), ca.MX.sym("e2")
        m, scale = ca.MX.sym("m", k), ca.MX.sym("scale", k)
        f, grad, rows, *radial = terms.map("samples", "serial", j, [0, 5], [0, 1])(
            x, s, p, g, w, e2
        )
        prior, prior_grad = objective.gn_prior(scale, x - m)
        c, cjac = residual(x, s[:, j - 1], p[:, k * (j - 1) :], g[:, j - 1])
        small = ca.vertcat(f + prior, c, ca.vec(cjac.T), grad + prior_grad)
        outputs = [ca.densify(o) for o in (small, rows, *radial)]
        inputs = [x, s, p, g, w, e2, m, scale]
        model = ca.Function(f"primopt_gn_{loss}_model", inputs, outputs)
        self._x, self._start = np.zeros(k), np.zeros((j, n))
        self._ref, self._mean = np.zeros((j, 3)), np.zeros(k)
        scale = np.zeros(k) if prior_scale is None else np.array(prior_scale, dtype=float)
        bufs = [
            self._x,
            self._start,
            np.ascontiguousarray(basis.transpose(0, 2, 1)),  # column-major (n, K J)
            self._ref,
            np.array(block_weights, dtype=float),
            np.array([eps**2]),
            self._mean,
            scale,
        ]
        shapes = [(4 + 4 * k,), (3 * j, k), *([(j, k)] if radial else [])]
        self._code = Compiled(
            f"reach_gn_{loss}",
            [model],
            [bufs],
            [[np.zeros(shape) for shape in shapes]],
            _MODEL_CFLAGS,
            "reach GN model",
        )
        self._prior_hess = objective.prior_hessian(scale)
        self._k = k
        self.owner: object | None = None  # the query whose data the buffers hold
        self._at: bytes | None = None  # the x the output buffers hold the model at

    def load(self, owner: object, start: np.ndarray, ref: np.ndarray, mean: np.ndarray | None):
        """Hold the query ``owner``'s start s (J, n) rad, reference g (J, 3) m, prior mean m."""
        self._start[...], self._ref[...] = start, ref
        self._mean[...] = 0.0 if mean is None else mean
        self.owner, self._at = owner, None

    def _outputs(self, x: np.ndarray) -> list[np.ndarray]:
        """The output buffers at x (computed unless they hold x already)."""
        key = x.tobytes()
        if self._at != key:
            self._x[...] = x
            self._code.call(0)
            self._at = key
        return self._code.outputs[0]

    def objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The objective f and the terminal residual c (3,) at x (a fresh array)."""
        small = self._outputs(x)[0]
        return float(small[0]), small[1:4].copy()

    def model(
        self, x: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """The objective, c (3,), d c / d x (3, K), gradient (K,), J'WJ + P, full Hessian at x.

        The full Hessian (K, K) for ``norm``, None for ``squared``; fresh arrays.
        """
        small, a, *radial = self._outputs(x)
        k = self._k
        hess = a.T @ a
        hess += self._prior_hess
        full = hess - radial[0].T @ radial[0] if radial else None
        c, cjac, grad = small[1:4].copy(), small[4 : 4 + 3 * k].reshape(3, k), small[4 + 3 * k :]
        return float(small[0]), c, cjac.copy(), grad.copy(), hess, full
