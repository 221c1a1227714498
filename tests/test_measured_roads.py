"""Measured and built roads (mr_suspension_env.roads): the shipped Belgian block against its
hash and its measured facts, track extraction against surfaces whose tracks are known in
closed form, the looped road's seams, the rigid-wheel envelope against its geometry, every
bad input's error, and the env driving a road to its end."""

from __future__ import annotations

import hashlib
import math
import sys

import numpy as np
import pytest
from gymnasium.error import ResetNeeded

from mr_suspension_env import EnvConfig, roads
from mr_suspension_env.env import MRQuarterCarEnv, MRQuarterCarVectorEnv
from mr_suspension_env.roads import registry

pycrg = pytest.importorskip("pycrg")

SHA256 = "cc6c1d8732c743142db06e9cfa87a32674efef4e10c9a6aee5abb94c50729e6a"
SHORT = {"episode_seconds": 0.5}


# -- the shipped Belgian block ----------------------------------------------------------------
def test_the_shipped_belgian_block_is_the_file_with_its_licence():
    data = registry.BELGIAN_BLOCK.read_bytes()
    assert hashlib.sha256(data).hexdigest() == SHA256
    assert len(data) == 1_379_085
    folder = registry.BELGIAN_BLOCK.parent
    assert "Apache License" in (folder / "LICENSE").read_text()
    assert "ASAM OpenCRG" in (folder / "NOTICE").read_text()


def test_the_belgian_block_passes_the_check_and_has_its_grid():
    with pycrg.DataSet.open(registry.BELGIAN_BLOCK, check=True) as ds:
        assert ds.u_range() == pytest.approx((730.0, 740.0), abs=1e-9)
        assert ds.v_range() == pytest.approx((-1.7, 1.7), abs=1e-9)
        assert ds.increments() == pytest.approx((0.01, 0.01), abs=1e-12)
        z = ds.grid().z
    assert z.shape == (1001, 341)
    assert np.isfinite(z).all()
    bb = roads.belgian_block()
    assert bb.heights.shape == (341, 1001) and bb.spacing == pytest.approx(0.01)
    assert bb.lateral_offsets[0] == pytest.approx(-1.7) and bb.lateral_offsets[-1] == 1.7


def test_the_belgian_block_tracks_have_their_measured_roughness():
    """RMS 24 and 23 mm, peak-to-peak 100 and 90 mm at v = +0.75 and -0.75 m, detrended."""
    bb = roads.belgian_block()
    left, right = bb.track(0.75), bb.track(-0.75)
    assert round(1000 * np.sqrt(np.mean(left**2))) == 24
    assert round(1000 * np.sqrt(np.mean(right**2))) == 23
    assert round(1000 * np.ptp(left)) == 100
    assert round(1000 * np.ptp(right)) == 90
    # the raw tracks' correlation is about -0.4; removing each track's own slope (0.30 and
    # 0.41 %) makes it about -0.6
    raw = roads.read_crg(registry.BELGIAN_BLOCK, [-0.75, 0.75], detrend=False)
    assert round(np.corrcoef(raw.heights)[0, 1], 1) == -0.4
    assert round(np.corrcoef(left, right)[0, 1], 1) == -0.6
    for h in raw.heights:
        slope = np.polyfit(raw.distance, h, 1)[0]
        assert 0.0025 < slope < 0.0045


def test_a_damaged_copy_is_refused(tmp_path, monkeypatch):
    bad = tmp_path / "belgian_block.crg"
    data = bytearray(registry.BELGIAN_BLOCK.read_bytes())
    data[-100] ^= 0xFF
    bad.write_bytes(bytes(data))
    monkeypatch.setattr(registry, "BELGIAN_BLOCK", bad)
    registry.belgian_block.cache_clear()
    try:
        with pytest.raises(ValueError, match="sha256"):
            registry.belgian_block()
    finally:
        registry.belgian_block.cache_clear()


