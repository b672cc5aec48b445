"""BringupOptions: what the command line gives, and what is refused at once."""

from __future__ import annotations

import pytest

from engraver_ros.cli import _parser
from engraver_ros.launcher import BringupOptions


def options_of(*argv: str) -> BringupOptions:
    args = _parser().parse_args(['bringup', *argv])
    return BringupOptions.from_namespace(args, progress=None)


def test_view_wait_comes_from_the_command_line_and_needs_view() -> None:
    assert options_of('--view', '--view-wait').view_wait is True
    assert options_of('--view').view_wait is False
    with pytest.raises(ValueError, match='view_wait needs view'):
        options_of('--view-wait')


def test_view_port_and_host_are_checked() -> None:
    with pytest.raises(ValueError, match='view_port must be 0..65535, got 70000'):
        BringupOptions(view=True, view_port=70000, progress=None)
    with pytest.raises(ValueError, match='view_host must name an address'):
        BringupOptions(view=True, view_host='', progress=None)
