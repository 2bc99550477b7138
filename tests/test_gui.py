"""The designer session on a real ViserServer (port 0): controls → re-simulation → scene."""

import io
import json
import zipfile

import numpy as np
import pytest
import viser

from app.gui import poles as pole_patterns
from app.gui.files import presets as files_presets
from app.gui.session import Session
from app.resources import default_example
from conftest import SCENARIOS, wait_until
from quadcore import Scenario, design


@pytest.fixture()
def session():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, default_example())
    assert wait_until(lambda: s.runs >= 1, 90), s.error
    yield s
    s.close()
    srv.stop()


# the designer's first design until December 2026 (a 21-drone V starting below its places, no take-off):
# it tilts past its limit and saturates its rotors, which the tests of red drones, tuning and refusals need
BELOW = SCENARIOS.parent / "tests" / "data" / "v21_below_no_takeoff.json"


@pytest.fixture()
def below():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, json.loads(BELOW.read_text()))
    assert wait_until(lambda: s.runs >= 1, 90), s.error
    yield s
    s.close()
    srv.stop()


def test_default_design_is_the_thesis_21_drone_3d_v_and_flies_clean(session):
    f = session.flight
    assert f.result.n_drones == 21 and f.scenario.track.kind == "viviani" and f.scenario.formation.shape == "heights"
    assert f.metrics.warnings == () and f.scenario.takeoff is not None and f.scenario.landing is not None
    assert session.drawer.drones is not None
    assert len(session.drawer.drones.batched_positions) == 21
    assert "Ranks**: controllability 12, observability 12" in session.analysis.content
    assert not session.control("track.speed").visible and session.control("track.radius").visible


