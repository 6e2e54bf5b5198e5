"""Chapter 3 analysis: thesis numbers, tables, PCA, MANOVA (by statsmodels) and figures. Fast but for
the MANOVA's level under the null (3,000 statsmodels tests), which `make test-slow` runs."""

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from experiments.chapter3 import analysis
from experiments.chapter3 import thesis_numbers as tn
from tests.thesis_text import parse_cell, printed_rows, thesis_lines

PNG = b"\x89PNG\r\n\x1a\n"


# --- Thesis numbers -----------------------------------------------------------------------
def _check_cell(cell, where, std_may_be_none=False):
    assert isinstance(cell, tuple) and len(cell) == 2, where
    mean, std = cell
    assert isinstance(mean, float), where
    if std is None:
        assert std_may_be_none, f"{where}: std None"
    else:
        assert isinstance(std, float) and std >= 0, where


def test_table_3_1_keys_and_cells():
    assert tuple(tn.TABLE_3_1) == tn.ENVS
    for env, rows in tn.TABLE_3_1.items():
        assert tuple(rows) == tn.ENV_METRICS[env], env
        for metric, row in rows.items():
            assert tuple(row) == tn.ALGORITHMS, (env, metric)
            for algo, cell in row.items():
                if env == "waterworld" and algo == "maac":
                    assert cell is None  # NA: MAAC has no continuous actions
                else:
                    _check_cell(cell, (env, metric, algo))


@pytest.mark.parametrize("table", [tn.TABLE_3_2, tn.TABLE_3_3], ids=["3.2", "3.3"])
def test_scaling_tables_keys_and_cells(table):
    assert tuple(table) == tn.N_AGENTS
    for n, rows in table.items():
        assert tuple(rows) == tn.SCALING_METRICS
        for metric, row in rows.items():
            assert tuple(row) == tn.ALGORITHMS
            for algo, cell in row.items():
                _check_cell(cell, (n, metric, algo))


def test_table_3_4_keys_and_cells():
    assert tuple(tn.TABLE_3_4) == tn.ENVS
    for env, rows in tn.TABLE_3_4.items():
        assert tuple(rows) == tn.ENV_METRICS[env], env
        for metric, row in rows.items():
            assert tuple(row) == tn.VARIANTS
            for variant, cell in row.items():
                bare = (env, metric, variant) == ("waterworld", "return", "no_write")
                _check_cell(cell, (env, metric, variant), std_may_be_none=bare)
                assert (cell[1] is None) == bare
            # The full model's column is table 3.1's MD-MADDPG column.
            assert row["md_maddpg"] == tn.TABLE_3_1[env][metric]["md_maddpg"]
    assert tn.TABLE_3_4["waterworld"]["return"]["no_write"] == (21.95, None)


def test_table_3_5_keys_and_cells():
    assert tuple(tn.TABLE_3_5) == tn.ENVS
    for env, rows in tn.TABLE_3_5.items():
        assert tuple(rows) == tn.ENV_METRICS[env]
        for metric, cell in rows.items():
            _check_cell(cell, (env, metric))


def test_label_and_name_maps_cover_every_key():
    assert set(tn.ALGORITHM_LABELS) == set(tn.ALGORITHMS) and set(tn.VARIANT_LABELS) == set(tn.VARIANTS)
    assert set(tn.ENV_LABELS) == set(tn.ENVS) == set(tn.ENV_METRIC_NAMES)
    for env, metrics in tn.ENV_METRICS.items():
        assert set(metrics) <= set(tn.METRIC_LABELS)
        assert set(tn.ENV_METRIC_NAMES[env]) == set(metrics)


def _printed_table(lines, caption):
    """The markdown rows just above the line that starts with `caption`, as
    [(first column, metric label, [cells])], the first column carried over blank rows."""
    rows, first = [], None
    for fields in printed_rows(lines, caption):
        first = fields[0] or first
        rows.append((first, fields[1], fields[2:]))
    return rows