# -- tracks of surfaces known in closed form -------------------------------------------------
def _write_crg(path, z, du, v, **kwargs):
    pycrg.write(path, z, du, v, mods={}, **kwargs)
    return path


def test_tracks_of_a_plane_are_the_plane(tmp_path):
    """z = a + b u + c v on a dyadic grid (exact in float32): every track, on and between the
    long sections, is the plane; detrended, it is zero."""
    du, v = 0.25, np.arange(-4, 5) * 0.25
    u = du * np.arange(81)
    a, b, c = 0.25, 2.0**-7, 0.125
    z = a + b * u[:, None] + c * v[None, :]
    path = _write_crg(tmp_path / "plane.crg", z, du, v)
    offsets = [-1.0, -0.3, 0.0, 0.6, 1.0]
    raw = roads.read_crg(path, offsets, detrend=False)
    assert raw.spacing == du
    for k, off in enumerate(offsets):
        np.testing.assert_allclose(raw.heights[k], a + b * u + c * off, rtol=0, atol=1e-12)
    every = roads.read_crg(path, detrend=False)  # all long sections, interpolated between
    np.testing.assert_allclose(every.track(-0.3), a + b * u - 0.3 * c, rtol=0, atol=1e-12)
    flat = roads.read_crg(path, offsets)
    np.testing.assert_allclose(flat.heights, 0.0, rtol=0, atol=1e-12)


def test_detrending_removes_the_reference_lines_slope_and_banking(tmp_path):
    """A grid g(u) on a reference line with slope and banking: detrended, each track is g less
    its own straight line, whatever the slope and banking."""
    du, v = 0.25, np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    u = du * np.arange(201)
    g = 0.015625 * np.round(64 * np.sin(2 * np.pi * u / 7.0)) / 64  # float32-exact values
    z = np.repeat(g[:, None], v.size, axis=1)
    path = _write_crg(tmp_path / "sloped.crg", z, du, v, slope=0.02, banking=0.03)
    track = roads.read_crg(path, [0.5]).track(0.5)
    expected = g - np.polyval(np.polyfit(u, g, 1), u)
    np.testing.assert_allclose(track, expected, rtol=0, atol=1e-9)
    raw = roads.read_crg(path, [0.5], detrend=False).track(0.5)
    assert np.ptp(raw - g) > 0.9  # 2 % over 50 m: the slope was there to remove


def test_a_track_between_long_sections_is_opencrgs_own_evaluation():
    bb = roads.read_crg(registry.BELGIAN_BLOCK, detrend=False)
    with pycrg.DataSet.open(registry.BELGIAN_BLOCK, check=True) as ds:
        u = ds.grid().u
        with ds.create_contact_point() as cp:
            for v in (0.755, -0.7333, 1.6999):
                np.testing.assert_allclose(bb.track(v), cp.uv_to_z_many(u, v), atol=1e-12)


def test_a_profile_returns_one_track_per_lateral_offset():
    h = np.array([[0.0, 0.01, 0.02], [0.02, 0.01, 0.0]])
    p = roads.RoadProfile(h, 0.1, [-0.5, 0.5])
    np.testing.assert_array_equal(p.profile([0.5, -0.5]), h[::-1])
    np.testing.assert_allclose(p.profile([0.0])[0], [0.01, 0.01, 0.01], atol=1e-15)
    sep = p.tracks([0.5, -0.5])
    assert not sep.interpolate and sep.lateral_offsets == (-0.5, 0.5)
    with pytest.raises(ValueError, match=r"lateral_offset must be one of the road's tracks"):
        sep.profile([0.0])
    level = roads.RoadProfile([0.0, 0.01], 0.1)
    assert level.profile([-3.0, 7.0]).shape == (2, 2)  # the same at every lateral position