def test_a_big_formation_is_drawn_with_the_simple_mesh(session):
    """Above SIMPLE_ABOVE drones each is the two arms only (24 triangles instead of 84, the same
    span): a software renderer's time per frame goes with the triangles (3x the frames at 5,000)."""
    from app.gui.scene import SIMPLE_ABOVE
    from quadcore import QuadParams

    assert np.asarray(session.drawer.drones.faces).shape == (84, 3)
    n, cols = SIMPLE_ABOVE + 1, 25
    offsets = [[(j % cols) * 1.5, 0.0, (j // cols) * 1.5] for j in range(n)]
    runs = session.runs
    session.set_design({"n_drones": n, "model": "linear", "formation": {"shape": "custom", "offsets": offsets},
                        "track": {"kind": "line", "speed": 1.0, "height": 3}, "start": {"kind": "reference"},
                        "duration": 2, "sample_rate": 20})  # fmt: skip
    assert wait_until(lambda: session.runs > runs and session.flight.result.n_drones == n, 60), session.error
    drones = session.drawer.drones
    assert np.asarray(drones.faces).shape == (24, 3) and len(drones.batched_positions) == n
    v = np.asarray(drones.vertices)
    arm = QuadParams().l
    assert np.allclose(v[:, :2].min(axis=0), -arm) and np.allclose(v[:, :2].max(axis=0), arm)
    runs = session.runs
    session.set_design(default_example())  # back to 21 drones: the full mesh again
    assert wait_until(lambda: session.runs > runs and session.flight.result.n_drones == 21, 60), session.error
    assert np.asarray(session.drawer.drones.faces).shape == (84, 3)


def test_changing_n_resimulates_and_rebuilds_the_batch(below):
    runs = below.runs
    below.n.value = 9
    assert wait_until(lambda: below.flight.result.n_drones == 9 and below.runs > runs, 30)
    assert len(below.drawer.drones.batched_positions) == 9
    # a drone is red exactly while it breaks a limit at the shown time, orange if only at another time
    below.playing.value = False
    f = below.flight
    seen = set()
    for t in (0.0, 1.0, 15.0):
        below.time.value = t
        k = int(round(t * f.result.sample_rate))
        pos = f.result.positions[k]
        att = f.result.attitudes[k]
        tilt = np.degrees(np.arccos(np.cos(att[:, 0]) * np.cos(att[:, 1]))) > f.scenario.limits.tilt_limit
        w = f.result.rotor_speeds[k]
        sat = ((w >= f.result.rotor_limit) | (w <= 0)).any(axis=1)
        d = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(9) * 1e9
        close = d.min(axis=1) < f.scenario.limits.safety_distance
        now = tilt | sat | close
        ever = set(f.metrics.too_close) | set(f.metrics.saturated_drones) | {
            j for w_ in f.metrics.warnings if w_.code == "tilt" for j in w_.drones}
        colors = np.asarray(below.drawer.drones.batched_colors)
        for j in range(9):
            want = (200, 0, 0) if now[j] else ((225, 60, 200) if j in ever else ((212, 160, 23) if j == 0 else (25, 55, 150)))
            assert tuple(colors[j]) == want, (t, j, tuple(colors[j]), want)
            seen.add(want)
    assert (200, 0, 0) in seen and len(seen) >= 2  # the test saw drones breaking a limit now and drones that did not


def test_pole_pattern_and_text(session):
    session.pole_speed.value = 3.0
    session.pole_angle.value = 30.0
    assert wait_until(lambda: abs(abs(session.flight.scenario.poles.x[0]) - 3.0) < 1e-4, 30)
    p = session.flight.scenario.poles.x
    assert any(abs(z.imag) > 0 for z in p)  # a fan of complex pairs
    d = design(session.flight.scenario.poles)
    np.testing.assert_allclose(np.poly(d.A_cl[:4, :4]), np.real(np.poly(np.array(p))), atol=1e-9)
    assert pole_patterns.parse_poles("-1, -2+1j, -2-1j", "f") == [-1.0, [-2.0, 1.0], [-2.0, -1.0]]


def test_bad_poles_warn_and_keep_the_last_picture(session):
    before = session.flight
    session.pole_text["x"].value = "-1, -2, 3, -4"
    assert wait_until(lambda: session.error is not None, 10)
    assert "controller.poles.x[2]" in session.status.content and "last good flight" in session.status.content
    assert session.flight is before


def test_fast_poles_warn_of_saturation_in_the_nonlinear_model(below):
    below.pole_speed.value = 8.0
    assert wait_until(lambda: abs(abs(below.flight.scenario.poles.x[0]) - 8.0) < 1e-4, 60)
    codes = {w.code for w in below.flight.metrics.warnings}
    assert "saturation" in codes or below.flight.result.status == "diverged"
    assert "saturat" in below.warnings.content or "diverged" in below.warnings.content


def test_json_load_round_trip_and_bad_upload(session):
    data = json.loads((__import__("conftest").SCENARIOS / "fig09_circle_v3.json").read_text())
    session.load_json(json.dumps(data))
    assert wait_until(lambda: session.flight.result.n_drones == 3 and session.flight.scenario.track.kind == "circle", 30)
    assert Scenario.from_json(session._scenario_bytes().decode()) == session.flight.scenario
    session.load_json('{"n_drones": -5}')
    assert "not loaded" in session.status.content and session.flight.result.n_drones == 3
    assert session._csv_bytes().decode().splitlines()[1].startswith("t,drone,x")


def test_playback_moves_the_drones(session):
    session.playing.value = False
    session.time.value = 0.0
    p0 = np.array(session.drawer.drones.batched_positions)
    session.time.value = 10.0
    p1 = np.array(session.drawer.drones.batched_positions)
    k = int(round(10.0 / (session.flight.result.t[1])))
    np.testing.assert_allclose(p1, session.flight.result.positions[k], atol=1e-5)
    assert np.abs(p1 - p0).max() > 1.0


def test_only_changed_geometry_is_resent(session):
    key = session.drawer.reference_key
    runs = session.runs
    session.pole_text["z"].value = "-2.5, -3"  # poles change the paths, not the references
    assert wait_until(lambda: session.runs > runs, 30)
    assert session.drawer.reference_key == key
    runs = session.runs
    session.control("track.radius").value = 5.0  # the track changes the references
    assert wait_until(lambda: session.runs > runs, 30)
    assert session.drawer.reference_key != key


def test_both_models_and_drone_size(session):
    runs = session.runs
    session.both.value = True
    assert wait_until(lambda: session.runs > runs and session.other_flight is not None, 60)
    assert session.other_flight.result.model.value == "linear"
    assert session.drawer.other_paths is not None
    session.drone_size.value = 5.0
    np.testing.assert_allclose(session.drawer.drones.batched_scales, 5.0)


def test_error_plot_summarises_large_formations(session):
    runs = session.runs
    session.n.value = 40
    assert wait_until(lambda: session.runs > runs and session.flight.result.n_drones == 40, 60)
    with session.lock:  # the flight and its panels together
        f, series, data = session.flight, session.plot.series, session.plot.data
    labels = [s["label"] for s in series]
    assert labels == ["t (s)", "leader", "mean of all", "worst drone"]
    err = f.result.tracking_error()
    worst = np.asarray(data[3])
    stride = max(1, len(f.result.t) // 600)
    np.testing.assert_allclose(worst, err[::stride].max(axis=1) * session.error_unit[1])


def test_the_error_plot_is_in_a_unit_its_ticks_can_show(session):
    """uPlot writes an axis's numbers with at most three decimals: the first design's errors (all
    below 0.05 mm) read "0" at every tick in metres. The plot takes the largest unit in which the
    errors' span is at least 0.01 (so a fifth of it, about a tick's step, keeps a digit within
    three decimals), says it in its title, and holds the errors in it."""
    from app.gui.panels import LENGTH_UNITS, length_unit

    for span in np.logspace(-8, 2, 41):
        for lo in (0.0, 0.009, 1.0):
            unit = length_unit(lo, lo + float(span))
            step = span * unit[1] / 5  # about uPlot's step between ticks
            assert round(step, 3) > 0 or unit == LENGTH_UNITS[-1], (lo, span, unit)
            larger = LENGTH_UNITS[: LENGTH_UNITS.index(unit)]
            assert all(span * factor < 0.01 for _name, factor in larger), (lo, span, unit)  # (no larger unit would do)
    assert length_unit(0.5, 0.5) == ("m", 1.0)  # (no span: by the value)
    assert length_unit(0.0, 2.0, log=True) == ("mm", 1e3)  # a log scale's floor (1e-5 m) reads 0.01 there
    with session.lock:
        f, data, title, unit = session.flight, session.plot.data, session.plot.title, session.error_unit
    err = f.result.tracking_error()
    assert err.max() < 5e-5 and unit == ("mm", 1e3) and title == "Tracking error ‖r − p‖ (mm)"
    stride = max(1, len(f.result.t) // 600)
    np.testing.assert_allclose(np.asarray(data[1]), err[::stride, 0] * 1e3)


def test_controls_come_from_the_declarations(session):
    """Every slider bound to a scenario field uses the field's label and lies inside its range."""
    from quadcore.fields import INTEGER, NUMBER

    assert len(session.controls.handles) >= 15
    for path, h in session.controls.handles.items():
        spec = session.controls.specs[path]
        if spec.kind in (NUMBER, INTEGER):
            assert spec.in_range(h.min) and spec.in_range(h.max), path
            assert spec.unit in h.label or spec.unit in ("", "1"), (path, h.label)
            assert h.hint and spec.doc in h.hint


def test_switching_track_shows_only_its_parameters_and_flies(session):
    runs = session.runs
    session.control("track.kind").value = "line"
    assert wait_until(lambda: session.runs > runs and session.flight.scenario.track.kind == "line", 30), session.error
    assert session.control("track.speed").visible and session.control("track.height").visible
    assert not session.control("track.radius").visible and not session.control("track.climb_rate").visible
    assert set(session.flight.scenario.track.to_dict()) == {"kind", "height", "speed"}
    session.control("track.kind").value = "helix"
    assert wait_until(lambda: session.flight.scenario.track.kind == "helix", 30), session.error
    assert session.control("track.climb_rate").visible and not session.control("track.speed").visible


def test_fields_without_a_control_survive_a_change(session):
    """Parameters and limits loaded from a file are kept (no hidden state to forget)."""
    data = default_example()
    data["params"] = {"m": 0.5}
    data["description"] = "heavier"
    session.set_design(data)
    assert wait_until(lambda: session.flight.scenario.params.m == 0.5, 30)
    runs = session.runs
    session.n.value = 5
    assert wait_until(lambda: session.runs > runs and session.flight.result.n_drones == 5, 30)
    assert session.flight.scenario.params.m == 0.5
    assert session.flight.scenario.description == "heavier (changed in the designer)"  # a changed design says so


def test_first_start_says_what_it_waits_for_then_shows_the_flight(monkeypatch):
    """While serve's warm-up still compiles every loop, a new tab says so (the loop, about how long,
    and that the design's options are switches inside it); once the linear loop and the measures are
    ready it shows the linear flight, saying so, and the nonlinear flight when its loop is ready."""
    import threading as th

    from app import warmup
    from quadcore import Model

    monkeypatch.setattr(warmup, "_thread", th.current_thread())
    monkeypatch.setattr(warmup, "_state", {"nonlinear loop": "preparing", "linear loop": "preparing", "flight measures": "preparing"})
    monkeypatch.setattr(warmup, "_since", {"nonlinear loop": 0.0, "linear loop": 0.0, "flight measures": 0.0})
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, default_example())
    try:
        assert wait_until(lambda: "Preparing the nonlinear simulator" in s.status.content, 30), s.status.content
        assert "switched inside that one loop" in s.status.content and s.runs == 0
        warmup._state["linear loop"] = warmup._state["flight measures"] = "ready"
        assert wait_until(lambda: s.runs >= 1, 60), s.error
        assert s.flight.result.model is Model.LINEAR and s.flight.scenario.model is Model.LINEAR
        assert s.design().model is Model.NONLINEAR  # the design itself is not changed
        assert "Linear model shown meanwhile" in s.status.content and "Preparing the nonlinear simulator" in s.status.content
        assert 'data-state="busy"' in s.badge.content and "meanwhile" in s.badge.content
        assert "linear hover model" in s.status.content.split("\n\n")[1]  # the flight's own status names the model shown
        warmup._state["nonlinear loop"] = "ready"
        assert wait_until(lambda: s.runs >= 2, 60), s.error
        assert s.flight.result.model is Model.NONLINEAR and "Preparing" not in s.status.content and "meanwhile" not in s.status.content
        assert "meanwhile" not in s.badge.content
    finally:
        s.close()
        srv.stop()


def test_presets_load_when_chosen_and_the_list_shows_what_is_loaded():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, default_example(), preset="designer_default")
    try:
        assert wait_until(lambda: s.runs >= 1, 60)
        assert s.preset.value == "designer_default"
        assert s.flight.scenario.description.startswith("The designer's first design")  # unchanged: as in the file
        s.preset.value = "fig09_circle_v3"  # choosing loads it, no second button
        assert wait_until(lambda: s.flight.result.n_drones == 3 and s.flight.scenario.track.kind == "circle", 30)
        assert "changed" not in s.flight.scenario.description
        s.load_json(json.dumps(default_example()))
        assert wait_until(lambda: s.flight.result.n_drones == 21, 30)
        assert s.preset.value == "(your design)"  # an upload is not a preset
    finally:
        s.close()
        srv.stop()


def test_bad_poles_name_every_problem_and_mark_their_box(session):
    session.pole_text["x"].value = "1, -2"
    assert wait_until(lambda: session.error is not None and "needs exactly 4" in session.error, 10)
    assert "real part must be < 0" in session.error  # both problems of the field, not only the count
    assert "INVALID" in session.pole_text["x"].label and "INVALID" not in session.pole_text["y"].label
    session.pole_text["x"].value = "-1.6, -1.8, -2, -2.2"
    assert wait_until(lambda: "INVALID" not in session.pole_text["x"].label, 10)
    assert "custom" in session.pole_source.content or "pattern" in session.pole_source.content


def test_controller_tab_lqr_integral_flat_and_tune(below):
    """The controller section reaches the flight: LQR with its weights, integral action (one more
    pole per chain in the pole boxes), flat feedforward, a design mass error; the tune button
    loads the fastest safe pole scale the core finds for the same design."""
    c = below.ctl_tab
    runs = below.runs
    c.design.value = "lqr"
    c.q["x"][0].value = 3.0  # Q x position = 1000
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.controller.design == "lqr", 30), below.error
    sc = below.flight.scenario
    assert sc.controller.lqr.q.x[0] == pytest.approx(1000.0)
    assert "LQR" in below.analysis.content and "gain margin" in below.analysis.content and " dB" in below.analysis.content
    runs = below.runs
    c.design.value = "poles"
    c.integral.value = True
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.controller.integral, 30), below.error
    assert len(below.flight.scenario.poles.x) == 5 and len(pole_patterns.parse_poles(below.pole_text["z"].value, "z")) == 3
    runs = below.runs
    c.feedforward.value = "flat"
    c.mass_error.value = 20.0
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.controller.design_params is not None, 30), below.error
    sc = below.flight.scenario
    assert sc.controller.feedforward == "flat" and sc.controller.design_params.m == pytest.approx(sc.params.m * 1.2)
    assert wait_until(lambda: "Flown drone's poles" in below.analysis.content, 10)  # (the panels follow the flight's scene)
    c.integral.value = False  # the extra poles go again
    assert wait_until(lambda: len(pole_patterns.parse_poles(below.pole_text["x"].value, "x")) == 4, 10)
    c.mass_error.value = 0.0
    c.feedforward.value = "hover"
    assert wait_until(lambda: below.flight.scenario.controller.design_params is None and not below.flight.scenario.controller.integral
                      and "Flown drone's poles" not in below.analysis.content, 30)  # fmt: skip
    below.control("params.rotor_time_constant").value = 0.05
    below.controls.toggles["params.rotor_time_constant"].value = True  # the rotors lag: the flown poles are not the design's
    assert wait_until(lambda: below.flight.scenario.params.rotor_time_constant == 0.05 and "rotors' lag τ = 50 ms" in below.analysis.content
                      and "Flown drone settles" in below.analysis.content, 30)  # fmt: skip
    below.controls.toggles["params.rotor_time_constant"].value = False
    assert wait_until(lambda: below.flight.scenario.params.rotor_time_constant is None and "Flown drone's poles" not in below.analysis.content, 30)
    from quadcore.tune import fastest_safe

    want = fastest_safe(below.design(), time_limit=20.0).pole_scale
    th = below.tune()
    th.join(60)
    assert want is not None and c.last_tune.pole_scale == pytest.approx(want, rel=1e-12)
    assert wait_until(lambda: below.flight.scenario.controller.pole_scale == pytest.approx(want, rel=1e-12), 30)
    assert "fastest safe pole_scale" in c.tune_md.content


