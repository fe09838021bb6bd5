"""efuzzy's conformance suite on both plug-ins: the one line every plugin's tests start with."""

# --8<-- [start:conformance]
from efuzzy.testing import parametrize_with_checks

from efuzzy_duffing import Duffing, PolePlacement


@parametrize_with_checks([Duffing, PolePlacement])
def test_conformance(check):
    check()
# --8<-- [end:conformance]
