"""Discrete dynamical movement primitives (Ijspeert et al. 2013), one per dimension, numpy only.

Model, for each dimension, with ``tau`` the movement's duration (Ijspeert et al. 2013, Eq. 3-4)::

    tau * dv/dt = K (g - y) - D v + a f(s),    tau * dy/dt = v,    tau * ds/dt = -alpha_s s

with ``K = alpha_y * beta_y`` and ``D = alpha_y`` (critically damped for ``beta_y = alpha_y / 4``), i.e.
``tau² ÿ = alpha_y (beta_y (g - y) - tau ẏ) + a f(s)``, the form movement-primitives uses. The phase
``s(t) = exp(-alpha_s t / tau)`` runs from 1 to 0.01 at ``t = tau``. The forcing term is
``f(s) = s · Σ psi_i(s) w_i / Σ psi_i(s)`` with N Gaussians ``psi_i = exp(-h_i (s - c_i)²)`` whose centres
are the phase at N instants evenly spaced in time and whose widths make neighbours overlap at 0.8.

Amplitude ``a``: the paper's ``a = g - y0``, so that a new goal scales the demonstrated shape. That
blows up where the demonstration's ``g - y0`` is close to zero (a lift that returns to its start
height: dividing by a ~0 offset, then multiplying by the new goal's offset). In those dimensions the
forcing term is left unscaled (``a = 1``, as movement-primitives always does): the shape is kept as
demonstrated and the transformation system still converges to the new goal. A dimension is scaled
only where its demonstrated net offset ``|g - y0|`` is at least ``scale_min_offset`` (1 mm) and at
least ``scale_min_ratio`` (half) of its range in the demonstration; see :attr:`DiscreteDMP.scaled`.

Weights, ``method`` (numbers measured on tests/test_dmp.py's demonstration: a 0.4-m reach with a 0.1-m
lift, 500 samples over 2 s, N = 15, maximum position error of the rollout against the demonstration):

* ``"lstsq"`` (default): one global least-squares fit of all N weights of a dimension to the target
  forcing term: 1.7 mm (0.2 mm at a tenth of the step: most of it is the Euler step, not the fit).
* ``"lwr"``: locally weighted regression, each weight fitted on its own under its Gaussian (the
  paper's Eq. 2.14): 38 mm. Overlapping bases fitted one by one blur the forcing term; it is offered
  for comparison with the paper.

Integration is semi-implicit Euler at a fixed ``dt``, movement-primitives' ``euler`` step: each step
takes the spring-damper acceleration at its start and the forcing term at its end phase, updates
the velocity, then the position with the new velocity. Because the
model is linear and the phase is known in closed form, the rollout needs no Python loop: the state
after k steps is ``A^k x0`` plus the convolution of the step's impulse response with the precomputed
forcing term (matrix powers by doubling, convolution by FFT), the same recursion exact to rounding.

The fit and the step are movement-primitives' (0.9.1; same weights to 1e-8 relative, rollouts equal
to rounding at the demonstration's own step; ``bench/dmp_bench.py``). Taking the forcing term at the
step's start instead reproduces the demonstration above better (0.55 mm) but leaves the reference
implementation by 1.5 mm; agreement with the reference was chosen.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]
Method = Literal["lstsq", "lwr"]

METHODS: tuple[str, ...] = ("lstsq", "lwr")
MIN_SAMPLES = 10
# Bounds on what one DMP may ask of time and memory, a stored or imported one included: a demonstration of
# at most MAX_SAMPLES samples over at most MAX_DURATION_S, and a rollout of at most MAX_SAMPLES samples (a
# 7-D pose rollout of that many peaks at about 60 MB; bench/dmp_bench.py measures it).
MAX_SAMPLES = 100_000
MAX_DURATION_S = 600.0
MAX_BASIS = 200
ALPHA_S = math.log(100.0)  # phase falls to 0.01 at t = tau
OVERLAP = 0.8


@dataclass(frozen=True)
class Rollout:
    """A DMP rollout: ``times`` (n,), ``positions``, ``velocities`` and ``accelerations`` (n, d)."""

    times: Array
    positions: Array
    velocities: Array
    accelerations: Array


# --- validation ---------------------------------------------------------------------------------


def check_times(times: ArrayLike) -> Array:
    """``times`` as a float array, or a ValueError saying what is wrong with them."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"times must be a 1-D array of sample times in seconds; got shape {t.shape}")
    if len(t) < MIN_SAMPLES:
        raise ValueError(
            f"a demonstration needs at least {MIN_SAMPLES} samples; got {len(t)}: record it longer or at a higher rate"
        )
    if len(t) > MAX_SAMPLES:
        raise ValueError(
            f"a demonstration may have at most {MAX_SAMPLES} samples; got {len(t)}: record at a lower rate"
        )
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise ValueError(f"times contain NaN or infinite values at sample(s) {bad[:5].tolist()}; fix or drop them")
    if t[-1] == t[0]:
        raise ValueError("the demonstration has zero duration (all sample times are equal): give each sample its time")
    if t[-1] - t[0] > MAX_DURATION_S:
        raise ValueError(
            f"the demonstration lasts {t[-1] - t[0]:.6g} s; at most {MAX_DURATION_S:g} s is accepted: "
            "cut it into segments"
        )
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ValueError(
            f"times must be strictly increasing; sample {k} (t={t[k]:.6g} s) is not after sample {k - 1} "
            f"(t={t[k - 1]:.6g} s): sort the samples and drop duplicates"
        )
    return t


