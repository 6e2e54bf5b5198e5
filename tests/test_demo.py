"""The rollout demo (`make demo`): a small run, and clear errors for bad settings."""

import pytest

from marljax import demo


def test_demo_prints_throughput_and_writes_a_gif(tmp_path, capsys):
    demo.main(["--env", "sync_cn", "--n-envs", "8", "--n-steps", "5", "--n-episodes", "4", "--out", str(tmp_path)])
    assert (tmp_path / "sync_cn.gif").stat().st_size > 0
    assert "sync_cn" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "spread"], "unknown environment 'spread'; available: cn, po_cn"),
        (["--n-envs", "0"], "n_envs must be >= 1, got 0"),
        (["--n-steps", "0"], "n_steps must be >= 1, got 0"),
        (["--n-episodes", "-1"], "n_episodes must be >= 1, got -1"),
    ],
)
def test_demo_refuses_bad_settings(args, message):
    with pytest.raises(SystemExit, match=message):
        demo.main(args)
