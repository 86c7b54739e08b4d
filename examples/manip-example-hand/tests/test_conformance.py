"""The plugin passes manip's own conformance check for hands."""

from manip_example_hand.hand import WideJawHand

from manipcli.testing import check_hand


def test_wide_jaw_conforms():
    check_hand(WideJawHand)
