"""`navstudy bench train`: the figures it prints (never asserting wall-clock time)."""

import json

import pytest

from server.cli import main
from trainer.bench_train import update_flops


def test_update_flops_hand_computed():
    # obs 2, one hidden layer of 4, batch 1, actor every update:
    # critic 2 x 2(4*4 + 4*1) = 80; target 2(2*4 + 4*2) + 80 = 112; critic step 3*80 + 112 = 352;
    # actor step 3 (32 + 40) = 216
    assert update_flops(2, (4,), 1, 1) == pytest.approx(568.0)
    # the paper's networks: ~0.4 GFLOP per update
    assert update_flops(14, (256, 256, 256), 128, 2) / 1e9 == pytest.approx(0.416, abs=0.001)


def test_bench_train_json(capsys):
    assert main(["bench", "train", "--json", "--steps", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    (row,) = out["rows"]
    assert set(row) == {"agents", "precision", "ours_updates_per_s", "sb3_updates_per_s",
                        "ratio", "peak_gflops", "peak_fraction", "agent_updates_per_s"}
    assert row["agents"] == 1 and row["precision"] == "fp32"
    assert row["ours_updates_per_s"] > 0 and row["sb3_updates_per_s"] > 0
    assert row["ratio"] == pytest.approx(row["ours_updates_per_s"] / row["sb3_updates_per_s"],
                                         rel=0.02)
    assert out["study_estimate_hours"] > 0 and out["gflop_per_update"] == pytest.approx(0.416,
                                                                                        abs=1e-3)
