"""Without the train extra, training says how to install it in one line."""

from __future__ import annotations

import sys

import pytest

from radar_ego_env.cli import main


def test_train_without_stable_baselines3_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now fails
    code = main(["train", "--algo", "ppo", "--timesteps", "8", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert 'pip install -e ".[train]"' in err and "Traceback" not in err


def test_import_sb3_message(monkeypatch):
    from radar_ego_env.evaluation.agents.sb3 import import_sb3

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ValueError, match=r'pip install -e "\.\[train\]"'):
        import_sb3()
