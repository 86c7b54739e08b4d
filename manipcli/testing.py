"""Conformance checks that plugin authors run in their own test suites.

Each plugin kind of ``manipcli.extension_points`` has one ``check_<kind>`` function that
raises ``AssertionError`` naming the first expectation the plugin fails, in the spirit
of scikit-learn's ``check_estimator``::

    from manipcli.testing import check_hand
    check_hand(MyHand)
"""

from manipcli.testing_hands import check_hand
from manipcli.testing_plugins import (
    check_executor,
    check_object_source,
    check_planner,
    check_strategy,
    check_task,
)

__all__ = [
    "check_executor",
    "check_hand",
    "check_object_source",
    "check_planner",
    "check_strategy",
    "check_task",
]