def test_transcription_matches_the_thesis_text():
    lines = thesis_lines()
    env_key = {label: env for env, label in tn.ENV_LABELS.items()} | {"PO-CN": "po_cn"}
    metric_key = {label: metric for metric, label in tn.METRIC_LABELS.items()}
    checked = 0
    for caption, table, columns, key in [
        ("Table 3.1:", tn.TABLE_3_1, tn.ALGORITHMS, env_key.__getitem__),
        ("Table 3.2:", tn.TABLE_3_2, tn.ALGORITHMS, int),
        ("Table 3.3:", tn.TABLE_3_3, tn.ALGORITHMS, int),
        ("Table 3.4:", tn.TABLE_3_4, tn.VARIANTS, env_key.__getitem__),
        ("Table 3.5:", tn.TABLE_3_5, None, env_key.__getitem__),
    ]:
        rows = _printed_table(lines, caption)
        stored_rows = sum(len(v) for v in table.values())
        assert len(rows) == stored_rows, caption
        for first, metric_label, cells in rows:
            stored = table[key(first)][metric_key[metric_label]]
            if columns is None:
                assert [parse_cell(c) for c in cells] == [stored], (caption, first, metric_label)
            else:
                assert [parse_cell(c) for c in cells] == [stored[c] for c in columns], (caption, first, metric_label)
            checked += len(cells)
    assert checked == 16 * 5 + 12 * 5 * 2 + 16 * 4 + 16


# --- Tables -------------------------------------------------------------------------------
def test_markdown_table_cells():
    thesis = {
        "cn": {"return": {"maddpg": (-2.30, 0.11), "md_maddpg": (-2.27, 0.10)}, "distance": {"maddpg": (0.15, 0.051)}},
        "waterworld": {"return": {"maddpg": (262.29, 141.07), "maac": None, "md_maddpg": (21.95, None)}},
    }
    results = {"cn": {"return": {"maddpg": (-2.5, 0.123)}}, "waterworld": {"return": {"md_maddpg": (3.0, 1.0)}}}
    text = analysis.markdown_table(
        results,
        thesis,
        ["maddpg", "maac", "md_maddpg"],
        ["return", "distance"],
        env_labels={"cn": "CN", "waterworld": "Waterworld"},
        metric_labels={"return": "Reward"},
        algorithm_labels={"maddpg": "MADDPG"},
    )
    lines = text.strip().splitlines()
    assert lines[0] == "| Environment | Metric | MADDPG | maac | md_maddpg |"
    assert lines[1] == "|---|---|---:|---:|---:|"
    assert lines[2] == "| CN | Reward | -2.50 ± 0.12 (-2.30 ± 0.11) | — | — (-2.27 ± 0.10) |"
    assert lines[3] == "|  | distance | — (0.15 ± 0.051) | — | — |"
    assert lines[4] == "| Waterworld | Reward | — (262.29 ± 141.07) | NA | 3.00 ± 1.00 (21.95) |"
    assert len(lines) == 5  # Waterworld has no distance row in either table


def test_comparison_cell_cases():
    assert analysis.comparison_cell((1.0, 0.5), None, True) == "1.00 ± 0.50 (NA)"
    assert analysis.comparison_cell(None, None, True) == "NA"
    assert analysis.comparison_cell((1.0, None), None, False) == "1.00"
    assert analysis.comparison_cell((1.23456, 0.5), (-16.0, 0.1), True, decimals=3) == "1.235 ± 0.500 (-16.000 ± 0.100)"


