"""Tracking objects that move together along a belt (the conveyor paper's section III-E).

Each track is a constant-velocity Kalman filter on (x, y, vx, vy). At every frame the
chain of tracks, ordered along the belt by their predicted positions, is aligned with
the chain of detections, ordered the same way, by Needleman–Wunsch (``align``): a match
pairs a track with a detection of the same object type inside the gate, a skip leaves a
track unobserved (a dropout) or a detection unexplained (a new object). A new track
starts at its detection with the sensor's position noise, and inherits the velocity and
velocity covariance of the best-known track before it, so every object on the belt
shares one robust running estimate of the belt's velocity (``velocity_``, the
precision-weighted mean of the reported tracks' velocities; before any is reported, the
best unreported track's, forgotten for the prior again once that track is lost). A track
is reported after ``report_after`` observations; its yaw is the RANSAC robust mean
(``robust_yaw``) of its last ``yaw_history`` yaw estimates, modulo the object's symmetry
period.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from manipcli.conveyor.perception import circular_distance, circular_mean

if TYPE_CHECKING:
    from manipcli.config import PerceptionConfig
    from manipcli.conveyor.perception import Detection

_H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


def robust_yaw(yaws: np.ndarray, period: float, tolerance: float) -> float:
    """RANSAC robust mean of yaw estimates (n,) with symmetry ``period`` (0.0: C∞ -> 0.0).

    Every estimate is tried as the hypothesis (the history is short, so the search is
    exhaustive and deterministic); the one with most estimates within ``tolerance``
    (ties: the smaller summed distance) wins, and the result is the circular mean of its
    inliers, in [-period/2, period/2).
    """
    yaws = np.asarray(yaws, dtype=float)
    if period == 0.0 or len(yaws) == 0:
        return 0.0
    d = circular_distance(yaws[:, None], yaws[None, :], period)  # (hypothesis, estimate)
    inlier = d <= tolerance
    counts = inlier.sum(axis=1)
    spread = np.where(inlier, d, 0.0).sum(axis=1)
    best = np.lexsort((spread, -counts))[0]
    return circular_mean(yaws[inlier[best]], period)


def align(score: np.ndarray, gap: float) -> list[tuple[int, int]]:
    """Needleman–Wunsch global alignment of two chains.

    score: (n, m) float, the score of pairing element i of the first chain with element j
    of the second (``-inf``: never); each skip of an element scores ``-gap``. Returns the
    matched pairs (i, j), increasing in both i and j, of the best alignment.
    """
    n, m = score.shape
    S = np.empty((n + 1, m + 1))
    S[:, 0] = -gap * np.arange(n + 1)
    S[0, :] = -gap * np.arange(m + 1)
    move = np.zeros((n + 1, m + 1), dtype=np.int8)  # 0 diagonal, 1 skip i, 2 skip j
    move[1:, 0] = 1
    move[0, 1:] = 2
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            options = (S[i - 1, j - 1] + score[i - 1, j - 1], S[i - 1, j] - gap, S[i, j - 1] - gap)
            k = int(np.argmax(options))
            S[i, j] = options[k]
            move[i, j] = k
    pairs = []
    i, j = n, m
    while i > 0 or j > 0:
        k = move[i, j]
        if k == 0:
            pairs.append((i - 1, j - 1))
            i, j = i - 1, j - 1
        elif k == 1:
            i -= 1
        else:
            j -= 1
    return pairs[::-1]


@dataclass
class Track:
    """One tracked object: its filtered state at time ``t`` (world frame, SI units)."""

    id: int
    object: str
    x: float
    y: float
    yaw: float
    vx: float
    vy: float
    t: float  # time of the state, s
    n_obs: int
    t_obs: float = 0.0  # time of the last observation, s
    yaw_period: float = 2.0 * math.pi  # 0.0 for C∞
    report_after: int = 3
    P: np.ndarray = field(default_factory=lambda: np.eye(4), repr=False)  # (4, 4) covariance
    yaws: deque = field(default_factory=deque, repr=False)  # recent yaw estimates

    @property
    def reported(self) -> bool:
        """Whether the track has enough observations to be acted on."""
        return self.n_obs >= self.report_after

    @property
    def velocity_sigma(self) -> float:
        """Standard deviation of the velocity estimate along its worst axis (m/s)."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.P[2:, 2:])[-1], 0.0)))

    @property
    def position_sigma(self) -> float:
        """Standard deviation of the position estimate along its worst axis (m)."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.P[:2, :2])[-1], 0.0)))

    @property
    def state(self) -> np.ndarray:
        """(4,) float: x, y, vx, vy."""
        return np.array([self.x, self.y, self.vx, self.vy])

    def predict(self, t: float) -> tuple[float, float, float]:
        """(x, y, yaw) at time ``t`` under constant velocity."""
        dt = t - self.t
        return self.x + self.vx * dt, self.y + self.vy * dt, self.yaw


class Tracker:
    """Kalman tracks of the objects on the belt, associated by Needleman–Wunsch.

    belt_direction: (2,) unit vector along which objects move; orders the chains and
    gives the sign of ``belt_speed``.
    """

    def __init__(self, config: PerceptionConfig, belt_direction: np.ndarray) -> None:
        self.config = config
        d = np.asarray(belt_direction, dtype=float)[:2]
        self.belt_direction = d / np.linalg.norm(d)
        self.tracks_: list[Track] = []
        self._next_id = 0
        # the running velocity estimate new tracks inherit
        self.velocity_ = np.zeros(2)
        self.velocity_cov_ = np.eye(2) * config.initial_velocity_sigma**2
        # the unreported track the estimate comes from (None: the prior, or reported ones)
        self._velocity_from: int | None = None

    @property
    def belt_speed(self) -> float:
        """The running estimate of the belt's speed along its direction (m/s)."""
        return float(self.velocity_ @ self.belt_direction)

    @property
    def tracks(self) -> list[Track]:
        return list(self.tracks_)

    def remove(self, track_id: int) -> None:
        """Forget a track (the manipulation side took the object); unknown ids are ignored."""
        self.tracks_ = [tr for tr in self.tracks_ if tr.id != track_id]

    # ------------------------------------------------------------------ Kalman filter

    def _predict(self, track: Track, t: float) -> None:
        dt = t - track.t
        if dt <= 0.0:
            return
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.config.acceleration_sigma**2
        Q1 = q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        s = F @ track.state
        track.P = F @ track.P @ F.T + Q
        track.x, track.y, track.vx, track.vy = (float(v) for v in s)
        track.t = t

    def _innovation(self, track: Track, det: Detection) -> tuple[np.ndarray, np.ndarray]:
        """Innovation (2,) and its covariance (2, 2) of a detection for a predicted track."""
        R = np.eye(2) * self.config.position_sigma**2
        return np.array([det.x - track.x, det.y - track.y]), _H @ track.P @ _H.T + R

    def _correct(self, track: Track, det: Detection) -> None:
        nu, S = self._innovation(track, det)
        K = track.P @ _H.T @ np.linalg.inv(S)
        s = track.state + K @ nu
        track.P = (np.eye(4) - K @ _H) @ track.P
        track.x, track.y, track.vx, track.vy = (float(v) for v in s)
        track.n_obs += 1
        track.t_obs = det.t
        track.yaws.append(det.yaw)
        track.yaw = robust_yaw(
            np.array(track.yaws), track.yaw_period, math.radians(self.config.yaw_inlier_deg)
        )

    def _new_track(self, det: Detection, t: float) -> Track:
        cfg = self.config
        P = np.zeros((4, 4))
        P[:2, :2] = np.eye(2) * cfg.position_sigma**2
        P[2:, 2:] = self.velocity_cov_
        track = Track(
            id=self._next_id,
            object=det.object,
            x=det.x,
            y=det.y,
            yaw=0.0 if det.yaw_period == 0.0 else det.yaw,
            vx=float(self.velocity_[0]),
            vy=float(self.velocity_[1]),
            t=det.t,
            n_obs=1,
            t_obs=det.t,
            yaw_period=det.yaw_period,
            report_after=cfg.report_after,
            P=P,
            yaws=deque([det.yaw], maxlen=cfg.yaw_history),
        )
        self._next_id += 1
        if det.t < t:
            self._predict(track, t)
        return track

    def _update_velocity(self, observed: list[Track]) -> None:
        """The running velocity estimate from this frame's observed tracks: the
        precision-weighted mean of the reported ones' velocities (their errors are nearly
        independent), or the best-known track's until one is reported."""
        pool = [tr for tr in observed if tr.reported] or [tr for tr in observed if tr.n_obs >= 2]
        if not pool:
            if self._velocity_from is not None and all(
                tr.id != self._velocity_from for tr in observed
            ):
                # it came from a track of two observations that is lost now: one bad
                # detection (an object entering half seen) may have given it; new tracks
                # start from the prior again, or they would all inherit it and never match
                self.velocity_ = np.zeros(2)
                self.velocity_cov_ = np.eye(2) * self.config.initial_velocity_sigma**2
                self._velocity_from = None
            return
        if not any(tr.reported for tr in pool):
            best = min(pool, key=lambda tr: float(np.trace(tr.P[2:, 2:])))
            self.velocity_ = np.array([best.vx, best.vy])
            self.velocity_cov_ = best.P[2:, 2:].copy()
            self._velocity_from = best.id
            return
        self._velocity_from = None
        info = np.zeros((2, 2))
        weighted = np.zeros(2)
        for tr in pool:
            W = np.linalg.inv(tr.P[2:, 2:])
            info += W
            weighted += W @ np.array([tr.vx, tr.vy])
        cov = np.linalg.inv(info)
        self.velocity_ = cov @ weighted
        # a new track inherits the spread of one track, not the (too confident) fused one
        self.velocity_cov_ = min((tr.P[2:, 2:] for tr in pool), key=np.trace).copy()

    # ------------------------------------------------------------------ association

    def update(self, detections: list[Detection], t: float) -> list[Track]:
        """Integrate one frame's detections taken at time ``t``; returns the live tracks."""
        cfg = self.config
        for track in self.tracks_:
            self._predict(track, t)
        d = self.belt_direction
        tracks = sorted(self.tracks_, key=lambda tr: tr.x * d[0] + tr.y * d[1])
        dets = sorted(detections, key=lambda de: de.x * d[0] + de.y * d[1])
        score = np.full((len(tracks), len(dets)), -np.inf)
        for i, tr in enumerate(tracks):
            for j, de in enumerate(dets):
                if de.object != tr.object:
                    continue  # identity-aware: never pair different object types
                nu, S = self._innovation(tr, de)
                d2 = float(nu @ np.linalg.solve(S, nu))
                if d2 <= cfg.gate:
                    score[i, j] = -0.5 * d2
        pairs = align(score, cfg.gap_penalty)
        matched_tracks = set()
        matched_dets = set()
        for i, j in pairs:
            if np.isfinite(score[i, j]):
                self._correct(tracks[i], dets[j])
                matched_tracks.add(i)
                matched_dets.add(j)
        self._update_velocity([tracks[i] for i in matched_tracks])
        for j, de in enumerate(dets):
            if j not in matched_dets:
                self.tracks_.append(self._new_track(de, t))
        self.tracks_ = [tr for tr in self.tracks_ if t - tr.t_obs <= cfg.track_timeout]
        self.tracks_.sort(key=lambda tr: tr.id)
        return list(self.tracks_)
