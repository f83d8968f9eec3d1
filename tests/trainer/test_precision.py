"""precision=auto (trainer.precision): bf16 only with native bf16 and a faster probe; the resolved
precision is what the run records. Tiny budgets (3 x 32 networks, 40 updates)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch

from trainer import precision as prec
from trainer.artifacts import finalize
from trainer.loop import CHECKPOINT, Trainer


def never(*_):
    raise AssertionError("the probe must not run")


def real_flags() -> set[str]:
    """This machine's CPU flags, read here independently of trainer.precision."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def metrics(trainer: Trainer) -> list[dict]:
    return [{k: v for k, v in m.to_dict().items() if k != "elapsed_s"}
            for m in trainer.runs[0].history]


def test_this_machines_cpuinfo_decides(tiny_config):
    flags = real_flags()
    assert prec.cpu_flags() == flags
    native = bool(flags & {"amx_bf16", "avx512_bf16"})
    assert prec.native_bf16("cpu")[0] is native
    config, why = prec.resolve(tiny_config(precision="auto"), 21, 1)
    assert config.precision in ("fp32", "bf16") and why.startswith(
        f"precision auto -> {config.precision}: ")
    if not native:  # this project's 2-core box: AVX-512F, no AMX or AVX512-BF16
        assert config.precision == "fp32"
        assert "no native bf16 (CPU without amx_bf16 or avx512_bf16)" in why
    else:
        assert "ms in bf16 vs" in why  # the probe decided


@pytest.mark.parametrize(("flags", "probe", "want", "why"), [
    ({"avx512f", "avx512bw", "avx512vl"}, never, "fp32", "no native bf16"),
    (set(), never, "fp32", "no native bf16"),
    ({"avx512f", "amx_bf16", "amx_tile"}, lambda *_: (0.010, 0.004), "bf16",
     "CPU flags amx_bf16; update 4.0 ms in bf16 vs 10.0 ms in fp32"),
    ({"avx512_bf16"}, lambda *_: (0.010, 0.009), "bf16", "avx512_bf16"),  # the margin, exactly
    ({"avx512_bf16"}, lambda *_: (0.010, 0.0095), "fp32", "bf16 is not faster here"),
    ({"amx_bf16", "avx512_bf16"}, lambda *_: (0.010, 0.025), "fp32",
     "CPU flags amx_bf16, avx512_bf16, but bf16 is not faster here"),
])
def test_injected_flag_sets(tiny_config, flags, probe, want, why):
    config, note = prec.resolve(tiny_config(precision="auto"), 21, 4, flags=flags, probe=probe)
    assert config.precision == want and why in note
    assert config == tiny_config(precision=want)  # nothing else changes


def test_cpuinfo_without_flags_or_unreadable_means_no_native_bf16(tmp_path):
    (tmp_path / "cpuinfo").write_text("processor\t: 0\nmodel name\t: x\n")
    assert prec.cpu_flags(tmp_path / "cpuinfo") == set()
    assert prec.cpu_flags(tmp_path / "missing") == set()
    (tmp_path / "cpuinfo").write_text("processor\t: 0\nflags\t\t: fpu sse2 amx_bf16 avx512f\n")
    assert prec.native_bf16("cpu", prec.cpu_flags(tmp_path / "cpuinfo")) == (
        True, "CPU flags amx_bf16")


def test_set_precisions_and_the_reference_learner_are_left_alone(tiny_config):
    for p in ("fp32", "bf16"):
        config, note = prec.resolve(tiny_config(precision=p), 21, flags={"amx_bf16"}, probe=never)
        assert config.precision == p and note == f"precision {p} (set)"
    ref = tiny_config(precision="auto", learner="reference")
    config, note = prec.resolve(ref, 21, flags={"amx_bf16"}, probe=never)
    assert config.precision == "fp32" and "reference learner is fp32 only" in note
    with pytest.raises(ValueError, match="reference learner runs in fp32 only"):
        tiny_config(precision="bf16", learner="reference")
    with pytest.raises(ValueError, match="precision"):
        tiny_config(precision="fp16")


