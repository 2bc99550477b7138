"""Tracks have exact derivatives; formations have the thesis's ranks and sides."""

import numpy as np
import pytest

from quadcore.errors import InputError
from quadcore.fields import specs
from quadcore.formations import Formation, ranks_and_sides
from quadcore.tracks import OFFSET_MODES, TRACKS, evaluate, make_track


def track_params(kind):
    return list(specs(TRACKS[kind]))


MODES = [(k, m) for k in sorted(TRACKS) for m in OFFSET_MODES if m == "radius" or TRACKS[k].normal_offsets]


@pytest.mark.parametrize("kind, mode", MODES)
def test_derivatives_match_finite_differences(kind, mode):
    own = dict(radius=3.0, angular_speed=0.7, height=2.0, climb_rate=0.3, speed=1.3)
    track = make_track(kind, **{k: v for k, v in own.items() if k in track_params(kind)})
    terms = track.terms(np.array([0.0, 0.8, -1.1]), mode)
    lag = np.array([0.0, 0.4, 1.3])
    t = np.array([0.0, 0.37, 2.9, 11.0])
    h = 1e-3
    r = evaluate(terms, t, lag)
    rp = evaluate(terms, t + h, lag)
    rm = evaluate(terms, t - h, lag)
    for d in range(1, 5):  # d-th derivative = central difference of the (d−1)-th
        fd = (rp[..., d - 1] - rm[..., d - 1]) / (2 * h)
        scale = 1 + np.abs(r[..., d]).max()
        np.testing.assert_allclose(r[..., d], fd, atol=2e-5 * scale)


def test_circle_and_viviani_are_the_thesis_formulas():
    chi, w, h = 4.0, 0.3, 6.0
    t = np.linspace(0, 20, 41)
    offs = np.array([0.0, 0.5, -0.5])
    lag = np.array([0.0, 0.5, 0.5])
    tau = t[:, None] - lag
    R = chi + offs
    c = evaluate(make_track("circle", radius=chi, angular_speed=w, height=h).terms(offs), t, lag)[..., 0]
    np.testing.assert_allclose(c[..., 0], R * np.cos(w * tau), atol=1e-12)
    np.testing.assert_allclose(c[..., 1], R * np.sin(w * tau), atol=1e-12)
    np.testing.assert_allclose(c[..., 2], h)
    v = evaluate(make_track("viviani", radius=chi, angular_speed=w, height=h).terms(offs), t, lag)[..., 0]
    np.testing.assert_allclose(v[..., 0], R * np.cos(w * tau) ** 2, atol=1e-12)
    np.testing.assert_allclose(v[..., 1], R * np.cos(w * tau) * np.sin(w * tau), atol=1e-12)
    np.testing.assert_allclose(v[..., 2], h + chi * np.sin(w * tau), atol=1e-12)  # χ, not R
    np.testing.assert_allclose(v[..., 3], 0.0)


def test_normal_offsets_on_viviani_are_concentric_ground_circles():
    chi, w, h = 4.0, 0.3, 6.0
    t = np.linspace(0, 40, 801)
    offs = np.array([0.0, 0.3, -0.3, 0.6, -0.6])
    lag = np.array([0.0, 0.5, 0.5, 1.0, 1.0])
    tau = t[:, None] - lag
    v = evaluate(make_track("viviani", radius=chi, angular_speed=w, height=h).terms(offs, "normal"), t, lag)[..., 0]
    rad = chi / 2 + offs
    np.testing.assert_allclose(v[..., 0], chi / 2 + rad * np.cos(2 * w * tau), atol=1e-12)
    np.testing.assert_allclose(v[..., 1], rad * np.sin(2 * w * tau), atol=1e-12)
    np.testing.assert_allclose(v[..., 2], h + chi * np.sin(w * tau), atol=1e-12)
    # every drone stays on its circle about (χ/2, 0): horizontal distances are at least |δi − δj|
    ground = np.hypot(v[..., 0] - chi / 2, v[..., 1])
    np.testing.assert_allclose(ground, np.abs(rad) * np.ones_like(ground), atol=1e-12)
    for i in range(5):
        for j in range(i + 1, 5):
            d = np.hypot(v[:, i, 0] - v[:, j, 0], v[:, i, 1] - v[:, j, 1])
            assert d.min() >= abs(offs[i] - offs[j]) - 1e-12
    # the thesis's radius mode lets them meet where cos ωτ = 0 (x = y = 0)
    r = evaluate(make_track("viviani", radius=chi, angular_speed=w, height=h).terms(offs[1:3]), t, np.zeros(2))[..., 0]
    assert np.hypot(r[:, 0, 0] - r[:, 1, 0], r[:, 0, 1] - r[:, 1, 1]).min() < 1e-3


