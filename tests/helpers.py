"""Helpers that tests of several modules use (the rest live beside their tests, and in conftest.py)."""

from __future__ import annotations

import control
import numpy as np
import struct
import time
import zlib
import yaml

from hcsynth import identify as idf, lower
from hcsynth.backends.python import PythonController

from conftest import EXAMPLES, run_cli, zwick_dir


def one_line_exit_2(args, field, seconds=5.0):
    t0 = time.monotonic()
    code, out, err = run_cli(*args)
    assert time.monotonic() - t0 < seconds, err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f": {field}:" in err, err
    return err


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value


def _linear_step(d, steps: int) -> np.ndarray:
    """The lowered controller on the nominal linear design plant (its delay buffer included),
    from rest at 0 N, r = 1 N from sample 0: F(k)."""
    ctl = PythonController(lower(d, "double"))
    ctl.init(0.0)
    Phi, Gamma, C = d.discrete.Phi, d.discrete.Gamma[:, 0], d.discrete.C[0]
    x = np.zeros(d.order)
    F = np.empty(steps)
    for k in range(steps):
        F[k] = C @ x
        u = ctl.step(F[k], 1.0)
        x = Phi @ x + Gamma * u
    return F


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def robust_spec(tmp_path, **unc):
    data = yaml.safe_load(ROBUST.read_text())
    data["uncertainty"].update(unc)
    p = tmp_path / "r.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


X149 = """
name: x149
sample_time: 0.0012185
robot: {velocity_damping: 0.100287, delay_samples: 4}
contact: {model: qlv, K: 6096.33, eta: 59045.1, gamma: 2.05487, beta: 2.43341}
operating_point: {force: 1.3335}
design: {poles: [-2.25887, -15.6507, -80.0635]}
observer: {Qx: 4.441e-06, Qp: 0.002062, R: 0.06231}
simulation: {delay_samples: 4}
"""