def test_markdown_table_for_every_thesis_table():
    empty = analysis.markdown_table(
        None, tn.TABLE_3_1, tn.ALGORITHMS, None, tn.ENV_LABELS, tn.METRIC_LABELS, tn.ALGORITHM_LABELS
    ).splitlines()
    assert len(empty) == 2 + 16
    assert empty[2] == (
        "| CN | Reward | — (-2.30 ± 0.11) | — (-2.29 ± 0.10) | — (-2.70 ± 0.26) | — (-4.72 ± 1.35) | — (-2.27 ± 0.10) |"
    )
    assert "| NA |" in empty[-1]

    scaling = analysis.markdown_table(
        {4: {"return": {"md_maddpg": (-6.0, 0.5)}}},
        tn.TABLE_3_2,
        tn.ALGORITHMS,
        tn.SCALING_METRICS,
        metric_labels=tn.METRIC_LABELS,
        row_header="# agents",
    ).splitlines()
    assert scaling[0].startswith("| # agents | Metric |") and len(scaling) == 2 + 12
    assert scaling[5].startswith("| 4 | Reward |") and scaling[5].endswith("| -6.00 ± 0.50 (-6.12 ± 0.52) |")

    noise = analysis.markdown_table(
        {"cn": {"return": (-3.0, 0.2)}},
        tn.TABLE_3_5,
        None,
        env_labels=tn.ENV_LABELS,
        metric_labels=tn.METRIC_LABELS,
        algorithm_labels={None: "MD-MADDPG - noise"},
    ).splitlines()
    assert noise[0] == "| Environment | Metric | MD-MADDPG - noise |"
    assert noise[2] == "| CN | Reward | -3.00 ± 0.20 (-2.28 ± 0.10) |"
    assert len(noise) == 2 + 16

    ablation = analysis.markdown_table(None, tn.TABLE_3_4, tn.VARIANTS, tn.ENV_METRICS, tn.ENV_LABELS, tn.METRIC_LABELS)
    assert "— (21.95) |" in ablation


# --- PCA ----------------------------------------------------------------------------------
def test_pca_recovers_a_planted_signal():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 200)
    signal = np.sin(6 * t) + t
    x = np.outer(signal, rng.normal(size=32)) + 3.0 + 1e-3 * rng.normal(size=(200, 32))
    components, explained = analysis.principal_components(x, k=3)
    assert components.shape == (200, 3) and explained.shape == (3,)
    assert explained[0] > 0.9 and np.all(np.diff(explained) <= 0) and explained.sum() <= 1 + 1e-12
    assert np.all(components.min(axis=0) == 0.0) and np.all(components.max(axis=0) == 1.0)
    assert abs(np.corrcoef(components[:, 0], signal)[0, 1]) > 0.999
    # Deterministic, and the axes of `fit` are used when given.
    again, _ = analysis.principal_components(x.copy(), k=3)
    np.testing.assert_array_equal(components, again)
    fitted, explained_fit = analysis.principal_components(x[:50], k=3, fit=x)
    np.testing.assert_allclose(explained_fit, explained)
    assert abs(np.corrcoef(fitted[:, 0], signal[:50])[0, 1]) > 0.999


def test_pca_constant_and_low_rank_data_give_no_nans():
    components, explained = analysis.principal_components(np.full((40, 8), 0.7), k=3)
    assert np.all(components == 0.0) and np.all(explained == 0.0)
    rng = np.random.default_rng(1)
    plane = rng.normal(size=(30, 2))  # D = 2 < k = 3
    components, explained = analysis.principal_components(plane, k=3)
    assert np.all(np.isfinite(components)) and np.all(components[:, 2] == 0.0) and explained[2] == 0.0
    assert explained[:2].sum() == pytest.approx(1.0)
    with pytest.raises(ValueError):
        analysis.principal_components(np.zeros((4, 3, 2)))


# --- Figures ------------------------------------------------------------------------------
def _is_png(path):
    data = Path(path).read_bytes()
    return len(data) > 1000 and data.startswith(PNG)


def test_communication_figure(tmp_path):
    rng = np.random.default_rng(2)
    steps = 60
    phases = np.repeat([0, 1, 2], 20)
    vectors = rng.normal(size=(steps, 2, 16)) + phases[:, None, None] * rng.normal(size=(1, 2, 16))
    vectors[:, 1] = 5.0  # a silent agent: constant writes
    path = tmp_path / "write.png"
    ratios = analysis.communication_figure(path, vectors, phases, "Sync CN: write vectors", agent_names=["a", "b"])
    assert _is_png(path)
    assert ratios.shape == (2, 3) and np.all(np.isfinite(ratios))
    assert ratios[0, 0] > ratios[0, 1] > 0 and np.all(ratios[1] == 0)
    with pytest.raises(ValueError):
        analysis.communication_figure(tmp_path / "bad.png", vectors, phases[:-1], "bad")


