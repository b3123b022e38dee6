"""Command-line entry point of the maglev stack (``maglev``)."""

import argparse
import sys


def _cmd_reproduce(args: argparse.Namespace) -> int:
    # Imported lazily so that `maglev --help` stays fast.
    from maglev_bringup import reproduce

    return reproduce.main(json_output=args.json)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='maglev', description='maglev control stack tools.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True

    rep = sub.add_parser(
        'reproduce', help='run the reference experiments and report results')
    rep.add_argument('--json', action='store_true',
                     help='print results as JSON instead of text')
    rep.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # `maglev ... | head`
        sys.stderr.close()
        return 0


if __name__ == '__main__':
    sys.exit(main())
