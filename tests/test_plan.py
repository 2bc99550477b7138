"""Formation changes, take-off and landing (the plan): continuity, assignment, flights, validation."""

import itertools

import numpy as np
import pytest

from conftest import SCENARIOS
from quadcore import InputError, Scenario, run
from quadcore.engine.reference import smooth_step
from quadcore.plan import FormationChange, assign
from quadcore.plan import smooth_step as smooth_step_array
from quadcore.scenario import plan
from quadcore.tune import shortest_safe_change

CHANGE = {"at": 10.0, "duration": 4.0, "formation": {"shape": "line", "spacing": 1.2}}


def planned(**extra):
    data = {"n_drones": 5, "duration": 30.0, "formation_changes": [CHANGE], **extra}
    return Scenario.from_dict(data)


def derivative(f, h):
    """The 5-point central difference along axis 0 (error h⁴ f⁽⁵⁾ / 30), at samples 2..n−3."""
    return (-f[4:] + 8 * f[3:-1] - 8 * f[1:-3] + f[:-4]) / (12 * h)


def test_smooth_step_is_c4_and_its_derivatives_are_exact():
    u = np.linspace(0, 1, 2001)
    T = 2.5
    s = np.array([smooth_step.py_func(x, T) for x in u])  # the loops' (compiled from this source)
    np.testing.assert_allclose(smooth_step_array(u, T).T, s, rtol=1e-13, atol=1e-13)  # and numpy's, for the plan's references
    assert s[0, 0] == 0.0 and s[-1, 0] == pytest.approx(1.0, abs=1e-13)
    # every derivative up to the 4th vanishes at both ends
    np.testing.assert_allclose(s[[0, -1], 1:], 0.0, atol=1e-9)
    # each derivative is the time derivative of the one before (5-point differences, h = T/2000)
    h = T / 2000
    for d in range(4):
        np.testing.assert_allclose(derivative(s[:, d], h), s[2:-2, d + 1], rtol=0, atol=1e-9 * np.abs(s[:, d + 1]).max())
    assert np.all(np.diff(s[:, 0]) >= 0)  # monotone: no drone overshoots its new slot


def test_references_are_continuous_to_the_4th_derivative_across_a_change():
    pl = plan(planned())
    for edge in (10.0, 14.0):
        eps = 1e-7
        r = pl.evaluate(np.array([edge - eps, edge + eps]))
        np.testing.assert_allclose(r[0], r[1], rtol=0, atol=1e-5)
    # finite differences of the sampled references agree with the derivatives the loops use
    t = np.linspace(9.0, 15.0, 6001)
    r = pl.evaluate(t)
    h = t[1] - t[0]
    # (4th-order accurate where the 5th derivative is smooth: not on stencils across an edge,
    # where the blend is C⁴ but its 5th derivative jumps; the edges' continuity is checked above)
    mid = t[2:-2]
    smooth = (np.abs(mid - 10.0) > 2.5 * h) & (np.abs(mid - 14.0) > 2.5 * h)
    for d in range(4):
        scale = max(1.0, np.abs(r[:, :, :, d + 1]).max())
        np.testing.assert_allclose(derivative(r[..., d], h)[smooth], r[2:-2, :, :, d + 1][smooth], rtol=0, atol=1e-7 * scale)


def test_before_and_after_the_change_each_formation_is_flown_exactly():
    sc = planned()
    pl = plan(sc)
    before = run(sc.with_(formation_changes=(), model="linear")).result
    new_formation = sc.with_(formation=sc.formation_changes[0].formation, formation_changes=(), model="linear")
    after = run(new_formation).result
    r = pl.evaluate(before.t)[:, :, :3, 0]
    k10, k14 = 1000, 1400
    # (to rounding: the linear loop advances its harmonics by one rotation per sample)
    np.testing.assert_allclose(r[:k10], before.references[:k10], rtol=0, atol=1e-12)
    # after the change drone j flies slot slots[1][j] of the new formation
    np.testing.assert_allclose(r[k14 + 1 :], after.references[k14 + 1 :, pl.slots[1]], rtol=0, atol=1e-12)


