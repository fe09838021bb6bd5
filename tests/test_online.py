"""The online controller: one loop for simulate and the user's own code; input limits;
deadlines; the checks at the plant and measurement boundary."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import pytest

import efuzzy
from efuzzy import OnlineController
from efuzzy.controller import PDCController
from efuzzy.designer import Designer
from efuzzy.errors import DivergenceError, ValidationError
from efuzzy.learners import SSFBeM
from efuzzy.loop import ClosedLoop
from efuzzy.plant import Plant
from efuzzy.plants import Henon
from efuzzy.prediction import predict_stream
from efuzzy.solver import TIME_LIMIT, Solver
from efuzzy.testing.audit import AuditingDesigner
from efuzzy.testing.checks_designer import henon_rule_base, multi_input_rule_base
from efuzzy.types import Design, Status

from _designers import FixedGains, PerRuleLQR

BANDS = (0.0256, 0.0077)


def _user_loop(ctl: OnlineController, steps: int, window: tuple[int, int]) -> None:
    """The caller owns the loop: read the state, ask for the input, apply it."""
    plant = Henon()
    x = plant.x0
    for k in range(steps):
        u = ctl.step(plant.measure(k, x), control=window[0] <= k < window[1])
        x = plant.step(k, x, u)


# ------------------------------------------------------------------- one loop, two drivers
def test_one_loop_two_drivers_give_identical_trajectories():
    res = efuzzy.simulate("henon", SSFBeM(rho=0.3), PerRuleLQR(), steps=560,
                          control=(500, 560), bands=BANDS)
    ctl = OnlineController(SSFBeM(rho=0.3), PerRuleLQR())
    _user_loop(ctl, 560, (500, 560))
    pd.testing.assert_frame_equal(ctl.log, res.trajectory, check_exact=True)
    assert res.metrics["settling_steps"] is not None


def test_one_loop_two_drivers_with_the_lmi_designer():
    kw = {"rls_update": "active", "rho": 0.3}
    res = efuzzy.simulate("henon", SSFBeM(**kw), "fuzzy-lyapunov", "clarabel-direct",
                          steps=530, control=(500, 530), bands=BANDS)
    ctl = OnlineController(SSFBeM(**kw), "fuzzy-lyapunov", "clarabel-direct")
    _user_loop(ctl, 530, (500, 530))
    timing = ["solve_time"]
    pd.testing.assert_frame_equal(ctl.log.drop(columns=timing),
                                  res.trajectory.drop(columns=timing), check_exact=True)
    assert (ctl.log["design"].iloc[500:] == "certified").any()


def test_control_false_learns_only_and_returns_zeros_of_the_input_shape():
    ctl = OnlineController(SSFBeM(rho=0.3, input_matrix=np.eye(3)[:, :2]), "lqr",
                           input_limits=[(-1, 1), (-2, 2)])
    assert ctl.n_inputs == 2
    u = ctl.step(np.array([1.0, 0.0, 0.5]), control=False)
    assert u.shape == (2,) and not u.any()
    learnt = OnlineController(SSFBeM(rho=0.3), None)
    _user_loop(learnt, 50, (50, 50))
    assert learnt.learner.n_rules > 0 and (learnt.log["design"] == "off").all()
    with pytest.raises(ValidationError, match="control=True needs a designer"):
        learnt.step([0.1, 0.1], control=True)


def test_the_returned_input_is_a_copy_and_the_measurement_is_copied():
    ctl = OnlineController(SSFBeM(rho=0.3), PerRuleLQR())
    y = np.array([1.0, 0.0])
    ctl.step(y, control=False)
    y[:] = 99.0  # the caller reuses its buffer
    assert ctl.log.loc[0, "x1"] == 1.0
    u = ctl.step(np.array([-0.4, 0.3]))
    u[:] = 5.0
    assert ctl.log.loc[1, "u1"] != 5.0


@pytest.mark.parametrize("y, match", [
    ([1.0, 0.0, 0.0], r"shape \(2,\)"), ([[1.0, 0.0]], r"shape \(2,\)"), ("ab", "real vector"),
    (None, "real vector"), ([1j, 0.0], "real vector"),
])
def test_a_bad_measurement_is_refused_and_changes_nothing(y, match):
    ctl = OnlineController(SSFBeM(rho=0.3), PerRuleLQR(), on_invalid="skip")
    ctl.step([1.0, 0.0], control=False)
    before = (ctl.k, ctl.learner.n_samples, len(ctl.log))
    with pytest.raises(ValidationError, match=match):
        ctl.step(y)
    assert (ctl.k, ctl.learner.n_samples, len(ctl.log)) == before


def test_a_non_finite_measurement_raises_or_is_skipped():
    ctl = OnlineController(SSFBeM(rho=0.3), None)
    ctl.step([1.0, 0.0], control=False)
    with pytest.raises(ValidationError, match="k=1 is not finite"):
        ctl.step([np.nan, 0.0], control=False)
    assert ctl.k == 1 and len(ctl.log) == 1
    skip = OnlineController(SSFBeM(rho=0.3), None, on_invalid="skip")
    skip.step([1.0, 0.0], control=False)
    skip.step([np.nan, 0.0], control=False)
    assert skip.skipped == 1 and skip.log["skipped"].tolist() == [False, True]


@pytest.mark.parametrize("kw, match", [
    ({"fallback": "bogus"}, "fallback"), ({"unexplored": 3}, "unexplored"),
    ({"solver": 42}, "solver"), ({"on_invalid": "drop"}, "on_invalid"),
    ({"tracking": "lead"}, "tracking"), ({"deadline": 0.0}, "deadline"),
    ({"input_limits": [(1.0, -1.0)]}, "low must be below high"),
    ({"input_limits": [(0.5, 1.0)]}, "contain 0"),
    ({"input_limits": [(-1.0, np.inf)]}, "finite"),
    ({"input_limits": [(-1, 1)], "n_inputs": 2}, "each of the 2 inputs"),
    ({"setpoint": [0.0, 0.0, 0.0], "n_states": 2}, "setpoint must have length 2"),
    ({"setpoint": [0.0, 0.0], "reference": [0.0, 0.0]}, "not both"),
    ({"history": "log.txt"}, "history"),
])
def test_bad_controller_arguments_are_refused_naming_them(kw, match):
    designer = kw.pop("designer", "lqr")
    with pytest.raises(ValidationError, match=match):
        OnlineController(SSFBeM(), designer, **kw)


@pytest.mark.parametrize("kw, match", [
    ({"fallback": "bogus"}, "fallback"), ({"unexplored": 3}, "unexplored"),
    ({"solver": 42}, "solver"),
])
def test_an_open_loop_still_checks_the_controller_arguments(kw, match):
    with pytest.raises((ValidationError, efuzzy.PluginNotFoundError), match=match):
        efuzzy.simulate("henon", "ss-fbem", None, steps=5, control=None, **kw)


# ----------------------------------------------------------------------- input limits
class Loud(FixedGains):
    """Certified gains whose input far exceeds any reasonable actuator."""

    def __init__(self):
        super().__init__(K=((-8.0, 3.0),), u0=(-6.0,))


@pytest.mark.parametrize("fallback", ["keep", "withhold", "relax"])
def test_the_commanded_input_never_leaves_the_limits(fallback):
    res = efuzzy.simulate("henon", SSFBeM(rho=0.3), Loud(), steps=540, control=(500, 540),
                          fallback=fallback, input_limits=[(-0.5, 0.4)])
    u = res.trajectory["u1"].to_numpy()
    assert u.min() >= -0.5 and u.max() <= 0.4
    sat = res.trajectory["saturated"].to_numpy()
    assert sat[500:540].any() and not sat[:500].any()
    assert res.metrics["saturated_steps"] == sat.sum()
    # a clipped step is never certified, whatever the design said
    status = res.trajectory["design"].iloc[500:540]
    clean = status.isin(["certified", "relaxed"]) & ~res.trajectory["saturated"].iloc[500:540]
    attempted = status.isin(["certified", "relaxed", "failed"]).sum()
    assert res.metrics["certified_fraction"] == clean.sum() / attempted < 1.0


class LimitedHenon(Henon):
    input_limits = ((-0.3, 0.3),)


def test_a_plant_declares_its_limits_and_the_loop_takes_them():
    res = efuzzy.simulate(LimitedHenon(), SSFBeM(rho=0.3), Loud(), steps=520,
                          control=(500, 520))
    assert np.abs(res.trajectory["u1"]).max() <= 0.3 and res.metrics["saturated_steps"] > 0
    assert np.array_equal(res.loop.online.input_limits, [[-0.3, 0.3]])


def test_limits_wider_than_the_plants_are_refused():
    with pytest.raises(ValidationError, match="declares input_limits.*must lie inside"):
        efuzzy.simulate(LimitedHenon(), "ss-fbem", Loud(), steps=5, control=None,
                        input_limits=[(-1.0, 1.0)])
    with pytest.raises(ValidationError, match="declares input_limits.*got None"):
        ClosedLoop(LimitedHenon(), OnlineController(SSFBeM(), Loud(), n_states=2))
    res = efuzzy.simulate(LimitedHenon(), SSFBeM(rho=0.3), Loud(), steps=510,
                          control=(500, 510), input_limits=[(-0.1, 0.2)])
    assert res.trajectory["u1"].between(-0.1, 0.2).all()


def test_a_plant_with_bad_limits_is_refused_naming_it():
    class Bad(Henon):
        input_limits = ((0.3, -0.3),)

    with pytest.raises(ValidationError, match="plant Bad.*input_limits.*low must be below"):
        efuzzy.simulate(Bad(), "ss-fbem", steps=5, control=None)


@pytest.mark.parametrize("affine", ["offset", "none"])
def test_the_lmi_design_bounds_the_total_input_inside_the_box(affine):
    rb, x = henon_rule_base(), np.array([0.2, 0.05])
    limits = np.array([[-1.5, 1.6]])
    base = efuzzy.make("designer", "fuzzy-lyapunov", zeta=None, affine=affine)
    bounded = base.with_input_limits(limits)
    assert base.input_limits is None and np.array_equal(bounded.input_limits, limits)
    d = bounded.design(rb, x, np.array([0]))
    assert d.certified and d.input_bound
    total = d.K[0] @ x + d.u0[0]
    assert limits[0, 0] <= total[0] <= limits[0, 1]
    room = min(limits[0, 1] - d.u0[0, 0], d.u0[0, 0] - limits[0, 0])
    assert np.linalg.norm(d.K[0] @ x) <= room * (1 + 1e-9)
    assert not base.design(rb, x, np.array([0])).input_bound


def test_limits_that_leave_no_room_for_the_offset_make_the_design_infeasible():
    rb, x = henon_rule_base(), np.array([0.2, 0.05])
    d = efuzzy.make("designer", "fuzzy-lyapunov").with_input_limits([(-0.5, 0.5)])
    out = d.design(rb, x, np.array([0]))  # the offset is about -1.06
    assert not out.certified and "input limits" in out.message


def test_a_multi_input_design_keeps_every_input_inside_its_own_range():
    rb = multi_input_rule_base()
    x = np.array([0.3, -0.2, 0.1])
    limits = np.array([[-0.4, 0.5], [-1.0, 0.8]])
    d = efuzzy.make("designer", "common-p", zeta=None).with_input_limits(limits)
    out = d.design(rb, x, np.array([0, 1]))
    assert out.certified
    total = np.einsum("cmn,n->cm", out.K, x) + out.u0
    assert (total >= limits[:, 0]).all() and (total <= limits[:, 1]).all()


# ----------------------------------------------------------------- relaxed designers
def test_relaxed_is_part_of_the_designer_contract():
    class Plain(Designer):
        def design(self, rule_base, x, rules, solver=None):
            return Design(tuple(rules), Status.INFEASIBLE, False)

    assert Plain().relaxed() is None and Plain().with_input_limits([(-1, 1)]) is None
    lmi = efuzzy.make("designer", "feng-relaxed", zeta=1.1).with_input_limits([(-2, 2)])
    relaxed = lmi.relaxed()
    assert relaxed.zeta is None and relaxed.input_limits is None and not relaxed.bounds_input
    assert relaxed.relaxed() is None


def test_the_controller_relaxes_only_through_the_contract():
    class Probed(FixedGains):
        """Offers the old, unofficial name only: the controller must not find it."""

        def relaxed(self):
            return None

        def without_input_bound(self):
            raise AssertionError("probed for an attribute outside the contract")

    rb, x = henon_rule_base(), np.array([0.2, 0.05])
    ctl = PDCController(Probed(fail_rules=(0,)), fallback="relax")
    assert ctl.update(rb, x).status == "failed"
    audited = AuditingDesigner(FixedGains(fail_rules=(0,)))
    ctl = PDCController(audited, fallback="relax")
    assert ctl.update(rb, x).status == "relaxed" and len(audited.log) == 2


# --------------------------------------------------------------------------- deadlines
class Slow(FixedGains):
    """Certifies after ``delay`` seconds on the calls listed in ``slow``."""

    def __init__(self, delay=1.0, slow=()):
        super().__init__(K=((-0.5, 0.1),), u0=(-0.9,))
        self.delay, self.slow, self.n = delay, slow, 0

    def design(self, rule_base, x, rules, solver=None):
        self.n += 1
        if self.n in self.slow or self.slow == "all":
            time.sleep(self.delay)
        return super().design(rule_base, x, rules, solver)


def test_a_deadline_too_short_for_any_design_applies_no_gain_and_counts_the_misses():
    learner = SSFBeM(rho=0.3)
    res = efuzzy.simulate("henon", learner, "fuzzy-lyapunov", steps=515, control=(500, 515),
                          deadline=1e-9, bands=BANDS)
    traj = res.trajectory.iloc[500:515]
    attempted = traj["design"].isin(["certified", "relaxed", "failed"])
    assert attempted.all() and (traj["design"] == "failed").all()
    assert traj["deadline_missed"].all() and res.metrics["deadline_misses"] == 15
    assert "deadline missed" in traj["design_message"].iloc[0]
    assert not traj["u1"].any()  # no rule ever holds gains: nothing is applied
    assert res.metrics["certified_fraction"] == 0.0


def test_a_late_design_is_discarded_and_the_last_certified_gains_are_kept():
    designer = Slow(slow=(2,))  # a second design far beyond the deadline, the others far within
    res = efuzzy.simulate("henon", SSFBeM(rho=0.3), designer, steps=504, control=(500, 504),
                          deadline=0.25, fallback="keep")
    traj = res.trajectory
    assert traj["deadline_missed"].tolist()[500:] == [False, True, False, False]
    assert traj.iloc[501]["design"] == "failed"
    assert "deadline missed" in traj.iloc[501]["design_message"]

    class FailsSecond(Slow):  # the same designer, failing its second design in time
        def design(self, rule_base, x, rules, solver=None):
            if self.n == 1:
                self.n += 1
                return Design(tuple(int(r) for r in rules), Status.INFEASIBLE, False)
            return super().design(rule_base, x, rules, solver)

    ref = efuzzy.simulate("henon", SSFBeM(rho=0.3), FailsSecond(), steps=504,
                          control=(500, 504), fallback="keep")
    # the late gains were never applied: the inputs are those of a failed second design
    np.testing.assert_array_equal(traj["u1"], ref.trajectory["u1"])
    assert (ref.trajectory["design"].iloc[500:] == traj["design"].iloc[500:]).all()


class Spy(Solver):
    """Records the per-call time limit the caller imposed during each solve."""

    capabilities = frozenset({"sdp", TIME_LIMIT})

    def __init__(self):
        self.inner = efuzzy.make("solver", "clarabel-direct")
        self.seen: list = []

    def solve(self, problem):
        self.seen.append(self.call_time_limit)
        with self.inner.time_limited(self.call_time_limit):
            return self.inner.solve(problem)


def test_the_deadline_reaches_the_solver_as_its_time_limit():
    spy = Spy()
    rb, x = henon_rule_base(), np.array([0.2, 0.05])
    ctl = PDCController(efuzzy.make("designer", "fuzzy-lyapunov"), spy, deadline=2.0)
    assert ctl.update(rb, x).status == "certified"
    assert len(spy.seen) == 1 and 0.0 < spy.seen[0] <= 2.0
    assert spy.call_time_limit is None  # restored after the design
    ctl = PDCController(efuzzy.make("designer", "fuzzy-lyapunov"), spy)
    ctl.update(rb, x)
    assert spy.seen[-1] is None
    default = PDCController(efuzzy.make("designer", "fuzzy-lyapunov"), deadline=1.0)
    assert TIME_LIMIT in default.solver.capabilities


@pytest.mark.parametrize("name", ["clarabel-direct", "clarabel", "chain"])
def test_solvers_with_the_capability_honour_the_callers_time_limit(name):
    solver = efuzzy.make("solver", name)
    problem = efuzzy.make("designer", "fuzzy-lyapunov").formulate(
        henon_rule_base(), np.array([0.2, 0.05]), np.array([0]))
    assert TIME_LIMIT in solver.capabilities
    free = solver.solve(problem)
    with solver.time_limited(1e-9):
        assert solver.call_time_limit == 1e-9
        cut = solver.solve(problem)
    assert solver.call_time_limit is None
    assert free.status is Status.OPTIMAL and cut.status is not Status.OPTIMAL
    again = solver.solve(problem)
    assert again.status is Status.OPTIMAL and np.array_equal(again.y, free.y)


# ------------------------------------------------------------------- history to a file
@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_a_closed_loop_streams_its_history_to_a_file(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    res = efuzzy.simulate("henon", SSFBeM(rho=0.3), PerRuleLQR(), steps=530,
                          control=(500, 530), history=path, chunk_rows=64)
    assert res.history_path == path
    if suffix == ".parquet":
        table = pd.read_parquet(path)
    else:
        text = {"design_message": str, "detection_rules": str}
        table = pd.read_csv(path, dtype=text).fillna(dict.fromkeys(text, ""))
    pd.testing.assert_frame_equal(table, res.trajectory, check_dtype=suffix == ".parquet")
    ref = efuzzy.simulate("henon", SSFBeM(rho=0.3), PerRuleLQR(), steps=530,
                          control=(500, 530))
    assert ref.metrics == res.metrics


def test_an_online_log_streamed_to_a_file_is_finished_on_close(tmp_path):
    path = tmp_path / "log.parquet"
    with OnlineController(SSFBeM(rho=0.3), None, history=path) as ctl:
        _user_loop(ctl, 40, (40, 40))
        assert ctl.log is None
    table = pd.read_parquet(path)
    assert table["k"].tolist() == list(range(40))
    samples = ctl.learner.n_samples
    with pytest.raises(ValidationError, match="is closed"):
        ctl.step([0.1, 0.2], control=False)
    assert ctl.k == 40 and ctl.learner.n_samples == samples  # nothing changed


def test_an_in_memory_log_steps_on_after_close():
    ctl = OnlineController(SSFBeM(rho=0.3), None)
    _user_loop(ctl, 10, (10, 10))
    ctl.close()
    ctl.step([0.1, 0.2], control=False)
    assert ctl.log["k"].tolist() == list(range(11))


def test_a_non_finite_measurement_error_shows_the_measurement_under_a_reference():
    ctl = OnlineController(SSFBeM(rho=0.3), None, reference=lambda k: np.array([0.5, 0.5]),
                           tracking="shift", n_states=2)
    with pytest.raises(ValidationError, match=r"not finite: \[nan +1\.\]"):
        ctl.step([np.nan, 1.0], control=False)


# ------------------------------------------------------------------ the plant boundary
class Returns(Plant):
    """A 2-state plant whose ``step`` or ``measure`` returns ``value``."""

    n_states, n_inputs = 2, 1

    def __init__(self, value=None, where="step"):
        self.value, self.where = value, where

    def step(self, k, x, u):
        return self.value if self.where == "step" else np.array([0.5, 0.1])

    def measure(self, k, x):
        return self.value if self.where == "measure" else x


@pytest.mark.parametrize("value, match", [
    (np.zeros(3), r"shape \(2,\)"), (np.zeros(1), r"shape \(2,\)"), (0.5, r"shape \(2,\)"),
    (None, "None"), ("ab", "real vector"), (np.array([None, 1.0], dtype=object), "object"),
    (np.array([1j, 0.0]), "complex"), (np.zeros((2, 1)), r"shape \(2,\)"),
])
@pytest.mark.parametrize("where", ["step", "measure"])
def test_what_a_plant_returns_is_checked_naming_the_plant(value, match, where):
    with pytest.raises(ValidationError, match=f"plant Returns: {where}.*{match}"):
        efuzzy.simulate(Returns(value, where), "ss-fbem", steps=5, control=None)
    with pytest.raises(ValidationError, match=f"plant Returns: {where}"):
        predict_stream(Returns(value, where), "ss-fbem", steps=5)


def test_a_plant_returning_a_list_of_numbers_is_accepted():
    res = efuzzy.simulate(Returns([0.5, 0.1]), "ss-fbem", steps=5, control=None)
    assert res.trajectory["x1"].tolist() == [0.0, 0.5, 0.5, 0.5, 0.5]


@pytest.mark.parametrize("attr, value", [("n_states", 0), ("n_inputs", 0),
                                         ("n_states", 2.0), ("n_inputs", None)])
def test_a_plant_without_states_or_inputs_is_refused(attr, value):
    plant = Returns(np.zeros(2))
    setattr(plant, attr, value)
    with pytest.raises(ValidationError, match=f"plant Returns: {attr} must be an integer"):
        efuzzy.simulate(plant, "ss-fbem", steps=5, control=None)
    with pytest.raises(ValidationError, match=f"plant Returns: {attr}"):
        ClosedLoop(plant, SSFBeM())


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning")
def test_prediction_stops_at_the_divergence_bound():
    with pytest.raises(DivergenceError, match="1e\\+12"):
        predict_stream("henon", "ss-fbem", steps=200, x0=[1e5, 0.0])


def test_a_reference_callable_that_raises_is_named_with_its_step():
    def wobble(k):
        if k == 7:
            raise RuntimeError("sensor table ended")
        return np.zeros(2)

    with pytest.raises(ValidationError, match=r"wobble raised at k=7: RuntimeError: sensor"):
        efuzzy.simulate("henon", "ss-fbem", PerRuleLQR(), steps=20, control=(5, 20),
                        reference=wobble)


def test_a_closed_loop_takes_a_ready_controller_and_refuses_its_arguments_twice():
    ctl = OnlineController(SSFBeM(rho=0.3), PerRuleLQR(), n_states=2)
    loop = ClosedLoop(Henon(), ctl, control=(5, 10))
    for _ in range(12):
        loop.step()
    assert loop.online is ctl and len(ctl.log) == 12 and loop.learner is ctl.learner
    with pytest.raises(ValidationError, match="setpoint: these belong to the OnlineController"):
        ClosedLoop(Henon(), OnlineController(SSFBeM(), None), setpoint=[0.1, 0.0])


def test_the_latency_of_every_step_is_measured():
    ctl = OnlineController(SSFBeM(rho=0.3), None)
    assert np.isnan(ctl.step_time)
    ctl.step([1.0, 0.0], control=False)
    assert np.isfinite(ctl.step_time) and ctl.step_time >= 0.0
    assert "step_time" not in ctl.log  # the log stays deterministic


def test_learn_ends_the_stream_with_the_last_transition():
    ctl = OnlineController(SSFBeM(rho=0.3), None)
    ctl.step([1.0, 0.0], control=False)
    ctl.learn([-0.4, 0.3])
    assert ctl.learner.n_samples == 1 and ctl.k == 2 and len(ctl.log) == 1
    ctl.step([1.076, -0.12], control=False)  # no input followed the learnt sample
    assert ctl.learner.n_samples == 1


def test_time_limits_nest_to_the_tighter_one_and_are_restored():
    solver = efuzzy.make("solver", "scs")
    with solver.time_limited(2.0):
        with solver.time_limited(5.0):
            assert solver.call_time_limit == 2.0
        with solver.time_limited(0.5), solver.time_limited(None):
            assert solver.call_time_limit == 0.5
        assert solver.call_time_limit == 2.0
    assert solver.call_time_limit is None
    with pytest.raises(ValidationError, match="seconds"), solver.time_limited(-1.0):
        pass