def check_values(values: ArrayLike, n: int, name: str, width: int | None = None) -> Array:
    """``values`` as an (n, d) float array (a 1-D input becomes (n, 1)), or a ValueError."""
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.shape[0] != n or (width is not None and v.shape[1] != width):
        want = f"({n}, {width})" if width is not None else f"({n},) or ({n}, d)"
        raise ValueError(f"{name} must have shape {want}, one row per time sample; got {np.shape(values)}")
    bad = np.flatnonzero(~np.isfinite(v).all(axis=1))
    if len(bad):
        raise ValueError(
            f"{name} contain NaN or infinite values at sample(s) {bad[:5].tolist()}; "
            "drop or interpolate those samples before fitting"
        )
    return v


def check_vector(value: ArrayLike, size: int, name: str) -> Array:
    """A finite 1-D float vector of ``size`` entries, or a ValueError."""
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (size,) or not np.isfinite(v).all():
        raise ValueError(f"{name} must be {size} finite number(s); got {value!r}")
    return v


def check_timing(duration: float, dt: float, alpha_y: float) -> int:
    """Number of rollout samples for ``duration`` at ``dt``, or a ValueError for an unusable pair."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds; got {duration!r}")
    if duration > MAX_DURATION_S:
        raise ValueError(f"duration must be at most {MAX_DURATION_S:g} s; got {duration:.6g} s")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds; got {dt!r}")
    if duration / dt + 1 > MAX_SAMPLES:
        raise ValueError(
            f"a {duration:.6g}-s rollout at dt={dt:.4g} s would take {duration / dt + 1:.4g} samples; at most "
            f"{MAX_SAMPLES} are allowed: use a dt of at least {duration / (MAX_SAMPLES - 1):.4g} s"
        )
    # semi-implicit Euler of the critically damped system is only well behaved for dt * D / tau < 1
    if dt * alpha_y > duration:
        raise ValueError(
            f"dt={dt:.4g} s is too coarse for a {duration:.4g}-s movement (needs dt <= duration / alpha_y = "
            f"{duration / alpha_y:.4g} s): use a smaller dt"
        )
    return round(duration / dt) + 1


# --- the model's pieces -------------------------------------------------------------------------


def phase(t: ArrayLike, duration: float, alpha_s: float = ALPHA_S) -> Array:
    """Canonical system in closed form: ``s(t) = exp(-alpha_s t / tau)``."""
    return np.exp(-alpha_s * np.asarray(t, dtype=float) / duration)


def basis(n_basis: int, alpha_s: float = ALPHA_S, overlap: float = OVERLAP) -> tuple[Array, Array]:
    """Centres and widths of ``n_basis`` Gaussians in phase, centres evenly spaced in time."""
    if not 2 <= n_basis <= MAX_BASIS:
        raise ValueError(f"n_basis must be from 2 to {MAX_BASIS}; got {n_basis}")
    centres = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
    widths = np.empty(n_basis)
    widths[:-1] = -math.log(overlap) / np.diff(centres) ** 2
    widths[-1] = widths[-2]
    return centres, widths


def activations(s: Array, centres: Array, widths: Array) -> Array:
    """Unnormalised basis activations ``psi`` (n, N) at phases ``s`` (n,)."""
    return np.exp(-widths * (s[:, None] - centres) ** 2)


def design(s: Array, psi: Array) -> Array:
    """Regressors of the forcing term: ``s psi_i / Σ psi`` (n, N), so that ``f = design @ w``."""
    return psi * (s / psi.sum(axis=1))[:, None]


def fit_weights(s: Array, psi: Array, targets: Array, method: str) -> Array:
    """Weights (N, d) of the forcing term that best produce ``targets`` (n, d)."""
    if method == "lstsq":
        return np.linalg.lstsq(design(s, psi), targets, rcond=None)[0]
    if method == "lwr":
        # Ijspeert et al. 2013, Eq. 2.14: w_i = s^T Γ_i f / s^T Γ_i s, Γ_i = diag(psi_i); the (g - y0)
        # factor of the paper's ξ = s (g - y0) is already divided out of ``targets``
        sp = psi * s[:, None]
        return (sp.T @ targets) / (sp * s[:, None]).sum(axis=0)[:, None]
    raise ValueError(f"method must be one of {METHODS}; got {method!r}")


def gradient(t: Array, y: Array) -> Array:
    """``dy/dt`` (n, d) of samples ``y`` (n, d) at times ``t``, as ``np.gradient(y, t, axis=0)``.

    Second-order central differences inside (exact for parabolas, uneven steps too), one-sided at the ends.
    """
    h = np.diff(t)
    h1, h2 = h[:-1, None], h[1:, None]
    out = np.empty_like(y)
    out[1:-1] = (h1 * h1 * y[2:] - h2 * h2 * y[:-2] + (h2 * h2 - h1 * h1) * y[1:-1]) / (h1 * h2 * (h1 + h2))
    out[0] = (y[1] - y[0]) / h[0]
    out[-1] = (y[-1] - y[-2]) / h[-1]
    return out


def derivatives(t: Array, y: Array) -> tuple[Array, Array]:
    """Velocity and acceleration of a demonstration, ending at rest (as the DMP does)."""
    yd = gradient(t, y)
    yd[-1] = 0.0
    ydd = gradient(t, yd)
    ydd[-1] = 0.0
    return yd, ydd


def scaled_dims(y: Array, min_offset: float, min_ratio: float) -> NDArray[np.bool_]:
    """Which dimensions use the ``(g - y0)`` amplitude scaling (see the module docstring)."""
    offset = np.abs(y[-1] - y[0])
    return (offset >= min_offset) & (offset >= min_ratio * np.ptp(y, axis=0))


def integrate_linear(
    y0: Array, goal: Array, u: Array, dt: float, k: float, d: float, v0: Array | None = None
) -> tuple[Array, Array]:
    """Positions and velocities (n, dims) of ``ÿ = k (g - y) - d ẏ + u`` by semi-implicit Euler.

    Step ``j`` (from sample j-1 to j) is ``ẏ += dt (k (g - y) - d ẏ + u[j]); y += dt ẏ`` with ``y``
    and ``ẏ`` at sample j-1 and the forcing term at the step's end phase, as movement-primitives
    integrates; ``u[0]`` is unused. Computed in closed form (matrix powers and an FFT convolution).
    """
    n, dims = u.shape
    a = np.array([[1.0 - dt * dt * k, dt * (1.0 - dt * d)], [-dt * k, 1.0 - dt * d]])  # on (y - g, ẏ)
    powers = np.empty((n, 2, 2))
    powers[0] = np.eye(2)
    m, a_m = 1, a
    while m < n:
        hi = min(2 * m, n)
        powers[m:hi] = powers[: hi - m] @ a_m
        a_m = a_m @ a_m
        m *= 2
    x0 = np.stack([y0 - goal, np.zeros(dims) if v0 is None else v0])  # (2, dims)
    x = powers @ x0  # free response (n, 2, dims)
    impulse = powers @ np.array([dt * dt, dt])  # response to one step's input (n, 2)
    forced = np.zeros_like(u)
    forced[1:] = u[1:]
    size = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(impulse, size, axis=0)[:, :, None] * np.fft.rfft(forced, size, axis=0)[:, None, :]
    x += np.fft.irfft(spec, size, axis=0)[:n]
    return x[:, 0] + goal, x[:, 1]


# --- serialisation helpers ----------------------------------------------------------------------


def require_keys(data: object, keys: tuple[str, ...], kind: str) -> Mapping[str, Any]:
    """``data`` as a mapping holding ``keys``, or a ValueError naming what is missing."""
    if not isinstance(data, Mapping):
        raise ValueError(f"malformed {kind} dict: expected a mapping, got {type(data).__name__}")
    missing = [k for k in keys if k not in data]
    if missing:
        raise ValueError(f"malformed {kind} dict: missing key(s) {missing}")
    if data.get("type", kind) != kind:
        raise ValueError(f"malformed {kind} dict: 'type' is {data['type']!r}, expected {kind!r}")
    return data


def read_array(data: Mapping[str, Any], key: str, shape: tuple[int, ...], kind: str) -> Array:
    """Entry ``key`` as a finite float array of ``shape``, or a ValueError."""
    try:
        arr = np.asarray(data[key], dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"malformed {kind} dict: {key!r} must be numbers of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"malformed {kind} dict: {key!r} must have shape {shape}; got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"malformed {kind} dict: {key!r} holds NaN or infinite values; all must be finite")
    return arr


def read_number(
    data: Mapping[str, Any], key: str, kind: str, default: float | None = None, allow_zero: bool = False
) -> float:
    """Entry ``key`` (or ``default`` where it is absent) as a finite positive float, or a ValueError."""
    value = data.get(key, default)
    try:
        ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
    except OverflowError:  # an int too large for a float
        ok = False
    if not ok or value < 0 or (value == 0 and not allow_zero):
        what = "a non-negative" if allow_zero else "a positive"
        raise ValueError(f"malformed {kind} dict: {key!r} must be {what} number; got {value!r}")
    return float(value)


def read_length(data: Mapping[str, Any], key: str, kind: str) -> int:
    """Length of list entry ``key`` (at least 1), or a ValueError."""
    value = data[key]
    if not isinstance(value, list) or not value:
        raise ValueError(f"malformed {kind} dict: {key!r} must be a non-empty list of numbers; got {value!r}")
    return len(value)


def read_flags(data: Mapping[str, Any], key: str, size: int, kind: str) -> NDArray[np.bool_]:
    """Entry ``key`` as ``size`` booleans, or a ValueError."""
    flags = data[key]
    if not isinstance(flags, list) or len(flags) != size or not all(isinstance(b, bool) for b in flags):
        raise ValueError(f"malformed {kind} dict: {key!r} must be a list of {size} booleans; got {flags!r}")
    return np.array(flags, dtype=bool)


def read_n_basis(data: Mapping[str, Any], kind: str) -> int:
    """Entry ``n_basis`` as an int >= 2, or a ValueError."""
    n = data["n_basis"]
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= MAX_BASIS:
        raise ValueError(f"malformed {kind} dict: 'n_basis' must be an integer from 2 to {MAX_BASIS}; got {n!r}")
    return n


def read_method(data: Mapping[str, Any], kind: str) -> str:
    """Entry ``method``, one of :data:`METHODS`, or a ValueError."""
    if data["method"] not in METHODS:
        raise ValueError(f"malformed {kind} dict: 'method' must be one of {METHODS}; got {data['method']!r}")
    return str(data["method"])


# --- the DMP ------------------------------------------------------------------------------------


class DMPBase:
    """Parameters and fitted state shared by :class:`DiscreteDMP` and the Cartesian DMP.

    Args:
        n_basis: Gaussian basis functions per dimension (N).
        method: ``"lstsq"`` (global least squares, default, more accurate) or ``"lwr"``.
        alpha_y, beta_y: gains of the transformation system (``K = alpha_y beta_y``, ``D = alpha_y``).
        alpha_s: decay of the canonical system.
        goal_scaling: scale the forcing term by ``(g - y0)`` where that is well conditioned.
        scale_min_offset, scale_min_ratio: when a dimension counts as well conditioned (module docstring).
    """

    def __init__(
        self,
        n_basis: int = 15,
        method: Method = "lstsq",
        alpha_y: float = 25.0,
        beta_y: float = 6.25,
        alpha_s: float = ALPHA_S,
        goal_scaling: bool = True,
        scale_min_offset: float = 1e-3,
        scale_min_ratio: float = 0.5,
    ) -> None:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}; got {method!r}")
        if not all(math.isfinite(v) and v > 0 for v in (alpha_y, beta_y, alpha_s)):
            raise ValueError(f"alpha_y, beta_y and alpha_s must be positive; got {alpha_y}, {beta_y}, {alpha_s}")
        self.n_basis = int(n_basis)
        self.method: str = method
        self.alpha_y = float(alpha_y)
        self.beta_y = float(beta_y)
        self.alpha_s = float(alpha_s)
        self.goal_scaling = bool(goal_scaling)
        self.scale_min_offset = float(scale_min_offset)
        self.scale_min_ratio = float(scale_min_ratio)
        self.centres, self.widths = basis(self.n_basis, self.alpha_s)
        self.duration = 0.0  # of the demonstration, s
        self.dt = 0.0  # the demonstration's mean sample spacing, s
        self.weights: Array | None = None
        self.start: Array | None = None
        self.goal: Array | None = None
        self.scaled: NDArray[np.bool_] | None = None

    def config_dict(self) -> dict[str, Any]:
        """The parameters as JSON-safe values."""
        return {
            "n_basis": self.n_basis,
            "method": self.method,
            "alpha_y": self.alpha_y,
            "beta_y": self.beta_y,
            "alpha_s": self.alpha_s,
            "goal_scaling": self.goal_scaling,
            "scale_min_offset": self.scale_min_offset,
            "scale_min_ratio": self.scale_min_ratio,
            "duration": self.duration,
            "dt": self.dt,
        }

    CONFIG_KEYS = ("n_basis", "method", "alpha_y", "beta_y", "alpha_s", "duration", "dt")
    KIND = "dmp"  # the ``type`` of :meth:`to_dict`'s output

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe description (plain lists and numbers) for ``from_dict``."""
        if self.weights is None or self.start is None or self.goal is None or self.scaled is None:
            raise ValueError("the DMP has not been fitted: call fit() first")
        return {
            "type": self.KIND,
            "version": 1,
            **self.config_dict(),
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "scaled": [bool(b) for b in self.scaled],
            "weights": self.weights.tolist(),
        }

    @staticmethod
    def config_kwargs(data: Mapping[str, Any], kind: str) -> dict[str, Any]:
        """Constructor arguments from a :meth:`config_dict` (already checked to hold ``CONFIG_KEYS``)."""
        goal_scaling = data.get("goal_scaling", True)
        if not isinstance(goal_scaling, bool):
            raise ValueError(f"malformed {kind} dict: 'goal_scaling' must be true or false; got {goal_scaling!r}")
        return {
            "n_basis": read_n_basis(data, kind),
            "method": read_method(data, kind),
            "alpha_y": read_number(data, "alpha_y", kind),
            "beta_y": read_number(data, "beta_y", kind),
            "alpha_s": read_number(data, "alpha_s", kind),
            "goal_scaling": goal_scaling,
            "scale_min_offset": read_number(data, "scale_min_offset", kind, default=1e-3, allow_zero=True),
            "scale_min_ratio": read_number(data, "scale_min_ratio", kind, default=0.5, allow_zero=True),
        }

    def read_timing(self, data: Mapping[str, Any], kind: str) -> None:
        """Set ``duration`` and ``dt`` from a :meth:`config_dict`; the default rollout must fit the bounds."""
        duration = read_number(data, "duration", kind)
        dt = read_number(data, "dt", kind)
        try:
            check_timing(duration, dt, self.alpha_y)
        except ValueError as e:
            raise ValueError(f"malformed {kind} dict: {e}") from None
        self.duration, self.dt = duration, dt

    def fit_scaling(self, y: Array) -> NDArray[np.bool_]:
        """Which of the columns of demonstration ``y`` get the ``(g - y0)`` amplitude scaling."""
        if not self.goal_scaling:
            return np.zeros(y.shape[1], dtype=bool)
        return scaled_dims(y, self.scale_min_offset, self.scale_min_ratio)

    def timing(self, duration: float | None, dt: float | None) -> tuple[float, float, Array]:
        """Rollout duration, step and sample times (defaults: the demonstration's)."""
        if self.duration <= 0:
            raise ValueError("the DMP has not been fitted: call fit() first")
        tau = self.duration if duration is None else float(duration)
        step = self.dt if dt is None else float(dt)
        n = check_timing(tau, step, self.alpha_y)
        return tau, step, np.arange(n) * step

    def gains(self, tau: float) -> tuple[float, float]:
        """``K / tau²`` and ``D / tau``: the acceleration is ``k (g - y) - d ẏ + f / tau²``."""
        return self.alpha_y * self.beta_y / (tau * tau), self.alpha_y / tau


