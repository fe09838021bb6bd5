"""Saving an OnlineController and resuming it: the next inputs are the uninterrupted
controller's, bit for bit, in the same process and after the saving process was killed."""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import efuzzy
from efuzzy import OnlineController
from efuzzy.errors import StateError
from efuzzy.learners import SSFBeM
from efuzzy.plants import Henon
from efuzzy.reference import Sinusoid
from efuzzy.state import read_state

from _designers import PerRuleLQR

#: The configurations resumed: learner, designer, solver and controller options.
CONFIGS = {
    "ssfbem-fuzzy-lyapunov-limits": (
        ("ss-fbem", {"rho": 0.3, "rls_update": "active"}), "fuzzy-lyapunov", "clarabel-direct",
        {"input_limits": [(-1.5, 1.5)]}),
    "ssfbem-fuzzy-lyapunov-setpoint-keep": (
        ("ss-fbem", {"rho": 0.25, "coordinates": "minmax", "bounds": [[-1.5, 1.5], [-0.5, 0.5]]}),
        "fuzzy-lyapunov", None, {"setpoint": [0.63135, 0.18941], "fallback": "keep"}),
    "rls-affine-lqr": (("rls-affine", {"forgetting": 0.95}), "lqr", None, {}),
    "ets-common-p": (("ets", {"radius": 0.4}), "common-p", "clarabel-direct",
                     {"unexplored": "zero"}),
    "ssfbem-sinusoid-shift": (
        ("ss-fbem", {"rho": 0.3}), "fuzzy-lyapunov", None,
        {"reference": Sinusoid([0.2, 0.06], [0.1, 0.03], 40.0, [0.0, 1.0]),
         "tracking": "shift"}),
    "ssfbem-sinusoid-feedforward": (
        ("ss-fbem", {"rho": 0.3}), "fuzzy-lyapunov", None,
        {"reference": Sinusoid([0.2, 0.06], [0.1, 0.03], 40.0, [0.0, 1.0])}),
}
ON = 500


def _controller(config: str, **overrides) -> OnlineController:
    (learner, params), designer, solver, options = CONFIGS[config]
    return OnlineController(efuzzy.make("learner", learner, **params), designer, solver,
                            **{**options, **overrides})


def _run(ctl: OnlineController, x: np.ndarray, start: int, stop: int,
         measured=None) -> tuple[np.ndarray, list[np.ndarray]]:
    """Drive the Henon plant from ``x`` at ``start``; the inputs of steps start..stop-1."""
    plant, inputs = Henon(), []
    for k in range(start, stop):
        y = plant.measure(k, x) if measured is None else measured(k, x)
        u = ctl.step(y, control=k >= ON)
        inputs.append(u)
        x = plant.step(k, x, u)
    return x, inputs


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> bool:
    return len(a) == len(b) and all(p.tobytes() == q.tobytes() for p, q in zip(a, b, strict=True))


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("save_at", [300, 530])
def test_a_loaded_controller_gives_the_uninterrupted_inputs_bit_for_bit(config, save_at,
                                                                         tmp_path):
    whole = _controller(config)
    x, _ = _run(whole, Henon().x0, 0, save_at)
    _, expected = _run(whole, x, save_at, 570)
    first = _controller(config)
    x, _ = _run(first, Henon().x0, 0, save_at)
    first.save(tmp_path / "state")
    loaded = OnlineController.load(tmp_path / "state")
    _, inputs = _run(loaded, x, save_at, 570)
    assert _same(inputs, expected)
    assert loaded.learner.rule_base().equals(whole.learner.rule_base())
    assert (loaded.log["design"] == "certified").any()  # designs happened after the load
    timing = ["solve_time"]
    pd.testing.assert_frame_equal(
        loaded.log.drop(columns=timing),
        whole.log.iloc[save_at:].reset_index(drop=True).drop(columns=timing), check_exact=True)


