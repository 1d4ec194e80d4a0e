"""The estimation map: its cells, its paired statistics, its reproducibility and its script."""

import json

import numpy as np
import pytest
from script_loading import load_script

from controllers.f15 import ExcitationSAS, F15EstimationModel, Manoeuvre
from controllers.f15.sweep import (
    AIR_DATA,
    MAP_CELLS,
    Cell,
    ScaledStartF15Env,
    _cell_setup,
    paired_divergences,
    paired_rmse_ratio,
    run_map,
    run_seed,
    summarise_cell,
)
from tether_env.envs.f15_fault import F15FaultEnv
from tether_env.physics.f15 import euler_from_quaternion
from tether_env.physics.f15_sensors import sensor_layout

_DEG = np.pi / 180.0


def test_the_design_is_two_three_by_three_maps_through_todays_cell():
    assert len(MAP_CELLS) == 17 == len(set(MAP_CELLS))
    assert Cell() in MAP_CELLS
    assert all(Cell.from_name(c.name) == c for c in MAP_CELLS)
    with pytest.raises(ValueError, match="unknown level"):
        Cell(fault="stuck")


def test_scaled_start_multiplies_the_environments_own_perturbation():
    base = F15FaultEnv(episode_time=1.0)
    base.reset(seed=5)
    x1 = base.x.copy()
    ones = ScaledStartF15Env(1.0, episode_time=1.0)
    ones.reset(seed=5)
    np.testing.assert_array_equal(ones.x, x1)
    scaled = ScaledStartF15Env(3.0, episode_time=1.0)
    scaled.reset(seed=5)
    trim = base.trim.x
    for rows in (slice(3, 6), slice(10, 13)):
        np.testing.assert_allclose(scaled.x[rows] - trim[rows], 3 * (x1[rows] - trim[rows]))
    np.testing.assert_array_equal(scaled.x[:3], trim[:3])
    angles = [np.array(euler_from_quaternion(x[6:10]))[:2, 0] for x in (x1, scaled.x, trim)]
    np.testing.assert_allclose(angles[1] - angles[2], 3 * (angles[0] - angles[2]), atol=1e-12)


def test_the_filters_prior_is_scaled_with_the_start():
    env, model, _, _ = _cell_setup(Cell(uncertainty="10x"), 1.0, (0.5, 0.5))
    today = F15EstimationModel(env.plant, env.config["sensors"], env.trim, dt=env.dt)
    np.testing.assert_allclose(model.augmented.P0, 100.0 * today.augmented.P0)
    for kind in ("srukf", "ekf"):
        np.testing.assert_allclose(model.make_filter(kind).P, 100.0 * today.augmented.P0)


def test_air_data_filters_read_the_air_data_channels_of_the_full_suite():
    env, model, sensors, columns = _cell_setup(Cell(sensors="air_data"), 1.0, (0.5, 0.5))
    assert model.sensor_names == AIR_DATA
    layout = sensor_layout(env.config["sensors"])
    expected = np.concatenate([np.arange(99)[layout[name]] for name in AIR_DATA])
    np.testing.assert_array_equal(columns, expected)
    assert [env.config["sensors"][i].name for i in sensors] == list(AIR_DATA)


def test_manoeuvre_schedule():
    env = F15FaultEnv(episode_time=1.0)
    suite = env.config["sensors"]
    today = ExcitationSAS(env.plant, env.trim, suite)
    assert today.manoeuvre == Manoeuvre()
    large = ExcitationSAS(env.plant, env.trim, suite, manoeuvre=Manoeuvre(4.0, 8.0, 20.0, 45.0))
    for t, stab, aileron in ((0.6, 1.0, 0.0), (1.2, -1.0, 0.0), (2.7, 0.0, 2.0), (7.3, 0.0, -2.0)):
        np.testing.assert_allclose(today.doublets(t), np.array([stab, aileron]) * _DEG)
        np.testing.assert_allclose(large.doublets(t), 4 * np.array([stab, aileron]) * _DEG)
    assert today.pull(1.0) == (0.0, 0.0)
    np.testing.assert_allclose(large.pull(4.6), np.array([20.0, 45.0]) * _DEG)
    assert large.pull(2.1) == (0.0, 0.0)


def test_paired_ratio_against_closed_forms_and_a_second_bootstrap():
    rng = np.random.default_rng(1)
    sse_b = rng.gamma(2.0, 1.0, 20)
    exact = paired_rmse_ratio(4.0 * sse_b, sse_b, np.full(20, 50))
    assert exact["ratio"] == pytest.approx(2.0) and exact["ci95"] == pytest.approx([2.0, 2.0])
    sse_a = sse_b * rng.lognormal(0.0, 0.2, 20)
    entry = paired_rmse_ratio(sse_a, sse_b, np.full(20, 50))
    assert entry["ratio"] == pytest.approx(np.sqrt(sse_a.sum() / sse_b.sum()), rel=1e-14)
    # A plain numpy bootstrap over the seeds, both filters resampled together.
    picks = rng.integers(20, size=(20_000, 20))
    draws = np.sqrt(sse_a[picks].sum(axis=1) / sse_b[picks].sum(axis=1))
    low, high = np.percentile(draws, [2.5, 97.5])
    width = high - low
    assert entry["ci95"][0] == pytest.approx(low, abs=0.1 * width)
    assert entry["ci95"][1] == pytest.approx(high, abs=0.1 * width)
    assert paired_rmse_ratio([], [], [])["ratio"] is None