def test_explore_tab_sweeps_one_and_two_fields_and_loads_a_picked_design(session):
    """The Explore tab flies a grid of the design shown on the Dask engine, plots the metric with
    the safe designs marked (a curve for one field, a heat map for two), and loads a picked design."""
    from app.gui.explore_tab import NONE, cell_size
    from quadcore.sweep import Sweep, run_sweep

    ex = session.explore
    fig09 = json.loads((SCENARIOS / "fig09_circle_v3.json").read_text())
    session.set_design({**fig09, "duration": 8.0, "start": {"kind": "reference"}})  # drones start on their paths
    assert wait_until(lambda: session.flight.scenario.duration == 8.0, 30)
    ex.choose(ex.a, "formation.spacing")
    ex.a_min.value, ex.a_max.value, ex.a_count.value = 0.05, 1.25, 5
    th = ex.start()
    assert th is not None
    th.join(120)
    assert ex.table is not None and ex.table.status == "done" and len(ex.table.rows) == 5
    want = run_sweep(Sweep.from_dict(ex.spec())).rows  # the same sweep, flown apart from the tab
    assert [r["min_separation"] for r in ex.table.rows] == [r["min_separation"] for r in want]
    assert ex.plot.visible and not ex.image.visible
    x, all_, safe, picked = ex.plot.data
    np.testing.assert_allclose(x, [0.05, 0.35, 0.65, 0.95, 1.25])
    assert np.array_equal(all_, [r["min_separation"] for r in want])
    flags = np.array([r["safe"] for r in want])
    assert not flags[0] and flags.any()  # 5 cm apart is unsafe; wider is safe
    lo, hi = ex.plot.scales["y"]["range"]
    assert lo < all_.min() and all_.max() < hi and not np.isnan(safe).any()  # uPlot gets no NaN
    assert (safe[~flags] < lo).all() and np.array_equal(safe[flags], all_[flags])  # the unsafe sit below the chart
    assert picked[0] == all_[0] and (picked[1:] < lo).all()  # the picked design (the first) in red
    assert "Explored** 5 of 5" in ex.status.content
    # a length too small for metres at three decimals (the steady errors: micrometres) in a unit that shows it
    ex.metric.value = "steady_error"
    ex._draw()  # (what choosing the metric in the page does: viser calls on_update for the page's changes)
    errors = np.array([r["steady_error"] for r in want])
    assert 1e-5 < np.ptp(errors) < 0.01 and ex.plot.title.startswith("steady error (mm)")  # (9-12 mm: in metres 0.009, 0.01, 0.01, ...)
    np.testing.assert_allclose(ex.plot.data[1], errors * 1e3)
    ex.metric.value = "min_separation"
    ex._draw()
    best = ex.table.best_safe()
    assert best["safe"] and ex.best_button.visible
    ex.load_best()
    assert wait_until(lambda: session.flight.scenario.formation.spacing == best["formation.spacing"], 30)

    ex.choose(ex.b, "controller.pole_scale")
    assert ex.b_min.visible and ex.b_min.value < ex.b_max.value  # a default range around the design's value
    ex.b_min.value, ex.b_max.value, ex.b_count.value = 0.5, 2.0, 3
    ex.a_count.value = 4
    ex.start().join(120)
    assert len(ex.table.rows) == 12 and ex.image.visible and not ex.plot.visible
    assert ex.bar.visible and "(left)" in ex.bar_ticks.content and "**controller.pole_scale** 0.5, 1.25, 2" in ex.legend.content
    assert tuple(ex.bar.image[0, 0]) == (68, 1, 84) and tuple(ex.bar.image[0, -1]) == (253, 231, 37)  # low → high
    c = cell_size(4)
    h, w, _ = ex.image.image.shape
    assert h > 3 * c and w > 4 * c  # the map (3 × 4 cells) in its frame of axes
    assert tuple(ex.bar.image[-1, 0]) == (255, 255, 255)  # the bar's numbers under it
    values, flags = ex.grid("min_separation")
    assert values.shape == (4, 3) and values[1, 2] == ex.table.rows[1 * 3 + 2]["min_separation"]
    ex.pick_a.value, ex.pick_b.value = 3, 1
    assert "controller.pole_scale = 1.25" in ex.picked.content and "formation.spacing = 1.25" in ex.picked.content
    ex.load_picked()
    assert wait_until(lambda: session.flight.scenario.controller.pole_scale == 1.25 and session.flight.scenario.formation.spacing == 1.25, 30)
    ex.b.value = NONE
    assert not ex.b_min.visible