def test_a_change_to_the_same_formation_changes_nothing():
    base = Scenario.load(SCENARIOS / "fig09_circle_v3.json")
    same = base.with_(formation_changes=(FormationChange(at=5.0, duration=3.0, formation=base.formation, assignment="keep"),))
    for model in ("linear", "nonlinear"):
        a = run(base.with_(model=model)).result
        b = run(same.with_(model=model)).result
        # to rounding only: a planned flight's loops take absolute time (t + h/2 − lag, not t − lag + h/2),
        # and its linear loop evaluates the harmonics directly instead of rotating them sample by sample
        np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.attitudes, b.attitudes, rtol=0, atol=1e-12)


def test_optimal_assignment_is_the_brute_force_optimum():
    rng = np.random.default_rng(7)
    for n in (2, 3, 4, 5, 6):
        for _ in range(5):
            old = rng.normal(size=(n, 3)) * 3
            new = rng.normal(size=(n, 3)) * 3
            order = assign(old, new, "optimal")
            assert sorted(order.tolist()) == list(range(n))
            cost = ((old - new[order]) ** 2).sum()
            best = min(((old - new[list(p)]) ** 2).sum() for p in itertools.permutations(range(n)))
            assert cost == pytest.approx(best, rel=1e-12)
            assert assign(old, new, "keep").tolist() == list(range(n))


def test_optimal_assignment_in_a_scenario_uses_the_places_at_the_start_of_the_change():
    # a V whose sides swap: each follower takes the slot on the other side, which keep would not
    sc = planned(formation={"shape": "v", "spacing": 0.8, "lag": 0.0},
                 formation_changes=[{"at": 5.0, "duration": 3.0, "formation": {"shape": "v", "spacing": -0.8, "lag": 0.0}}])  # fmt: skip
    pl = plan(sc)
    assert pl.slots[1].tolist() == [0, 2, 1, 4, 3]
    kept = plan(sc.with_(formation_changes=(sc.formation_changes[0].__class__(**{**sc.formation_changes[0].__dict__, "assignment": "keep"}),)))
    assert kept.slots[1].tolist() == [0, 1, 2, 3, 4]
    # the optimal one moves the drones less: the sum of squared distances at the start
    r0 = pl.evaluate(np.array([5.0]))[0, :, :3, 0]
    r1 = pl.evaluate(np.array([8.0 + 1e-9]))[0, :, :3, 0]
    k1 = kept.evaluate(np.array([8.0 + 1e-9]))[0, :, :3, 0]
    assert ((r1 - r0) ** 2).sum() < ((k1 - r0) ** 2).sum()


def test_the_nonlinear_flight_through_a_change_at_the_thesis_poles_does_not_diverge():
    for name in ("fig09_circle_v3", "fig14_viviani_v21"):
        base = Scenario.load(SCENARIOS / f"{name}.json")
        sc = base.with_(formation_changes=Scenario.from_dict(
            {"n_drones": base.n_drones, "formation_changes": [{"at": 10.0, "duration": 5.0, "formation": {"shape": "line", "spacing": 1.0}}]}
        ).formation_changes)  # fmt: skip
        f = run(sc.with_(model="nonlinear"))
        assert f.result.status == "ok", f.result.message
        # tracking through the blend: on the circle the error stays as small as before it
        err = f.result.tracking_error()
        if name == "fig09_circle_v3":
            assert err[1000:1600].max() < 0.05
        (tc,) = f.metrics.transitions
        assert tc.kind == "change" and tc.start == 10.0 and tc.end == 15.0 and tc.flown