GAIN_FAULT = {"input_gain": [[560, 1.0], [560, 0.6]]}  # the actuator loses 40% at k = 560


def _fault_run(ctl: OnlineController, x: np.ndarray, start: int, stop: int):
    plant, inputs = efuzzy.make("plant", "henon-tv", **GAIN_FAULT), []
    for k in range(start, stop):
        inputs.append(ctl.step(x, control=k >= ON))
        x = plant.step(k, x, inputs[-1])
    return x, inputs


@pytest.mark.parametrize("save_at", [555, 563, 600])
def test_a_controller_resumes_bit_for_bit_through_detected_changes(save_at, tmp_path):
    """With change detection and the adaptive input model on (the defaults): saved before
    the fault, between its detections, and once B^i is learnt in the re-opened rules."""
    def controller():
        return OnlineController(SSFBeM(rho=0.3, rls_update="active"), "fuzzy-lyapunov")

    whole = controller()
    x, _ = _fault_run(whole, Henon().x0, 0, save_at)
    _, expected = _fault_run(whole, x, save_at, 640)
    first = controller()
    x, _ = _fault_run(first, Henon().x0, 0, save_at)
    first.save(tmp_path / "state")
    loaded = OnlineController.load(tmp_path / "state")
    _, inputs = _fault_run(loaded, x, save_at, 640)
    assert _same(inputs, expected)
    after = whole.log.iloc[save_at:].reset_index(drop=True)
    assert loaded.learner.n_changes == whole.learner.n_changes > 0
    assert (after["detections"].sum() > 0) == (save_at < 564)
    pd.testing.assert_frame_equal(loaded.log.drop(columns=["solve_time"]),
                                  after.drop(columns=["solve_time"]), check_exact=True)


def test_a_controller_with_skipped_samples_resumes_with_its_held_input(tmp_path):
    def measured(k, x):  # sensor drop-outs, one of them right before the save
        return np.full(2, np.nan) if k in (509, 519, 539) else x

    whole = _controller("rls-affine-lqr", on_invalid="skip")
    x, _ = _run(whole, Henon().x0, 0, 520, measured)
    _, expected = _run(whole, x, 520, 560, measured)
    first = _controller("rls-affine-lqr", on_invalid="skip")
    x, _ = _run(first, Henon().x0, 0, 520, measured)
    assert first.skipped == 2 and first._prev is None
    first.save(tmp_path / "s")
    loaded = OnlineController.load(tmp_path / "s")
    assert (loaded.k, loaded.skipped) == (520, 2)
    _, inputs = _run(loaded, x, 520, 560, measured)
    assert _same(inputs, expected) and loaded.skipped == whole.skipped == 3


def test_a_controller_saved_before_its_first_measurement_fixes_its_dimensions_later(tmp_path):
    ctl = OnlineController("ss-fbem", "lqr")
    ctl.save(tmp_path / "s")
    loaded = OnlineController.load(tmp_path / "s")
    assert loaded.n_states is None and loaded.k == 0
    u = loaded.step([0.5, 0.1, 0.2], control=False)
    assert loaded.n_states == 3 and u.shape == (1,)


