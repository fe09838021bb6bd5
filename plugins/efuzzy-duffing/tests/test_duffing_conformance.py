"""efuzzy's conformance suite on both plug-ins: the one line every plugin's tests start with."""

import pytest

# efuzzy's plant and designer checks are still being written; run them as soon as they exist.
pytest.importorskip("efuzzy.testing.checks_plant")
pytest.importorskip("efuzzy.testing.checks_designer")

# --8<-- [start:conformance]
from efuzzy.testing import parametrize_with_checks  # noqa: E402

from efuzzy_duffing import Duffing, PolePlacement  # noqa: E402


@parametrize_with_checks([Duffing, PolePlacement])
def test_conformance(check):
    check()
# --8<-- [end:conformance]
