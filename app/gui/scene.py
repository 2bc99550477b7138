"""Drawing a flight: one batched mesh for all drones, thin lines for tracks and paths.

Geometry is re-sent only when it changed (new flight); playback sends poses (and colours when
they change). A drone is red while it breaks a limit at the time shown (closer than the safety
distance to another, or inside its safety ellipsoid; tilted past the limit, a rotor saturated),
cyan while it flies in another's wake (downwash), magenta if it breaks a limit at some other
time of the flight; the leader gold, the others navy. With a safety ellipsoid, the ellipsoid is drawn around each drone in
trouble at the time shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcore import Flight
from quadcore.frames import euler_to_wxyz
from quadcore.metrics import Limits, within_safety
from quadcore.simulate import tilt_angles

from .geometry import quad_mesh

# one meaning per colour (the panel's legend says them): drones in strong colours, lines in light ones
LEADER = (212, 160, 23)  # gold
FOLLOWER = (25, 55, 150)  # navy: apart from the light blue of the flown paths
NOW = (200, 0, 0)  # breaks a limit at the shown time (a deep red: light makes it paler)
OTHER_TIME = (225, 60, 200)  # magenta: breaks a limit at some other time of the flight (not the leader's gold)
IN_WAKE = (0, 175, 215)  # cyan: in another drone's wake at the shown time
PATHS = (120, 160, 235)  # the flown paths: light blue
OTHER_MODEL = (60, 170, 80)  # the other model's paths: green
PINNED = (175, 175, 190)  # the pinned design's paths: light grey
WAKE_SHOWN = 0.2  # m/s: a wake that colours the drone in it
MAX_ELLIPSOIDS = 60  # drones in trouble that get their safety ellipsoid drawn
# lines drawn per flight: a software renderer (WebGL without a GPU) spends ~17 µs a frame on each
# (2-core machine: 24,000 gave 2.3 frames/s at 21 drones, 8,000 gives 8-11); ~190 segments per
# drone path and kind at 21 drones over 52 s, smooth; the Results tab's "path detail" thins further
MAX_SEGMENTS = 8_000
MAX_DROP_LINES = 200  # drones that get a line down to the ground (depth cue)
MAX_LABELS = 12  # drones whose number is shown at once
LABEL_ANCHORS = ("bottom-left", "bottom-right")  # a number to the right of its drone, the next one's to the left
SIMPLE_ABOVE = 500  # drones: bigger formations are drawn with the simple mesh (quad_mesh(simple=True))
FRAME_MARGIN = 3.0  # m added to what the camera frames (two drones close together: a few metres of context)
MIN_SCREEN_SHARE = 0.015  # of the view's height: the least a drone is drawn wide at the formation's distance
DRONE_SPAN = 0.45  # m: a drone's width at scale 1 (two arms of 0.225 m)
PANEL_SHIFT = 0.22  # of the framed span: the look-at point moves right so the scene clears the panel
# no image-based light: viser's at its default intensity (1) washed every colour out (a navy drone
# drawn (137, 170, 225), the light blue of the paths (120, 160, 235)). At 0.2 the browser test's
# first screenshot had 272 navy pixels (median (72, 107, 180)); without it 1,125 (53, 92, 157): the
# ambient and directional lights below light the drones. It also cost the first start: the page
# prepares the environment map (three.js's PMREM) at the first frame that draws a drone, and in
# software WebGL that frame took 4-5 s once the page had waited for a compiling flight (the
# designer's first nonlinear picture on an empty cache 16.4 → 12.8 s, medians of 4 interleaved rounds)
# viser's default lights (a directional light of intensity 3 from above, casting shadows, and a
# weak one from below) lit the tops of the drones seen from above so strongly that at t = 35 s of
# the first design a navy drone was drawn (95, 132, 190), next to the paths' (120, 160, 235): 2 of
# 20 followers showed a navy pixel; an ambient light and a gentle one from above draw them navy at
# every time looked at (3, 20, 25, 35, 45 s), and no shadows to render
AMBIENT_LIGHT, SUN_LIGHT = 0.6, 1.0
SUN_AT = (-2.0, -3.0, 10.0)  # m: where the directional light shines from (towards the origin), above the scene


def _segments(paths: np.ndarray, budget: int) -> np.ndarray:
    """(n_t, n, 3) paths → (S, 2, 3) segments, thinned in time to at most ``budget``."""
    n_t, n, _ = paths.shape
    stride = max(1, int(np.ceil(n * (n_t - 1) / budget)))
    p = paths[::stride]
    if len(p) < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    seg = np.stack([p[:-1], p[1:]], axis=2)  # (n_t', n, 2, 3)
    return seg.reshape(-1, 2, 3).astype(np.float32)


@dataclass(frozen=True)
class Violations:
    """Which drone breaks which limit when: tilt and saturation per sample (n_t, n), the
    drones that ever do (n,), and the limits for the per-time separation check."""

    tilt: np.ndarray
    saturated: np.ndarray
    ever: np.ndarray
    limits: Limits
    wake: np.ndarray | None = None  # (n_t, n): in a wake of more than WAKE_SHOWN m/s

    @classmethod
    def of(cls, flight: Flight) -> Violations:
        r, lim = flight.result, flight.scenario.limits
        # only the drones whose own figures show a breach are looked at sample by sample (a big
        # formation that keeps its limits costs nothing here)
        tilt = np.zeros(r.positions.shape[:2], dtype=bool)
        tilted = np.flatnonzero(np.degrees(r.max_tilt) > lim.tilt_limit)  # (the largest tilt over the samples kept)
        if tilted.size:
            tilt[:, tilted] = np.degrees(tilt_angles(r.attitudes[:, tilted])) > lim.tilt_limit
        saturated = np.zeros_like(tilt)
        clipped = np.flatnonzero((r.saturated_fraction > 0) | (r.max_rotor_speed >= r.rotor_ceiling))
        at_limit = r.saturated(clipped) if clipped.size else None
        if at_limit is not None:
            saturated[:, clipped] = at_limit
        ever: np.ndarray = np.asarray(tilt.any(axis=0) | saturated.any(axis=0))
        ever[list(flight.metrics.too_close)] = True
        wake = None if r.wake_speeds is None else r.wake_speeds > WAKE_SHOWN
        return cls(tilt=tilt, saturated=saturated, ever=ever, limits=lim, wake=wake)

    def at(self, positions: np.ndarray, k: int) -> np.ndarray:
        """(n,) drones breaking a limit at sample k, whose positions are ``positions`` (n, 3)."""
        return self.tilt[k] | self.saturated[k] | within_safety(positions, self.limits)


    def in_wake(self, k: int) -> np.ndarray | None:
        """(n,) the drones in a wake at sample k (None: no downwash)."""
        return None if self.wake is None else self.wake[min(k, self.wake.shape[0] - 1)]


def colors(n: int, now: np.ndarray, ever: np.ndarray, wake: np.ndarray | None = None) -> np.ndarray:
    c = np.tile(np.array(FOLLOWER, dtype=np.uint8), (n, 1))
    c[0] = LEADER
    c[ever & ~now] = OTHER_TIME
    if wake is not None:
        c[wake & ~now] = IN_WAKE
    c[now] = NOW
    return c


def ellipsoid_mesh(radii: tuple[float, float, float], rings: int = 8, segments: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A UV ellipsoid of semi-axes ``radii`` (m) centred on the origin: vertices (V, 3), faces (F, 3)."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1).reshape(-1, 3)
    faces = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, c, b), (b, c, d)]
    return (unit * np.asarray(radii)).astype(np.float32), np.array(faces, dtype=np.uint32)


class SceneDrawer:
    def __init__(self, target: Any) -> None:
        self.scene = target.scene
        self.target = target
        self.scene.set_up_direction("+z")
        self.scene.configure_environment_map(None)  # (no image-based light: above)
        self.scene.configure_default_lights(enabled=False)
        self.scene.add_light_ambient("/lights/ambient", intensity=AMBIENT_LIGHT)
        self.scene.add_light_directional("/lights/sun", intensity=SUN_LIGHT, position=SUN_AT)
        self.scene.add_grid("/ground", width=60, height=60, cell_size=1.0, position=(0, 0, 0))
        self.drones = None
        self.n = -1
        self.size = 1.0  # visual scale of the drone models (1 = true size, arm 0.225 m)
        self.reference_key: object = None  # what the drawn reference lines were made from
        self.frame_key: object = None  # what the camera was last framed for (N, shape, track)
        self.other_paths = None  # the other model's paths, when shown
        self.follow = False  # the camera follows the formation during playback
        self.violations: Violations | None = None
        self.now: np.ndarray | None = None  # drones shown red now
        self._wake_now: np.ndarray | None = None  # drones shown in a wake now
        self.wind_shown = False  # the mean wind's arrow is in the scene
        self.ellipsoids_at: tuple[int, ...] = ()  # the drones whose safety ellipsoid is drawn
        self._offset = np.array([1.2, -1.2, 0.9])  # camera position − look-at, set by framing
        self.labelled: tuple[int, ...] = ()  # drones whose number is shown (a problem's, the selected one)
        self._labels: dict[int, Any] = {}
        self.shown = {"references": True, "paths": True, "pinned": True}  # which kinds of lines are drawn
        self._lines: dict[str, Any] = {}  # kind → its line segments' handle
        self.pinned_key: object = None  # the pinned flight whose ghost paths are drawn
        self.centre: np.ndarray | None = None  # the formation's centre at the time shown (m)
        self.detail = 1.0  # the share of MAX_SEGMENTS the paths are drawn with (thinner: fewer, coarser lines)
        self.min_scale = 0.0  # the screen-space minimum of the drones' scale (camera_moved)
        self._scale: float | None = None  # the scale drawn
        self.drones_n = -1

    def draw_flight(self, flight: Flight, other: Flight | None = None) -> None:
        """Send a new flight: the batch (rebuilt only if N changed), paths, and the reference
        lines only when the references changed (track, formation, N, timing)."""
        r = flight.result
        n = r.n_drones
        self.violations = Violations.of(flight)
        self.now = self.violations.at(r.positions[0], 0)
        pos0 = r.positions[0].astype(np.float32)
        wxyz0 = euler_to_wxyz(r.attitudes[0]).astype(np.float32)
        col = colors(n, self.now, self.violations.ever, self.violations.in_wake(0))
        if self.drones is None or n != self.n:
            verts, faces = quad_mesh(simple=n > SIMPLE_ABOVE)
            self.drones = self.scene.add_batched_meshes_simple(
                "/drones", verts, faces, batched_wxyzs=wxyz0, batched_positions=pos0,
                batched_colors=col, batched_scales=np.full(n, max(self.size, self.min_scale), dtype=np.float32), lod="off",
            )  # fmt: skip
            self.n = n
            self._scale, self.drones_n = max(self.size, self.min_scale), n
        else:
            self.drones.batched_colors = col
        budget = max(200, int(self.detail * MAX_SEGMENTS) // (3 if other is not None else 2))
        sc = flight.scenario
        key = (sc.n_drones, sc.formation, sc.track, sc.duration, sc.sample_rate, len(r.t), other is not None)
        if key != self.reference_key:
            self._lines["references"] = self.scene.add_line_segments(
                "/references", _segments(r.references, budget), colors=(150, 150, 150), thickness=0.02, visible=self.shown["references"])
            self.reference_key = key
        self._lines["paths"] = self.scene.add_line_segments("/paths", _segments(r.positions, budget), colors=PATHS,
                                                            thickness=0.02, visible=self.shown["paths"])  # fmt: skip
        if other is not None:
            self.other_paths = self.scene.add_line_segments(
                "/paths_other", _segments(other.result.positions, budget), colors=OTHER_MODEL, thickness=0.02
            )
        elif self.other_paths is not None:
            self.other_paths.remove()
            self.other_paths = None
        self._drop_lines(r.positions[0])
        self._ellipsoids(r.positions[0], redraw=True)
        self._wind(flight)
        # frame the whole flight on a new kind of design (N, shape, track kind), not on every nudge
        frame_key = (sc.n_drones, sc.formation.shape, sc.formation.offset_mode, sc.track.kind)
        if frame_key != self.frame_key:
            self.frame(np.concatenate([r.references.reshape(-1, 3), r.positions.reshape(-1, 3)]))
            self.frame_key = frame_key

    def show_kind(self, kind: str, shown: bool) -> None:
        """Draw or hide one kind of lines: "references" (planned), "paths" (flown), "pinned" (ghosts)."""
        self.shown[kind] = bool(shown)
        handle = self._lines.get(kind)
        if handle is not None:
            handle.visible = bool(shown)

    def draw_pinned(self, pinned: Flight | None) -> None:
        """The pinned design's flown paths as ghosts (light, thin); none when nothing is pinned."""
        key = None if pinned is None else id(pinned)
        if key == self.pinned_key:
            return
        self.pinned_key = key
        if pinned is None:
            if self._lines.pop("pinned", None) is not None:
                self.scene.remove_by_name("/pinned_paths")
            return
        self._lines["pinned"] = self.scene.add_line_segments(
            "/pinned_paths", _segments(pinned.result.positions, MAX_SEGMENTS // 3), colors=PINNED, thickness=0.015,
            visible=self.shown["pinned"])  # fmt: skip

    def set_labels(self, drones: tuple[int, ...], positions: np.ndarray) -> None:
        """Show the numbers of ``drones`` (at most MAX_LABELS) beside them at ``positions`` (n, 3)."""
        keep = tuple(sorted({int(d) for d in drones if 0 <= d < positions.shape[0]}))[:MAX_LABELS]
        # every other number to the left of its drone: a pair closer than a number is wide (a
        # separation problem's) shows both numbers side by side, not one over the other
        anchors = {j: LABEL_ANCHORS[i % 2] for i, j in enumerate(keep)}
        for j in [j for j, h in self._labels.items() if anchors.get(j) != h.anchor]:
            self._labels.pop(j).remove()
        for j in keep:
            if j not in self._labels:
                self._labels[j] = self.scene.add_label(f"/labels/drone_{j}", f"#{j}", position=tuple(positions[j].astype(float)),
                                                       anchor=anchors[j], font_screen_scale=1.3)  # fmt: skip
        self.labelled = keep
        self._move_labels(positions)

    def _move_labels(self, positions: np.ndarray) -> None:
        for j, h in self._labels.items():
            if j < positions.shape[0]:
                h.position = tuple(positions[j].astype(float) + np.array([0.0, 0.0, 0.15]))

    def _wind(self, flight: Flight) -> None:
        """The mean wind as an arrow above the formation's start (1 m per m/s, 2 to 8 m), with its speed."""
        env = flight.scenario.environment
        w = np.asarray(env.wind, dtype=float)
        speed = float(np.linalg.norm(w))
        if speed == 0.0:
            if self.wind_shown:
                for name in ("/wind", "/wind_label"):
                    self.scene.remove_by_name(name)
            self.wind_shown = False
            return
        p0 = flight.result.references[0]
        centre = p0.mean(axis=0) + np.array([0.0, 0.0, 2.0])
        length = min(8.0, max(2.0, speed))
        tail = centre - 0.5 * length * w / speed
        head = centre + 0.5 * length * w / speed
        self.scene.add_arrows("/wind", np.array([[tail, head]], dtype=np.float32), colors=(0, 150, 136),
                              shaft_radius=0.08, head_radius=0.25, head_length=0.6)  # fmt: skip
        turb = "" if env.turbulence is None else " + gusts"
        self.scene.add_label("/wind_label", f"wind {speed:.1f} m/s{turb}", position=tuple(head.astype(float)))
        self.wind_shown = True

    def set_size(self, size: float) -> None:
        """Draw every drone ``size`` times its true size (instance scales, not node scale), and at
        least at its screen-space minimum (:meth:`camera_moved`)."""
        self.size = float(size)
        self._apply_scale()

    def camera_moved(self, position: np.ndarray, fov: float) -> None:
        """The view moved (``position`` m, vertical ``fov`` rad): a drone is drawn at least
        MIN_SCREEN_SHARE of the view's height wide at the formation's distance, whatever the zoom."""
        if self.drones is None or self.centre is None:
            return
        distance = float(np.linalg.norm(np.asarray(position, dtype=float) - self.centre))
        view_height = 2.0 * distance * math.tan(0.5 * fov)  # m, at that distance
        self.min_scale = MIN_SCREEN_SHARE * view_height / DRONE_SPAN
        self._apply_scale()

    def _apply_scale(self) -> None:
        scale = max(self.size, self.min_scale)
        if self.drones is not None and (self._scale is None or abs(scale - self._scale) > 0.1 * self._scale or self.drones_n != self.n):
            self.drones.batched_scales = np.full(self.n, scale, dtype=np.float32)
            self._scale, self.drones_n = scale, self.n

    def _cameras(self) -> list[Any]:
        clients = self.target.get_clients().values() if hasattr(self.target, "get_clients") else [self.target]
        return [c for c in clients if hasattr(c, "camera")]

    def frame(self, points: np.ndarray) -> None:
        """Point every camera at ``points`` (m, (P, 3)), the scene shifted left of the panel."""
        lo, hi = points.min(axis=0), points.max(axis=0)
        centre = (lo + hi) / 2
        span = float((hi - lo).max()) + FRAME_MARGIN
        self._offset = np.array([1.2, -1.2, 0.9]) * span
        right = np.cross(-self._offset, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        look = centre + PANEL_SHIFT * span * right  # the panel covers the right of the view
        for c in self._cameras():
            # position first: viser's position setter drags look_at along with it
            c.camera.position = tuple(look + self._offset)
            c.camera.look_at = tuple(look)

    def _ellipsoids(self, positions: np.ndarray, redraw: bool = False) -> None:
        """The safety ellipsoid around each drone too close to another at ``positions`` (n, 3) (the
        first MAX_ELLIPSOIDS); none without an ellipsoid or when all keep clear."""
        v = self.violations
        radii = None if v is None else v.limits.safety_ellipsoid
        at: tuple[int, ...] = ()
        if v is not None and radii is not None and positions.shape[0] > 1:
            at = tuple(int(j) for j in np.flatnonzero(within_safety(positions, v.limits))[:MAX_ELLIPSOIDS])
        if at == self.ellipsoids_at and not redraw:
            return
        if at and radii is not None:
            verts, faces = ellipsoid_mesh(radii)
            self.scene.add_batched_meshes_simple(
                "/ellipsoids", verts, faces, batched_wxyzs=np.tile(np.array([1.0, 0, 0, 0], dtype=np.float32), (len(at), 1)),
                batched_positions=positions[list(at)].astype(np.float32), batched_colors=NOW, wireframe=True, opacity=0.5,
                lod="off", cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
        elif self.ellipsoids_at:
            self.scene.remove_by_name("/ellipsoids")
        self.ellipsoids_at = at

    def _drop_lines(self, positions: np.ndarray) -> None:
        if positions.shape[0] > MAX_DROP_LINES:
            return
        top = positions.astype(np.float32)
        ground = top.copy()
        ground[:, 2] = 0.0
        self.scene.add_line_segments("/drop_lines", np.stack([top, ground], axis=1), colors=(120, 120, 120), thickness=0.01)

    def show_time(self, flight: Flight, t: float) -> None:
        """Poses at time t (s): positions, attitudes, colours when they change, the camera if following."""
        if self.drones is None:
            return
        r = flight.result
        k = int(np.clip(round(t * r.sample_rate), 0, len(r.t) - 1))
        pos = r.positions[k]
        self.centre = pos.mean(axis=0)
        with self.target.atomic():
            self.drones.batched_positions = pos.astype(np.float32)
            self.drones.batched_wxyzs = euler_to_wxyz(r.attitudes[k]).astype(np.float32)
            if self.violations is not None and self.violations.tilt.shape[1] == r.n_drones:
                now = self.violations.at(pos, k)
                wake = self.violations.in_wake(k)
                key = (now, wake)
                if self.now is None or not np.array_equal(now, self.now) or not np.array_equal(wake, self._wake_now):
                    self.now, self._wake_now = key
                    self.drones.batched_colors = colors(r.n_drones, now, self.violations.ever, wake)
                self._ellipsoids(pos)
            self._drop_lines(pos)
            self._move_labels(pos)
            if self.follow:
                look = pos.mean(axis=0)
                for c in self._cameras():
                    c.camera.position = tuple(look + self._offset)
                    c.camera.look_at = tuple(look)