def test_explore_with_nothing_safe_names_and_loads_the_least_unsafe_design(session):
    ex = session.explore
    fig14 = json.loads((SCENARIOS / "fig14_viviani_v21.json").read_text())
    session.set_design({**fig14, "duration": 8.0, "n_drones": 7})
    assert wait_until(lambda: session.flight.scenario.n_drones == 7 and session.flight.scenario.duration == 8.0, 30)
    ex.choose(ex.a, "limits.safety_distance")  # a distance nothing keeps: 2 m and more between drones 0.3 m apart
    ex.a_min.value, ex.a_max.value, ex.a_count.value = 2.0, 3.0, 3
    ex.start().join(120)
    assert ex.table is not None and not any(r["safe"] for r in ex.table.rows)
    least = ex.table.least_unsafe()
    assert least is not None and least["limits.safety_distance"] == 2.0  # the smallest distance is the least short of it
    assert f"none safe: the least unsafe is design {least['design']}" in ex.status.content
    assert ex.best_button.visible and ex.best_button.label == "Load the least unsafe design"
    ex.load_best()
    assert wait_until(lambda: session.flight.scenario.limits.safety_distance == 2.0, 30)


def test_explore_tab_says_why_a_bad_range_is_not_flown(session):
    ex = session.explore
    ex.choose(ex.a, "formation.spacing")
    ex.a_min.value, ex.a_max.value = 1.0, 0.5
    assert ex.start() is None
    assert "Not explored" in ex.status.content and "vary[0].max" in ex.status.content


