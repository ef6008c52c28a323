"""``python -m ehservo_ros.bag BAG...``: recover bags cut short, print what was done."""

import argparse
import sys
from typing import List, Optional

from . import BagError, recover

__all__ = ['main']


def main(argv: Optional[List[str]] = None) -> int:
    """Recover each bag folder given; return 0, or 1 if one could not be recovered."""
    parser = argparse.ArgumentParser(
        prog='python -m ehservo_ros.bag',
        description='Recover rosbag2 MCAP bags cut short (kill -9, full disk): rewrite each '
                    'truncated .mcap up to its last complete chunk (the original is kept as '
                    '.mcap.truncated) and rewrite metadata.yaml.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag folder')
    args = parser.parse_args(argv)
    code = 0
    for bag in args.bags:
        try:
            report = recover(bag)
        except (BagError, ValueError) as exc:
            print(f'{bag}: {exc}', file=sys.stderr)
            code = 1
            continue
        if report.recovered_files:
            print(f'{bag}: recovered {report.messages} messages in '
                  f'{", ".join(report.recovered_files)}; {report.bytes_dropped} bytes of '
                  f'incomplete tail dropped')
        else:
            print(f'{bag}: complete, metadata.yaml rewritten')
    return code


if __name__ == '__main__':
    sys.exit(main())