# -- looping ----------------------------------------------------------------------------------
def test_a_looped_road_has_no_step_at_its_seams():
    spacing, blend = 0.01, 0.5
    s = spacing * np.arange(1001)
    x = 0.02 * np.sin(2 * np.pi * s / 1.37) + 0.01 * np.cos(2 * np.pi * s / 0.29)
    looped = roads.loop(x, spacing, blend, 55.0)
    b, period = 50, 1001 - 50
    assert looped.size == 5501
    np.testing.assert_array_equal(looped[:period], x[:period])  # the first lap as recorded
    np.testing.assert_array_equal(looped[period + b : 2 * period], x[b:period])
    np.testing.assert_array_equal(looped[2 * period : 3 * period], looped[period : 2 * period])
    # each seam steps as the record does from its sample n-b-1 to n-b
    for seam in (period, 2 * period, 3 * period):
        assert looped[seam] - looped[seam - 1] == pytest.approx(x[period] - x[period - 1])
    # inside the crossfade a step is at most the larger of the two blended records' steps,
    # plus the weight's own change times their difference
    dw = 0.5 * (1 - math.cos(math.pi / b))
    bound = np.abs(np.diff(x)).max() + dw * np.ptp(x) * 2
    assert np.abs(np.diff(looped)).max() <= bound


def test_the_looped_passage_keeps_its_lead_in_once():
    road = roads.named_road("belgian_block_loop", 10.0)
    assert road.ending == "loop" and road.lead_in == pytest.approx(20.0)
    covered = road.covering(100.0)
    n = round(road.lead_in / road.spacing)
    surface = roads.belgian_block().track(0.75)
    period = 1001 - 50  # the 0.5 m crossfade at 0.01 m
    np.testing.assert_array_equal(covered[n : n + period], surface[:period])
    lap2, lap3 = covered[n + period : n + 2 * period], covered[n + 2 * period : n + 3 * period]
    np.testing.assert_array_equal(lap2, lap3)
    seam = covered[n + period] - covered[n + period - 1]
    assert seam == pytest.approx(surface[period] - surface[period - 1], abs=1e-15)
    assert covered[n] - covered[n - 1] == pytest.approx(0.0, abs=1e-4)  # the ramp's end


# -- events and the envelope ------------------------------------------------------------------
def test_the_envelope_of_a_step_is_the_wheels_arc():
    spacing, R, H = 0.001, 0.3, 0.05
    s = spacing * np.arange(-600, 601)
    road = np.where(s >= 0, H, 0.0)
    eff = roads.rolling_circle(road, spacing, R)
    before = s < 0
    arc = np.maximum(0.0, H + np.sqrt(np.maximum(R * R - s**2, 0)) - R)
    np.testing.assert_allclose(eff[before], arc[before], atol=1e-12)
    np.testing.assert_allclose(eff[~before], H, atol=1e-12)


def test_a_wheel_drops_little_into_a_flangeway():
    spacing, R = 0.005, 0.3
    road = np.zeros(401)
    road[201:215] = -0.05  # 14 intervals = 70 mm between the edges at samples 200 and 214
    drop = -roads.rolling_circle(road, spacing, R).min()
    assert drop == pytest.approx(R - math.sqrt(R * R - 0.035**2), rel=1e-12)
    assert drop < 0.0021


@pytest.mark.parametrize(
    ("name", "low", "high"),
    [("speed_bump", 0.0, 0.075), ("pothole", -0.05, 0.0), ("kerb", 0.0, 0.1)],
)
def test_events_have_their_dimensions(name, low, high):
    track = roads.named_road(name, 10.0).track()
    assert track.min() == pytest.approx(low, abs=1e-12)
    assert track.max() == pytest.approx(high, abs=1e-12)


