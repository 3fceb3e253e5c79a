"""The sweep's figures from synthetic tables: the cells' numbers, and PNG files that show something."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quadii.sweep import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MASS = "true_vehicle.mass_kg.scale"
DELAY = "sensing.delay_s"
GUST = "disturbance.gust_torque.gain"


def _rows(keys: dict[str, list[object]], seeds: int = 3, *, as_text: bool = False) -> list[dict[str, object]]:
    """A table over the product of ``keys`` x laws x seeds: nominal's RMS grows with every value,
    I&I's is 10x smaller; nominal diverges at the largest first-key value."""
    rng = np.random.default_rng(4)
    grid: list[dict[str, object]] = [{}]
    for k, values in keys.items():
        grid = [{**g, k: v} for g in grid for v in values]
    rows: list[dict[str, object]] = []
    first = next(iter(keys), None)
    for point in grid:
        for law in ("ii", "nominal"):
            for seed in range(seeds):
                scale = 1.0 + sum(float(str(v)) for v in point.values() if not isinstance(v, str))
                rms = scale * (0.002 if law == "ii" else 0.02) * float(rng.uniform(0.8, 1.2))
                diverged = law == "nominal" and first is not None and point[first] == keys[first][-1]
                row: dict[str, object] = {"run": len(rows), "law": law, "seed": seed, **point,
                                          "rms_xy_m": 4.0 if diverged else rms, "diverged": diverged}
                rows.append({k: (str(v).lower() if isinstance(v, bool) else str(v)) if as_text else v
                             for k, v in row.items()})
    return rows


def _assert_pngs(paths: list[Path], names: list[str]) -> None:
    import matplotlib.image

    assert sorted(p.name for p in paths) == sorted(names)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE, f"{p.name} is not a PNG"
        pixels = matplotlib.image.imread(p)
        assert pixels.shape[0] > 100 and pixels.shape[1] > 100
        assert float(np.std(pixels[..., :3])) > 0.01, f"{p.name} is blank"


def test_two_keys_draw_the_maps_and_the_distribution(tmp_path: Path) -> None:
    rows = _rows({MASS: [0.8, 1.3, 1.8], DELAY: [0.0, 0.03], GUST: [0.0, 5.0]})
    paths = plots.write_plots(rows, [MASS, DELAY, GUST], tmp_path / "plots")
    _assert_pngs(paths, ["rms_xy_map.png", "divergence_map.png", "rms_xy_distribution.png"])
    assert all(p.parent == tmp_path / "plots" for p in paths)


def test_a_cell_pools_seeds_and_the_other_keys_with_diverged_runs_as_infinite() -> None:
    rows = _rows({MASS: [0.8, 1.8], DELAY: [0.0, 0.03], GUST: [0.0, 5.0]})
    x = plots.key_axis(MASS, [r[MASS] for r in rows])
    y = plots.key_axis(DELAY, [r[DELAY] for r in rows])
    median, rate = plots.grid(rows, "ii", (x, y))
    assert median.shape == (2, 2)
    for i, m in enumerate((0.8, 1.8)):
        for j, d in enumerate((0.0, 0.03)):
            cell = [float(str(r["rms_xy_m"])) for r in rows if r["law"] == "ii" and r[MASS] == m and r[DELAY] == d]
            assert len(cell) == 3 * 2                       # 3 seeds x 2 gust gains
            assert median[i, j] == float(np.median(cell))
    assert not rate.any()
    n_median, n_rate = plots.grid(rows, "nominal", (x, y))
    assert np.isinf(n_median[1]).all() and np.isfinite(n_median[0]).all()
    np.testing.assert_array_equal(n_rate, [[0.0, 0.0], [1.0, 1.0]])


def test_one_key_draws_lines_instead_of_maps(tmp_path: Path) -> None:
    paths = plots.write_plots(_rows({DELAY: [0.0, 0.02, 0.05]}), [DELAY], tmp_path)
    _assert_pngs(paths, ["rms_xy_line.png", "divergence_line.png", "rms_xy_distribution.png"])


def test_no_key_draws_only_the_distribution(tmp_path: Path) -> None:
    paths = plots.write_plots(_rows({}, seeds=10), [], tmp_path)
    _assert_pngs(paths, ["rms_xy_distribution.png"])


def test_the_csv_text_and_categorical_values_plot_too(tmp_path: Path) -> None:
    rows = _rows({"autopilot": ["px4", "ardupilot"], DELAY: [0.0, 0.03]}, as_text=True)
    assert rows[0]["diverged"] in ("true", "false") and isinstance(rows[0]["rms_xy_m"], str)
    paths = plots.write_plots(rows, ["autopilot", DELAY], tmp_path)
    _assert_pngs(paths, ["rms_xy_map.png", "divergence_map.png", "rms_xy_distribution.png"])
    axis = plots.key_axis("autopilot", [r["autopilot"] for r in rows])
    assert axis.labels == ("ardupilot", "px4") and axis.centers is None


def test_sampled_keys_are_binned(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    rows = [{**r, MASS: float(rng.uniform(0.8, 1.8)), DELAY: float(rng.uniform(0.0, 0.05))}
            for r in _rows({}, seeds=60)]
    axis = plots.key_axis(MASS, [r[MASS] for r in rows])
    assert axis.edges is not None and len(axis.labels) == plots.BINS
    top = max(float(str(r[MASS])) for r in rows)
    assert axis.index(top) == plots.BINS - 1 and axis.index(axis.edges[0]) == 0
    counts = np.bincount([axis.index(r[MASS]) for r in rows], minlength=plots.BINS)
    assert counts.sum() == len(rows) and counts.min() > 0
    paths = plots.write_plots(rows, [MASS, DELAY], tmp_path)
    _assert_pngs(paths, ["rms_xy_map.png", "divergence_map.png", "rms_xy_distribution.png"])


def test_a_law_that_always_diverged_still_plots(tmp_path: Path) -> None:
    rows = _rows({MASS: [1.0, 1.5], DELAY: [0.0]})
    for r in rows:
        if r["law"] == "nominal":
            r["diverged"], r["rms_xy_m"] = True, math.nan
    paths = plots.write_plots(rows, [MASS, DELAY], tmp_path)
    _assert_pngs(paths, ["rms_xy_map.png", "divergence_map.png", "rms_xy_distribution.png"])


def test_i_and_i_comes_first(tmp_path: Path) -> None:
    rows = [r for r in _rows({DELAY: [0.0]}) if r["law"] == "nominal"] + \
           [r for r in _rows({DELAY: [0.0]}) if r["law"] == "ii"]
    assert plots.laws_of(rows) == ["ii", "nominal"]


def test_a_row_without_a_varied_key_is_an_error(tmp_path: Path) -> None:
    rows = _rows({DELAY: [0.0]})
    with pytest.raises(ValueError, match=r"run 0 has no column true_vehicle\.mass_kg\.scale"):
        plots.write_plots(rows, [MASS], tmp_path)