# ------------------------------------------------------------------ a process that dies
CHILD = """
import os, signal, sys
import efuzzy
from efuzzy.plants import Henon
ctl = efuzzy.OnlineController(efuzzy.make("learner", "ss-fbem", rho=0.3, rls_update="active"),
                              "fuzzy-lyapunov", "clarabel-direct", input_limits=[(-1.5, 1.5)])
plant, x = Henon(), Henon().x0
for k in range({stop}):
    x = plant.step(k, x, ctl.step(plant.measure(k, x), control=k >= {on}))
ctl.save(sys.argv[1])
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_save_kill_the_process_load_the_next_inputs_are_identical(tmp_path):
    save_at = 515
    child = subprocess.run([sys.executable, "-c", CHILD.format(stop=save_at, on=ON),
                            str(tmp_path / "state")], capture_output=True, text=True,
                           timeout=300)
    assert child.returncode == -signal.SIGKILL, child.stderr
    whole = _controller("ssfbem-fuzzy-lyapunov-limits")
    x, _ = _run(whole, Henon().x0, 0, save_at)
    _, expected = _run(whole, x, save_at, 560)
    loaded = OnlineController.load(tmp_path / "state")
    _, inputs = _run(loaded, x, save_at, 560)
    assert _same(inputs, expected)
    assert np.abs(np.concatenate(inputs)).max() > 0.01  # the controller acts


SAVER = """
import sys
import numpy as np
import efuzzy
ctl = efuzzy.OnlineController(efuzzy.make("learner", "ss-fbem", rho=0.1), None, n_states=2)
x = np.array([1.0, 0.0])
for k in range(100000):
    ctl.step(x, control=False)
    x = np.array([x[1] + 1.0 - 1.4 * x[0] ** 2, 0.3 * x[0]])
    ctl.save(sys.argv[1])
    print(ctl.k, flush=True)
"""


def test_a_process_killed_while_saving_leaves_a_state_that_loads(tmp_path):
    """SIGKILL at random points of a loop of saves: the state on disk is always a whole one
    (the last committed save, or the one in progress), and the next save clears the dead
    writer's temporary files."""
    rng = random.Random(7)
    target = tmp_path / "state"
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", SAVER, str(target)],
                                stdout=subprocess.PIPE, text=True)
        saved = [int(proc.stdout.readline())]
        time.sleep(rng.uniform(0.0, 0.3))
        os.kill(proc.pid, signal.SIGKILL)
        rest = proc.stdout.read().split()
        proc.wait()
        saved += [int(k) for k in rest]
        loaded = OnlineController.load(target)
        assert saved[-1] <= loaded.k <= saved[-1] + 1
        assert loaded.learner.n_samples == loaded.k - 1
    loaded.save(target)
    assert sorted(p.name.split("-")[0] for p in target.iterdir()) == ["arrays", "state.json"]


def test_a_save_that_fails_before_its_commit_keeps_the_previous_state(tmp_path, monkeypatch):
    ctl = _controller("rls-affine-lqr")
    x, _ = _run(ctl, Henon().x0, 0, 510)
    ctl.save(tmp_path / "s")
    before = {p.name: p.read_bytes() for p in (tmp_path / "s").iterdir()}
    _run(ctl, x, 510, 520)
    calls = []
    real = os.replace

    def crash_at_commit(src, dst):
        calls.append(dst)
        if str(dst).endswith("state.json"):
            raise OSError("disk full")
        real(src, dst)

    monkeypatch.setattr(os, "replace", crash_at_commit)
    with pytest.raises(OSError, match="disk full"):
        ctl.save(tmp_path / "s")
    monkeypatch.undo()
    assert len(calls) == 2
    left = {p.name: p.read_bytes() for p in (tmp_path / "s").iterdir()}
    assert {k: v for k, v in left.items() if k in before} == before
    assert OnlineController.load(tmp_path / "s").k == 510
    ctl.save(tmp_path / "s")  # the next save removes the orphaned array file
    assert len(list((tmp_path / "s").iterdir())) == 2
    assert OnlineController.load(tmp_path / "s").k == 520


class Unsaveable(SSFBeM):
    def state_dict(self):
        raise StateError("Unsaveable does not support saving its state")


class Hooked(PerRuleLQR):
    def __init__(self, hook=print):
        self.hook = hook


class NoMargin(PerRuleLQR):
    def design(self, rule_base, x, rules, solver=None):
        design = super().design(rule_base, x, rules, solver)
        return dataclasses.replace(design, margin=float("nan"))


