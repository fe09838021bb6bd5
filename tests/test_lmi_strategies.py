"""The exported hypothesis strategies generate what they promise."""

import numpy as np
from hypothesis import HealthCheck, given, settings

from efuzzy.testing import strategies as efs
from efuzzy.types import RuleBase

FAST = settings(max_examples=200, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@FAST
@given(m=efs.psd_matrices(3, min_eigenvalue=0.5, max_eigenvalue=4.0))
def test_psd_matrices_are_symmetric_with_eigenvalues_in_range(m):
    np.testing.assert_array_equal(m, m.T)
    lam = np.linalg.eigvalsh(m)
    assert lam[0] >= 0.5 - 1e-9 and lam[-1] <= 4.0 + 1e-9


@FAST
@given(rb=efs.rule_bases(n_states=(2, 3), n_inputs=(1, 2), n_rules=(1, 3), stabilisable=True))
def test_stabilisable_rule_bases_are_robustly_stabilisable(rb):
    assert isinstance(rb, RuleBase) and 1 <= rb.n_rules <= 3
    assert all(efs.pbh_distance(a, b) >= 0.1 for a, b in zip(rb.A, rb.B, strict=True))


@FAST
@given(rb=efs.rule_bases(n_states=(2, 3), n_inputs=(1, 2), stabilisable=False))
def test_unstabilisable_rule_bases_have_an_unreachable_unstable_mode(rb):
    assert efs.pbh_distance(rb.A[0], rb.B[0]) < 1e-9
    assert np.abs(np.linalg.eigvals(rb.A[0])).max() >= 1.2 - 1e-9


@FAST
@given(x=efs.states(4, bound=0.5))
def test_states_are_finite_and_bounded(x):
    assert x.shape == (4,) and np.isfinite(x).all() and np.abs(x).max() <= 0.5
