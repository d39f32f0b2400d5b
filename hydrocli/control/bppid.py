"""BP-neural-network PID (paper Eq. 16-24): a 4-H-3 network tunes the gains of Eq. 19 online.

Network
    inputs ``p = [u_i / S, u_f / S, u_g / S, u(k-1) / U]``: command, feedback and error in
    sensor volts divided by the sensor full-scale ``S`` (``signal_scale``, 10 V on the paper's
    bench), and the previous controller output divided by the output limit ``U``, so every input
    lies in about [-1, 1]; hidden ``a = tanh(W1 p + b1)`` (Eq. 18, 20); outputs
    ``o = logistic(W2 a + b2)`` (Eq. 17, 21) scaled to the gains
    ``K_z = lo_z + (hi_z - lo_z) o_z`` by per-gain ranges (the logistic keeps them positive).

Learning (Eq. 22-24, done right)
    After each sample the network descends ``E = e(k+1)^2 / 2`` with respect to its weights.
    By the chain rule ``dE/dK_z = -e(k+1) J du(k)/dK_z`` with ``du/dK = [e(k)-e(k-1), e(k),
    d(k)-d(k-1)]`` (zero while the output is saturated: the clipped output does not depend on
    the gains) and the plant sensitivity ``J = dy(k+1)/du(k)`` taken as the sign of the measured
    increments ``sign(dy du)`` (default) or from a model (:func:`model_jacobian`, the first
    Markov parameter of the ZOH plant).  Derivatives of the activations are taken at the
    pre-activations (``logistic'(z) = s(1-s)``, ``tanh'(z) = 1 - tanh(z)^2``), and momentum is
    applied once: ``dW(k) = -eta dE/dW + alpha dW(k-1)``, ``W += dW(k)``.

Use it like :class:`hydrocli.control.pid.PID`: ``reset()`` clears the signal history (learned
weights are kept), ``update(r, y)`` returns the output volts, ``gains`` the current (kp, ki, kd).
``state_dict()`` / :meth:`BPPID.from_state` round-trip the whole controller (weights, momentum
and settings) through plain floats and lists.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydrocli.control.pid import check_delay, derivative_pole, discretise_plant

__all__ = [
    "hidden_size",
    "init_weights",
    "forward",
    "backward",
    "online_gradient",
    "model_jacobian",
    "BPPID",
]


def hidden_size(n_inputs: int = 4, n_outputs: int = 3, a: float = 9.0) -> int:
    """Hidden-layer size rule of Eq. 16, read as ``round(sqrt(S + S_2) + a)``, a in 1..10.

    The printed form puts ``a`` inside the root, which cannot give the paper's 12 neurons for
    4 inputs and 3 outputs (it tops out at sqrt(17) ~ 4); the usual rule with a = 9 gives 12.

    Parameters
    ----------
    n_inputs : int, optional
        Input neurons S.
    n_outputs : int, optional
        Output neurons S_2.
    a : float, optional
        The rule's constant, 1..10.

    Returns
    -------
    int
        Hidden neurons.
    """
    if not 1.0 <= a <= 10.0:
        raise ValueError(f"a must be within 1..10, got {a}")
    return int(round(math.sqrt(n_inputs + n_outputs) + a))


def init_weights(hidden: int, rng: np.random.Generator, scale: float = 0.5) -> dict:
    """Seeded uniform(-scale, scale) weights of a 4-hidden-3 network.

    Parameters
    ----------
    hidden : int
        Hidden-layer neurons.
    rng : numpy.random.Generator
        Source of the weights (seeded, for reproducible controllers).
    scale : float, optional
        Half-width of the uniform distribution.

    Returns
    -------
    dict
        ``W1`` (hidden, 4), ``b1`` (hidden,), ``W2`` (3, hidden), ``b2`` (3,).
    """
    if hidden < 1:
        raise ValueError(f"hidden must be >= 1, got {hidden}")
    u = lambda *shape: rng.uniform(-scale, scale, size=shape)  # noqa: E731
    return {"W1": u(hidden, 4), "b1": u(hidden), "W2": u(3, hidden), "b2": u(3)}


def forward(w: dict, p: np.ndarray) -> tuple[np.ndarray, tuple]:
    """Network outputs o (3,) in (0, 1) and the cache for :func:`backward`.

    Parameters
    ----------
    w : dict
        Network weights ``W1`` (hidden, 4), ``b1`` (hidden,), ``W2`` (3, hidden), ``b2`` (3,).
    p : numpy.ndarray
        The 4 normalised inputs.

    Returns
    -------
    o : numpy.ndarray
        Logistic outputs (3,), scaled to (kp, ki, kd) by the caller.
    cache : tuple
        Intermediate values :func:`backward` needs.
    """
    z1 = w["W1"] @ p + w["b1"]
    a1 = np.tanh(z1)
    z2 = w["W2"] @ a1 + w["b2"]
    o = 1.0 / (1.0 + np.exp(-z2))
    return o, (p, z1, a1, z2, o)


def backward(w: dict, cache: tuple, dL_do: np.ndarray) -> dict:
    """Gradient of a loss with respect to the weights, given dL/do at the outputs.

    Parameters
    ----------
    w : dict
        Network weights ``W1`` (hidden, 4), ``b1`` (hidden,), ``W2`` (3, hidden), ``b2`` (3,).
    cache : tuple
        The cache :func:`forward` returned for the same input.
    dL_do : numpy.ndarray
        Derivative of the loss with respect to the 3 outputs.

    Returns
    -------
    dict
        dL/dW with the keys and shapes of ``w``.
    """
    p, z1, a1, z2, o = cache
    d2 = dL_do * o * (1.0 - o)  # logistic'(z2), at the pre-activation z2
    d1 = (w["W2"].T @ d2) * (1.0 - a1 * a1)  # tanh'(z1) = 1 - tanh(z1)^2
    return {"W1": np.outer(d1, p), "b1": d1, "W2": np.outer(d2, a1), "b2": d2}


def online_gradient(
    w: dict, cache: tuple, span: np.ndarray, du_dK: np.ndarray, e_next: float, J: float
) -> dict:
    """dE/dW of ``E = e(k+1)^2 / 2`` at the current weights (Eq. 22-24).

    ``e(k+1) = r - y(k+1)`` with ``dy(k+1)/du(k) = J`` and ``du(k)/dK = du_dK``.

    Parameters
    ----------
    w : dict
        Network weights ``W1`` (hidden, 4), ``b1`` (hidden,), ``W2`` (3, hidden), ``b2`` (3,).
    cache : tuple
        The cache :func:`forward` returned for the same input.
    span : numpy.ndarray
        Width (hi - lo) of each gain's range: dK/do.
    du_dK : numpy.ndarray
        Derivative of the output u(k) [V] with respect to (kp, ki, kd).
    e_next : float
        The error e(k+1) [V].
    J : float
        Plant sensitivity dy(k+1)/du(k) [V/V].

    Returns
    -------
    dict
        dE/dW with the keys and shapes of ``w``.
    """
    dL_dK = -e_next * J * du_dK
    return backward(w, cache, dL_dK * span)


def model_jacobian(model: Any, sample_time: float) -> float:
    """dy(k+1)/du(k) of the ZOH-sampled model: its first Markov parameter C B (+ D).

    Parameters
    ----------
    model : hydrocli.plant.linear.LinearModel or control.TransferFunction
        Continuous plant, V -> V.
    sample_time : float
        Sample period [s] of the zero-order hold.

    Returns
    -------
    float
        Sensitivity [V/V].
    """
    A, B, C, D = discretise_plant(model, sample_time)
    return float(C @ B)


class BPPID:
    """BP-neural-network PID with the :class:`~hydrocli.control.pid.PID` interface.

    Parameters
    ----------
    sample_time : float
        T_s [s].
    hidden : int
        Hidden-layer neurons (paper: 12).
    kp_range, ki_range, kd_range : (float, float)
        Range (lo, hi) the logistic outputs are scaled to (per-sample gains, lo >= 0).
    learning_rate, momentum : float
        eta and alpha of the weight update.
    sensitivity : "sign" or float
        Plant sensitivity dy/du: sign of the measured increments, or a fixed number (e.g. from
        :func:`model_jacobian`).
    output_limit, derivative_filter, signal_scale : float
        As :class:`PID` (output limit [V], derivative filter time constant [s]);
        signal_scale [V] normalises the volt inputs (sensor full scale).
    weights : dict, optional
        Initial weights (default: :func:`init_weights` with ``rng``).
    rng : numpy Generator, optional
        For the initial weights (pass ``ctx.rng(...)`` so they are seeded).
    learning : bool
        Online learning on (default) or frozen weights.
    init_scale : float
        Half-width of the uniform initial weights (used when ``weights`` is not given).
    delay : int
        Computation delay [samples], 0 or 1 (as :class:`~hydrocli.control.pid.PID`).  The
        network's input ``u(k-1)`` is its own last computed output.  Learning still pairs
        e(k) with the output computed at k-1 (which, delayed, first shows in y(k+1)): an
        approximation that keeps the gradient's sign while the loop's crossover is well below
        the Nyquist frequency.

    Raises
    ------
    ValueError
        On a non-positive sample time, an empty hidden layer, a gain range not
        ``0 <= lo < hi``, a negative learning rate, a momentum outside [0, 1) or an
        unknown ``sensitivity``.
    """

    def __init__(
        self,
        sample_time: float,
        hidden: int = 12,
        kp_range: tuple[float, float] = (0.0, 20.0),
        ki_range: tuple[float, float] = (0.0, 2.0),
        kd_range: tuple[float, float] = (0.0, 1.0),
        learning_rate: float = 0.05,
        momentum: float = 0.05,
        sensitivity: str | float = "sign",
        output_limit: float = 24.0,
        derivative_filter: float = 0.0,
        signal_scale: float = 10.0,
        weights: dict | None = None,
        rng: np.random.Generator | None = None,
        learning: bool = True,
        init_scale: float = 0.5,
        delay: int = 0,
    ) -> None:
        if not sample_time > 0.0:
            raise ValueError(f"sample_time must be > 0, got {sample_time!r}")
        if hidden < 1:
            raise ValueError(f"hidden must be >= 1, got {hidden}")
        for name, (lo, hi) in (
            ("kp_range", kp_range),
            ("ki_range", ki_range),
            ("kd_range", kd_range),
        ):
            if not 0.0 <= lo < hi:
                raise ValueError(f"{name} must satisfy 0 <= lo < hi, got {(lo, hi)}")
        if learning_rate < 0.0 or not 0.0 <= momentum < 1.0:
            raise ValueError("learning_rate must be >= 0 and momentum within [0, 1)")
        if sensitivity != "sign" and not isinstance(sensitivity, int | float):
            raise ValueError(f"sensitivity must be 'sign' or a number, got {sensitivity!r}")
        self.sample_time = float(sample_time)
        self.hidden = int(hidden)
        self.lo = np.array([kp_range[0], ki_range[0], kd_range[0]], dtype=float)
        self.span = np.array([kp_range[1], ki_range[1], kd_range[1]], dtype=float) - self.lo
        self.learning_rate, self.momentum = float(learning_rate), float(momentum)
        self.sensitivity: str | float = sensitivity if sensitivity == "sign" else float(sensitivity)
        self.output_limit, self.signal_scale = float(output_limit), float(signal_scale)
        self.derivative_filter = float(derivative_filter)
        self.learning = bool(learning)
        self.delay = check_delay(delay)
        if weights is None:
            weights = init_weights(self.hidden, rng or np.random.default_rng(0), init_scale)
        self.weights = {k: np.array(v, dtype=float) for k, v in weights.items()}
        if self.weights["W1"].shape != (self.hidden, 4):
            raise ValueError(f"weights do not match hidden={self.hidden}")
        self.velocity = {k: np.zeros_like(v) for k, v in self.weights.items()}
        self.reset()

    # ------------------------------------------------------------------ interface
    @property
    def alpha(self) -> float:
        """Pole of the first-order derivative filter in z (0: no filtering)."""
        return derivative_pole(self.derivative_filter, self.sample_time)

    @property
    def gains(self) -> tuple[float, float, float]:
        """The current per-sample gains (kp, ki, kd)."""
        return self._gains

    def reset(self) -> None:
        """Forget the signal history; the learned weights stay."""
        self._v = 0.0  # unsaturated accumulator (see hydrocli.control.pid)
        self._u = self._u2 = 0.0  # applied (saturated) outputs u(k-1), u(k-2)
        self._e1 = self._d1 = 0.0
        self._y1: float | None = None
        self._cache: tuple | None = None
        self._du_dK = np.zeros(3)
        self._held = 0.0  # computed output waiting for the next sample (delay=1)
        o, _ = forward(self.weights, np.zeros(4))
        kp, ki, kd = (float(g) for g in self.lo + self.span * o)
        self._gains = (kp, ki, kd)

    def update(self, r: float, y: float) -> float:
        """One sample: learn from the new measurement, then compute gains and the output.

        A non-finite input gives 0 V and changes nothing (no NaN reaches the weights).

        Parameters
        ----------
        r : float
            Reference [V] (sensor volts).
        y : float
            Measured output [V].

        Returns
        -------
        float
            Controller output [V], clamped to ``+-output_limit``.
        """
        e = r - y
        if not math.isfinite(e):
            return 0.0
        if self.learning and self._cache is not None and self.learning_rate > 0.0:
            self._learn(e, y)
        p = np.array(
            [
                r / self.signal_scale,
                y / self.signal_scale,
                e / self.signal_scale,
                self._u / self.output_limit,
            ]
        )
        o, cache = forward(self.weights, p)
        K = self.lo + self.span * o
        a = self.alpha
        d = a * self._d1 + (1.0 - a) * (e - self._e1)
        du_dK = np.array([e - self._e1, e, d - self._d1])
        v = self._v + K[0] * du_dK[0] + K[2] * du_dK[2]
        vi = v + K[1] * e
        lim = self.output_limit
        if not ((vi > lim and e > 0.0) or (vi < -lim and e < 0.0)):
            v = vi  # conditional integration (anti-windup), as in PID
        if abs(v) >= lim:
            u = math.copysign(lim, v)
            du_dK = np.zeros(3)  # saturated: the output no longer depends on the gains
        else:
            u = v
        self._cache, self._du_dK = cache, du_dK
        self._v, self._u2, self._u = v, self._u, u
        self._e1, self._d1, self._y1 = e, d, y
        self._gains = (float(K[0]), float(K[1]), float(K[2]))
        if self.delay:
            u, self._held = self._held, u
        return u

    def _learn(self, e: float, y: float) -> None:
        assert self._cache is not None and self._y1 is not None
        if isinstance(self.sensitivity, float):
            J = self.sensitivity
        else:
            J = float(np.sign((y - self._y1) * (self._u - self._u2)))
        if J == 0.0:
            return
        g = online_gradient(self.weights, self._cache, self.span, self._du_dK, e, J)
        eta, mom = self.learning_rate, self.momentum
        for k, w in self.weights.items():
            v = self.velocity[k]
            v *= mom
            v -= eta * g[k]
            w += v

    # ------------------------------------------------------------------ persistence
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to rebuild this controller (JSON-able)."""
        hi = self.lo + self.span
        return {
            "type": "bppid",
            "sample_time": self.sample_time,
            "hidden": self.hidden,
            "kp_range": [float(self.lo[0]), float(hi[0])],
            "ki_range": [float(self.lo[1]), float(hi[1])],
            "kd_range": [float(self.lo[2]), float(hi[2])],
            "learning_rate": self.learning_rate,
            "momentum": self.momentum,
            "sensitivity": self.sensitivity,
            "output_limit": self.output_limit,
            "derivative_filter": self.derivative_filter,
            "signal_scale": self.signal_scale,
            "learning": self.learning,
            "delay": self.delay,
            "weights": {k: v.tolist() for k, v in self.weights.items()},
            "velocity": {k: v.tolist() for k, v in self.velocity.items()},
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> BPPID:
        """Rebuild from :meth:`state_dict` (the learned weights and momentum included).

        Parameters
        ----------
        state : dict
            What :meth:`state_dict` returned.

        Returns
        -------
        BPPID
        """
        s = dict(state)
        s.pop("type", None)
        velocity = s.pop("velocity", None)
        s["kp_range"], s["ki_range"], s["kd_range"] = (
            tuple(s[k]) for k in ("kp_range", "ki_range", "kd_range")
        )
        c = cls(**s)
        if velocity is not None:
            c.velocity = {k: np.array(v, dtype=float) for k, v in velocity.items()}
        return c

    def copy(self) -> BPPID:
        """An independent copy (weights, momentum and settings; the signal history reset).

        Returns
        -------
        BPPID
        """
        return BPPID.from_state(self.state_dict())

    def __repr__(self) -> str:
        kp, ki, kd = self.gains
        return f"BPPID(hidden={self.hidden}, gains=({kp:.4g}, {ki:.4g}, {kd:.4g}))"
