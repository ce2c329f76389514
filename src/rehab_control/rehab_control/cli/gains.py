"""``rehab-gains``: controller gain design from the command line.

Examples::

    rehab-gains pole-placement --inertia 2 --viscous 0.0139 --torque-constant 1.98 \\
        --zeta 0.7071 --time-constant 0.4
    {"k_p": 12.626..., "k_d": 5.0434...}

    rehab-gains exp-impedance --slope 100 --max-error 0.05 --max-torque 10
    {"K1": 3.9795..., "K2": 25.128...}

Exit codes: 0 success, 2 bad or impossible input (message on stderr).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence

from rehab_control.core.design import exp_gains, pole_placement
from rehab_control.errors import ConfigError


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors exit with code 2 after a one-line message."""


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with both sub-commands."""
    parser = _Parser(
        prog='rehab-gains',
        description='Design controller gains for the seed controllers and print them as JSON.',
        epilog='Exit status: 0 on success, 2 on bad or impossible input.',
    )
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    pp = sub.add_parser(
        'pole-placement',
        help='RehabRoby state-feedback gains k_p, k_d (seed 002 eqs. 3.18-3.20)',
        description=(
            "State-feedback gains of one joint M q'' + B_v q' = K_tr i by pole placement: "
            'w0 = 1/(zeta T), k_p = M w0^2 / K_tr [A/rad], k_d = (2 zeta w0 M - B_v) / K_tr '
            '[A*s/rad]. Seed values: zeta = 0.7071, T = 0.4 s.'
        ),
    )
    pp.add_argument('--inertia', type=_finite, required=True, metavar='M',
                    help='mean axis inertia M, kg*m^2 (> 0)')
    pp.add_argument('--viscous', type=_finite, required=True, metavar='B',
                    help='viscous friction B_v, N*m*s/rad (>= 0)')
    pp.add_argument('--torque-constant', type=_finite, required=True, metavar='K',
                    help='K_tr = motor torque constant * gear ratio, N*m/A (> 0)')
    pp.add_argument('--zeta', type=_finite, required=True, metavar='Z',
                    help='damping ratio xi (> 0), e.g. 0.7071')
    pp.add_argument('--time-constant', type=_finite, required=True, metavar='T',
                    help='characteristic time T = 1/(xi w0), s (> 0), e.g. 0.4')
    ex = sub.add_parser(
        'exp-impedance',
        help='exponential impedance gains K1, K2 (seed 004 eqs. 5-8)',
        description=(
            'Solve T_max = K1 (exp(S0 e_max / K1) - 1) for K1 numerically, then K2 = S0 / K1, '
            'so that tau(e) = K1 (exp(K2 e) - 1) starts with slope S0 and reaches T_max at '
            'e_max. Requires T_max > S0 * e_max.'
        ),
    )
    ex.add_argument('--slope', type=_finite, required=True, metavar='S0',
                    help='initial slope S0 = K1*K2, N*m/rad (> 0)')
    ex.add_argument('--max-error', type=_finite, required=True, metavar='E',
                    help='angle error e_max at the maximum torque, rad (> 0)')
    ex.add_argument('--max-torque', type=_finite, required=True, metavar='T',
                    help='maximum torque T_max, N*m (> S0 * e_max)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rehab-gains``; returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:  # argparse already printed usage / the error to stderr
        return int(exc.code) if isinstance(exc.code, int) else 2
    try:
        if args.command == 'pole-placement':
            k_p, k_d = pole_placement(args.inertia, args.viscous, args.torque_constant,
                                      args.zeta, args.time_constant)
            result = {'k_p': k_p, 'k_d': k_d}
        else:
            k1, k2 = exp_gains(args.slope, args.max_error, args.max_torque)
            result = {'K1': k1, 'K2': k2}
    except ConfigError as exc:
        print(f'rehab-gains {args.command}: error: {exc}', file=sys.stderr)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