def test_choose_episode_takes_the_first_to_reach_the_last_phase():
    phases = np.array([[0, 0, 1, 1], [0, 1, 2, 2], [0, 2, 1, 0], [0, 0, 0, 0]])  # Sync CN's phase may fall back
    choice = analysis.choose_episode(phases, last=2)
    assert (choice.episode, choice.phase, choice.count, choice.reaching_last) == (1, 2, 2, 2)
    assert choice.describe() == "episode 2 of 4: the first to reach the last phase, 2 (2 of 4 do)"


def test_choose_episode_falls_back_to_the_highest_phase_reached():
    choice = analysis.choose_episode(np.array([[0, 0], [0, 1], [1, 1]]), last=2)
    assert (choice.episode, choice.phase, choice.count, choice.reaching_last) == (1, 1, 2, 0)
    assert "none reaches the last phase (2); the first to reach phase 1" in choice.describe()
    unbounded = analysis.choose_episode(np.array([[0, 0], [0, 3], [1, 3]]), last=None)  # Waterworld: captures
    assert (unbounded.episode, unbounded.phase, unbounded.count, unbounded.reaching_last) == (1, 3, 2, None)
    assert "no last phase; the first to reach phase 3" in unbounded.describe()


def test_seed_boxplot_and_memory_size_plot(tmp_path):
    rng = np.random.default_rng(3)
    returns = {seed: rng.normal(100, 10, size=50) for seed in (1, 2, 3)}
    assert _is_png(analysis.seed_boxplot(tmp_path / "seeds.png", returns, 0.1267, "Swapping CN", "reward, distance"))
    assert _is_png(analysis.seed_boxplot(tmp_path / "seeds_list.png", list(returns.values()), None, "Sequential CN"))
    sizes, means, stds = [400, 50, 100, 200], [90, 60, 80, 130], [20, 10, 15, 40]
    path = analysis.memory_size_plot(tmp_path / "memory.png", sizes, means, stds, "Swapping CN")
    assert _is_png(path)


# --- MANOVA -------------------------------------------------------------------------------
def test_manova_with_one_variable_is_anova():
    rng = np.random.default_rng(4)
    groups = [rng.normal(loc, 1.0, size=n) for loc, n in [(0.0, 12), (0.4, 15), (0.9, 9), (0.1, 20)]]
    wilks, f, df1, df2, p = analysis.manova([g[:, None] for g in groups])
    reference = stats.f_oneway(*groups)
    assert f == pytest.approx(reference.statistic, rel=1e-8, abs=1e-8)
    assert p == pytest.approx(reference.pvalue, rel=1e-8, abs=1e-8)
    assert (df1, df2) == (3.0, 52.0)
    every = np.concatenate(groups)
    within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    assert wilks == pytest.approx(within / ((every - every.mean()) ** 2).sum(), rel=1e-10)
    assert analysis.manova(groups)[4] == pytest.approx(p, rel=1e-12)  # 1-D groups are p = 1


def test_manova_two_groups_is_hotelling():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(14, 3)), rng.normal(size=(11, 3)) + [0.5, 0.0, -0.3]
    n1, n2, p = len(a), len(b), 3
    pooled = ((n1 - 1) * np.cov(a.T) + (n2 - 1) * np.cov(b.T)) / (n1 + n2 - 2)
    d = a.mean(0) - b.mean(0)
    t2 = n1 * n2 / (n1 + n2) * d @ np.linalg.solve(pooled, d)
    f_exact = (n1 + n2 - p - 1) / (p * (n1 + n2 - 2)) * t2
    _, f, df1, df2, pval = analysis.manova([a, b])
    assert f == pytest.approx(f_exact, rel=1e-9) and (df1, df2) == (3.0, n1 + n2 - p - 1)
    assert pval == pytest.approx(stats.f.sf(f_exact, p, n1 + n2 - p - 1), rel=1e-9)


def _wilks(groups):
    """Wilks' lambda from the eigenvalues of W^-1 B, a route independent of `manova`."""
    every = np.concatenate(groups)
    within = sum(np.cov(g.T, bias=True) * len(g) for g in groups)
    between = sum(len(g) * np.outer(g.mean(0) - every.mean(0), g.mean(0) - every.mean(0)) for g in groups)
    return float(np.prod(1.0 / (1.0 + np.linalg.eigvals(np.linalg.solve(within, between)).real)))


