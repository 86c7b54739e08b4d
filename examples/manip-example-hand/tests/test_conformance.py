"""The plugin passes manip's own conformance check for hands."""

from manipcli.testing import check_hand
from manip_example_hand.hand import WideJawHand


def test_wide_jaw_conforms():
    check_hand(WideJawHand)