@pytest.mark.parametrize("learner, designer, match", [
    (Unsaveable(), "lqr", "does not support saving"),
    (SSFBeM(), Hooked(), r"designer \(Hooked\) parameters.hook = <built-in function print>.*"
                         "cannot be saved"),
    (SSFBeM(), NoMargin(), r"rule\(s\) \[[0-9, ]+\] have no finite, non-negative certificate "
                           "margin"),
], ids=["learner", "parameter", "margin"])
def test_what_cannot_be_saved_is_refused_and_the_previous_state_kept(learner, designer, match,
                                                                      tmp_path):
    _controller("rls-affine-lqr").save(tmp_path / "s")
    kept = {p.name: p.read_bytes() for p in (tmp_path / "s").iterdir()}
    ctl = OnlineController(learner, designer)
    _run(ctl, Henon().x0, 0, 502)
    with pytest.raises(StateError, match=match):
        ctl.save(tmp_path / "s")
    assert {p.name: p.read_bytes() for p in (tmp_path / "s").iterdir()} == kept


# ------------------------------------------------------------------------ overrides
def test_a_learn_only_state_can_be_loaded_with_a_designer(tmp_path):
    ctl = OnlineController(SSFBeM(rho=0.3), None)
    x, _ = _run(ctl, Henon().x0, 0, 500)
    ctl.save(tmp_path / "s")
    with pytest.raises(efuzzy.ValidationError, match="needs a designer"):
        OnlineController.load(tmp_path / "s").step(x)
    loaded = OnlineController.load(tmp_path / "s", designer="lqr", deadline=0.5)
    assert loaded.controller.deadline == 0.5
    reference = OnlineController(SSFBeM(rho=0.3), "lqr")
    x_ref, _ = _run(reference, Henon().x0, 0, 500)
    # the same learnt model, a designer from now on: the same inputs as one built with it
    _, inputs = _run(loaded, x, 500, 540)
    _, expected = _run(reference, x_ref, 500, 540)
    assert _same(inputs, expected)
    dropped = OnlineController.load(tmp_path / "s", designer=False)
    assert dropped.controller is None


def test_an_unregistered_class_must_be_given_again_to_load(tmp_path):
    class Local(SSFBeM):
        pass

    ctl = OnlineController(Local(rho=0.3), PerRuleLQR())
    x, _ = _run(ctl, Henon().x0, 0, 505)
    ctl.save(tmp_path / "s")
    manifest = read_state(tmp_path / "s")[0]
    assert manifest["config"]["learner"]["name"] is None
    assert manifest["config"]["designer"]["class"].endswith("PerRuleLQR")
    with pytest.raises(StateError, match="not a registered plug-in: pass learner="):
        OnlineController.load(tmp_path / "s")
    with pytest.raises(StateError, match="designer.*not a registered plug-in: pass designer="):
        OnlineController.load(tmp_path / "s", learner=Local)
    loaded = OnlineController.load(tmp_path / "s", learner=Local, designer=PerRuleLQR())
    _, expected = _run(ctl, x, 505, 520)
    _, inputs = _run(loaded, x, 505, 520)
    assert _same(inputs, expected)


def test_a_callable_reference_is_given_again_when_loading(tmp_path):
    def wave(k):
        return np.array([0.2 + 0.1 * np.sin(k / 7), 0.06 + 0.03 * np.sin((k - 1) / 7)])

    ctl = OnlineController(SSFBeM(rho=0.3), "lqr", reference=wave, n_states=2)
    x, _ = _run(ctl, Henon().x0, 0, 505)
    ctl.save(tmp_path / "s")
    with pytest.raises(StateError, match="reference.*cannot be saved.*pass reference="):
        OnlineController.load(tmp_path / "s")
    loaded = OnlineController.load(tmp_path / "s", reference=efuzzy.reference.Function(wave, 2))
    _, expected = _run(ctl, x, 505, 520)
    _, inputs = _run(loaded, x, 505, 520)
    assert _same(inputs, expected)
