"""The GCS failsafe the ArduPilot backend sets before arming, chosen from the mission (no firmware needed):
land -> FS_GCS_ENABLE 5, return -> 1; FS_GCS_TIMEOUT after our own link guard; a user's value is used
and said so, unless it is no failsafe (0) or out of ArduCopter's range."""

from __future__ import annotations

import pytest

from dronevla_cli.backends.ardupilot import ArdupilotBackendError, gcs_failsafe_for
from dronevla_cli.config import SafetySpec


@pytest.mark.parametrize(("failsafe", "enable"), [("land", 5), ("return", 1)])
def test_the_missions_failsafe_picks_the_action(failsafe, enable):
    fs = gcs_failsafe_for(SafetySpec(failsafe=failsafe))
    assert (fs.enable, fs.timeout_s) == (enable, 5.0)  # link_timeout_s 3 + 2, the stock 5 s
    assert fs.params()["FS_GCS_ENABLE"][0] == enable and f"mission's failsafe: {failsafe}" in fs.source


@pytest.mark.parametrize(("link_timeout_s", "timeout_s"), [(1, 5.0), (3, 5.0), (6.5, 9.0), (200, 120.0)])
def test_the_firmwares_timeout_comes_after_our_link_guard(link_timeout_s, timeout_s):
    assert gcs_failsafe_for(SafetySpec(link_timeout_s=link_timeout_s)).timeout_s == timeout_s


def test_a_users_own_values_are_used_and_said_so():
    fs = gcs_failsafe_for(SafetySpec(), {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 8, "RTL_ALT": 150})
    assert (fs.enable, fs.timeout_s) == (1, 8.0)
    assert fs.describe() == ("FS_GCS_ENABLE 1 (RTL), FS_GCS_TIMEOUT 8 s, from the backend params, in place "
                             "of the mission's (land: 5, 5 s)")  # fmt: skip


@pytest.mark.parametrize(
    ("params", "said"),
    [({"FS_GCS_ENABLE": 0}, "FS_GCS_ENABLE 0 in the firmware params is no GCS failsafe"),
     ({"FS_GCS_ENABLE": 2}, "FS_GCS_ENABLE 2 in the firmware params is no GCS failsafe"),
     ({"FS_GCS_ENABLE": float("nan")}, "FS_GCS_ENABLE nan"),
     ({"FS_GCS_TIMEOUT": 1}, "FS_GCS_TIMEOUT 1 s in the firmware params: ArduCopter takes 2-120 s")],
)  # fmt: skip
def test_a_user_value_that_is_no_failsafe_is_a_usage_error(params, said):
    with pytest.raises(ArdupilotBackendError, match=said) as info:
        gcs_failsafe_for(SafetySpec(), params)
    assert info.value.exit_code == 2