def test_takeoff_and_landing_start_and_end_on_the_ground():
    sc = planned(start={"kind": "below"}, takeoff={"duration": 4.0}, landing={"at": 24.0, "duration": 5.0})
    pl = plan(sc)
    r = pl.evaluate(np.array([0.0, 29.0, 30.0]))[:, :, :3, 0]
    ground = pl.ground
    np.testing.assert_allclose(ground[:, 2], 0.0)
    np.testing.assert_array_equal(r[0], ground)
    np.testing.assert_array_equal(r[1], ground)
    np.testing.assert_array_equal(r[2], ground)
    # "below": the take-off climbs straight up to the first reference
    first = plan(sc.with_(takeoff=None, landing=None)).evaluate(np.zeros(1))[0, :, :3, 0]
    np.testing.assert_allclose(ground[:, :2], first[:, :2])
    for model in ("linear", "nonlinear"):
        f = run(sc.with_(model=model))
        assert f.result.status == "ok"
        assert [tc.kind for tc in f.metrics.transitions] == ["takeoff", "change", "landing"]
        assert np.abs(f.result.positions[-1, :, 2]).max() < 0.05


def test_a_transition_that_brings_drones_together_is_reported_with_pair_and_time():
    # two drones cross: swap sides with 'keep'
    # (the leader flies 2 m above them, out of their way)
    sc = Scenario.from_dict({"n_drones": 3, "duration": 20.0,
                             "formation": {"shape": "custom", "offsets": [[0, 0, 2], [1, 0, 0], [-1, 0, 0]]},
                             "formation_changes": [{"at": 5.0, "duration": 4.0, "assignment": "keep",
                                                    "formation": {"shape": "custom", "offsets": [[0, 0, 2], [-1, 0, 0], [1, 0, 0]]}}]})  # fmt: skip
    for model in ("linear", "nonlinear"):
        f = run(sc.with_(model=model))
        (tc,) = f.metrics.transitions
        assert not tc.safe and tc.pair == (1, 2) and 5.0 <= tc.time <= 9.0
        assert tc.min_separation < 0.5
        assert any(w.code == "transition" and "#1 and #2" in w.message for w in f.metrics.warnings)
        # 'optimal' keeps each drone on its side: safe
        opt = run(sc.with_(model=model, formation_changes=Scenario.from_dict(
            {"n_drones": 3, "formation_changes": [{**sc.formation_changes[0].to_dict(), "assignment": "optimal"}]}).formation_changes))  # fmt: skip
        assert opt.metrics.transitions[0].safe


@pytest.mark.parametrize("changes, field", [
    ([CHANGE, {**CHANGE, "at": 12.0}], "formation_changes[1].at"),
    ([{**CHANGE, "duration": -1.0}], "formation_changes[0].duration"),
    ([{**CHANGE, "duration": 0.0}], "formation_changes[0].duration"),
    ([{**CHANGE, "at": 28.0}], "formation_changes[0].duration"),
    ([{**CHANGE, "formation": {"shape": "custom", "offsets": [[0, 0, 0]]}}], "formation_changes[0].formation.offsets"),
    ([{**CHANGE, "assignment": "best"}], "formation_changes[0].assignment"),
    ([{**CHANGE, "when": 3}], "formation_changes[0].when"),
    ({"at": 1}, "formation_changes"),
])  # fmt: skip
def test_bad_changes_name_their_field(changes, field):
    with pytest.raises(InputError) as err:
        Scenario.from_dict({"n_drones": 5, "duration": 30.0, "formation_changes": changes})
    assert err.value.field == field


def test_landing_and_takeoff_must_fit_the_order():
    with pytest.raises(InputError) as err:
        planned(landing={"at": 12.0, "duration": 2.0})
    assert err.value.field == "landing.at" and "change 1" in err.value.message
    with pytest.raises(InputError) as err:
        planned(takeoff={"duration": 11.0})
    assert err.value.field == "formation_changes[0].at" and "take-off" in err.value.message
    with pytest.raises(InputError) as err:
        planned(landing={"at": 20.0, "duration": 11.0})
    assert err.value.field == "landing.duration"


