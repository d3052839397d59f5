"""State feedback, reference gain and the active observer: one immutable :class:`Design`.

docs/method.md, "State feedback", "Active observer" and "Margins". The gains are
computed with CasADi matrices; scipy and python-control serve as the independent
oracles of the tests.
"""

from __future__ import annotations

import cmath
import math
import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import DesignError
from ..numerics import exact_array, exact_solve_component, frozen
from ..physics.equilibrium import EquilibriumError
from ..physics.linearize import Linearization, linearize
from ..spec import Spec
from . import margins as margins_mod
from .plant import DiscretePlant, Plant, continuous_plant, discretize


def ackermann(Phi, Gamma, poles_z) -> np.ndarray:
    """State-feedback gain L (1 x n) placing eig(Phi - Gamma L) at ``poles_z``.

    Ackermann's formula L = e_n' Wc^-1 alpha(Phi), with Wc the controllability
    matrix and alpha the desired characteristic polynomial. alpha(Phi) is formed
    as a product of factors (Phi - z I), conjugate pairs combined into real
    quadratics, which keeps the cancellation of poles near z = 1 small.
    Repeated poles are fine (``control.place`` refuses them).
    """
    Phi = ca.DM(Phi)
    Gamma = ca.DM(Gamma)
    n = Phi.shape[0]
    if len(poles_z) != n:
        raise ValueError(f"{len(poles_z)} poles for a plant of order {n}")
    cols = [Gamma]
    for _ in range(n - 1):
        cols.append(ca.mtimes(Phi, cols[-1]))
    Wc = ca.horzcat(*cols)
    I = ca.DM.eye(n)
    alpha = ca.DM.eye(n)
    pending = sorted(poles_z, key=lambda z: (z.imag != 0, z.real, z.imag))
    while pending:
        z = pending.pop(0)
        if z.imag == 0:
            alpha = ca.mtimes(alpha, Phi - z.real * I)
        else:
            conj = min(pending, key=lambda w: abs(w - z.conjugate()))
            pending.remove(conj)
            alpha = ca.mtimes(alpha, ca.mtimes(Phi, Phi) - 2 * z.real * Phi + abs(z) ** 2 * I)
    e_n = ca.DM.zeros(n, 1)
    e_n[n - 1] = 1.0
    v = ca.solve(Wc.T, e_n)
    return np.array(ca.mtimes(v.T, alpha)).reshape(1, n)


def reference_gain(Phi_minus_I, Gamma, C, L) -> float:
    """Lr = 1 / (C (I - Phi + Gamma L)^-1 Gamma): unit nominal static gain (docs/method.md).

    Formed in delta form, I - Phi = -(Phi - I) from the accurate ``Phi_minus_I``, and solved
    by LU with partial pivoting (CasADi's ``lapacklu``): the matrix is badly scaled (states in
    N, N/s, ... and a delay buffer; condition numbers of 1e11 occur), and CasADi's default
    solve returned 0.0786 for an exact 52.94 on such a design. The design is checked
    afterwards against an independent static gain of the whole loop (:func:`static_gain`)."""
    D, Gamma, C, L = (ca.DM(np.asarray(m, dtype=float)) for m in (Phi_minus_I, Gamma, C, L))
    dc = ca.mtimes(C, ca.solve(-D + ca.mtimes(Gamma, L), Gamma, "lapacklu"))
    return 1.0 / float(dc)


