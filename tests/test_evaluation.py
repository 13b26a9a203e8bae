"""Baselines and the eval command against the closed-form optimum."""

import json

import pytest

from maup_mj.baselines import HoverPolicy, OraclePolicy, RandomPolicy
from maup_mj.cli import main
from maup_mj.evaluation import evaluate
from maup_mj.params import MAUPConfig, ScenarioParams


def run_cli_json(capsys, *args):
    assert main(["eval", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_hover_at_20_reports_the_bound(capsys):
    out = run_cli_json(
        capsys,
        "--policy",
        "hover",
        "--speed",
        "20",
        "--uavs",
        "2",
        "--slots",
        "200",
        "--episodes",
        "1",
    )
    assert out["energy_j"] == pytest.approx(395_824.0, rel=1e-3)
    assert out["ratio"] == pytest.approx(1.0, abs=5e-4)
    for key in ("bound_j", "episodes", "out_of_area", "settings"):
        assert key in out


def test_eval_oracle_at_10_reaches_bound_without_leaving(capsys):
    out = run_cli_json(capsys, "--policy", "oracle", "--speed", "10", "--episodes", "3")
    assert out["ratio"] == pytest.approx(1.0, abs=5e-4)
    assert out["out_of_area"] == 0


@pytest.mark.parametrize("speed", [10.0, 15.0, 20.0])
def test_oracle_is_never_beaten_by_random_or_hover(speed):
    config = MAUPConfig(scenario=ScenarioParams(speed_mps=speed, n_slots=50, boundary="hover"))
    oracle = evaluate(OraclePolicy(), config, episodes=4, seed=1)["ratio"]
    assert oracle == pytest.approx(1.0, abs=1e-9)
    assert evaluate(RandomPolicy(), config, episodes=4, seed=1)["ratio"] >= oracle
    assert evaluate(HoverPolicy(), config, episodes=4, seed=1)["ratio"] >= oracle


def test_random_at_20_near_paper_ratio(capsys):
    out = run_cli_json(
        capsys, "--policy", "random", "--speed", "20", "--episodes", "8", "--seed", "0"
    )
    # E[d] = d_max / 2 gives (P(V) - P(0)) / V * 20 m extra per slot: 1.0166; moves that would
    # leave the area are replaced by hovering, which lowers it slightly.
    assert 1.010 < out["ratio"] < 1.020
    assert out["out_of_area"] == 0


def test_eval_is_reproducible_from_seed():
    config = MAUPConfig(scenario=ScenarioParams(n_slots=30, boundary="hover"))
    a = evaluate(RandomPolicy(), config, episodes=3, seed=5)
    b = evaluate(RandomPolicy(), config, episodes=3, seed=5)
    assert a["per_episode_energy_j"] == b["per_episode_energy_j"]


def test_eval_cli_rejects_unknown_policy(capsys):
    assert main(["eval", "--policy", "teleport", "--json"]) == 2
    assert "unknown policy 'teleport'" in capsys.readouterr().err


def test_eval_cli_rejects_bad_scenario(capsys):
    assert main(["eval", "--uavs", "0", "--json"]) == 2
    assert "n_uavs" in capsys.readouterr().err