def test_a_plan_round_trips_through_json_and_plain_files_keep_their_form():
    sc = planned(takeoff={"duration": 2.0}, landing={"at": 20.0, "duration": 3.0})
    again = Scenario.from_json(sc.to_json())
    assert again == sc
    plain = Scenario.load(SCENARIOS / "fig09_circle_v3.json").to_dict()
    assert "formation_changes" not in plain and "takeoff" not in plain and "landing" not in plain


def test_the_shortest_safe_change_is_safe_and_10_percent_shorter_is_not():
    sc = Scenario.from_dict({"n_drones": 7, "duration": 30.0, "formation": {"shape": "v", "spacing": 0.8, "lag": 0.3},
                             "formation_changes": [{"at": 10.0, "duration": 6.0, "formation": {"shape": "line", "spacing": 1.5}}]})  # fmt: skip
    res = shortest_safe_change(sc, 0, time_limit=30.0)
    assert res.converged and res.duration is not None and 0.1 < res.duration < 20.0
    assert res.window == (10.0, 30.0)
    limit = sc.limits.tilt_limit

    def window_tilt_and_gap(duration):
        change = sc.formation_changes[0].__class__(**{**sc.formation_changes[0].__dict__, "duration": duration})
        f = run(sc.with_(formation_changes=(change,), model="nonlinear"), record_rotors=True)
        att = f.result.attitudes[1000:]
        tilt = np.degrees(np.arccos(np.cos(att[..., 0]) * np.cos(att[..., 1]))).max()
        pos = f.result.positions[1000:]
        gap = min(np.linalg.norm(pos[:, a] - pos[:, b], axis=1).min() for a in range(7) for b in range(a))
        return f, tilt, gap

    f, tilt, gap = window_tilt_and_gap(res.duration)
    assert f.result.status == "ok" and tilt <= limit and gap >= sc.limits.safety_distance
    assert res.shorter is not None and not res.shorter.safe and res.shorter.duration == pytest.approx(0.9 * res.duration)
    f, tilt, gap = window_tilt_and_gap(0.9 * res.duration)
    assert ("tilt" in res.binding) == (tilt > limit) and ("separation" in res.binding) == (gap < sc.limits.safety_distance)
    assert f.result.status != "ok" or tilt > limit or gap < sc.limits.safety_distance or "saturation" in res.binding
    assert res.scenario.formation_changes[0].duration == res.duration


def test_the_change_search_names_a_bad_index():
    with pytest.raises(InputError) as err:
        shortest_safe_change(planned(), 3)
    assert err.value.field == "index"
    with pytest.raises(InputError) as err:
        shortest_safe_change(Scenario(), 0)
    assert err.value.field == "index"


def test_the_readmes_show_flies_without_a_warning():
    """Take-off straight up, a V-to-line change, and a landing after one lap (near the start):
    every limit kept on the nonlinear model with flat feedforward (the README's example)."""
    show = Scenario.from_dict({"n_drones": 5, "duration": 30, "start": {"kind": "below"}, "controller": {"feedforward": "flat"},
                               "takeoff": {"duration": 4},
                               "formation_changes": [{"at": 8, "duration": 4, "formation": {"shape": "line", "spacing": 1.2},
                                                      "assignment": "optimal"}],
                               "landing": {"at": 21, "duration": 6}})  # fmt: skip
    f = run(show)
    assert f.result.status == "ok" and not f.metrics.warnings, [w.message for w in f.metrics.warnings]
    assert all(tc.safe for tc in f.metrics.transitions) and len(f.metrics.transitions) == 3
    np.testing.assert_allclose(f.result.positions[-1], plan(show).ground, atol=0.02)  # landed where it started