def test_the_real_probe_times_both_and_leaves_the_random_state(tiny_config):
    before = torch.get_rng_state()
    fp32_s, bf16_s = prec.probe_update(tiny_config(), 21, 2)
    assert fp32_s > 0 and bf16_s > 0
    assert torch.equal(torch.get_rng_state(), before)


def test_an_auto_training_records_the_precision_it_trained_in(tiny_config, demos, tmp_path,
                                                              monkeypatch, caplog):
    # native bf16 pretended, the real probe: whichever it picks, the run is that precision's
    # run exactly (the probe draws from no generator the training uses)
    monkeypatch.setattr(prec, "cpu_flags", lambda *_: {"amx_bf16"})
    with caplog.at_level(logging.INFO, logger="navstudy.trainer"):
        auto = Trainer(tiny_config(precision="auto"), demos, out_dir=tmp_path / "auto")
    picked = auto.config.precision
    assert picked in ("fp32", "bf16") and auto.learner.config.precision == picked
    assert [r.message for r in caplog.records] == [auto.precision_note]
    note = auto.precision_note
    assert note.startswith(f"precision auto -> {picked}: CPU flags amx_bf16")
    assert " ms in bf16 vs " in note
    auto.train()
    finalize(auto)
    same = Trainer(tiny_config(precision=picked), demos, out_dir=tmp_path / "set")
    same.train()
    assert metrics(auto) == metrics(same)
    assert json.loads((tmp_path / "auto" / "config.json").read_text())["precision"] == picked
    saved = torch.load(tmp_path / "auto" / CHECKPOINT, weights_only=False)
    assert saved["config"]["precision"] == picked


def test_a_resumed_auto_run_keeps_its_checkpoints_precision(tiny_config, demos, tmp_path,
                                                            monkeypatch):
    first = Trainer(tiny_config(precision="bf16", epochs=1), demos, out_dir=tmp_path)
    first.train()
    # another machine, without native bf16: the run goes on in bf16, as it began
    monkeypatch.setattr(prec, "cpu_flags", lambda *_: set())
    resumed = Trainer(tiny_config(precision="auto"), demos, out_dir=tmp_path)
    assert resumed.config.precision == "bf16"
    assert "checkpoint was trained in it" in resumed.precision_note
    resumed.train()
    whole = Trainer(tiny_config(precision="bf16"), demos, out_dir=tmp_path / "whole")
    whole.train()
    # the first epoch's row was written when the run was to have 1 epoch
    drop = lambda rows: [{k: v for k, v in r.items() if k != "epochs"} for r in rows]  # noqa: E731
    assert drop(metrics(resumed)) == drop(metrics(whole))


def test_the_tables_rule_is_two_fp32_seed_sds():
    from trainer.precision_table import COLUMNS, markdown, matches

    assert matches([0.0, 0.1, 0.2], [0.3])  # SD 0.1: 0.2 off is within 2 SD
    assert not matches([0.0, 0.1, 0.2], [0.31, 0.31])
    assert not matches([0.0, 0.0, 0.0], [0.05, 0.0, 0.0])  # a zero SD admits no difference
    assert matches([0.5, 0.5, 0.5], [0.5, 0.5, 0.5])
    col = {"fp32": [0.0, 0.0, 0.0], "bf16": [0.15, 0.0, 0.0], "fp32_sd": 0.0, "matches": False}
    cell = {"persona": "wall-follow", "layout": "room", "matches": False,
            "columns": dict.fromkeys(COLUMNS, col)}
    row = markdown({"cells": [cell]}).splitlines()[2]
    assert row.startswith("| wall-follow | room | 0±0 / 0.05 ✗ |") and row.endswith("| no |")
