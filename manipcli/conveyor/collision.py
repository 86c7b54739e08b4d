"""The planner's collision model of a Panda: spheres along the links against fixed boxes.

As in the paper (section IV-B), only the fixed geometry of the cell (belt, bins,
pedestals) is in the collision representation; the object being picked is not (the
pregrasps are chosen clear of it, and the open-loop grasp motion approaches it by
design). A grasped object is attached as one extra sphere below the hand.

Spheres: along the segments between consecutive joint origins (radius ``LINK_RADIUS``,
a conservative envelope of the Panda's link castings) and on the hand (palm and
fingers). A sphere collides with a box when its centre is closer than its radius plus
``margin`` to the box. Checking one configuration costs one forward kinematics and a
small vectorised distance computation (tens of microseconds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from manipcli.conveyor import panda
from manipcli.conveyor.layout import Box

LINK_RADIUS = 0.075
#: (segment from frame a to frame b of ``panda.link_frames``, spheres along it, radius)
_SEGMENTS = [(0, 2, 4, LINK_RADIUS), (2, 3, 2, LINK_RADIUS), (3, 4, 5, 0.07), (4, 6, 2, 0.065)]
#: hand spheres in the hand frame: (x, y, z, r) — palm across the fingers' travel, fingers
_HAND = np.array(
    [
        [0.0, 0.0, -0.10, 0.06],  # flange and wrist camera mount
        [0.0, -0.07, -0.03, 0.035],
        [0.0, 0.0, -0.03, 0.035],
        [0.0, 0.07, -0.03, 0.035],
        [0.0, 0.045, 0.035, 0.015],
        [0.0, -0.045, 0.035, 0.015],
    ]
)


class ArmCollision:
    """Validity of Panda configurations among fixed boxes, for one arm base.

    ``obstacles``: the boxes; ``margin``: clearance required (m); ``attached``: an
    optional (x, y, z, r) sphere in the hand frame (a grasped object).
    """

    def __init__(
        self,
        T_world_base: np.ndarray,
        obstacles: Sequence[Box],
        margin: float = 0.01,
        attached: np.ndarray | None = None,
    ) -> None:
        self.T_world_base = np.asarray(T_world_base, dtype=float)
        self.lower = np.array([b.lower for b in obstacles]).reshape(-1, 3)
        self.upper = np.array([b.upper for b in obstacles]).reshape(-1, 3)
        self.margin = float(margin)
        self.attached = None if attached is None else np.asarray(attached, dtype=float)
        self.checks = 0

    def spheres(self, q: np.ndarray) -> np.ndarray:
        """(n, 4) world sphere centres and radii of configuration ``q`` (7,)."""
        frames = panda.link_frames(q, self.T_world_base)
        out = []
        for a, b, n, r in _SEGMENTS:
            pa, pb = frames[a][:3, 3], frames[b][:3, 3]
            t = np.linspace(0.0, 1.0, n)[:, None]
            out.append(np.hstack([pa + t * (pb - pa), np.full((n, 1), r)]))
        hand = _HAND if self.attached is None else np.vstack([_HAND, self.attached])
        T = frames[7]
        out.append(np.hstack([hand[:, :3] @ T[:3, :3].T + T[:3, 3], hand[:, 3:]]))
        return np.vstack(out)

    def spheres_batch(self, Q: np.ndarray) -> np.ndarray:
        """(N, n, 4) sphere centres and radii of N configurations ``Q`` (N, 7)."""
        frames = panda.link_frames_batch(Q, self.T_world_base)
        out = []
        for a, b, n, r in _SEGMENTS:
            pa, pb = frames[:, a, :3, 3], frames[:, b, :3, 3]
            t = np.linspace(0.0, 1.0, n)[None, :, None]
            c = pa[:, None] + t * (pb - pa)[:, None]
            out.append(np.concatenate([c, np.full(c.shape[:2] + (1,), r)], axis=2))
        hand = _HAND if self.attached is None else np.vstack([_HAND, self.attached])
        R = frames[:, 7, :3, :3]
        p = frames[:, 7, :3, 3]
        c = np.einsum("nij,sj->nsi", R, hand[:, :3]) + p[:, None]
        r = np.broadcast_to(hand[None, :, 3:], c.shape[:2] + (1,))
        out.append(np.concatenate([c, r], axis=2))
        return np.concatenate(out, axis=1)

    def valid_batch(self, Q: np.ndarray) -> np.ndarray:
        """(N,) bool: ``is_valid`` of N configurations ``Q`` (N, 7) at once."""
        Q = np.asarray(Q, dtype=float).reshape(-1, panda.N_JOINTS)
        self.checks += len(Q)
        ok = np.all((Q >= panda.LOWER) & (Q <= panda.UPPER), axis=1)
        s = self.spheres_batch(Q)
        c = s[:, :, None, :3]
        d = np.maximum(np.maximum(self.lower - c, c - self.upper), 0.0)
        d2 = np.einsum("nsbk,nsbk->nsb", d, d)
        reach = s[:, :, 3:4] + self.margin  # (N, n, 1); reach <= 0 never collides
        hit = (d2 < reach * reach) & (reach > 0)
        return ok & ~hit.any(axis=(1, 2))

    def __call__(self, q: np.ndarray) -> bool:
        return self.is_valid(q)

    def batch(self, Q: np.ndarray) -> np.ndarray:
        return self.valid_batch(Q)

    def distance(self, q: np.ndarray) -> float:
        """Smallest clearance (m) between the arm's spheres and the boxes (negative: inside)."""
        s = self.spheres(q)
        c = s[:, None, :3]
        d = np.maximum(np.maximum(self.lower[None] - c, c - self.upper[None]), 0.0)
        return float(np.min(np.linalg.norm(d, axis=2) - s[:, 3:4]))

    def is_valid(self, q: np.ndarray) -> bool:
        """Within joint limits and at least ``margin`` from every box."""
        self.checks += 1
        q = np.asarray(q, dtype=float)
        if np.any(q < panda.LOWER) or np.any(q > panda.UPPER):
            return False
        return self.distance(q) >= self.margin
