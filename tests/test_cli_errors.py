"""The CLI's error message: printed verbatim, on one line, exit code 2."""

import pytest

from dynopets.cli.common import user_errors


def test_error_message_is_verbatim_and_never_hard_wrapped(capsys):
    path = "/tmp/" + "/".join(["a-rather-long-folder-name"] * 6) + "/nan.csv"
    msg = f"{path}: line 3: tracks must have shape [T, N, 2] = [5, 7, 2], got [5, 7]; drop the row or fix the estimate"

    @user_errors
    def cmd():
        raise ValueError(msg)

    with pytest.raises(SystemExit) as e:
        cmd()
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.strip() == f"error: {msg}"