# --- the plan's own verdict ---------------------------------------------------------------------
def _abreast(spacing, **extra):
    """Three drones abreast on a circle (radius 8 m): concentric circles at 8, 8 + s and 8 − s at one
    angle, so the planned paths' closest pair is the leader and a wing man, exactly s apart."""
    return Scenario.from_dict({"n_drones": 3, "duration": 10.0, "formation": {"shape": "line", "spacing": spacing},
                               "track": {"kind": "circle", "radius": 8.0}, "start": {"kind": "reference"}, **extra})  # fmt: skip


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_the_planned_separation_is_the_closed_form_and_a_plan_too_close_warns_with_what_would_fix_it(model):
    m = run(_abreast(0.3, model=model)).metrics
    assert m.planned_min_separation == pytest.approx(0.3, abs=1e-12) and m.planned_separation_pair in {(0, 1), (0, 2)}
    assert m.plan_breaks
    w = [w for w in m.warnings if w.code == "plan_separation"]
    assert len(w) == 1 and set(w[0].drones) == set(m.planned_separation_pair)
    assert "no controller can fix that" in w[0].message and "formation.spacing (now 0.3 m)" in w[0].message
    ok = run(_abreast(0.8, model=model)).metrics
    assert ok.planned_min_separation == pytest.approx(0.8, abs=1e-12) and not ok.plan_breaks
    assert "plan_separation" not in {w.code for w in ok.warnings}


def test_a_diverged_flight_still_judges_its_whole_plan():
    # the abreast drones meet only after the flight has diverged (a change at 8 s to 0.2 m): the
    # plan's verdict covers the whole plan, not the samples flown
    sc = _abreast(0.8, controller={"poles": {"x": [-60, -61, -62, -63]}}, formation_changes=[
        {"at": 8.0, "duration": 1.0, "formation": {"shape": "line", "spacing": 0.2}, "assignment": "keep"}])  # fmt: skip
    f = run(sc)
    assert f.result.status == "diverged" and f.result.diverged_at < 8.0
    assert f.metrics.plan_breaks and f.metrics.planned_min_separation == pytest.approx(0.2, abs=1e-9)
    assert f.metrics.planned_separation_time >= 9.0
    w = next(w for w in f.metrics.warnings if w.code == "plan_separation")
    assert "in the formation of change 1" in w.message and "formation_changes[0].formation.spacing (now 0.2 m)" in w.message


def test_a_change_whose_paths_cross_says_so_and_the_search_says_no_duration_fixes_the_plan():
    # two drones swap sides through each other with assignment 'keep': every duration's plan meets
    sc = Scenario.from_dict({"n_drones": 2, "duration": 12.0, "start": {"kind": "reference"}, "track": {"kind": "line", "speed": 0.5},
                             "formation": {"shape": "custom", "offsets": [[0.0, 0.0, 0.0], [1.5, 0.0, 0.0]]},
                             "formation_changes": [{"at": 2.0, "duration": 4.0, "assignment": "keep",
                                                    "formation": {"shape": "custom", "offsets": [[1.5, 0.0, 0.0], [0.0, 0.0, 0.0]]}}]})  # fmt: skip
    m = run(sc).metrics
    w = next(w for w in m.warnings if w.code == "plan_separation")
    assert "during formation change 1 (2-6 s)" in w.message and "assignment 'optimal'" in w.message
    r = shortest_safe_change(sc, 0, time_limit=20.0)
    assert r.duration is None and "plan_separation" in r.binding and "no controller can fix that" in r.message


def test_planned_positions_are_the_planned_references_without_their_derivatives():
    from quadcore.flight import prepare
    from quadcore.plan import planned_positions, planned_references

    sc = Scenario.load(SCENARIOS / "designer_default.json")  # a take-off, two changes and a landing
    p = prepare(sc)
    t = np.arange(p.n_samples) / p.sample_rate
    want = planned_references(p.terms, p.lag, p.schedule, t)[:, :, :3, 0]
    np.testing.assert_allclose(planned_positions(p.terms, p.lag, p.schedule, t), want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p.planned_positions(100), want[100:], rtol=0, atol=1e-12)