def test_paired_divergence_test_is_the_exact_sign_test():
    only_reference = [False] * 6 + [False] * 4
    reference = [True] * 6 + [False] * 4
    result = paired_divergences(only_reference, reference)
    assert result["p_value"] == pytest.approx(2 * 0.5**6) and result["winner"] == "ours"
    result = paired_divergences([False] * 5, [True] * 5)
    assert result["p_value"] == pytest.approx(2 * 0.5**5) and result["winner"] is None
    assert paired_divergences([True, True], [True, True])["winner"] is None


def test_a_cell_is_reproducible_from_its_seeds():
    """A reduced cell (2 seeds of 7 s, the fault at 1-1.5 s) twice, from a fresh setup."""
    cell = Cell(uncertainty="3x")

    def figures():
        _cell_setup.cache_clear()
        return summarise_cell(cell, [run_seed(cell, s, 7.0, (1.0, 1.5)) for s in (0, 1)])

    first, second = figures(), figures()
    assert json.dumps(first) == json.dumps(second)
    assert first["seeds"] == [0, 1] and first["flights_lost"] == 0
    for kind in ("srukf", "srukf_small_alpha"):
        assert first["ratios"][kind]["k_stabilator_left"]["ratio"] is not None
    assert first["filters"]["ekf"]["t_detect_s"]["missed"] == 0


def test_script_writes_json_plots_and_page(tmp_path, capsys):
    page, plots = tmp_path / "map.md", tmp_path / "plots"
    load_script("estimation_map.py").main(
        ["--cells", "today/doublets/full/locked", "--seeds", "2", "--episode-time", "1",
         "--onset", "0.5", "0.5", "--json", "--plot", str(plots), "--page", str(page)]
    )  # fmt: skip
    document = json.loads(capsys.readouterr().out)
    cell = document["cells"]["today/doublets/full/locked"]
    assert cell["seeds"] == [0, 1]
    assert set(cell["ratios"]) == {"srukf", "srukf_small_alpha"}
    assert len(list(plots.glob("map_*.png"))) == 5
    text = page.read_text()
    assert text.startswith("# F-15 estimation map") and "- command: `python" in text
    assert "map_alpha_deg" in text


def test_the_map_does_not_depend_on_the_number_of_workers():
    cells, seeds = [Cell(), Cell(fault="hard_over")], [0, 1]
    one = run_map(cells, seeds, 1, 0.6, (0.3, 0.3))
    two = run_map(cells, seeds, 2, 0.6, (0.3, 0.3))
    assert list(two) == [c.name for c in cells]
    assert json.dumps(one) == json.dumps(two)


def test_the_filters_take_the_process_noise_given(tmp_path):
    env, default, _, _ = _cell_setup(Cell(), 1.0, (0.5, 0.5))
    std = 2.0 * np.sqrt(np.diag(default.augmented.Q))
    _, noisy, _, _ = _cell_setup(Cell(), 1.0, (0.5, 0.5), tuple(std))
    np.testing.assert_allclose(noisy.augmented.Q, 4.0 * default.augmented.Q)
    missing = tmp_path / "noise.json"
    missing.write_text(json.dumps({"B": {"process_std": std.tolist()}}))
    with pytest.raises(SystemExit):
        load_script("estimation_map.py").main(["--noise-row", "A", "--noise-file", str(missing)])


def test_the_script_judges_detection_with_the_noise_rows_threshold(tmp_path, capsys):
    """A noise row tuned with a detection threshold lends it to the map; a row without one
    gets the default."""
    from controllers.f15.estimation import DEFAULT_PROCESS_STD
    from controllers.f15.flights import DETECTION_THRESHOLD

    noise = tmp_path / "noise.json"
    std = DEFAULT_PROCESS_STD.tolist()
    noise.write_text(
        json.dumps(
            {"A": {"process_std": std, "detection": {"threshold": 0.8}}, "B": {"process_std": std}}
        )
    )
    for row, expected in (("A", 0.8), ("B", DETECTION_THRESHOLD)):
        load_script("estimation_map.py").main(
            ["--cells", "today/doublets/full/locked", "--seeds", "1", "--episode-time", "1",
             "--onset", "0.5", "0.5", "--noise-row", row, "--noise-file", str(noise), "--json"]
        )  # fmt: skip
        out = capsys.readouterr()
        assert json.loads(out.out)["detection_threshold"] == expected
        assert f"below {expected:g})" in out.err