def test_the_speed_bump_is_a_round_top_of_its_length():
    bump = roads.speed_bump()
    s, h = bump.distance - 1.0, bump.track()  # 1 m of level road before it
    raised = s[h > 1e-4]
    assert raised[-1] - raised[0] == pytest.approx(3.7, abs=0.06)
    mid = np.argmax(h)
    assert s[mid] == pytest.approx(1.85, abs=0.005)
    # on the convex arc (radius rho) the wheel's centre rides the concentric arc of radius
    # rho + R, and the envelope is that arc less R
    rho, R = (3.7**2 / 4 + 0.075**2) / (2 * 0.075), 0.3
    at = np.abs(s - 1.0).argmin()
    expected = math.sqrt((rho + R) ** 2 - 0.85**2) - (rho - 0.075) - R
    # the envelope tries contact points on the 5 mm grid only, within 2.5 mm of the true
    # one, where the contact height's curvature is 1/R + 1/rho: it is low by at most this
    grid = 0.5 * 0.0025**2 * (1 / R + 1 / rho)
    assert expected - grid <= h[at] <= expected


def test_a_passage_has_its_lead_in_and_run_out():
    speed = 15.0
    road = roads.named_road("belgian_block", speed)
    surface = roads.belgian_block().track(0.75)
    n_in, n_out = round(2.0 * speed / 0.01), round(3.0 * speed / 0.01)
    h = road.track()
    assert h[0] == 0.0
    ramp = h[:n_in]
    assert np.all(np.diff(ramp) * np.sign(surface[0]) >= 0)  # rises monotonically
    np.testing.assert_array_equal(h[n_in : n_in + 1001], surface)
    assert np.all(h[-n_out:] == surface[-1])


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_heights_are_refused(bad):
    h = np.zeros(10)
    h[3] = bad
    with pytest.raises(ValueError, match="heights must hold only finite numbers"):
        roads.RoadProfile(h, 0.1)


def test_a_profile_in_millimetres_is_refused():
    mm = 1000 * roads.belgian_block().track(0.75)
    with pytest.raises(ValueError, match="looks like millimetres"):
        roads.RoadProfile(mm, 0.01)
    roads.RoadProfile(mm / 1000, 0.01)
    hill = 5.0 * np.sin(np.linspace(0, np.pi, 2001))  # 5 m over 2 km, 2.5 mm per 1 m step
    with pytest.raises(ValueError, match="max_deviation"):
        roads.RoadProfile(hill, 1.0)
    roads.RoadProfile(hill, 1.0, max_deviation=10.0)


def test_a_step_the_tire_cannot_follow_is_refused():
    h = np.zeros(20)
    h[10:] = 0.25
    with pytest.raises(ValueError, match=r"0.25 m between the samples at 0.9 and 1 m.*max_step"):
        roads.RoadProfile(h, 0.1)
    h[10:] = 0.15  # a kerb: accepted
    roads.RoadProfile(h, 0.1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"heights": [0.0]}, "heights must be a 1-D array of >= 2"),
        ({"spacing": 0.0}, "spacing must be > 0"),
        ({"heights": np.zeros((2, 5))}, "lateral_offsets must give the position"),
        ({"heights": np.zeros((2, 5)), "lateral_offsets": [0.5]}, "one position per track"),
        ({"heights": np.zeros((2, 5)), "lateral_offsets": [0.5, 0.5]}, "strictly increasing"),
        ({"ending": "wrap"}, "ending must be one of"),
        ({"ending": "loop", "blend": 5.0}, "blend must span 1 to"),
        ({"default_offset": 2.0, "heights": np.zeros((2, 5)), "lateral_offsets": [0, 1]}, "<= 1"),
    ],
)
def test_bad_profile_arguments_name_the_parameter(kwargs, match):
    args = {"heights": np.zeros(5), "spacing": 0.1, **kwargs}
    with pytest.raises(ValueError, match=match):
        roads.RoadProfile(args.pop("heights"), args.pop("spacing"), **args)


