"""Drawing a flight: one batched mesh for all drones, thin lines for tracks and paths.

Geometry is re-sent only when it changed (new flight); playback sends poses only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadcore import Flight
from quadcore.frames import euler_to_wxyz

from .geometry import quad_mesh

LEADER = (212, 160, 23)
FOLLOWER = (60, 130, 220)
WARNED = (220, 50, 47)
MAX_SEGMENTS = 24_000  # lines drawn per flight: enough for smooth paths, light for software WebGL


def _segments(paths: np.ndarray, budget: int) -> np.ndarray:
    """(n_t, n, 3) paths → (S, 2, 3) segments, thinned in time to at most ``budget``."""
    n_t, n, _ = paths.shape
    stride = max(1, int(np.ceil(n * (n_t - 1) / budget)))
    p = paths[::stride]
    if len(p) < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    seg = np.stack([p[:-1], p[1:]], axis=2)  # (n_t', n, 2, 3)
    return seg.reshape(-1, 2, 3).astype(np.float32)


class SceneDrawer:
    def __init__(self, target: Any) -> None:
        self.scene = target.scene
        self.target = target
        self.scene.set_up_direction("+z")
        self.scene.add_grid("/ground", width=60, height=60, cell_size=1.0, position=(0, 0, 0))
        self.verts, self.faces = quad_mesh()
        self.drones = None
        self.n = -1
        self.size = 1.0  # visual scale of the drone models (1 = true size, arm 0.225 m)
        self.reference_key: object = None  # what the drawn reference lines were made from
        self.other_paths = None  # the other model's paths, when shown
        self.framed = False

    def colors(self, flight: Flight) -> np.ndarray:
        n = flight.result.n_drones
        c = np.tile(np.array(FOLLOWER, dtype=np.uint8), (n, 1))
        c[0] = LEADER
        for w in flight.metrics.warnings:
            if w.code in ("separation", "tilt", "saturation", "diverged", "ground"):
                idx = np.array(w.drones, dtype=int)
                c[idx[idx < n]] = WARNED
        return c

    def draw_flight(self, flight: Flight, other: Flight | None = None) -> None:
        """Send a new flight: the batch (rebuilt only if N changed), paths, and the reference
        lines only when the references changed (track, formation, N, timing)."""
        r = flight.result
        n = r.n_drones
        pos0 = r.positions[0].astype(np.float32)
        wxyz0 = euler_to_wxyz(r.attitudes[0]).astype(np.float32)
        if self.drones is None or n != self.n:
            self.drones = self.scene.add_batched_meshes_simple(
                "/drones", self.verts, self.faces, batched_wxyzs=wxyz0, batched_positions=pos0,
                batched_colors=self.colors(flight), batched_scales=np.full(n, self.size, dtype=np.float32), lod="off",
            )  # fmt: skip
            self.n = n
        else:
            self.drones.batched_colors = self.colors(flight)
        budget = MAX_SEGMENTS // (3 if other is not None else 2)
        sc = flight.scenario
        key = (sc.n_drones, sc.formation, sc.track, sc.duration, sc.sample_rate, len(r.t), other is not None)
        if key != self.reference_key:
            self.scene.add_line_segments("/references", _segments(r.references, budget), colors=(150, 150, 150), thickness=0.02)
            self.reference_key = key
        self.scene.add_line_segments("/paths", _segments(r.positions, budget), colors=(40, 110, 230), thickness=0.03)
        if other is not None:
            self.other_paths = self.scene.add_line_segments(
                "/paths_other", _segments(other.result.positions, budget), colors=(240, 140, 20), thickness=0.03
            )
        elif self.other_paths is not None:
            self.other_paths.remove()
            self.other_paths = None
        if not self.framed:
            self.frame(r.references)

    def set_size(self, size: float) -> None:
        """Draw every drone ``size`` times its true size (instance scales, not node scale)."""
        self.size = float(size)
        if self.drones is not None:
            self.drones.batched_scales = np.full(self.n, self.size, dtype=np.float32)

    def frame(self, refs: np.ndarray) -> None:
        """Point every camera at the formation's tracks."""
        centre = refs.reshape(-1, 3).mean(axis=0)
        span = float(np.ptp(refs.reshape(-1, 3), axis=0).max()) + 2.0
        clients = self.target.get_clients().values() if hasattr(self.target, "get_clients") else [self.target]
        for c in clients:
            if hasattr(c, "camera"):
                # position first: viser's position setter drags look_at along with it
                c.camera.position = tuple(centre + np.array([1.2, -1.2, 0.9]) * span)
                c.camera.look_at = tuple(centre)
                self.framed = True

    def show_time(self, flight: Flight, t: float) -> None:
        """Poses at time t (s): positions and attitude quaternions only."""
        if self.drones is None:
            return
        r = flight.result
        k = int(np.clip(round(t / max(r.t[1] - r.t[0], 1e-9)) if len(r.t) > 1 else 0, 0, len(r.t) - 1))
        with self.target.atomic():
            self.drones.batched_positions = r.positions[k].astype(np.float32)
            self.drones.batched_wxyzs = euler_to_wxyz(r.attitudes[k]).astype(np.float32)
