"""A known generative model of grasps and task outcomes, in the shapes of the collect runs.

Used by the tests and the benchmarks to exercise the statistics end to end before (and
independently of) the simulation: states x from three clusters on the Möbius strip (one
straddling the θ wrap, like the paper's clusters I-III), three finger encoders
z_j ~ N(μ_j(x), σ_j²(x)) with smooth μ and σ (so the fitted model can be right), and a
task whose success probability φ(ε) is a known smooth bump of the perturbation ε = p - x.
Everything takes a ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from manipcli.postgrasp.state import canonical, difference

# (weight, r mean (m), θ mean (rad), r std, θ std)
CLUSTERS = (
    (0.45, 0.000, 0.05, 0.004, 0.20),
    (0.35, 0.008, 1.45, 0.003, 0.12),  # straddles θ = ±π/2
    (0.20, -0.010, -0.75, 0.003, 0.15),
)
FINGER_ANGLES = (0.0, 2 * math.pi / 3, 4 * math.pi / 3)
QUALITY_CENTRE, QUALITY_WIDTH = 0.6, 0.06  # rad: grasp_quality's logistic in z_0
TASK_WIDTH = (0.006, 0.15)  # (m, rad): φ(ε) = 0.95 exp(-½ |ε / width|²)
#: ``band=True``: success along ε_r = -BAND_REACH ε_θ (an offset and a tilt that cancel at
#: an end BAND_REACH below the hand, as drop's do), TASK_WIDTH[0] across, BAND_LENGTH along
BAND_REACH, BAND_LENGTH = 0.04, 0.5  # m/rad, rad


def sample_states(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) canonical states (r, θ) from the cluster mixture."""
    w = np.array([c[0] for c in CLUSTERS])
    k = rng.choice(len(CLUSTERS), size=n, p=w / w.sum())
    c = np.array([c[1:] for c in CLUSTERS])[k]
    x = c[:, :2] + rng.normal(size=(n, 2)) * c[:, 2:]
    return canonical(x, "mobius")


def sensor_mean(x: np.ndarray) -> np.ndarray:
    """μ(x): (n, 2) states → (n, 3) encoder angles (rad); invariant on the Möbius strip."""
    x = np.asarray(x, dtype=float)
    r, t = x[:, :1], x[:, 1:]
    b = np.array(FINGER_ANGLES)[None, :]
    return 0.6 + 0.25 * np.cos(2 * (t - b)) + 25.0 * r * np.cos(t - b)


def sensor_std(x: np.ndarray) -> np.ndarray:
    """σ(x): (n, 2) → (n, 3) rad, larger away from the fingers' aligned configurations."""
    t = np.asarray(x, dtype=float)[:, 1:]
    b = np.array(FINGER_ANGLES)[None, :]
    return 0.05 + 0.03 * (1 + np.sin(2 * (t - b)))


def sample_readings(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """z ~ N(μ(x), σ²(x)): (n, 2) → (n, 3)."""
    return sensor_mean(x) + sensor_std(x) * rng.normal(size=(len(x), 3))


def task_phi(eps: np.ndarray, band: bool = False) -> np.ndarray:
    """The true φ(ε) = P(success | ε): (n, 2) → (n,); ``band``: a narrow band across the
    axes of ε (``BAND_REACH``) instead of a bump along them."""
    eps = np.asarray(eps, dtype=float)
    if band:
        across = (eps[..., 0] + BAND_REACH * eps[..., 1]) / TASK_WIDTH[0]
        return 0.95 * np.exp(-0.5 * (across**2 + (eps[..., 1] / BAND_LENGTH) ** 2))
    e = eps / np.array(TASK_WIDTH)
    return 0.95 * np.exp(-0.5 * (e**2).sum(-1))


def grasp_quality(z: np.ndarray) -> np.ndarray:
    """A grasp quality in (0, 1) that the readings reveal: a logistic function of sensor
    0's reading (a grasp that closes finger 0 further holds better), the way the
    simulated tasks succeed for some grasps far more often than for others at the same
    ε = p - x. (n, 3) → (n,)."""
    z0 = np.asarray(z, dtype=float)[:, 0]
    return 1.0 / (1.0 + np.exp(-(z0 - QUALITY_CENTRE) / QUALITY_WIDTH))


def grasp_records(n: int, rng: np.random.Generator, held: float = 0.8) -> list[dict]:
    """Records of a "collect-grasps" run: a fraction ``held`` holds one marker."""
    x = sample_states(n, rng)
    z = sample_readings(x, rng)
    ok = rng.random(n) < held
    out = []
    for i in range(n):
        if ok[i]:
            out.append(
                {"held": True, "n_held": 1, "z": z[i].tolist(), "x": x[i].tolist(), "failure": None}
            )
        else:
            out.append({"held": False, "n_held": 0, "z": None, "x": None, "failure": "none held"})
    return out


def task_records(
    n: int,
    rng: np.random.Generator,
    *,
    task: str = "place",
    perturb: tuple[float, float] = (0.015, 0.4),
    policy: str = "perturb",
    predictor=None,
    hidden: bool = False,
    band: bool = False,
) -> list[dict]:
    """Records of a "collect-task" run: p = x + ε, ε uniform in ±perturb, success ~ φ(ε)
    (``hidden``: φ(ε) · ``grasp_quality``, success depends on the grasp through more than
    ε; ``band``: ``task_phi``'s band).

    With ``policy="predicted"`` the action is the ``predictor``'s best one
    (an ``ActionPredictor``), and its probability is recorded.
    """
    x = sample_states(n, rng)
    z = sample_readings(x, rng)
    out = []
    for i in range(n):
        predicted = predicted_raw = None
        if policy == "perturb":
            eps = (rng.random(2) * 2 - 1) * np.array(perturb)
            p = canonical(x[i] + eps, "mobius")
        else:
            choice = predictor.predict(z[i])
            p = choice.p
            predicted = float(choice.probability)
            predicted_raw = float(choice.raw_probability)
        eps = difference(p[None], x[i][None], "mobius")[0]
        prob = task_phi(eps[None], band)[0]
        if hidden:
            prob *= grasp_quality(z[i][None])[0]
        success = bool(rng.random() < prob)
        out.append(
            {
                "task": task,
                "held": True,
                "z": z[i].tolist(),
                "x": x[i].tolist(),
                "p": np.asarray(p).tolist(),
                "eps": eps.tolist(),
                "success": success,
                "policy": policy,
                "predicted": predicted,
                "predicted_raw": predicted_raw,
                "failure": None,
            }
        )
    return out


def write_run(
    path: Path | str, command: str, records: list[dict], seed: int = 0, summary: dict | None = None
) -> Path:
    """Write ``records`` as the trials of a run file of ``command`` (through RunWriter);
    ``summary``: more entries for its summary (what the command would return)."""
    from manipcli.runs.writer import RunWriter

    path = Path(path)
    with RunWriter(
        path,
        command=command,
        argv=["manip", *command.split("-")],
        config={"seed": seed},
        seed=seed,
        versions={"manip": "synthetic"},
    ) as w:
        for i, rec in enumerate(records):
            w.trial(i, rec)
        state = {"names": ["r", "theta"], "theta_period": math.pi}
        w.finish(0, {"state": state, **(summary or {})})
    return path