class Oracle:
    """The lowered controller (double) read off the Python reference, closed around a plant."""

    @classmethod
    def frozen(cls, d, force: float, plant) -> "Oracle":
        """A scheduled controller frozen at ``force``: its program read off at that force
        (hcsynth.analysis.schedule.frozen_compensator, the same [xa; u] state), on ``plant``."""
        from hcsynth.analysis.schedule import frozen_compensator

        M, K, _ = frozen_compensator(d, force)
        self = cls.__new__(cls)
        self.A, self.By, self.Br = np.asarray(M), np.asarray(K)[:, 0], None
        self.Phi, self.Gamma, self.C = np.asarray(plant.Phi), np.asarray(plant.Gamma)[:, 0], np.asarray(plant.C)[0]
        self.ts = d.sample_time
        return self

    def __init__(self, d, plant=None):
        model = lower(d, "double")
        ctrl = PythonController(model)
        ctrl.init(0.0)
        prog = model.program
        names = list(prog.state) + list(prog.ref_state)
        S = len(names)
        cols = []
        for j in range(S + 3):  # columns: each state, u (last command), y, r
            ctrl.state = {k: float(i == j) for i, k in enumerate(names)}
            ctrl.u = float(j == S)
            ctrl.faults = 0
            u = ctrl.step(float(j == S + 1), float(j == S + 2))
            cols.append([float(ctrl.state[k]) for k in names] + [float(u)])
        T = np.array(cols).T  # (S + 1, S + 3)
        self.A, self.By, self.Br = T[:, :S + 1], T[:, S + 1], T[:, S + 2]
        p = plant or d.undelayed
        self.Phi, self.Gamma, self.C = np.asarray(p.Phi), np.asarray(p.Gamma)[:, 0], np.asarray(p.C)[0]
        self.ts = d.sample_time

    def closed(self, k: float = 1.0, delay: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(A, B_r) of the loop on X(k) = [z(k-1); u(k-1) .. u(k-d); x(k)], r the input."""
        n, m = len(self.Phi), len(self.A)
        S = m + delay + n
        A = np.zeros((S, S))
        B = np.zeros(S)
        zr, xr = slice(0, m), slice(m + delay, S)  # the buffer's rows are m .. m + delay - 1
        # z(k) = A z(k-1) + By C x(k) + Br r
        A[zr, zr] = self.A
        A[zr, xr] = np.outer(self.By, self.C)
        B[zr] = 0.0 if self.Br is None else self.Br
        u_row_A = np.zeros(S)  # u(k) as a row over X(k)
        u_row_A[zr] = self.A[-1]
        u_row_A[xr] = self.By[-1] * self.C
        u_r = 0.0 if self.Br is None else self.Br[-1]
        if delay == 0:
            A[xr, :] = k * np.outer(self.Gamma, u_row_A)
            A[xr, xr] += self.Phi
            B[xr] = k * self.Gamma * u_r
        else:
            A[m, :] = u_row_A  # the newest buffer slot holds u(k)
            B[m] = u_r
            for i in range(1, delay):
                A[m + i, m + i - 1] = 1.0
            A[xr, xr] = self.Phi
            A[xr, m + delay - 1] = k * self.Gamma  # the oldest command u(k-d) drives the plant
        return A, B

    def radius(self, k: float = 1.0, delay: int = 0) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed(k, delay)[0]))))

    def radii(self, ks, delay: int = 0) -> np.ndarray:
        A0, A1 = self.closed(0.0, delay)[0], self.closed(1.0, delay)[0]  # the loop is affine in k
        ks = np.asarray(ks, dtype=float)
        mats = A0[None] + ks[:, None, None] * (A1 - A0)[None]
        return np.max(np.abs(np.linalg.eigvals(mats)), axis=1)

    def loop(self, w, delay: int = 0) -> np.ndarray:
        """L(e^{j w Ts}) = -z^-d U/Y G(z) (r = 0), by a solve at each point."""
        m, n = len(self.A), len(self.Phi)
        z = np.exp(1j * np.atleast_1d(np.asarray(w, dtype=float)) * self.ts)[:, None, None]
        Dz = -np.linalg.solve(np.eye(m) - self.A / z, np.broadcast_to(self.By[:, None], (len(z), m, 1)))[:, -1, 0]
        Gz = (self.C @ np.linalg.solve(z * np.eye(n) - self.Phi,
                                       np.broadcast_to(self.Gamma[:, None], (len(z), n, 1))))[:, 0]
        return Dz * Gz * z[:, 0, 0] ** (-delay)

    def static_gain(self, delay: int = 0) -> float:
        A, B = self.closed(1.0, delay)
        x = np.linalg.solve(np.eye(len(A)) - A, B)
        return float(self.C @ x[-len(self.Phi):])


def independent_loop(d, w):
    """L(e^{jwT}) from the AOB equations solved in the frequency domain (not margins.py).

    With y = Y z^k, xa = X z^k, u = U z^k:  X = (I - K C_a)(Phi_a X + Gamma_a U)/z + K Y,
    U = -[L 1] X;  D = -U/Y, and G from python-control's frequency response of (Phi, Gamma, C).
    """
    m = d.order + 1
    K, Ca, La = d.kalman_gain, d.C_a, d.L_aug
    IKC = np.eye(m) - K @ Ca
    out = []
    zs = np.exp(1j * w * d.sample_time)
    for z in zs:
        top = np.hstack([np.eye(m) - IKC @ d.Phi_a / z, -IKC @ d.Gamma_a / z])
        bot = np.hstack([La, [[1.0]]])
        sol = np.linalg.solve(np.vstack([top, bot]), np.vstack([K, [[0.0]]]))
        out.append(-sol[-1, 0])
    G = control.ss(d.discrete.Phi, d.discrete.Gamma, d.discrete.C, 0, d.sample_time)
    Gw = control.frequency_response(G, w).complex.ravel()
    return np.array(out) * Gw


def zwick_like(x_start=0.0, approach=0.0, dt=0.1):
    """A Zwick-like protocol: at rest 0.4 s, 1 mm/s for 6 mm (after ``approach`` in air), hold to 17 s."""
    ramp = (0.006 + approach) / 0.001
    t = np.arange(0.0, 0.4 + ramp + 10.6, dt)
    x = np.interp(t, [0.0, 0.4, 0.4 + ramp, t[-1]], [x_start, x_start, x_start + 0.006 + approach,
                                                     x_start + 0.006 + approach])
    return t, x


def png_ok(path):
    """A valid, non-empty PNG: signature, IHDR with a real size, and every chunk's CRC."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])
        assert zlib.crc32(kind + body) == crc
        chunks.append((kind, body))
        pos += 12 + n
    w, h = struct.unpack(">II", chunks[0][1][:8])
    assert chunks[0][0] == b"IHDR" and w > 300 and h > 200 and chunks[-1][0] == b"IEND"
    assert sum(len(b) for k, b in chunks if k == b"IDAT") > 10000


def zwick(name: str | None = None):
    base = zwick_dir()
    return base / name if name else sorted(base.glob("*.csv"))


def law_force(model, p, t, x, surface=0.0):
    d = np.maximum(x - surface, 0.0)
    return idf.reconstruct(model, p, t, d, np.gradient(d, t), 0.0 if model in ("kelvin_boltzmann", "qlv") else None)


def spec_file(tmp_path, data, name="s.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def hc_surface_loop(d, x_surf, v_surf, x0, xd0, steps, ctrl=None):
    """The paper's loop written from the method, apart from the tool's plant code: the unit-mass
    axis xdd = U - Kv xd integrated in closed form over each sample with U held, the spec's HC
    tissue on the indentation relative to the surface (0 out of contact), and ``ctrl`` (anything
    with ``init(y0)`` and ``step(y, r)``; default the Python controller). The force at each sample."""
    import math

    spec = d.spec
    K, lam, beta = (spec.simulation.tissue.params[k] for k in ("K", "lambda", "beta"))
    kv, h = spec.velocity_damping, d.sample_time
    ref = spec.simulation.reference
    ctrl = PythonController(lower(d)) if ctrl is None else ctrl
    decay = math.exp(-kv * h)
    x, xd = x0, xd0
    F = np.empty(steps)
    for k in range(steps):
        dlt, dltd = x - x_surf[k], xd - v_surf[k]
        F[k] = max(0.0, dlt ** beta * (K + lam * dltd)) if dlt > 0 else 0.0
        if k == 0:
            ctrl.init(F[0])
        U = float(ctrl.step(F[k], ref.final if k * h >= ref.step_time else ref.initial))
        x, xd = (x + xd * (1 - decay) / kv + U * (h / kv - (1 - decay) / kv ** 2),
                 xd * decay + U * (1 - decay) / kv)
    return F


def random_box_spec(g: np.random.Generator, i: int) -> str:
    """A random design (law, sample time, poles, observer weights, set-point; every seventh one
    scheduled) with an uncertainty box over its tissue stiffness, robot gain, delay and set-point."""
    law = ("hunt_crossley", "kelvin_voigt", "elastic", "kelvin_boltzmann", "qlv")[i % 5]
    K = float(g.uniform(300, 4000))
    contact = {"hunt_crossley": {"K": K, "lambda": float(g.uniform(1e4, 8e4)), "beta": float(g.uniform(1.05, 1.6))},
               "kelvin_voigt": {"K": K, "b": float(g.uniform(20, 300))}, "elastic": {"K": K},
               "kelvin_boltzmann": {"K": K, "eta": float(g.uniform(50, 500)), "gamma": float(g.uniform(0.02, 0.2))},
               "qlv": {"K": K, "eta": float(g.uniform(1000, 6000)), "gamma": float(g.uniform(0.2, 1.0)),
                       "beta": float(g.uniform(1.05, 1.6))}}[law]
    p = float(g.uniform(2, 20))
    poles = [-p, -p * float(g.uniform(1, 3))] + ([-p * float(g.uniform(3, 8))] if law in ("kelvin_boltzmann", "qlv") else [])
    F = float(g.uniform(1, 20))
    spec = {"name": f"r{i}", "sample_time": float(g.uniform(0.25e-3, 2e-3)),
            "robot": {"velocity_damping": float(g.uniform(0.01, 1.0))},
            "contact": {"model": law, **contact}, "operating_point": {"force": F}, "design": {"poles": poles},
            "observer": {"Qx": float(10 ** g.uniform(-7, -4)), "Qp": float(10 ** g.uniform(-4, -1)),
                         "R": float(10 ** g.uniform(-3, -1))},
            "uncertainty": {"tissue": {"model": law, "K": {"dist": "uniform", "low": 0.5 * K, "high": 1.5 * K}},
                            "robot": {"gain": {"dist": "uniform", "low": 0.5, "high": 1.6},
                                      "delay_samples": {"dist": "choice", "values": [0, 1, 2, 3]}},
                            "reference": {"final": {"dist": "uniform", "low": 0.5 * F, "high": 1.5 * F}}}}
    if i % 7 == 3:
        spec["operating_point"]["schedule"] = [round(0.5 * F, 3), round(F, 3), round(1.5 * F, 3)]
    return yaml.safe_dump(spec)