class DiscreteDMP(DMPBase):
    """A discrete DMP over d independent dimensions sharing one phase (parameters: :class:`DMPBase`).

    After :meth:`fit`: ``weights`` (N, d), ``start`` and ``goal`` (d,) of the demonstration, and
    ``scaled`` (d,), which dimensions use the ``(g - y0)`` amplitude scaling (their weights are per
    unit of ``g - y0``; the others' are movement-primitives' unscaled weights).
    """

    KIND = "discrete_dmp"

    @property
    def n_dims(self) -> int:
        """Number of dimensions (0 before fitting)."""
        return 0 if self.weights is None else self.weights.shape[1]

    def fit(self, times: ArrayLike, positions: ArrayLike) -> DiscreteDMP:
        """Learn the weights from one demonstration: ``times`` (n,), ``positions`` (n,) or (n, d)."""
        t = check_times(times)
        y = check_values(positions, len(t), "positions")
        t = t - t[0]
        tau = float(t[-1])
        yd, ydd = derivatives(t, y)
        start, goal = y[0].copy(), y[-1].copy()
        self.scaled = self.fit_scaling(y)
        target = tau * tau * ydd - self.alpha_y * (self.beta_y * (goal - y) - tau * yd)
        target /= np.where(self.scaled, goal - start, 1.0)
        s = phase(t, tau, self.alpha_s)
        self.weights = fit_weights(s, activations(s, self.centres, self.widths), target, self.method)
        self.start, self.goal, self.duration, self.dt = start, goal, tau, tau / (len(t) - 1)
        return self

    def forcing(self, s: ArrayLike) -> Array:
        """The learned forcing term ``f(s)`` (n, d), before amplitude scaling."""
        if self.weights is None:
            raise ValueError("the DMP has not been fitted: call fit() first")
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return design(s, activations(s, self.centres, self.widths)) @ self.weights

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
    ) -> Rollout:
        """Integrate from ``start`` (at rest) to ``goal`` over ``duration`` s at a fixed step ``dt``.

        Each defaults to the demonstration's (``dt``: its mean sample spacing). Sample k is at ``k dt``,
        k = 0 .. round(duration / dt); a longer ``duration`` slows the same path down.
        """
        if self.weights is None or self.start is None or self.goal is None or self.scaled is None:
            raise ValueError("the DMP has not been fitted: call fit() first")
        y0 = self.start if start is None else check_vector(start, self.n_dims, "start")
        g = self.goal if goal is None else check_vector(goal, self.n_dims, "goal")
        tau, step, times = self.timing(duration, dt)
        amplitude = np.where(self.scaled, g - y0, 1.0)
        k, d = self.gains(tau)
        u = self.forcing(phase(times, tau, self.alpha_s)) * (amplitude / (tau * tau))
        y, v = integrate_linear(y0, g, u, step, k, d)
        return Rollout(times, y, v, k * (g - y) - d * v + u)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DiscreteDMP:
        """Rebuild a fitted DMP from :meth:`to_dict`'s output; ValueError if ``data`` is malformed."""
        kind = cls.KIND
        data = require_keys(data, (*cls.CONFIG_KEYS, "start", "goal", "scaled", "weights"), kind)
        dmp = cls(**cls.config_kwargs(data, kind))
        dims = read_length(data, "start", kind)
        dmp.start = read_array(data, "start", (dims,), kind)
        dmp.goal = read_array(data, "goal", (dims,), kind)
        dmp.weights = read_array(data, "weights", (dmp.n_basis, dims), kind)
        dmp.scaled = read_flags(data, "scaled", dims, kind)
        dmp.read_timing(data, kind)
        return dmp