@pytest.mark.parametrize("kind", [k for k in sorted(TRACKS) if k != "viviani" and TRACKS[k].normal_offsets])
def test_normal_equals_radius_where_the_offset_already_keeps_its_distance(kind):
    own = dict(radius=3.0, angular_speed=0.7, height=2.0, climb_rate=0.3, speed=1.3)
    track = make_track(kind, **{k: v for k, v in own.items() if k in track_params(kind)})
    offs = np.array([0.0, 0.4, -0.4])
    a, b = track.terms(offs, "radius"), track.terms(offs, "normal")
    for x, y in ((a.poly, b.poly), (a.cos_amp, b.cos_amp), (a.sin_amp, b.sin_amp)):
        np.testing.assert_array_equal(x, y)


def test_normal_offsets_are_refused_where_they_have_no_exact_form():
    with pytest.raises(InputError) as err:
        make_track("lemniscate").terms(np.zeros(2), "normal")
    assert err.value.field == "formation.offset_mode" and "radius" in err.value.message
    from quadcore import Scenario

    with pytest.raises(InputError) as err:
        Scenario.from_dict({"track": {"kind": "lemniscate"}, "formation": {"offset_mode": "normal"}})
    assert err.value.field == "formation.offset_mode"
    assert "offset_mode" not in Scenario().to_dict()["formation"]  # the default keeps files as they were


def test_other_tracks_shapes():
    t = np.linspace(0, 10, 11)
    lem = evaluate(make_track("lemniscate", radius=2.0, angular_speed=0.5).terms(np.zeros(1)), t)[:, 0, :, 0]
    np.testing.assert_allclose(lem[:, 0], 2 * np.sin(0.5 * t), atol=1e-12)
    np.testing.assert_allclose(lem[:, 1], 2 * np.sin(0.5 * t) * np.cos(0.5 * t), atol=1e-12)
    hel = evaluate(make_track("helix", radius=2.0, angular_speed=0.5, height=1.0, climb_rate=0.2).terms(np.zeros(1)), t)
    np.testing.assert_allclose(hel[:, 0, 2, 0], 1.0 + 0.2 * t, atol=1e-12)
    line = evaluate(make_track("line", speed=1.5, height=2.0).terms(np.array([0.7])), t, np.array([1.0]))
    np.testing.assert_allclose(line[:, 0, 0, 0], 1.5 * (t - 1.0))
    np.testing.assert_allclose(line[:, 0, 1, 0], 0.7)


def test_track_parameters_are_checked():
    with pytest.raises(InputError, match=r"track.radius.*\(0, 500\] m"):
        make_track("circle", radius=0.0)
    with pytest.raises(InputError, match="track.kind"):
        make_track("spiral")
    with pytest.raises(InputError, match="track.angular_speed"):
        make_track("circle", angular_speed=float("inf"))


def test_tracks_own_their_parameters():
    with pytest.raises(InputError) as err:
        make_track("circle", speed=3)
    assert err.value.field == "track.speed" and "radius" in err.value.message
    with pytest.raises(InputError) as err:
        make_track("line", radius=3)
    assert err.value.field == "track.radius"
    assert track_params("line") == ["height", "speed"]
    assert track_params("helix") == ["radius", "angular_speed", "height", "climb_rate"]
    assert make_track("line").to_dict() == {"kind": "line", "height": 3.0, "speed": 1.0}


def test_ranks_and_sides_as_in_the_thesis():
    rank, side = ranks_and_sides(7)
    assert rank.tolist() == [0, 1, 1, 2, 2, 3, 3]
    assert side.tolist() == [0, 1, -1, 1, -1, 1, -1]


def test_formation_offsets():
    v = Formation(shape="v", spacing=0.5, lag=0.4).drone_offsets(5)
    np.testing.assert_allclose(v.lateral, [0, 0.5, -0.5, 1.0, -1.0])
    np.testing.assert_allclose(v.lag, [0, 0.4, 0.4, 0.8, 0.8])
    line = Formation(shape="line", spacing=0.5, lag=0.4).drone_offsets(3)
    np.testing.assert_allclose(line.lag, 0.0)
    hts = Formation(shape="heights", spacing=0.5, lag=0.4, height_step=0.25).drone_offsets(5)
    np.testing.assert_allclose(hts.height, [0, 0.25, 0.25, 0.5, 0.5])
    col = Formation(shape="column", spacing=0.5, lag=0.4).drone_offsets(4)
    np.testing.assert_allclose(col.lateral, 0.0)
    np.testing.assert_allclose(col.lag, [0, 0.4, 0.8, 1.2])
    big = Formation().drone_offsets(1000)
    assert big.n == 1000 and big.lag.max() == pytest.approx(500 * 0.5)
    cus = Formation(shape="custom", offsets=((0, 0, 0), (1.0, 0.2, -0.5))).drone_offsets(2)
    np.testing.assert_allclose(cus.height, [0, -0.5])
    with pytest.raises(InputError, match="formation.offsets.*n_drones = 3"):
        Formation(shape="custom", offsets=((0, 0, 0), (1.0, 0.2, -0.5))).drone_offsets(3)
    with pytest.raises(InputError, match="formation.shape"):
        Formation(shape="diamond")
    with pytest.raises(InputError, match="n_drones"):
        Formation().drone_offsets(0)