@pytest.mark.parametrize("p,g", [(2, 5), (4, 3)])
def test_manova_exact_cases(p, g):
    """p = 2: F = (1 - sqrt L) / sqrt L (N - g - 1) / (g - 1) on 2(g - 1), 2(N - g - 1) df;
    g = 3: F = (1 - sqrt L) / sqrt L (N - p - 2) / p on 2p, 2(N - p - 2) df."""
    rng = np.random.default_rng(8)
    groups = [rng.normal(size=(10 + j, p)) + 0.3 * j for j in range(g)]
    n = sum(len(x) for x in groups)
    wilks = _wilks(groups)
    root = np.sqrt(wilks)
    if p == 2:
        f_exact, df1, df2 = (1 - root) / root * (n - g - 1) / (g - 1), 2 * (g - 1), 2 * (n - g - 1)
    else:
        f_exact, df1, df2 = (1 - root) / root * (n - p - 2) / p, 2 * p, 2 * (n - p - 2)
    result = analysis.manova(groups)
    np.testing.assert_allclose(result[:4], (wilks, f_exact, df1, df2), rtol=1e-9)
    assert result[4] == pytest.approx(stats.f.sf(f_exact, df1, df2), rel=1e-8)


def test_manova_rao_agrees_with_bartlett_for_large_samples():
    """p = 3, g = 5 (not an exact case): Rao's F and Bartlett's chi-square,
    -(N - 1 - (p + g) / 2) ln L ~ chi2(p (g - 1)), give close p-values when N is large."""
    rng = np.random.default_rng(9)
    groups = [rng.normal(size=(80, 3)) + 0.06 * j for j in range(5)]
    wilks, _, df1, df2, p_value = analysis.manova(groups)
    assert df1 == 12 and df2 == pytest.approx(np.sqrt(140 / 20) * (395 - (3 - 4 + 1) / 2) - (12 - 2) / 2)
    bartlett = stats.chi2.sf(-(400 - 1 - 4) * np.log(wilks), 12)
    assert 1e-4 < p_value < 0.5 and p_value == pytest.approx(bartlett, rel=0.05)


def test_manova_separated_and_null_groups():
    rng = np.random.default_rng(6)
    separated = [rng.normal(size=(30, 3)) + 3.0 * shift for shift in np.eye(3)]
    assert analysis.manova(separated)[4] < 1e-6
    null = [rng.normal(size=(30, 3)) for _ in range(5)]
    assert analysis.manova(null)[4] > 0.01
    # Affine changes of the variables leave the test unchanged.
    mix = rng.normal(size=(3, 3))
    moved = analysis.manova([g @ mix + 7.0 for g in separated])
    np.testing.assert_allclose(moved, analysis.manova(separated), rtol=1e-8)


@pytest.mark.slow  # statsmodels builds a pandas table per test: about 15 ms each, 45 s in all on 2 cores
@pytest.mark.parametrize("p,g", [(2, 4), (3, 3), (3, 5)])
def test_manova_level_under_the_null(p, g):
    """Exact cases (p = 2, g = 3) and one Rao approximation (p = 3, g = 5) reject at the
    nominal 5% (1000 null data sets: binomial sd 0.007)."""
    rng = np.random.default_rng(7)
    data = rng.normal(size=(1000, g, 8, p))
    rejections = np.mean([analysis.manova(list(groups))[4] < 0.05 for groups in data])
    assert 0.03 < rejections < 0.07


def test_manova_rejects_bad_input():
    with pytest.raises(ValueError):
        analysis.manova([np.zeros((5, 2))])
    with pytest.raises(ValueError):
        analysis.manova([np.zeros((2, 3)), np.ones((2, 3))])  # N - g = 2 < p = 3
    with pytest.raises(ValueError):
        analysis.manova([np.zeros((5, 2)), np.zeros((5, 3))])
    with pytest.raises(ValueError):
        analysis.manova([np.c_[np.arange(5.0), np.ones(5)], np.c_[np.arange(5.0), np.ones(5)]])  # constant variable
