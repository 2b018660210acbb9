"""
``hybrid``: the project's command line (parser and main).

Every bad input ends with one line on stderr and exit status 2 (no traceback); a failure of
something that started (a run, a damaged recording) with one line and exit status 1.
"""

import os
import sys

from compensators import ConfigError
from hybrid_common.exits import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_USAGE

from .args import one_line, Parser
from .commands import GROUPS
from .errors import ToolError, UsageError
from .meter import Heartbeat
from .runfile import expand_config

__all__ = ['build_parser', 'main']


def build_parser():
    """Build the ``hybrid`` argument parser with every command group registered."""
    p = Parser(prog='hybrid',
               description='Computation delay and its compensation in a hybrid loop.')
    sub = p.add_subparsers(dest='cmd', parser_class=Parser)
    sub.required = True
    for group in GROUPS:
        group.register(sub)
    return p


def main(argv=None):
    """Run one ``hybrid`` command; return its exit status."""
    try:
        argv = sys.argv[1:] if argv is None else argv
        parser = build_parser()
        args = parser.parse_args(expand_config(argv, parser))
        with Heartbeat(f'hybrid {getattr(args, "cmd", "") or ""}'.strip()):
            return int(args.func(args) or 0)
    except (UsageError, ConfigError) as e:
        # a ConfigError this far up: input found unusable only once computed with (a loop
        # that grows beyond any number within a period); as bad input, one line and 2
        print(f'hybrid: error: {one_line(e)}', file=sys.stderr)
        return EXIT_USAGE
    except ToolError as e:
        print(f'hybrid: error: {one_line(e)}', file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print('hybrid: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return 0
    except Exception as e:        # the top level: never a traceback (HYBRID_DEBUG=1 shows it)
        if os.environ.get('HYBRID_DEBUG'):
            raise
        print(f'hybrid: internal error: {type(e).__name__}: {" ".join(str(e).split())[:300]} '
              '(set HYBRID_DEBUG=1 for the traceback)', file=sys.stderr)
        return EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