def test_heat_map_orientation_colours_safe_frames_and_pick():
    from app.gui.explore_tab import cell_size, heat_map

    values = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])  # (n_a = 3 across, n_b = 2 up)
    safe = np.array([[True, False], [False, False], [False, True]])
    img = heat_map(values, safe, pick=(1, 0))
    px = cell_size(3)
    assert img.shape == (2 * px, 3 * px, 3)

    def centre(a, b):  # cell (a, b): A across from the left, B up from the bottom
        return img[(1 - b) * px + px // 2 + 1, a * px + px // 2 - 1]

    lo, hi = centre(0, 0), centre(2, 1)
    assert tuple(lo) == (68, 1, 84) and tuple(hi) == (253, 231, 37)  # the lowest dark violet, the highest yellow
    assert tuple(img[(1 - 0) * px, 0 * px]) == (255, 255, 255)  # a safe cell's frame
    assert tuple(img[0, 0]) != (255, 255, 255)  # cell (0, 1) is unsafe: no frame
    stripes = img[0:px, 0:px].reshape(-1, 3)
    assert len({tuple(c) for c in stripes}) == 2  # unsafe: hatched in two shades
    assert tuple(img[(1 - 0) * px, 1 * px]) == (230, 30, 30)  # the picked cell's ring


def test_heat_maps_axes_tick_every_cells_centre_and_number_them():
    from app.gui.explore_tab import FONT_PX, MAX_TICKS, TICK_PX, cell_size, heat_map, with_axes

    n_a, n_b = 12, 3
    values = np.arange(n_a * n_b, dtype=float).reshape(n_a, n_b)
    hm = heat_map(values, np.zeros_like(values, dtype=bool))
    a_ticks, b_ticks = [f"{0.1 * k:.3g}" for k in range(n_a)], ["linear", "nonlinear", "x"]
    img = with_axes(hm, a_ticks, b_ticks, "formation.spacing", "model")
    px = cell_size(n_a)
    # the map is in the frame unchanged: find it by its first row
    top = left = -1
    found = False
    for r in range(img.shape[0] - hm.shape[0] + 1):
        cols = np.flatnonzero((img[r, :, :] == hm[0, 0]).all(axis=1))
        for c in cols:
            if c + hm.shape[1] <= img.shape[1] and np.array_equal(img[r:r + hm.shape[0], c:c + hm.shape[1]], hm):
                top, left, found = r, c, True
                break
        if found:
            break
    assert found
    white = np.array([255, 255, 255])
    below = top + hm.shape[0]
    for a in range(n_a):  # a tick under every column's centre, white between the ticks
        x = left + a * px + px // 2
        assert not np.array_equal(img[below + 1, x], white) and np.array_equal(img[below + 1, x + px // 2 - 1], white)
    for b in range(n_b):  # and left of every row's centre
        y = top + (n_b - 1 - b) * px + px // 2
        assert not np.array_equal(img[y, left - 2], white)
    step = -(-n_a // MAX_TICKS)  # the numbers: every second column of 12
    ink = lambda x: (img[below + TICK_PX + 1:below + TICK_PX + FONT_PX + 2, x - 2:x + 3] != 255).any()  # noqa: E731
    assert ink(left + px // 2) and ink(left + step * px + px // 2) and not ink(left + px + px // 2)
    assert not (img[top + 2:below - 2, :left - TICK_PX - 1] == 255).all()  # B's values written left of the rows


def test_plan_tab_adds_a_change_at_the_playback_time_and_the_timeline_shows_it(below):
    below.playing.value = False
    below.time.value = 12.0
    runs = below.runs
    pt = below.plan_tab
    pt.add_change(below.time.value)
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.formation_changes, 60), below.error
    (change,) = below.flight.scenario.formation_changes
    assert change.at == 12.0 and change.duration == 4.0 and change.formation.shape == "line"  # the default design is a V
    (tc,) = below.flight.metrics.transitions
    assert 'data-kind="change"' in below.timeline.content and f'data-safe="{str(tc.safe).lower()}"' in below.timeline.content
    # editing the picked change re-flies it; an overlapping landing is refused with a visible warning, the flight stays
    runs = below.runs
    pt.duration.value = 6.0
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.formation_changes[0].duration == 6.0, 60)
    pt.landing_at.value = 14.0
    pt.landing.value = True
    assert wait_until(lambda: "NOT SIMULATED" in below.status.content and "landing.at" in below.status.content, 30)
    assert below.flight.scenario.landing is None
    pt.landing_at.value = 25.0
    runs = below.runs
    pt.landing_at.value = 24.0
    assert wait_until(lambda: below.runs > runs and below.flight.scenario.landing is not None, 60), below.error
    assert [t.kind for t in below.flight.metrics.transitions] == ["change", "landing"]
    assert 'data-kind="landing"' in below.timeline.content
    # the design round-trips through the scenario file, plan included
    data = json.loads(below._scenario_bytes())
    assert data["formation_changes"][0]["duration"] == 6.0 and data["landing"]["at"] == 24.0
    pt.remove_change()
    assert wait_until(lambda: not below.flight.scenario.formation_changes, 60)


def test_plan_tab_search_loads_the_shortest_safe_duration(session):
    sc = Scenario.from_dict({"n_drones": 7, "duration": 30.0, "model": "nonlinear", "formation": {"shape": "v", "spacing": 0.8, "lag": 0.3},
                             "formation_changes": [{"at": 10.0, "duration": 6.0, "formation": {"shape": "line", "spacing": 1.5}}]})  # fmt: skip
    session.set_design(sc.to_dict())
    assert wait_until(lambda: session.flight.scenario.n_drones == 7 and session.flight.scenario.formation_changes, 60)
    th = session.plan_tab.start_search()
    th.join(60)
    assert "shortest safe duration" in session.plan_tab.search_md.content
    assert wait_until(lambda: session.flight.scenario.formation_changes[0].duration < 6.0, 60)
    assert session.plan_tab.duration.value == pytest.approx(session.flight.scenario.formation_changes[0].duration)


def test_export_panel_sends_a_zip_and_reports_the_deviation(session):
    panel = session.export_panel
    panel.format.value = "skyc"
    assert panel.export() is not None and not panel.refused  # the first design is safe: it exports as it is
    session.set_design(json.loads(BELOW.read_text()))
    assert wait_until(lambda: session.flight.scenario.takeoff is None, 60)
    assert panel.export() is None and panel.refused and "Not exported: the flight is not safe" in panel.result.content
    panel.allow_unsafe.value = True
    body = panel.export()  # offered to every tab of the server (none here; the browser test clicks it)
    show = json.loads(zipfile.ZipFile(io.BytesIO(body)).read("show.json"))
    assert len(show["swarm"]["drones"]) == session.flight.result.n_drones
    assert "largest deviation" in panel.result.content and panel.last["max_deviation"] <= 0.02
    panel.format.value = "vviz"
    vviz = json.loads(zipfile.ZipFile(io.BytesIO(panel.export())).read("show.vviz"))
    assert len(vviz["performances"]) == session.flight.result.n_drones and "formation-vviz.zip" in panel.result.content
    panel.fit.value = True
    panel.room.value = (4.0, 4.0, 2.0)
    panel.format.value = "crazyflie"
    panel.export()
    assert panel.last["fit"]["scale"] < 1 and "Fitted" in panel.result.content


def test_wind_tab_sets_the_air_shows_the_arrow_and_the_runs_band(session):
    sc = Scenario.from_dict({"n_drones": 5, "duration": 10.0, "model": "linear"})
    session.set_design(sc.to_dict())
    assert wait_until(lambda: session.flight.scenario.n_drones == 5, 60)
    air = session.air_tab
    assert session.design().to_dict() == Scenario.from_dict(session.design_dict()).to_dict()
    assert "environment" not in session.design().to_dict()  # still air: the file keeps its form
    runs = session.runs
    with session.controls.suspended():  # several controls at once, one flight
        air.suspended = True
        air.speed.value = 4.0
        air.direction.value = 90.0
        air.drag.value = 0.25
        air.turbulence.value = True
        air.runs.value = 8
        air.suspended = False
    session.changed()
    assert wait_until(lambda: session.runs > runs and session.flight.scenario.runs == 8, 90), session.error
    with session.lock:  # the flight is set before its panels are drawn (both under the lock)
        f = session.flight
        series, data, spread_text = session.plot.series, session.plot.data, air.spread_md.content
    assert f.scenario.environment.wind == pytest.approx((0.0, 4.0, 0.0), abs=1e-9)
    assert f.scenario.params.drag == (0.25, 0.25, 0.25) and f.scenario.environment.turbulence is not None
    assert session.drawer.wind_shown
    labels = [s["label"] for s in series]
    assert labels[-3:] == ["runs 5 %", "runs median", "runs 95 %"]
    stride = max(1, len(f.result.t) // 600)
    np.testing.assert_allclose(np.asarray(data[-1]), f.spread.error_percentiles[:: stride, 2] * session.error_unit[1])
    assert "**8 runs**" in spread_text
    # a loaded file's air survives a round trip through the tab unchanged (an anisotropic drag too)
    data = {**f.scenario.to_dict(), "params": {"drag": [0.1, 0.2, 0.3]}, "environment": {"wind": [1.2345, -0.5, 0.1]}}
    session.set_design(data)
    d = session.design().to_dict()
    assert d["params"]["drag"] == [0.1, 0.2, 0.3] and d["environment"]["wind"] == [1.2345, -0.5, 0.1]
    # an invalid combination is refused with a visible warning; the last flight stays
    shown = session.flight
    air.speed.value = 0.0
    air.vertical.value = 0.0
    air.turbulence.value = True
    assert wait_until(lambda: session.error is not None and "environment.turbulence" in session.error, 30)
    assert session.flight is shown


def test_wind_tab_sensing_controls_fly_an_estimator_and_round_trip(session):
    sc = Scenario.from_dict({"n_drones": 3, "duration": 8.0, "model": "nonlinear"})
    session.set_design(sc.to_dict())
    assert wait_until(lambda: session.flight.scenario.n_drones == 3 and session.flight.scenario.duration == 8.0, 60)
    air = session.air_tab
    runs = session.runs
    air.suspended = True
    air.kind.value = "kalman"
    air.noise["position"].value = 0.02
    air.noise["angles"].value = 0.01
    air.every.value = "2"
    air.suspended = False
    session.changed()
    # (the flight is shown, then its panels are written: wait for both)
    assert wait_until(lambda: session.runs > runs and session.flight.scenario.sensing.estimator.kind == "kalman"
                      and "Estimator" in session.analysis.content, 60), session.error  # fmt: skip
    sen = session.flight.scenario.sensing
    assert sen.rate == 50.0 and sen.noise.position == 0.02 and sen.outputs == "position"
    assert "observability rank 12" in session.analysis.content
    # an observer with unreadable poles: a visible warning naming the field; the flight stays
    shown = session.flight
    air.kind.value = "observer"
    air.observer["z"].value = "-3, x"
    assert wait_until(lambda: session.error is not None and "sensing.estimator.poles.z[1]" in session.error, 30)
    assert session.flight is shown
    # poles too fast for the measurement rate (90 rad/s needs 9 Hz; every 20 samples is 5 Hz): the warning names the rate
    air.suspended = True
    air.observer["z"].value = "-6, -8"
    air.observer["x"].value = "-60, -70, -80, -90"
    air.every.value = "20"
    air.suspended = False
    session.changed()
    assert wait_until(lambda: session.error is not None and "sensing.rate" in session.error and "at least 9 Hz" in session.error, 30), session.error
    assert session.flight is shown
    # a file's sensing comes back unchanged through the tab
    data = {**sc.to_dict(), "sensing": {"estimator": {"kind": "observer", "poles": {"x": [-3, -4, -5, -6]}}, "noise": {"position": 0.9},
                                        "seed": 7, "rate": 25}}  # fmt: skip
    session.set_design(data)
    assert session.design().sensing == Scenario.from_dict(data).sensing


# --- the verdict, problems you click, drones you find ------------------------------------------
def test_the_default_reads_safe_and_fig14s_problems_take_the_view_to_their_moment(session):
    assert session.status.content.startswith("**SAFE**") and session.verdict.problems == []
    assert not session.verdict.folder.visible
    assert 'data-state="safe"' in session.badge.content and ">SAFE — 21 drones, nonlinear<" in session.badge.content
    session.load_preset("fig14_viviani_v21")
    assert wait_until(lambda: session.status.content.startswith("**UNSAFE"), 60)
    with session.lock:  # (the flight is set before its panels are drawn)
        f = session.flight
        probs = session.verdict.problems
    assert f.scenario.formation.offset_mode == "radius"
    assert session.status.content.startswith(f"**UNSAFE ({len(probs)} problems)**")
    assert 'data-state="unsafe"' in session.badge.content and f">UNSAFE ({len(probs)} problems) — 21 drones" in session.badge.content
    assert [p.code for p in probs] == [w.code for w in f.metrics.warnings if w.code in ("separation", "tilt", "saturation",
                                                                                         "transition", "plan_separation")]  # fmt: skip
    assert len(session.verdict.buttons) == len(probs) and all("·" in b.label for b in session.verdict.buttons)
    i = [p.code for p in probs].index("separation")
    p = session.verdict.focus(i)
    assert p.time == f.metrics.min_separation_time and set(p.focus) == set(f.metrics.min_separation_pair)
    assert session.playing.value is False and session.time.value == pytest.approx(p.time)
    assert set(p.focus) <= set(session.drawer.labelled) and session.drone.value == f"#{p.focus[0]}"
    # the pair's numbers (its drones millimetres apart) side by side, not one over the other
    assert {session.drawer._labels[j].anchor for j in p.focus} == {"bottom-left", "bottom-right"}
    assert f"**Drone #{p.focus[0]}**" in session.drone_md.content and "closest neighbour" in session.drone_md.content
    # every problem's time is marked on the timeline
    for q in probs:
        if q.time is not None:
            assert f'data-code="{q.code}" data-time="{q.time:.3f}"' in session.timeline.content


def test_undo_and_redo_restore_each_design_exactly(session):
    first = json.dumps(session.design().to_dict(), sort_keys=True)
    session.n.value = 9
    assert wait_until(lambda: session.flight.result.n_drones == 9, 60)
    after_n = json.dumps(session.design().to_dict(), sort_keys=True)
    session.control("formation.spacing").value = 1.1
    assert wait_until(lambda: session.flight.scenario.formation.spacing == 1.1, 60)
    after_spacing = json.dumps(session.design().to_dict(), sort_keys=True)
    assert session.undo() and json.dumps(session.design().to_dict(), sort_keys=True) == after_n
    assert wait_until(lambda: session.flight.scenario.formation.spacing == 0.8, 60)
    assert session.undo() and json.dumps(session.design().to_dict(), sort_keys=True) == first
    assert not session.undo()  # nothing before the first design
    assert session.redo() and session.redo() and json.dumps(session.design().to_dict(), sort_keys=True) == after_spacing
    assert not session.redo()
    # 60 edits: the last 50 (and more) can be undone one by one
    for k in range(60):
        session.control("formation.lag").value = round(0.2 + 0.01 * k, 2)
        session._last_edit = (None, 0.0)  # each its own edit (not one slider drag)
    for k in range(59, 9, -1):
        assert session.undo() and session.design().formation.lag == pytest.approx(round(0.2 + 0.01 * (k - 1), 2))


def test_a_pinned_design_is_drawn_beside_and_the_verdict_shows_each_metrics_difference(session):
    pinned = session.flight
    session.pin()
    assert session.pinned is pinned and session.drawer.pinned_key == id(pinned)
    session.control("formation.spacing").value = 1.0
    assert wait_until(lambda: session.flight.scenario.formation.spacing == 1.0 and session.verdict.compare.content.count("Δ +0.000 m") < 2, 60)
    with session.lock:
        text = session.verdict.compare.content
        d = session.flight.metrics.min_separation - pinned.metrics.min_separation
    assert session.verdict.compare.visible and f"(Δ {d:+.3f} m)" in text and "max tilt" in text and "steady error" in text
    assert abs(d) > 0.05  # wider spacing, farther apart
    session.unpin()
    assert not session.verdict.compare.visible and session.drawer.pinned_key is None


def test_a_design_in_progress_survives_a_new_session_and_a_shared_link_opens_it(tmp_path):
    from app.gui.store import DesignStore

    store = DesignStore(tmp_path)
    browser = "0123456789abcdef0123456789abcdef"
    said = json.dumps({"browser": browser, "search": "", "page": "http://127.0.0.1:8080/"})
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, default_example(), store=store)
    try:
        assert wait_until(lambda: s.runs >= 1, 90), s.error
        s.page_said(said)
        s.n.value = 7
        assert wait_until(lambda: store.load(browser) is not None and store.load(browser)["n_drones"] == 7, 60)
        key = s.share_link()
        assert key and f"http://127.0.0.1:8080/?design={key}" in s.share_md.content
        kept = s.design().to_dict()
    finally:
        s.close()
        srv.stop()
    for search in ("", f"?design={key}"):  # a reload (same browser), and the link in another browser
        srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        s = Session(srv, default_example(), store=DesignStore(tmp_path))  # a new server on the same data folder
        try:
            other = browser if not search else "f" * 32
            s.page_said(json.dumps({"browser": other, "search": search, "page": "http://127.0.0.1:8080/"}))
            assert wait_until(lambda s=s: s.flight is not None and s.flight.scenario.n_drones == 7, 60)
            assert s.design().to_dict() == kept
            assert ("Opened the shared design" if search else "Your design in progress was opened again") in s.notice.content
        finally:
            s.close()
            srv.stop()
    assert store.load("../../etc/passwd") is None and store.shared("nope") is None  # ids off the pattern name no file


def test_a_new_tab_keeps_the_design_it_shows_without_flying_it_again(tmp_path):
    """The page's hello with nothing kept for it keeps the design on screen as it is: no second
    flight of the same design, no second scene sent to the page (the old code flew it again)."""
    import time

    from app.gui.store import DesignStore

    store = DesignStore(tmp_path)
    browser, tab = "a" * 32, "b" * 32
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s = Session(srv, default_example(), store=store)
    try:
        assert wait_until(lambda: s.runs >= 1 and s.worker.idle(), 90), s.error
        submitted = s.worker.submitted
        s.page_said(json.dumps({"browser": browser, "tab": tab, "search": "", "page": "http://127.0.0.1:8080/"}))
        shown = s.flight.scenario.to_dict()
        assert store.load(browser) == shown and store.load(tab) == shown == s.design().to_dict()
        time.sleep(1.0)
        assert s.worker.submitted == submitted and s.runs == 1
    finally:
        s.close()
        srv.stop()


def _move_every_control(s):
    """Move every control of the designer away from where a preset puts it: the generated ones,
    the pattern sliders, and every slider, checkbox and dropdown of the controller, plan and air tabs."""
    from viser._gui_handles import GuiButtonHandle, GuiInputHandle

    tabs = [h for tab in (s.ctl_tab, s.plan_tab, s.air_tab) for h in vars(tab).values()
            if isinstance(h, GuiInputHandle) and not isinstance(h, GuiButtonHandle)]  # fmt: skip
    for h in [*s.controls.handles.values(), *tabs]:
        v = h.value
        if isinstance(v, bool):
            h.value = not v
        elif isinstance(v, (int, float)) and hasattr(h, "max") and h.max is not None:
            h.value = h.max if v != h.max else h.min
        elif hasattr(h, "options"):
            opts = [o for o in h.options if o != v]
            if opts:
                h.value = opts[-1]
    s.pole_speed.value = 3.0
    s.pole_angle.value = 20.0


@pytest.mark.parametrize("name", sorted(files_presets()))
def test_loading_a_preset_after_every_control_moved_flies_exactly_the_preset(session, name):
    _move_every_control(session)
    session.load_preset(name)
    want = Scenario.from_dict(json.loads((SCENARIOS / f"{name}.json").read_text())).to_dict()
    assert wait_until(lambda: session.flight is not None and session.flight.scenario.to_dict() == want, 120), (
        session.error, session.flight.scenario.to_dict())
    assert session.design().to_dict() == want


def test_choosing_kalman_fills_working_noises_and_a_refusal_replaces_the_old_verdict(below):
    at = below.air_tab
    assert below.verdict.folder.visible  # the old default's tilt and saturation rows
    at.kind.value = "kalman"
    assert float(at.noise["position"].value) > 0 and float(at.noise["angles"].value) > 0
    assert "filled working values" in at.filled_md.content
    runs = below.runs
    assert wait_until(lambda: below.runs > runs, 120), below.error  # flown on the first try, no refusal
    assert below.flight.scenario.sensing.estimator.kind == "kalman" and below.error is None
    below.pole_text["x"].value = "-1, -1"  # two poles for a chain of four: refused
    assert wait_until(lambda: below.error is not None, 30)
    assert below.status.content.startswith("**NOT SIMULATED**") and not below.verdict.folder.visible
    assert 'data-state="refused"' in below.badge.content  # the badge in sight says so too


def test_drones_keep_a_screen_space_minimum_size_at_any_zoom(session):
    from app.gui.scene import DRONE_SPAN, MIN_SCREEN_SHARE

    d = session.drawer
    session._show_time()
    assert d.centre is not None
    far, fov = d.centre + np.array([0.0, 0.0, 400.0]), 1.3
    d.camera_moved(far, fov)
    want = MIN_SCREEN_SHARE * 2 * 400.0 * np.tan(fov / 2) / DRONE_SPAN  # the drone's width: 1.5 % of the view's height
    assert want > session.drone_size.value
    np.testing.assert_allclose(d.drones.batched_scales, want, rtol=1e-6)
    d.camera_moved(d.centre + np.array([0.0, 0.0, 5.0]), fov)  # close: the chosen size again
    np.testing.assert_allclose(d.drones.batched_scales, session.drone_size.value)


def test_explore_offers_only_the_tracks_own_fields_and_marks_diverged_cells(session):
    from app.gui.explore_tab import cell_size, heat_map

    ex = session.explore
    assert session.flight.scenario.track.kind == "viviani"
    paths = lambda h: {ex.paths[o] for o in h.options if o != "(none)"}  # noqa: E731
    assert "track.radius" in paths(ex.a) and "track.climb_rate" not in paths(ex.a) and "track.speed" not in paths(ex.b)
    assert ex.labels["formation.spacing"] == "Δχ spacing (m) · formation.spacing"  # the declaration's words and unit
    assert ex.labels["environment.wind.x"] == "Wind x (m/s) · environment.wind.x" and "environment.wind.z" in paths(ex.b)
    ex.choose(ex.a, "environment.wind.y")  # a wind component: a range of numbers (the design's is 0: 0 … 1 m/s to start)
    assert ex.a_min.visible and (ex.a_min.value, ex.a_max.value) == (0.0, 1.0)
    assert ex.spec()["vary"][0] == {"path": "environment.wind.y", "min": 0.0, "max": 1.0, "count": int(ex.a_count.value)}
    session.track.value = "helix"
    assert wait_until(lambda: "track.climb_rate" in paths(ex.a), 60)
    # a diverged design: grey with a black cross, its value (a flight cut short) out of the colour scale
    values = np.array([[100.0, 1.0], [2.0, 3.0]])
    diverged = np.array([[True, False], [False, False]])
    img = heat_map(values, np.zeros((2, 2), dtype=bool), None, diverged)
    px = cell_size(2)
    cell = img[px : 2 * px, 0:px]  # (a, b) = (0, 0): the bottom-left cell
    assert (cell[px // 2, px // 2] == 0).all() and tuple(cell[1, px // 2]) == (128, 128, 128)
    top = img[0:px, px : 2 * px]  # (1, 1) = 3.0: the largest value left, the top of the scale (yellow)
    assert tuple(top[px // 2, px // 2 + 3]) == (253, 231, 37)  # (a pixel between the hatch stripes)


def test_paths_can_be_thinned_and_hidden_per_kind(session):
    full = np.asarray(session.drawer._lines["paths"].points).shape[0]
    session.path_detail.value = 0.1
    thin = np.asarray(session.drawer._lines["paths"].points).shape[0]
    assert thin <= 0.15 * full and thin > 0
    session.show_lines["references"].value = False
    assert session.drawer._lines["references"].visible is False and session.drawer._lines["paths"].visible is True


def test_explore_sweeps_a_choice_over_its_values_as_a_discrete_axis(session):
    ex = session.explore
    fig09 = json.loads((SCENARIOS / "fig09_circle_v3.json").read_text())
    session.set_design({**fig09, "duration": 6.0})
    assert wait_until(lambda: session.flight.scenario.duration == 6.0, 30)
    ex.choose(ex.a, "controller.feedforward")
    assert not ex.a_min.visible and not ex.a_count.visible  # a choice has no range: every value it takes
    ex.start().join(120)
    assert ex.table is not None and [r["controller.feedforward"] for r in ex.table.rows] == ["hover", "flat"]
    x = ex.plot.data[0]
    np.testing.assert_array_equal(x, [0.0, 1.0])
    assert "Points along: 0 = hover, 1 = flat." in ex.legend.content
    ex.pick_a.value = 1
    assert "controller.feedforward = flat" in ex.picked.content
    ex.choose(ex.a, "formation.spacing")
    assert ex.a_min.visible