def test_a_crg_road_without_pycrg_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pycrg", None)
    with pytest.raises(ImportError, match=r'pip install "mr_suspension_env\[roads\]"'):
        roads.read_crg(registry.BELGIAN_BLOCK)


def test_an_offset_outside_the_crg_surface_is_refused():
    with pytest.raises(ValueError, match=r"lateral_offsets must be >= -1.7 and <= 1.7 m"):
        roads.read_crg(registry.BELGIAN_BLOCK, [0.0, 2.0])


# -- CSV --------------------------------------------------------------------------------------
def _csv(tmp_path, text):
    path = tmp_path / "road.csv"
    path.write_text(text)
    return path


def test_a_csv_profile_is_read_with_its_units(tmp_path):
    rows = "\n".join(f"{0.05 * k:.2f},{k % 7},{-(k % 5)}" for k in range(40))
    path = _csv(tmp_path, f"# two tracks\ndistance_m,right_mm,left_mm\n{rows}\n")
    p = roads.read_csv(path, lateral_offsets=[-0.75, 0.75])
    assert p.spacing == pytest.approx(0.05) and not p.interpolate
    k = np.arange(40)
    np.testing.assert_allclose(p.track(-0.75), (k % 7) / 1000, atol=1e-15)
    np.testing.assert_allclose(p.track(0.75), -(k % 5) / 1000, atol=1e-15)
    timed = _csv(tmp_path, "time_s,height_m\n" + "\n".join(f"{0.01 * k},{0.001 * k}" for k in k))
    p = roads.read_csv(timed, speed=20.0)
    assert p.spacing == pytest.approx(0.2)
    np.testing.assert_allclose(p.track(), 0.001 * k, atol=1e-15)