def tissue_zeros(dp: DiscretePlant) -> tuple[float, ...]:
    """The sampled plant's zeros zeta in (0, 1), as ``zeta - 1`` (exact where zeta is near 1).

    The invariant zeros of (Phi, Gamma, C) are the finite generalized eigenvalues of the
    Rosenbrock pencil; written in delta form, [[Phi - I, Gamma], [C, 0]] against
    diag(I, 0), they come out as zeta - 1 without the cancellation of Phi's entries near 1.
    A zero in (0, 1) is the image of the tissue's zero -K_tilde / lambda_tilde; the
    sampling zeros of a lag law's plant are negative and stay (docs/method.md, "The
    reference filter").
    """
    import scipy.linalg

    n = dp.Phi.shape[0]
    top = np.hstack([dp.Phi_minus_I, dp.Gamma])
    bottom = np.hstack([dp.C, np.zeros((1, 1))])
    E = np.zeros((n + 1, n + 1))
    E[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        w = scipy.linalg.eigvals(np.vstack([top, bottom]), E)
    finite = [complex(v) for v in w if np.isfinite(v)]
    return tuple(sorted(v.real for v in finite if v.imag == 0.0 and -1.0 < v.real < 0.0))


def delay_augment(dp: DiscretePlant, delay: int) -> DiscretePlant:
    """The plant with ``delay`` command-buffer states: x_d = [x; u(k-d), ..., u(k-1)].

    The oldest command drives the plant, the new command enters the last slot:
    x(k+1) = Phi x + Gamma b1, b_i(k+1) = b_(i+1)(k), b_d(k+1) = u(k); y = C x.
    """
    if delay == 0:
        return dp
    n = dp.Phi.shape[0]
    N = n + delay
    Phi, D = np.zeros((N, N)), np.zeros((N, N))
    Phi[:n, :n], D[:n, :n] = dp.Phi, dp.Phi_minus_I
    Phi[:n, n], D[:n, n] = dp.Gamma[:, 0], dp.Gamma[:, 0]
    for i in range(n, N):
        D[i, i] = -1.0
        if i + 1 < N:
            Phi[i, i + 1] = D[i, i + 1] = 1.0
    Gamma = np.zeros((N, 1))
    Gamma[N - 1, 0] = 1.0
    C = np.hstack([dp.C, np.zeros((1, delay))])
    return DiscretePlant(Phi=frozen(Phi), Gamma=frozen(Gamma), C=frozen(C), sample_time=dp.sample_time,
                         Phi_minus_I=frozen(D))


def augment(dp: DiscretePlant, Gamma_p=None, tones: tuple = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Phi_a = [[Phi, Gamma_p], [0, 1]], Gamma_a = [Gamma; 0], C_a = [C, 0]   (eq. 32).

    ``Gamma_p`` is where the active state enters: the plant input, Gamma by default; with a
    delay buffer, [Gamma; 0] (the model error acts on the plant, not on the buffer). Each of
    ``tones`` (the angle theta = 2 pi f Ts a sample) adds a resonator pair (c, s) after the
    active state: [c; s](k+1) = [[cos, sin], [-sin, cos]] [c; s](k), c entering where the active
    state does (:func:`augmented_delta` gives Phi_a - I accurately)."""
    D = augmented_delta(dp, Gamma_p, tones)
    Phi_a = D + np.eye(D.shape[0])
    n = dp.Phi.shape[0]
    Phi_a[:n, :n] = dp.Phi  # the plant's own block as it is, not I + (Phi - I)
    for i, th in enumerate(tones):
        j = n + 1 + 2 * i
        Phi_a[j:j + 2, j:j + 2] = [[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]]
    extra = Phi_a.shape[0] - n
    Gamma_a = np.vstack([dp.Gamma, np.zeros((extra, 1))])
    C_a = np.hstack([dp.C, np.zeros((1, extra))])
    return Phi_a, Gamma_a, C_a


def augmented_delta(dp: DiscretePlant, Gamma_p=None, tones: tuple = ()) -> np.ndarray:
    """Phi_a - I of :func:`augment`, each entry accurate (cos theta - 1 as -2 sin^2(theta / 2))."""
    n = dp.Phi.shape[0]
    Gp = dp.Gamma if Gamma_p is None else np.asarray(Gamma_p, dtype=float).reshape(n, 1)
    m = n + 1 + 2 * len(tones)
    D = np.zeros((m, m))
    D[:n, :n] = dp.Phi_minus_I
    D[:n, n:n + 1] = Gp
    for i, th in enumerate(tones):
        j = n + 1 + 2 * i
        D[:n, j:j + 1] = Gp  # the resonator's c acts where the active state does
        c1 = -2.0 * math.sin(0.5 * th) ** 2
        D[j:j + 2, j:j + 2] = [[c1, math.sin(th)], [-math.sin(th), c1]]
    return D


def filter_dare(Phi_a, C_a, Q, R: float, tol: float = 1e-14, max_iter: int = 200) -> np.ndarray:
    """A-priori covariance P of the steady-state Kalman filter (the filter DARE).

    Solves P = Phi P Phi' - Phi P C' (C P C' + R)^-1 C P Phi' + Q by the structure
    preserving doubling algorithm (quadratic convergence), in CasADi. The same P is
    returned by ``scipy.linalg.solve_discrete_are(Phi_a.T, C_a.T, Q, R)``.
    """
    A = ca.DM(np.asarray(Phi_a, dtype=float).T)
    Bm = ca.DM(np.asarray(C_a, dtype=float).T)
    n = A.shape[0]
    I = ca.DM.eye(n)
    G = ca.mtimes(Bm, Bm.T) / R
    H = ca.DM(np.asarray(Q, dtype=float))
    for _ in range(max_iter):
        W = I + ca.mtimes(G, H)
        WA = ca.solve(W, A)  # W^-1 A
        WG = ca.solve(W, G)  # W^-1 G
        H_next = H + ca.mtimes(A.T, ca.mtimes(H, WA))
        G = G + ca.mtimes(A, ca.mtimes(WG, A.T))
        A = ca.mtimes(A, WA)
        delta = float(ca.norm_inf(H_next - H))
        H = H_next
        if not math.isfinite(delta):
            raise ArithmeticError("the doubling algorithm for the filter DARE overflowed")
        if delta <= tol * max(1.0, float(ca.norm_inf(H))):
            break
    else:
        raise ArithmeticError(f"the doubling algorithm for the filter DARE did not converge in {max_iter} steps")
    P = np.array(H)
    return 0.5 * (P + P.T)


def filter_gain(P_prior, C_a, R: float) -> np.ndarray:
    """Filter-form Kalman gain K = P C' (C P C' + R)^-1 (docs/method.md, "Active observer")."""
    P_prior = np.asarray(P_prior)
    S = float((C_a @ P_prior @ C_a.T)[0, 0]) + R
    return (P_prior @ C_a.T) / S


@dataclass(frozen=True)
class Design:
    """Every number the templates, the Python reference and the JSON output need."""

    spec: Spec
    linearization: Linearization
    plant: Plant
    discrete: DiscretePlant  # the design model: the ZOH plant with its delay buffer (robot.delay_samples)
    poles_s: tuple[complex, ...]  # requested continuous poles [rad/s]
    poles_z: tuple[complex, ...]  # exp(s Ts)
    L: np.ndarray  # 1 x n state feedback, eq. 27
    Lr: float  # reference gain
    Phi_a: np.ndarray
    Phi_a_minus_I: np.ndarray  # Phi_a - I, accurate: the step's delta form
    Gamma_a: np.ndarray
    C_a: np.ndarray
    Q: np.ndarray
    R: float
    P_prior: np.ndarray  # a-priori steady-state covariance (DARE)
    kalman_gain: np.ndarray  # (n+1) x 1, filter form
    undelayed: DiscretePlant  # the ZOH plant alone
    delay: int = 0  # robot.delay_samples: buffer states of the design model
    P0_diag: tuple = ()  # time-varying gain: the diagonal of P(0) (P0, and 0 on the known buffer)
    schedule: tuple = ()  # operating_point.schedule: the Design at each of its forces (docs/method.md)
    reference_filter: tuple = ()  # design.reference_filter: the gain c = 1 - zeta of each cancelled plant zero zeta
    tones: tuple = ()  # design.motion: the angle 2 pi f Ts of each modelled tone (a resonator pair after the active state)

    @property
    def scheduled(self) -> bool:
        return bool(self.schedule)

    @property
    def order(self) -> int:
        """States of the design model: the plant's and the delay buffer's."""
        return self.discrete.Phi.shape[0]

    @property
    def sample_time(self) -> float:
        return self.spec.sample_time

    @property
    def time_varying(self) -> bool:
        """True with ``observer.gain: time_varying`` (eq. 35 runs in the controller)."""
        return self.spec.observer.gain == "time_varying"

    @property
    def L_aug(self) -> np.ndarray:
        """[L 1]: the control law on the augmented state (eq. 32); with design.motion also 1 on
        each resonator's c (the modelled motion is cancelled like the active state) and 0 on its s."""
        return np.hstack([self.L, [[1.0]]] + [np.array([[1.0, 0.0]])] * len(self.tones))

    @property
    def augmented(self) -> int:
        """States of the active observer: the design model's, the active state, two a tone."""
        return self.Phi_a.shape[0]

    # Analysis, computed on first use (code generation needs neither).
    def loop(self, plant: DiscretePlant | None = None, gain: float = 1.0, delay: int = 0) -> margins_mod.Loop:
        """The loop broken at the plant input: this controller on ``plant`` (default: the
        design plant) with ``gain`` on its input and ``delay`` samples of loop delay."""
        dp = plant or self.discrete
        M = margins_mod.compensator_matrix(self.Phi_a, self.Gamma_a, self.C_a, self.L_aug, self.kalman_gain)
        Md = margins_mod.compensator_delta(self.Phi_a_minus_I, self.Gamma_a, self.C_a, self.L_aug, self.kalman_gain)
        return margins_mod.Loop(M=M, K=self.kalman_gain, La=self.L_aug, Phi=dp.Phi, Gamma=dp.Gamma, C=dp.C,
                                ts=self.sample_time, gain=gain, delay=delay, Phi_minus_I=dp.Phi_minus_I, M_minus_I=Md)

    @functools.cached_property
    def margins(self) -> margins_mod.Margins:
        """Every margin of the nominal loop broken at the plant input (docs/method.md): the
        design model's, its delay buffer included."""
        return margins_mod.loop_margins(self.loop())

    def margins_with_delay(self, delay: int) -> margins_mod.Margins:
        """Every margin of this controller on the plant with ``delay`` samples of true loop
        delay (whatever delay it was designed for)."""
        return margins_mod.loop_margins(self.loop(plant=self.undelayed, delay=delay))

    @property
    def true_delay(self) -> int:
        """The loop delay the simulation assumes (simulation.delay_samples)."""
        return self.spec.simulation.delay_samples

    @functools.cached_property
    def closed_loop_poles(self) -> tuple[complex, ...]:
        """The nominal closed loop's poles (plant and AOB) as continuous equivalents [rad/s]."""
        Acl = self.loop().closed_loop_matrix()
        ts = self.sample_time
        return tuple(sorted((complex(np.log(complex(z)) / ts) for z in np.linalg.eigvals(Acl)),
                            key=lambda s: (s.real, s.imag)))

    def to_control(self):
        """The design as python-control objects (python-control is imported here only).

        Returns a :class:`hcsynth.control.python_control.ControlSystems` with ``plant``
        (continuous G(s) from U to F), ``plant_d`` (its ZOH G(z)), ``controller`` (D(z)
        from y to u, negative feedback: u = -D(z) y with r = 0), ``loop``
        (L(z) = D(z) G(z), broken at the plant input) and ``closed_loop`` (from r to F).

        Examples
        --------
        >>> import control, numpy as np
        >>> from hcsynth import design, load_spec
        >>> sys = design(load_spec("examples/paper-hc-p5.yaml")).to_control()
        >>> w = np.logspace(-3, np.log10(np.pi / 1e-3), 20000)  # dense, up to Nyquist (not control.margin)
        >>> gm, pm, sm, wpc, wgc, wms = control.stability_margins(control.frd(sys.loop, w))
        >>> round(float(pm), 2), round(float(wgc), 1)
        (62.98, 244.2)
        >>> round(float(control.dcgain(sys.closed_loop)), 9)
        1.0
        """
        from .python_control import control_systems

        return control_systems(self)


MAX_INDENTATION_M = 0.5  # no soft-tissue force task indents half a metre: a design deeper is refused


PLANT_LIMIT = 1e15  # |A Ts|, |B Ts| beyond this: the ZOH's scaling and squaring has no meaning left


def _check_plant(spec, lin, plant) -> None:
    """Refuse a linearized plant whose coefficients are not finite or beyond computation
    (K_tilde, lambda_tilde or 1/lag near the double range: eta = 1e308, gamma = 1e-320)."""
    ts = spec.sample_time
    with np.errstate(all="ignore"):
        big = float(np.max(np.abs(np.concatenate([np.ravel(plant.A), np.ravel(plant.B)])))) * ts  # NaN stays NaN
    if not big <= PLANT_LIMIT:
        raise DesignError(spec.source, "contact", f"the linearized plant is beyond computation (K_tilde = "
                          f"{lin.K_tilde:.3g} N/m, lambda_tilde = {lin.lambda_tilde:.3g} N s/m, lag = {lin.lag:.3g} s: "
                          f"coefficients x Ts up to {big:.3g}, at most {PLANT_LIMIT:g}); a tissue's parameters are "
                          f"many orders of magnitude smaller")


def _no_equilibrium(spec, reason: str) -> tuple[str, str]:
    """(field, reason) when no equilibrium was found: the stiffness when the law cannot push
    with the force at any plausible indentation (1 nm to 1 m), else the force."""
    c = spec.contact
    with np.errstate(all="ignore"):
        lo, hi = float(c.rhs(1e-9, 0.0)), float(c.rhs(1.0, 0.0))
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo <= spec.force <= hi:
        return "contact.K", (f"the {c.model} law pushes with {lo:.3g} N at 1 nm and {hi:.3g} N at 1 m: no "
                             f"plausible indentation holds operating_point.force = {spec.force:g} N (K = "
                             f"{c['K']:g}; is it in the law's units, docs/spec.md?)")
    return "operating_point.force", reason


def _check_indentation(spec, x_s: float) -> None:
    """Refuse an operating point far outside anything measured: deeper than the law was
    identified on (operating_point.indentation_max), or than any tissue (half a metre)."""
    limit, why = (spec.indentation_max, "operating_point.indentation_max, the deepest indentation the law was "
                  "identified on") if spec.indentation_max is not None else (
        MAX_INDENTATION_M, "half a metre, deeper than any soft tissue: the law's parameters do not describe a "
        "tissue at this force")
    if not x_s <= limit:
        raise DesignError(spec.source, "operating_point.force",
                          f"the equilibrium at {spec.force:g} N is x_s = {x_s * 1e3:.4g} mm, beyond {limit * 1e3:.4g} "
                          f"mm ({why}); choose a force the law covers")


def design(spec: Spec) -> Design:
    """Linearize, discretize, place the poles and compute the active observer of ``spec``.

    Parameters
    ----------
    spec : Spec
        A validated spec (:func:`hcsynth.load_spec`, :func:`hcsynth.spec_from_dict`).

    Returns
    -------
    Design
        Every number the backends, the simulation and the reports need.

    Examples
    --------
    >>> from hcsynth import design, load_spec
    >>> d = design(load_spec("examples/paper-hc-p5.yaml"))
    >>> round(d.linearization.K_tilde, 3), round(d.margins.phase_margin_deg, 2)
    (802.363, 62.98)
    """
    try:
        lin = linearize(spec.contact, spec.force)
    except EquilibriumError as e:
        raise DesignError(spec.source, *_no_equilibrium(spec, str(e))) from None
    _check_indentation(spec, lin.x_s)
    plant = continuous_plant(lin, spec.velocity_damping)
    _check_plant(spec, lin, plant)
    undelayed = discretize(plant, spec.sample_time)
    delay = spec.delay_samples
    dp = delay_augment(undelayed, delay)
    ts = spec.sample_time
    # the buffer's poles: z = 0 (deadbeat) unless design.delay_poles gives them
    poles_z = tuple(cmath.exp(p * ts) for p in spec.poles) + (
        tuple(cmath.exp(p * ts) for p in spec.delay_poles) if spec.delay_poles else (0j,) * delay)
    L = ackermann(dp.Phi, dp.Gamma, poles_z)
    try:
        Lr = reference_gain(dp.Phi_minus_I, dp.Gamma, dp.C, L)
    except ZeroDivisionError:
        Lr = math.inf
    if not math.isfinite(Lr):
        raise DesignError(spec.source, "design.poles", "the closed loop's static gain from r to F is zero or not "
                          "finite, so no reference gain Lr can set it (placement numerically unreliable for this "
                          "plant and these poles)")
    n = plant.order
    N = n + delay
    Gp = np.vstack([undelayed.Gamma, np.zeros((delay, 1))])  # the active state acts at the plant input
    tones = _tones(spec)
    Phi_a, Gamma_a, C_a = augment(dp, Gp, tones)
    Da = augmented_delta(dp, Gp, tones)
    ob = spec.observer
    # the buffer holds known commands: no noise; a tone's resonator states its weight (design.motion)
    Q = np.diag([ob.Qx] * n + [0.0] * delay + [ob.Qp] + [q for q in spec.motion.tone_weights for _ in (0, 1)])
    try:
        P = filter_dare(Phi_a, C_a, Q, ob.R)
    except (ArithmeticError, RuntimeError) as e:  # numpy's LinAlgError is a ValueError: caught below too
        raise DesignError(spec.source, "observer", f"no steady-state active observer for these weights and this "
                                                   f"plant ({e}); allowed: Qx, Qp, R and a plant in a computable "
                                                   f"range") from None
    if delay:  # the buffer is known exactly: its rows and columns of P are zero (set so, not rounded)
        P[n:N, :] = 0.0
        P[:, n:N] = 0.0
    K = filter_gain(P, C_a, ob.R)
    P0_diag = tuple([ob.P0] * n + [0.0] * delay + [ob.P0])
    d = Design(spec=spec, linearization=lin, plant=plant, discrete=dp, poles_s=tuple(spec.poles),
               poles_z=poles_z, L=frozen(L), Lr=Lr, Phi_a=frozen(Phi_a),
               Phi_a_minus_I=frozen(Da), Gamma_a=frozen(Gamma_a),
               C_a=frozen(C_a), Q=frozen(Q), R=ob.R, P_prior=frozen(P), kalman_gain=frozen(K),
               undelayed=undelayed, delay=delay, P0_diag=P0_diag, schedule=_grid(spec),
               reference_filter=_reference_filter(spec, lin, undelayed), tones=tones)
    check(d)
    return d


def _tones(spec: Spec) -> tuple[float, ...]:
    """design.motion: the angle a sample (2 pi f Ts) of every modelled tone; refused where the
    motion model is not available (the time-varying gain, a schedule)."""
    if not spec.motion.frequencies:
        return ()
    for why, bad in (("observer.gain: time_varying", spec.observer.gain == "time_varying"),
                     ("operating_point.schedule", bool(spec.schedule))):
        if bad:
            raise DesignError(spec.source, "design.motion", f"a motion model with {why}: not available; allowed: "
                                                            f"design.motion with the steady-state gain, unscheduled")
    return tuple(2.0 * math.pi * f * spec.sample_time for f in spec.motion.tones_hz)


def _reference_filter(spec: Spec, lin: Linearization, undelayed: DiscretePlant) -> tuple[float, ...]:
    """design.reference_filter: plant_zero: the gain c = 1 - zeta of the first-order filter
    rf(k) = rf(k-1) + c (r(k) - rf(k-1)), whose pole zeta is the sampled tissue zero."""
    if spec.reference_filter == "none":
        return ()
    zeros = tissue_zeros(undelayed)
    if len(zeros) != 1 or not 0.0 < -zeros[0] <= 1.0:
        why = (f"the tissue zero -K_tilde/lambda_tilde is {-lin.K_tilde / lin.lambda_tilde:.4g} rad/s, beyond what "
               f"Ts = {spec.sample_time:g} s resolves" if lin.lambda_tilde > 0.0 else
               f"the {spec.contact.model} law's plant K_tilde / (s^2 + Kv s) has no zero")
        raise DesignError(spec.source, "design.reference_filter",
                          f"plant_zero: the sampled plant at {spec.force:g} N has no zero in (0, 1) to cancel ({why}); "
                          f"allowed: none")
    zeta = 1.0 + zeros[0]
    on_zero = [p for p in spec.poles if abs(cmath.exp(p * spec.sample_time) - zeta) <= ZERO_POLE_TOLERANCE * -zeros[0]]
    if on_zero:  # the loop already cancels the zero: a filter on it would add a slow pole of its own
        raise DesignError(spec.source, "design.reference_filter",
                          f"plant_zero: design.poles already places {_fmt_poles(on_zero)} rad/s on the plant zero "
                          f"({math.log(zeta) / spec.sample_time:.4g} rad/s), which cancels it in the loop; the filter "
                          f"would add a second, uncancelled pole there and slow the step (rise 0.66 s -> 3.4 s on "
                          f"init's qlv spec); allowed: none, or move that pole")
    return (-zeros[0],)


ZERO_POLE_TOLERANCE = 0.01  # relative to 1 - zeta: a requested pole this close sits on the plant zero


def _fmt_poles(poles) -> str:
    return ", ".join(f"{complex(p).real:.4g}" if complex(p).imag == 0 else f"{complex(p):.4g}" for p in poles)


def _grid(spec: Spec) -> tuple:
    """The frozen-point designs of operating_point.schedule: the same poles, weights and delay
    at each listed force (a DesignError names the force that fails)."""
    if not spec.schedule:
        return ()
    if spec.observer.gain == "time_varying":
        raise DesignError(spec.source, "operating_point.schedule", "a schedule with observer.gain: time_varying "
                          "(scheduling interpolates the steady-state gains); use gain: steady_state")
    out = []
    for i, force in enumerate(spec.schedule):
        try:
            out.append(design(spec.replace(force=force, schedule=None)))
        except DesignError as e:
            raise DesignError(spec.source, f"operating_point.schedule[{i}]",
                              f"no design at {force:g} N: {str(e).split(': ', 2)[-1]}") from None
    return tuple(out)


PLACEMENT_TOLERANCE = 1e-6  # relative, on the characteristic polynomial of Phi - Gamma L
STATIC_GAIN_TOLERANCE = 1e-9  # relative: the nominal loop's static gain from r to y is 1


EXACT_STATIC_GAIN_SIZE = 48  # loop states up to which the static gain is computed exactly (time grows as n^3)


def _static_system(d: "Design", exact: bool):
    """(A_s - I, B_s) of :func:`static_gain`'s loop, in double or (``exact``) as object arrays of
    exact fractions of the double matrices: one assembly for both arithmetics."""
    conv = (lambda a: exact_array(a)) if exact else (lambda a: np.asarray(a, dtype=float))
    dp = d.discrete
    K, La, Ca, Ga, G, C, Da, D = (conv(a) for a in (d.kalman_gain, d.L_aug, d.C_a, d.Gamma_a, dp.Gamma, dp.C,
                                                    d.Phi_a_minus_I, dp.Phi_minus_I))
    m = Da.shape[0]
    IKC = conv(np.eye(m)) - K @ Ca
    M_minus_I = IKC @ (Da - Ga @ La) - K @ Ca
    M = M_minus_I + conv(np.eye(m))
    A = np.block([[D - G @ La @ K @ C, -(G @ La @ M)], [K @ C, M_minus_I]])
    B = np.concatenate([(G * (1 - (La @ IKC @ Ga)[0, 0]))[:, 0], (IKC @ Ga)[:, 0]]) * conv(d.Lr)
    return A, B


def static_gain(d: "Design") -> float:
    """The static gain from r to y of the whole nominal loop: the design plant (its delay
    buffer included) closed by the active observer and the feedback u = Lr r - [L 1] xa,
    computed independently of Lr's formula and exactly (rational arithmetic on the double
    matrices the controller is printed from: the loop of a slow design is too ill-conditioned
    for a floating-point solve to tell 1e-9); past EXACT_STATIC_GAIN_SIZE states (long delay
    buffers) by an equilibrated LU in double.

    With w(k) = xa(k-1), the loop's state is s = [x; w]:

        w(k+1) = M w + K C x + (I - K C_a) Gamma_a Lr r
        x(k+1) = (Phi - Gamma [L 1] K C) x - Gamma [L 1] M w + Gamma (1 - [L 1] (I - K C_a) Gamma_a) Lr r

    and the static gain is y = x[0] of (A_s - I) s = -B_s, with A_s - I in delta form (Phi - I,
    Phi_a - I; M - I = (I - K C_a)(Phi_a - I - Gamma_a [L 1]) - K C_a)."""
    exact = d.discrete.Phi.shape[0] + d.Phi_a.shape[0] <= EXACT_STATIC_GAIN_SIZE
    A, B = _static_system(d, exact)
    if exact:
        return float(exact_solve_component(A.tolist(), (-B).tolist(), 0))  # y = C x = x[0] (the first state is F)
    with np.errstate(all="ignore"):
        row = 1.0 / np.maximum(np.max(np.abs(A), axis=1), np.finfo(float).tiny)
        try:
            return float(np.linalg.solve(A * row[:, None], -row * B)[0])
        except np.linalg.LinAlgError:
            raise ZeroDivisionError("singular matrix") from None


def check(d: Design) -> None:
    """Refuse a design that is not what was asked (DesignError naming the cause): gains that
    are not finite, placed poles that differ from the requested ones (an ill-conditioned
    plant: Ackermann's formula cancels), an unstable nominal closed loop."""
    src = d.spec.source
    for name, value in (("L", d.L), ("Lr", d.Lr), ("kalman_gain", d.kalman_gain), ("Phi", d.discrete.Phi)):
        if not np.all(np.isfinite(value)):
            raise DesignError(src, "design.poles" if name in ("L", "Lr") else "observer",
                              f"the {name} of this design is not finite: the plant or the weights are out of the "
                              f"range a design can be computed in")
    unresolved = [p for p, z in zip(d.poles_s, d.poles_z) if not abs(z) < 1.0]
    if unresolved:
        raise DesignError(src, "design.poles", f"the poles {', '.join(f'{complex(p):.3g}' for p in unresolved)} rad/s are "
                                               f"z = exp(s Ts) = 1 in double precision at Ts = {d.sample_time:g} s: "
                                               f"too slow to place at this sample time")
    want = np.real(np.poly(np.array(d.poles_z)))
    got = np.real(np.poly(d.discrete.Phi - d.discrete.Gamma @ d.L))
    err = float(np.max(np.abs(got - want)) / max(1.0, float(np.max(np.abs(want)))))
    if not err <= PLACEMENT_TOLERANCE:
        Wc = np.hstack([np.linalg.matrix_power(d.discrete.Phi, k) @ d.discrete.Gamma for k in range(d.order)])
        placed = ", ".join(f"{complex(np.log(complex(z)) / d.sample_time):.4g}"
                           for z in np.linalg.eigvals(d.discrete.Phi - d.discrete.Gamma @ d.L) if z != 0)
        raise DesignError(src, "design.poles", f"pole placement is numerically unreliable for this plant: the "
                                               f"placed poles ({placed} rad/s) are not the requested ones "
                                               f"(controllability matrix condition number {np.linalg.cond(Wc):.2g}); "
                                               f"check the contact parameters and the sample time")
    radius = float(np.max(np.abs(np.linalg.eigvals(d.loop().closed_loop_matrix()))))
    if not radius < 1.0:
        raise DesignError(src, "observer", f"the nominal closed loop (plant and observer) is unstable (a pole at "
                                           f"|z| = {radius:.6g}): the observer weights Qx, Qp, R do not give a "
                                           f"stabilizing active observer for this plant")
    try:
        gain = static_gain(d)
    except ZeroDivisionError:
        gain = math.nan
    if not abs(gain - 1.0) <= STATIC_GAIN_TOLERANCE:
        raise DesignError(src, "design.poles", f"the closed loop's static gain from r to F is {gain:.10g}, not 1 "
                                               f"(within {STATIC_GAIN_TOLERANCE:g}): the reference gain Lr = "
                                               f"{d.Lr:.6g} is numerically unreliable for this plant and these poles")
