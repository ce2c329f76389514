"""rehab-session through canopen_driver_node and emulated drives: ``--driver canopen-emulated``.

    .venv/bin/python -m tests.canopen.protocol_driver elbow-follow --short --out DIR

Kept as the entry point of tests/canopen/test_protocol_canopen.py; the node specs come from
``rehab_bringup.core.graph.canopen_specs`` (the runner's own option).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from rehab_bringup import session


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    return session.main([*args, '--driver', 'canopen-emulated'])


if __name__ == '__main__':
    sys.exit(main())