def test_a_csv_gap_is_refused_or_bridged_linearly(tmp_path):
    x = np.r_[np.arange(10) * 0.1, 1.5 + np.arange(10) * 0.1]
    h = 0.01 * np.sin(x)
    rows = "\n".join(f"{a:.17g},{b:.17g}" for a, b in zip(x, h, strict=True))
    path = _csv(tmp_path, "distance_m,h_m\n" + rows)
    with pytest.raises(ValueError, match="not uniform.*resample=True"):
        roads.read_csv(path)
    p = roads.read_csv(path, resample=True)
    grid = 0.1 * np.arange(25)
    np.testing.assert_allclose(p.track(), np.interp(grid, x, h), atol=1e-15)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("0.0,0.1\n0.1,0.2\n", "a header row is required"),
        ("x,h_m\n0,0\n1,0\n", "first column must be 'distance_m' or 'time_s'"),
        ("distance_m,h\n0,0\n1,0\n", "must state its unit"),
        ("distance_m,h_m\n0,0\n0.2,0\n0.1,0\n", "must increase strictly"),
        ("distance_m,h_m\n0,0\n0.1,nan\n0.2,0\n", "heights must hold only finite"),
        ("distance_m,h_m\n0,0\n0.1,abc\n", "not a number"),
        ("time_s,h_m\n0,0\n0.1,0\n", "needs the speed"),
        ("distance_m,a_m,b_m\n0,0,0\n0.1,0,0\n", "need lateral_offsets"),
    ],
)
def test_bad_csv_files_are_refused_with_the_reason(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        roads.read_csv(_csv(tmp_path, text))


# -- the env ---------------------------------------------------------------------------------
def test_the_env_drives_a_passage_to_its_end():
    speed = 20.0
    env = MRQuarterCarEnv(road="belgian_block", speed=speed)
    road = roads.named_road("belgian_block", speed)
    periods = math.floor(road.length / (speed * 0.005) + 1e-9)  # 110 m: 1100 periods
    assert periods == 1100
    obs, info = env.reset(seed=3)
    seen, n, truncated = [info["road"]], 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step([1500.0])
        assert np.isfinite(obs).all() and np.isfinite(reward) and not terminated
        seen.append(info["road"])
        n += 1
    assert n == periods
    distance = speed * 0.005 * np.arange(n + 1)
    np.testing.assert_allclose(seen, np.interp(distance, road.distance, road.track()), atol=1e-15)
    with pytest.raises(ResetNeeded):
        env.step([0.0])


def test_a_looped_road_lasts_the_episode_and_options_last_one_episode():
    env = MRQuarterCarEnv(episode_seconds=6.0, speed=20.0)
    env.reset(seed=0, options={"road": "belgian_block_loop", "lateral_offset": -0.75})
    steps = 0
    while not env.step([0.0])[3]:
        steps += 1
    assert steps + 1 == 1200
    env.reset(seed=0)
    fresh = MRQuarterCarEnv(episode_seconds=6.0, speed=20.0)
    fresh.reset(seed=0)
    for _ in range(20):  # back on the random road, as a fresh env
        a, b = env.step([500.0]), fresh.step([500.0])
        assert np.array_equal(a[0], b[0])


def test_the_vector_env_truncates_each_car_where_its_road_ends():
    envs = MRQuarterCarVectorEnv(2, road="speed_bump", speed=14.0)
    envs.reset(seed=0)
    length = roads.named_road("speed_bump", 14.0).length
    periods = math.floor(length / (14.0 * 0.005) + 1e-9)
    for t in range(periods):
        *_, truncated, _ = envs.step(np.zeros((2, 1)))
        assert truncated.all() == (t == periods - 1)
    obs, reward, *_ = envs.step(np.zeros((2, 1)))  # next-step autoreset: on the bump again
    assert np.all(reward == 0.0) and np.all(obs == 0.0)


def test_env_road_arguments_are_checked_by_name():
    with pytest.raises(ValueError, match=r"road must be one of \['belgian_block'"):
        EnvConfig(road="cobbles")
    with pytest.raises(TypeError, match="road must be None, a RoadProfile"):
        EnvConfig(road=np.zeros(10))
    env = MRQuarterCarEnv(**SHORT)
    with pytest.raises(ValueError, match="road and road_profile cannot be given together"):
        env.reset(options={"road": "kerb", "road_profile": np.zeros(200), "road_spacing": 0.1})
    with pytest.raises(ValueError, match="lateral_offset needs a road"):
        env.reset(options={"lateral_offset": 0.75})
    with pytest.raises(ValueError, match="lateral_offset must be one of the road's tracks"):
        env.reset(options={"road": "belgian_block", "lateral_offset": 0.0})
    short = roads.RoadProfile([0.0, 0.0], 0.05)
    with pytest.raises(ValueError, match="less than one control period"):
        env.reset(options={"road": short})


# -- the published benchmark (slow tier) ------------------------------------------------------
def _published(scenario: str) -> dict[str, list[str]]:
    """The rows of the table under ``### <scenario> m/s`` in docs/roads.md."""
    from pathlib import Path

    lines = (Path(__file__).resolve().parents[1] / "docs" / "roads.md").read_text().splitlines()
    start = lines.index(f"### {scenario} m/s") + 4  # heading, blank, header, rule
    rows = {}
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["belgian_block 20", "speed_bump 8", "level_crossing 14"])
def test_the_published_measured_road_table_is_reproduced(scenario):
    """Every baseline's row of the published table, recomputed and printed as it prints (the
    bound's and the generalist's rows are not recomputed here: ``python -m
    benchmarks.measured_roads`` does)."""
    from agents import all_baselines
    from agents.evaluation.episodes import run_episode
    from benchmarks import measured_roads as bench

    case = next(c for c in bench.scenarios() if c["name"] == scenario)
    published = _published(scenario)
    for name, policy in all_baselines().items():
        row = bench.measures(run_episode(policy, 1, 0, **case["env"]), case["skip"])
        printed = [fmt.format(row[k]).strip() for k, _, fmt in bench.COLUMNS]
        assert printed == published[name], name
