"""The rollout demo (`make demo`): a small run, and clear errors for bad settings."""

import pytest

from marljax import demo


def test_demo_prints_throughput_and_writes_a_gif(tmp_path, capsys):
    demo.main(["--env", "sync_cn", "--n-envs", "8", "--n-steps", "5", "--n-episodes", "4", "--out", str(tmp_path)])
    assert (tmp_path / "sync_cn.gif").stat().st_size > 0
    assert "sync_cn" in capsys.readouterr().out


def test_demo_writes_both_policies_metrics(tmp_path):
    results = tmp_path / "policies.md"
    args = ["--env", "formation_control", "--preset", "scalable", "--n-episodes", "4", "--no-gifs", "--no-throughput"]
    demo.main([*args, "--results", str(results), "--out", str(tmp_path)])
    rows = [line.split(" | ") for line in results.read_text().splitlines() if line.startswith("| formation_control")]
    assert [row[1] for row in rows][:2] == ["return", "length"] and "success" in [row[1] for row in rows]
    assert rows[0][0] == "| formation_control, N = 10"  # the preset's team
    scripted, random = (float(cell.split(" ± ")[0]) for cell in rows[0][2:4])
    assert scripted > random  # the scripted policy solves Formation, the random one does not
    assert not list(tmp_path.glob("*.gif"))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "spread"], "unknown environment 'spread'; available: cn, po_cn"),
        (["--n-envs", "0"], "n_envs must be >= 1, got 0"),
        (["--n-steps", "0"], "n_steps must be >= 1, got 0"),
        (["--n-episodes", "-1"], "n_episodes must be >= 1, got -1"),
        (["--env", "cn", "--preset", "scalable"], "no chosen environment has the preset 'scalable'"),
        (["--env"], "choose at least one environment: 'all' or some of cn, po_cn"),
    ],
)
def test_demo_refuses_bad_settings(args, message):
    with pytest.raises(SystemExit, match=message):
        demo.main(args)
